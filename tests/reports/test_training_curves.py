"""The training-curves figure draws a run's validation loss dashed on its training loss's panel."""

from __future__ import annotations

import pandas as pd
from report_fixtures import MATRIX, write_cell

from graspfactory.benchmarks.results import ResultsWriter, open_results
from graspfactory.reports.figures import training_curves


def test_validation_curve_shares_the_training_panel(tmp_path):
    url = str(tmp_path / "r")
    w = ResultsWriter.create(url, matrix=MATRIX, matrix_hash="m1", planned=[], dropped=[], provenance={})
    steps = pd.DataFrame({"step": [1, 2, 3, 4], "loss": [1.0, 0.8, 0.7, 0.65], "lr": [1e-3] * 4,
                          "val_loss": [None, 0.9, None, 0.95], "best": [None, True, None, False]})
    write_cell(w, "pile", "vgn", 0, "clutter_removal", {("gsr", "all"): 0.5}, raw={"train_metrics": steps})
    w.consolidate()
    res = training_curves([open_results(url)])
    fig = res.figures["training_curves"]
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert titles == ["best", "loss", "lr"] or titles == ["loss", "lr"]  # no panel of its own for val_loss
    ax = next(a for a in fig.axes if a.get_title() == "loss")
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(lines) == {"vgn s0", "vgn s0 val"} and lines["vgn s0 val"].get_linestyle() == "--"
    assert list(lines["vgn s0 val"].get_xdata()) == [2, 4] and list(lines["vgn s0 val"].get_ydata()) == [0.9, 0.95]
