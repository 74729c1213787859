"""The data-scaling figure: GSR and DR of one model against its training scenes (log x), mean ± std over seeds,
from stored results only — the size from each cell's provenance (``train_scenes``, else the ``-n<scenes>`` of its
``train_data_hash``, else the matrix's ``train.scenes``); untrained baselines are left out."""

from __future__ import annotations

import numpy as np
import pytest
from report_fixtures import SCALING, make_results, make_scaling_results

from graspfactory.benchmarks.results import Cell, open_results
from graspfactory.reports.build import write_report
from graspfactory.reports.figures import data_scaling
from graspfactory.reports.headline import headline_table
from graspfactory.reports.scaling import by_training_size, scaling_frame, train_scenes
from graspfactory.reports.tables import TABLES, build_table


@pytest.fixture
def scaling(tmp_path):
    return open_results(make_scaling_results(str(tmp_path / "scaling")))


def test_frame_holds_trained_cells_with_their_size(scaling) -> None:
    d = scaling_frame([scaling])
    assert set(d["model"]) == {"vgn"}                                  # random has no training provenance
    assert sorted(d["train_scenes"].unique()) == [100, 300, 1000]
    gsr = d[d["metric"] == "GSR"].groupby("train_scenes")["value"].mean()
    assert gsr.to_dict() == pytest.approx({100: 50.0, 300: 60.0, 1000: 80.0})


def test_figure_draws_mean_and_std_on_log_x(scaling) -> None:
    res = data_scaling([scaling])
    assert not res.notes
    fig = res.figures["data_scaling"]
    gsr_ax, dr_ax = fig.axes[:2]
    assert gsr_ax.get_xscale() == "log" and gsr_ax.get_xlabel() == "training scenes"
    line = gsr_ax.lines[0]
    assert list(line.get_xdata()) == [100, 300, 1000]
    assert np.allclose(line.get_ydata(), [50.0, 60.0, 80.0])
    assert np.allclose(dr_ax.lines[0].get_ydata(), [30.0, 50.0, 70.0])
    # error bars: sample std over the two seeds (100 scenes: GSR 40 / 60 -> 14.14)
    bars = gsr_ax.collections[0].get_segments()
    lo, hi = bars[0][:, 1]
    assert hi - lo == pytest.approx(2 * np.std([40.0, 60.0], ddof=1))
    assert len(SCALING) == len(bars)


def test_one_size_gives_a_note(result_set) -> None:
    res = data_scaling([result_set])
    assert not res.figures and "data_scaling: not drawn" in res.notes[0]


def test_train_scenes_precedence(scaling) -> None:
    base = {"train_key": "k"}
    c = Cell("x", "pile-n300", "vgn", "lite", 0, "clutter_removal", "ok")
    assert train_scenes(c, scaling) is None                                         # not trained by the run
    assert train_scenes(Cell(**{**c.to_dict(), "provenance": {**base, "train_scenes": 7,
                                                                "train_data_hash": "h-n9"}}), scaling) == 7
    assert train_scenes(Cell(**{**c.to_dict(), "provenance": {**base, "train_data_hash": "h-n9"}}), scaling) == 9
    # an existing training dataset's key has no count: the matrix's train.scenes answers
    assert train_scenes(Cell(**{**c.to_dict(), "provenance": {**base, "train_data_hash": "abc"}}), scaling) == 300


def test_tables_give_a_row_per_training_size(scaling, tmp_path) -> None:
    split = by_training_size(scaling)
    assert by_training_size(split).cells == split.cells                      # idempotent: sizes are still read
    bt = build_table(TABLES.get("clutter"), [split])
    assert [r[0] for r in bt.rows] == ["random", "vgn (100 train scenes)", "vgn (300 train scenes)",
                                       "vgn (1000 train scenes)"]            # numbers in labels sort by value
    means = [bt.cells[((f"vgn ({n} train scenes)",), "pile/GSR (%)")].mean for n in SCALING]
    assert means == pytest.approx([50.0, 60.0, 80.0])                      # not pooled over sizes
    head = headline_table([scaling])
    assert head.cells[(("vgn (1000 train scenes)",), "clutter:pile/DR (%)")].mean == pytest.approx(70.0)
    md = (write_report([scaling], tmp_path / "rep", formats=["md", "png"], scenes=False).out / "report.md").read_text()
    assert "| vgn (1000 train scenes) | **80.0 ± 14.1** |" in md and "| vgn [paper] | 62.3<sup>" in md
    assert "![data_scaling](figures/data_scaling.png)" in md
    # a model trained on one size keeps its name
    one = open_results(make_results(str(tmp_path / "one")))
    assert by_training_size(one) is one


def test_split_sets_give_the_same_scaling(scaling) -> None:
    a, b = scaling_frame([scaling]), scaling_frame([by_training_size(scaling)])
    assert a.sort_values(list(a.columns)).reset_index(drop=True).equals(b.sort_values(list(b.columns)).reset_index(drop=True))
    ax = data_scaling([by_training_size(scaling)]).figures["data_scaling"].axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["100", "300", "1000"]


def test_one_size_per_test_set_keeps_the_model_name(tmp_path) -> None:
    """The reference matrix trains a model on 300 pile and 100 tabletop scenes, each scored on its own test set:
    two sizes, but one per test set — not a scaling run, so the model keeps one row."""
    from report_fixtures import MATRIX, _row

    from graspfactory.benchmarks.results import ResultsWriter, cell_id

    w = ResultsWriter.create(str(tmp_path / "r"), matrix=MATRIX, matrix_hash="m1")
    for ds, n, test_hash in (("pile", 300, "aaaaaaaaaaaa1111"), ("packed", 100, "bbbbbbbbbbbb2222")):
        cid = cell_id(ds, "cgt", "lite", 0, "clutter_removal")
        rows = [_row(cid, ds, "cgt", 0, "clutter_removal", "gsr", 0.5)]
        assert rows[0]["dataset_hash"] == test_hash
        prov = {"git": "abc123", "train_data_hash": f"{test_hash}-n{n}"}
        w.write_cell(Cell(cid, ds, "cgt", "lite", 0, "clutter_removal", "ok", wall_s=1.0, provenance=prov), rows)
    w.consolidate()
    rs = open_results(str(tmp_path / "r"))
    assert {train_scenes(c, rs) for c in rs.cells} == {300, 100}
    assert by_training_size(rs) is rs  # nothing renamed
