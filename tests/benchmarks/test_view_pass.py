"""The one view pass (``benchmarks/evaluators/views.py``): view-based evaluators that share a pass get the results
of separate passes on a fresh model each; the runner's groups share only where that holds."""

import numpy as np
import pytest

from graspfactory.benchmarks.cells import cell_groups
from graspfactory.benchmarks.evaluators import (
    EVALUATORS,
    EvalContext,
    ViewSelection,
    evaluate_cell,
    score_views,
    shared_passes,
)
from graspfactory.factory.testing.labelers import box_asset, make_record, make_state, resting
from graspfactory.models.registry import build_model

pytest.importorskip("open3d")
pytest.importorskip("embreex")

B, C = 0.04, 0.15


@pytest.fixture(scope="module")
def records():
    a = box_asset((B, B, B), friction=1.0)
    return [make_record(make_state([(a, resting(a, C + 0.02 * k, C))]), cloud_points=1200, seed=k, index=k)
            for k in range(2)]


def _cell(name, model, records, **params):
    cls = EVALUATORS.get(name)
    return cls(), EvalContext(model=model, model_name="random", dataset=records, scene_spec=None,
                              params=cls.Params(**params), seed=0, rng=np.random.default_rng(0), executor=None)


def _values(res):
    return {(v.metric, v.split): v.value for v in res.metrics}


def test_a_shared_pass_equals_separate_passes_on_a_fresh_model_each(records):
    names = ("graspnet_ap", "pad_contact_ap")
    alone = [_values(evaluate_cell(*_cell(n, build_model("random"), records, top_k=10))) for n in names]
    model = build_model("random")  # one model, one prediction per view for both
    shared = score_views([_cell(n, model, records, top_k=10) for n in names])
    assert [_values(r) for r in shared] == alone
    assert all(len(v) > 3 for v in alone)


def test_which_selections_share_a_pass():
    every = ViewSelection(0, 1, "fused")
    some = ViewSelection(0, 1, "fused", every_view=False)
    assert shared_passes([every, ViewSelection(0, 1, "fused"), ViewSelection(0, 0, "fused"), some, some]) == \
        [[0, 1], [2], [3], [4]]
    with pytest.raises(ValueError, match="cannot share"):
        none: list = []
        score_views([_cell("graspnet_ap", None, none, max_views=1), _cell("pad_contact_ap", None, none, max_views=2)])


def test_the_runner_groups_view_cells_of_one_model_and_seed(tmp_path):
    from graspfactory.benchmarks.cells import CellTask
    from graspfactory.benchmarks.matrix import CellPlan, EvaluatorEntry

    def task(model, evaluator, seed=0, error="", **params):
        cls = EVALUATORS.get(evaluator)
        plan = CellPlan(dataset="d", model=model, config="lite", seed=seed, evaluator=evaluator)
        return CellTask(plan=plan, out=str(tmp_path), matrix_name="m", matrix_hash="h", dataset_url="", dataset_hash="",
                        scene="pile", scene_spec=None, model=None,
                        evaluator=EvaluatorEntry(evaluator, cls.Params(**params), frozenset()), device="cpu",
                        precision="auto", threads=1, evaluator_cls=cls, setup_error=error)

    tasks = [task("random", "graspnet_ap", max_views=1), task("random", "contact_coverage"),
             task("random", "rectangle"), task("random", "clutter_removal"), task("random", "suction_ap", max_views=2),
             task("random", "pad_contact_ap", seed=1, max_views=1), task("random", "pad_contact_ap", max_views=1),
             task("antipodal", "graspnet_ap", max_views=1), task("random", "suction_ap", error="no data", max_views=1)]
    groups = [[t.plan.evaluator + ("" if t.plan.seed == 0 else "@1") + ("" if t.plan.model == "random" else "/a")
               for t in g.tasks] for g in cell_groups(tasks)]
    assert groups == [["graspnet_ap", "contact_coverage", "pad_contact_ap"], ["rectangle"], ["clutter_removal"],
                      ["suction_ap"], ["pad_contact_ap@1"], ["graspnet_ap/a"], ["suction_ap"]]


def test_the_runner_shares_a_pass_and_commits_the_numbers_of_one_cell_per_pass(tmp_path, monkeypatch):
    from _runner_support import matrix_yaml, write

    import graspfactory.benchmarks.cells as cells
    from graspfactory.benchmarks.matrix import load_matrix
    from graspfactory.benchmarks.results import open_results
    from graspfactory.benchmarks.runner import run_matrix

    m = load_matrix(write(tmp_path / "m.yaml", matrix_yaml(
        evaluators="graspnet_ap: {max_views: 1, contacts: mesh}\n  pad_contact_ap: {max_views: 1, top_k: 10}",
        models="random: {}\n  oracle: {}")))
    shared = []
    run_shared = cells._run_shared
    monkeypatch.setattr(cells, "_run_shared", lambda g, ex: shared.append(str(g)) or run_shared(g, ex))
    s = run_matrix(m, str(tmp_path / "shared"), cache=tmp_path / "cache", progress=False)
    assert (s.ok, s.failed, len(shared)) == (4, 0, 2), (s.failures, shared)
    monkeypatch.setattr(cells, "cell_groups", lambda tasks: [cells.CellGroup((t,)) for t in tasks])
    monkeypatch.setattr("graspfactory.benchmarks.runner.cell_groups", cells.cell_groups)
    run_matrix(m, str(tmp_path / "alone"), cache=tmp_path / "cache", progress=False)
    assert len(shared) == 2  # nothing shared the second time
    a, b = (open_results(str(tmp_path / d)) for d in ("shared", "alone"))
    cols = ["cell", "metric", "split", "value", "count"]
    assert a.table[cols].equals(b.table[cols])
    assert [c.cell_id for c in a.cells] == [c.cell_id for c in b.cells]
    for c in a.cells:  # the same raw tables, but for the seconds
        for name in ("views", "ranked"):
            x, y = a.raw(c.cell_id, name), b.raw(c.cell_id, name)
            keep = [k for k in x.columns if not k.endswith("_s")]
            assert x[keep].equals(y[keep]), (c.cell_id, name)
