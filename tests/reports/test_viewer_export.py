"""The viewer's scene (viser messages, no browser): the gripper of a known grasp is serialised where its pose
says, filters and clicks, the one-file export and the ``graspfactory view`` command's errors and --run."""

from __future__ import annotations

import numpy as np
import pytest
from viewer_fixtures import GRASP_POS, GRASP_WIDTH, TOP_DOWN, one_box_record, write_one_box

from graspfactory.factory.cli import main
from graspfactory.labelers.gripper import preset
from graspfactory.reports.viewer import geometry as G
from graspfactory.reports.viewer.scene import dataset_scene, scene_model
from graspfactory.reports.viewer.viser_scene import (
    SceneViewer,
    ViewOptions,
    export_html,
    make_server,
    read_embedded_scene,
    stop_server,
)


@pytest.fixture(scope="module")
def one_box_url(tmp_path_factory) -> str:
    return write_one_box(str(tmp_path_factory.mktemp("viewer") / "one-box.zarr"))


def _by_name(messages, name, kind):
    return [m for m in messages if m.get("name") == name and m["type"] == kind]


def test_exported_gripper_sits_at_the_grasp_pose() -> None:
    g = preset("franka")
    html, viewer = export_html(scene_model(one_box_record(), g), ViewOptions(color_by="outcome"))
    assert html.lstrip().lower().startswith("<!doctype html") and 'id="gf-notes"' in html
    msgs = read_embedded_scene(html)
    (mesh,) = _by_name(msgs, "/grasps/labels", "BatchedMeshesMessage")
    p = mesh["props"]
    pos = p["batched_positions"].reshape(-1, 3)
    size = p["batched_scales"].reshape(-1, 3)
    col = p["batched_colors"].reshape(-1, 3)
    assert pos.shape == (3, 3)
    for j, (_, half, centre) in enumerate(g.boxes(GRASP_WIDTH)):  # palm, left finger, right finger
        np.testing.assert_allclose(pos[j], TOP_DOWN @ centre + GRASP_POS, atol=1e-6)
        np.testing.assert_allclose(size[j], 2 * half, atol=1e-6)
    # top-down: palm above the grasp centre, the fingers' pads at x = 0.15 ± width / 2
    assert pos[0, 2] > GRASP_POS[2] + g.root_to_centre
    assert pos[1, 0] + size[1, 0] / 2 == pytest.approx(0.15 - GRASP_WIDTH / 2, abs=1e-6)
    np.testing.assert_array_equal(col, np.repeat(G.OUTCOME_COLORS[[G.HELD]], 3, axis=0))  # held: green
    (obj,) = _by_name(msgs, "/objects/0", "SetPositionMessage")
    np.testing.assert_allclose(obj["position"], [0.15, 0.15, 0.03], atol=1e-9)
    assert _by_name(msgs, "/suction/cups", "BatchedMeshesMessage") and _by_name(msgs, "/tsdf", "MeshMessage")
    assert len(_by_name(msgs, "/objects/0/hulls/0", "MeshMessage")) == 1
    assert viewer.shown["labels"].tolist() == [0]


def test_filters_subsets_and_clicks() -> None:
    model = scene_model(one_box_record(), preset("franka"))
    server = make_server()
    try:
        v = SceneViewer(server, model, ViewOptions(), gui=True)
        assert v.filters.color_by == "outcome"  # the scene had a physics trial
        row = v.click("labels", 2)  # the right finger of grasp 0
        assert row["row"] == 0 and row["outcome"] == "held" and row["trial"] == "SUCCESS"
        assert row["position_m"] == [0.15, 0.15, 0.05] and row["width_m"] == 0.05
        assert row["reason"].startswith("physics trial: held")
        assert v.selected == row
        v.filters.max_mu = 0.2  # the grasp holds from μ = 0.3: filtered out
        v.redraw()
        assert v.shown["labels"].size == 0 and "0 shown of 0" in v.notes["labels"]
        v.filters.max_mu, v.filters.outcomes = 1.0, {G.COLLISION}
        v.redraw()
        assert v.shown["labels"].size == 0
        su = v.click("suction", 0)
        assert su["kind"] == "suction" and 0.0 <= su["score"] <= 1.0
    finally:
        stop_server(server)
    # a subset, and the note that says so
    _, viewer = export_html(model, ViewOptions(max_suction=10))
    assert len(viewer.shown["suction"]) == 10 and "evenly spaced subset" in viewer.notes["suction"]


def test_view_command_writes_a_page(one_box_url, tmp_path, capsys) -> None:
    assert main(["view", one_box_url, "--scene", "0", "--html", str(tmp_path / "pages")]) == 0
    page = tmp_path / "pages" / "one-box-scene0000.html"
    assert page.exists() and "one-box" in capsys.readouterr().out
    msgs = read_embedded_scene(page.read_text())
    assert _by_name(msgs, "/grasps/labels", "BatchedMeshesMessage")
    assert dataset_scene(one_box_url, 0).gripper == preset("franka")


def test_view_command_errors(one_box_url, capsys) -> None:
    assert main(["view", one_box_url, "--scene", "7", "--html", "x.html"]) == 2
    err = capsys.readouterr().err
    assert "scene 7" in err and "stored scenes: 0" in err
    assert main(["view", one_box_url, "--scene", "0", "--max-grasps", "-1", "--html", "x.html"]) == 2
    assert "max_grasps" in capsys.readouterr().err
    assert main(["view", one_box_url + "-missing", "--scene", "0", "--html", "x.html"]) == 2


def test_view_command_with_a_baseline_run(one_box_url, tmp_path) -> None:
    out = tmp_path / "pred.html"
    assert main(["view", one_box_url, "--scene", "0", "--run", "antipodal", "--html", str(out)]) == 0
    msgs = read_embedded_scene(out.read_text())
    (pred,) = _by_name(msgs, "/grasps/predictions", "BatchedMeshesMessage")
    assert pred["props"]["batched_positions"].size % 9 == 0 and pred["props"]["batched_positions"].size > 0
    assert "predictions (antipodal" in out.read_text()


def test_controls_hold_any_mu_and_score() -> None:
    """The sliders' ranges hold the scene's largest μ* and the predictions' scores, wherever they fall."""
    import dataclasses

    from graspfactory.reports.viewer.scene import prediction_layer

    rec = one_box_record()
    g = dataclasses.replace(rec.labels.grasps, min_mu=np.array([7.8272786], np.float32))
    rec = dataclasses.replace(rec, labels=dataclasses.replace(rec.labels, grasps=g))
    pred = prediction_layer([[0.15, 0.15, 0.05]] * 2, [[1.0, 0, 0, 0]] * 2, [0.05, 0.04], [0.123456, 0.9876])
    server = make_server()
    try:
        v = SceneViewer(server, scene_model(rec, preset("franka"), predictions=pred), ViewOptions(), gui=True)
        assert v.shown["labels"].tolist() == [0] and v.shown["predictions"].tolist() == [0, 1]
    finally:
        stop_server(server)
