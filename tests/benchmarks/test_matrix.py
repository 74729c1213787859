"""Matrix specs: bad matrices give clean errors naming the key; cells and dropped pairs; the content hash."""

from __future__ import annotations

import pytest
from _runner_support import matrix_yaml, write  # noqa: E402  (tests/benchmarks on sys.path, rootdir conftest)

from graspfactory.benchmarks.matrix import load_matrix
from graspfactory.factory.core.errors import SpecError


def _load(tmp_path, text: str, name: str = "m.yaml"):
    return load_matrix(write(tmp_path / name, text))


@pytest.mark.parametrize("text, key, allowed", [
    (matrix_yaml(models="nosuch: {}"), "models.nosuch", "antipodal"),
    (matrix_yaml(models="x: {model: nosuch}"), "models.x.model", "random"),
    (matrix_yaml(evaluators="nosuch: {}"), "evaluators.nosuch", "top_score"),
    (matrix_yaml(evaluators="suction_only: {}"), "evaluators.suction_only", "random (forward, grasps)"),
    (matrix_yaml(evaluators="top_score: {radius: fast}"), "evaluators.top_score.radius", "a number"),
    (matrix_yaml(evaluators="top_score: {colour: red}"), "evaluators.top_score.colour", "radius"),
    (matrix_yaml().replace("scenes: 2\n", "scenes: 2\n    colour: red\n", 1), "datasets.pile.colour", "spec"),
    (matrix_yaml().replace("seeds: [0]", "seeds: [0, 0]"), "seeds", "distinct"),
    (matrix_yaml(models="random: {steps: 10}"), "models.random.steps", "no steps"),
])
def test_bad_matrices_name_the_key(tmp_path, text: str, key: str, allowed: str) -> None:
    with pytest.raises(SpecError) as e:
        _load(tmp_path, text)
    msg = str(e.value)
    assert "m.yaml:" in msg and f": {key}:" in msg and allowed in msg, msg
    assert e.value.line is not None


def test_missing_datasets_are_errors(tmp_path) -> None:
    text = matrix_yaml().replace(str(_support_quick()), "nosuch/spec.yaml")
    with pytest.raises(SpecError, match=r"datasets\.pile\.spec: got 'nosuch/spec.yaml': missing dataset"):
        _load(tmp_path, text)
    text = matrix_yaml(extra_dataset="  imported: {path: nosuch.zarr}\n")
    with pytest.raises(SpecError, match=r"datasets\.imported\.path: got 'nosuch.zarr': missing dataset"):
        _load(tmp_path, text)


def test_learned_model_needs_training_data(tmp_path) -> None:
    text = matrix_yaml(models="vgn: {steps: 2}").replace("    train: {scenes: 2, split: all}\n", "")
    with pytest.raises(SpecError, match=r"datasets\.pile: has no training data, but model 'vgn' is trained"):
        _load(tmp_path, text)


def _support_quick():
    from _runner_support import QUICK
    return QUICK


def test_cells_drop_what_does_not_apply_and_say_why(tmp_path) -> None:
    m = _load(tmp_path, matrix_yaml(evaluators="top_score: {}\n  suction_only: {}\n  latency: {repeats: 2}",
                                    models="random: {}\n  sgsin: {steps: 1}", seeds="[0, 1]"))
    planned, dropped = m.cells()
    # 1 dataset x 2 models x 2 seeds x 3 evaluators = 12; random cannot do suction: 2 dropped
    assert len(planned) + len(dropped) == 12 and len(dropped) == 2
    assert {d["model"] for d in dropped} == {"random"} and all(d["evaluator"] == "suction_only" for d in dropped)
    assert "suction_only needs suction; random produces forward, grasps" in dropped[0]["reason"]
    assert m.model("sgsin").outputs == {"grasps", "suction", "forward"} and m.model("sgsin").trainable
    assert len({c.cell_id for c in planned}) == len(planned)


def test_content_hash_follows_the_resolved_scene_spec(tmp_path) -> None:
    a = _load(tmp_path, matrix_yaml(), "a.yaml")
    b = _load(tmp_path, matrix_yaml(), "b.yaml")
    c = _load(tmp_path, matrix_yaml().replace("camera.views=1", "camera.views=2"), "c.yaml")
    assert a.content_hash() == b.content_hash() != c.content_hash()
    assert a.dataset("pile").test.spec_hash != c.dataset("pile").test.spec_hash
    d = _load(tmp_path, matrix_yaml().replace("train: {scenes: 2,", "train: {scenes: 3,"), "d.yaml")
    assert d.dataset("pile").train.key != d.dataset("pile").test.key == a.dataset("pile").test.key


@pytest.mark.parametrize("name", ["smoke.yaml", "quick.yaml", "vgn-sim.yaml", "graspnet-ap.yaml", "suction.yaml",
                                  "reference.yaml", "reference-scaling.yaml"])
def test_shipped_matrices_load(name: str) -> None:
    from _runner_support import ROOT
    path = ROOT / "benchmarks" / "matrices" / name
    assert path.exists(), f"{path} does not ship"
    m = load_matrix(path)
    planned, _ = m.cells()
    assert planned


def test_datasets_restrict_models_and_evaluators(tmp_path) -> None:
    extra = f"  other:\n    spec: {_support_quick()}\n    scenes: 1\n    split: test\n"
    text = matrix_yaml(evaluators="top_score: {datasets: [pile]}\n  latency: {repeats: 2}",
                       models="random: {}\n  vgn: {steps: 1, datasets: [pile]}", extra_dataset=extra)
    m = _load(tmp_path, text)  # 'other' has no training data: fine, vgn does not run there
    planned, dropped = m.cells()
    cells = {(c.dataset, c.model, c.evaluator) for c in planned}
    assert cells == {("pile", "random", "top_score"), ("pile", "random", "latency"), ("pile", "vgn", "top_score"),
                     ("pile", "vgn", "latency"), ("other", "random", "latency")}
    why = {(d["dataset"], d["model"], d["evaluator"]): d["reason"] for d in dropped}
    assert why[("other", "vgn", "latency")] == "vgn runs on pile only (models.vgn.datasets)"
    assert why[("other", "random", "top_score")] == "top_score runs on pile only (evaluators.top_score.datasets)"
    assert m.evaluator("top_score").params == type(m.evaluator("top_score").params)()  # not a parameter
    # without a restriction the content hash is what it was (results directories of shipped matrices stay valid)
    plain = _load(tmp_path, matrix_yaml(), "plain.yaml").to_dict()
    assert "datasets" not in plain["models"][0] and "datasets" not in plain["evaluators"][0]
    with pytest.raises(SpecError, match=r"models\.vgn\.datasets\[0\]: got 'nosuch': unknown dataset; allowed: pile, other"):
        _load(tmp_path, text.replace("datasets: [pile]}\n", "datasets: [nosuch]}\n", 1).replace(
            "vgn: {steps: 1, datasets: [pile]}", "vgn: {steps: 1, datasets: [nosuch]}"), "bad.yaml")


def test_reference_matrix_plans_with_list(tmp_path) -> None:
    """`bench benchmarks/matrices/reference.yaml --list` plans the reference run without generating or training:
    every learned model on the datasets of its papers' metric, each learned model with a validation split and a
    stopping rule."""
    import json
    import subprocess
    import sys

    from _runner_support import ROOT
    path = ROOT / "benchmarks" / "matrices" / "reference.yaml"
    r = subprocess.run([sys.executable, "-m", "graspfactory.factory", "bench", str(path), "--out", str(tmp_path / "r"),
                        "--list", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads(r.stdout)
    planned = {(c["dataset"], c["model"], c["evaluator"]) for c in rows if c["status"] != "dropped"}
    for model in ("vgn", "contact_graspnet", "cgt"):
        assert {("pile", model, "clutter_removal"), ("packed", model, "clutter_removal")} <= planned
    assert {("tabletop", m, "graspnet_ap") for m in ("contact_graspnet", "cgt", "sgsin", "oracle")} <= planned
    assert {("tabletop", m, "rectangle") for m in ("grconvnet", "transcnn")} <= planned
    assert ("tabletop", "sgsin", "suction_ap") in planned and ("pile", "random", "clutter_removal") in planned
    assert not (tmp_path / "r" / "cells").exists()  # planning writes no cell
    m = load_matrix(path)
    assert len(m.seeds) == 3 and m.evaluator("clutter_removal").params.rounds >= 50
    for mo in m.models:
        if mo.trainable:
            over = dict(mo.overrides)
            assert over["val_fraction"] > 0 and over["patience"] > 0 and over["max_minutes"] > 0, mo.label
