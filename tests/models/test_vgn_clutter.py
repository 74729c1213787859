"""Issue 30 kept fixed: a briefly trained VGN grasps boxes, it does not close on air.

Scenes are boxes made in code (``factory.testing.scenes.BoxSpec``) resting on the table, observed the way the
clutter-removal evaluator observes (MuJoCo depth of the spec's cameras fused into a TSDF,
``benchmarks.evaluators.clutter_removal.observe``) and labelled analytically (``box_face_grasps``: top-down grasps
1 cm below the top across the narrower side; negatives in the air above, beside and too wide). VGN trains on them
with the one trainer; on unseen box scenes its top-ranked grasp centres must lie between two opposite faces of a box
with both pads clear of it (the pads straddle the box), and in clutter removal it must beat ``random``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import LabelSet, SceneState
from graspfactory.factory.testing.scenes import BoxSpec, box_face_grasps, box_spec_asset
from graspfactory.labelers.gripper import preset
from graspfactory.models.closing import points_between_fingers, true_points

SPEC = """
version: 1
name: vgn-boxes
seed: 0
scenes: 1
workspace: {size: [0.3, 0.3, 0.3], table_size: [0.6, 0.6], below_table: 0.05}
objects:
  sources:
    - {type: primitives, set: random, shapes: [box], count: 4, seed: 0}
  count: 2
  size: {uniform: [0.04, 0.06]}
  density: 500.0
  friction: 1.0
  split: all
  decomposition: {method: convex_hull}
layout:
  type: pile
  drop_area: [0.1, 0.1]
  drop_height: 0.15
  settle: {lin_tol: 0.005, ang_tol: 0.05, max_steps: 2000, timestep: 0.002}
camera:
  width: 160
  height: 120
  fx: 135.0
  fy: 135.0
  views: 2
  placement: {type: cap, radius: 0.6, theta: {uniform: [0.0, 0.6]}, phi: {uniform: [0.0, 6.2832]}}
  noise: none
  renderer: mujoco
tsdf: {resolution: 32, truncation_voxels: 4}
cloud: {view_voxel: 0.005, fused_voxel: 0.004, normal_radius: 0.01, max_points: 4096}
gripper: franka
labels:
  grasps:
    sampler: {type: surface_normal, points: 20, yaws: 6}
    physics: {lift: 0.1, shake: false}
"""

GRIPPER = preset("franka")


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    from graspfactory.factory.spec import load_spec

    p = tmp_path_factory.mktemp("spec") / "vgn-boxes.yaml"
    p.write_text(SPEC)
    return load_spec(p)


def box_scene(rng: np.random.Generator, n: int) -> tuple[BoxSpec, ...]:
    """``n`` boxes (3.5–5.5 cm across, 3–6 cm tall, any yaw) anywhere in the middle 16 cm of the table, their
    centres at least 7.5 cm apart (no two touch)."""
    centres: list[np.ndarray] = []
    while len(centres) < n:
        c = rng.uniform(0.07, 0.23, size=2)
        if all(np.linalg.norm(c - o) >= 0.075 for o in centres):
            centres.append(c)
    return tuple(BoxSpec(size=(float(rng.uniform(0.035, 0.055)), float(rng.uniform(0.035, 0.055)),
                               float(rng.uniform(0.03, 0.06))),
                         center_xy=(float(c[0]), float(c[1])), yaw=float(rng.uniform(-np.pi, np.pi))) for c in centres)


def box_state(boxes: tuple[BoxSpec, ...]) -> SceneState:
    return SceneState(assets=tuple(dataclasses.replace(box_spec_asset(b), friction=1.0) for b in boxes),
                      T_world_obj=np.array([b.T_world_obj for b in boxes]).reshape(-1, 4, 4),
                      workspace_min=np.array([0.0, 0.0, -0.05]), workspace_max=np.array([0.3, 0.3, 0.25]),
                      table_size=np.array([0.6, 0.6]))


def box_labels(boxes: tuple[BoxSpec, ...]):
    """Analytic top-down labels of boxes (project grasp frame): positives on a 3 × 3 grid over the inner top face,
    1 and 2 cm below it, closing across the narrower side; negatives in the air 2.5 and 4 cm above each positive
    column, and 6 cm beside each box just above the table (``box_face_grasps``'s air and table negatives too)."""
    from graspfactory.factory.core.frames import frame_from_axes
    from graspfactory.factory.testing.scenes import grasp_table

    rows = []
    down = np.array([0.0, 0.0, -1.0])
    for b in boxes:
        T = b.T_world_obj
        ex, ey = T[:3, 0], T[:3, 1]
        a, w, c = b.size
        closing, across, e_close, e_across = (ex, ey, a, w) if a <= w else (ey, ex, w, a)
        R = frame_from_axes(down, closing)
        for u in (-0.25, 0.0, 0.25):
            for v in (-0.15, 0.0, 0.15):
                top = np.array([*b.center_xy, c]) + u * e_across * across + v * e_close * closing
                for dz in (0.01, 0.02):
                    rows.append((top - [0, 0, min(dz, c / 2)], R, e_close, True))
                for dz in (0.025, 0.04):
                    rows.append((top + [0, 0, dz], R, 0.08, False))
        rows.append((np.array([*b.center_xy, 0.02]) + 0.06 * across, R, 0.08, False))
    g = grasp_table([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows], [r[3] for r in rows])
    from graspfactory.factory.core.payloads import GraspTable

    return GraspTable.concat([g, box_face_grasps(boxes, side=False)])


def observed_record(spec, boxes: tuple[BoxSpec, ...], seed: int, index: int = 0):
    """The boxes observed as clutter removal observes them, with analytic top-down labels (:func:`box_labels`)."""
    from graspfactory.benchmarks.evaluators.clutter_removal import observe

    rec = observe(spec, box_state(boxes), np.random.default_rng(seed), index=index, seed=seed)
    return dataclasses.replace(rec, labels=LabelSet(grasps=box_labels(boxes)))


def straddles(boxes: tuple[BoxSpec, ...], position: np.ndarray, R: np.ndarray, max_opening: float = 0.08) -> bool:
    """The grasp's centre lies between two opposite faces of some box (along the closing axis), both open pads are
    clear of that box, and the pads' region holds its surface (``models.closing`` on the true box surface)."""
    for b in boxes:
        T = b.T_world_obj
        p = T[:3, :3].T @ (np.asarray(position, float) - T[:3, 3])
        x = T[:3, :3].T @ np.asarray(R, float)[:, 0]
        h = float(np.abs(x) @ b.half)  # the box's half extent along the closing axis
        s = abs(float(p @ x))  # the centre's offset from the box centre along it
        if s <= h and s + h <= max_opening / 2:
            n = points_between_fingers(true_points(box_state((b,))), position[None], R[None], GRIPPER)[0]
            if n > 0:
                return True
    return False


def _train(spec, tmp_path, steps: int, scenes: int, **over):
    from graspfactory.models.trainer import load_model, train

    rng = np.random.default_rng(0)
    recs = [observed_record(spec, box_scene(rng, int(rng.integers(1, 4))), seed=i, index=i) for i in range(scenes)]
    train("vgn", recs, tmp_path / "run", config="lite", steps=steps, progress=False,
          overrides={"train.batch_size": 4, **over})
    return load_model(tmp_path / "run")[0]


def _top_straddle(model, spec, scenes: int, seed: int) -> list[tuple[bool, float]]:
    """Per unseen scene: (the top-ranked grasp straddles a box, share of the top 3 that do)."""
    from graspfactory.models.base import Observation

    rng = np.random.default_rng(seed)
    out = []
    for i in range(scenes):
        boxes = box_scene(rng, 2)
        rec = observed_record(spec, boxes, seed=1000 + i)
        g = model.predict(Observation.from_record(rec)).grasps
        if not len(g):
            out.append((False, 0.0))
            continue
        R = quat_to_matrix(g.quat_xyzw)
        ok = [straddles(boxes, g.position[k], R[k]) for k in range(min(3, len(g)))]
        out.append((ok[0], float(np.mean(ok))))
    return out


def test_straddle_helper_knows_a_box_grasp_from_air():
    b = BoxSpec(size=(0.04, 0.05, 0.05), center_xy=(0.15, 0.15), yaw=0.3)
    g = box_face_grasps((b,), side=False)
    R = quat_to_matrix(g.quat_xyzw)
    got = [straddles((b,), g.position[k], R[k]) for k in range(len(g))]
    assert got == list(np.asarray(g.success, bool))  # the positives straddle; air above / beside / table do not


@pytest.fixture(scope="module")
def trained(spec, tmp_path_factory):
    """VGN ``lite`` trained 600 steps (batch 4) on 32 box scenes (1–3 boxes each), once for the module; decoded at
    quality threshold 0.3 (so briefly trained, its scores on unseen scenes stay below lite's 0.5 at times)."""
    m = _train(spec, tmp_path_factory.mktemp("vgn-boxes"), steps=600, scenes=32)
    m.config = m.config.replace(quality_threshold=0.3)
    return m


@pytest.mark.slow
def test_briefly_trained_vgn_closes_on_boxes_and_beats_random_at_clutter_removal(spec, trained):
    from graspfactory.benchmarks.evaluators.clutter_removal import (
        ClutterRemovalParams,
        RoundSetup,
        clutter_round,
        physics_of,
    )
    from graspfactory.models.base import Observation
    from graspfactory.models.closing import closing_stats
    from graspfactory.models.registry import build_model

    rng = np.random.default_rng(7)
    stats = []
    for i in range(4):  # unseen scenes: the proposals hold a box between the fingers (true geometry)
        boxes = box_scene(rng, 2)
        g = trained.predict(Observation.from_record(observed_record(spec, boxes, seed=1000 + i))).grasps
        stats.append(closing_stats(g, true_points(box_state(boxes)), GRIPPER, source="true"))
    made = [st for st in stats if st.proposals]
    # the best-scored grasp closes on a box in every scene that has one, most of the rest too (measured 2/3–5/6)
    assert len(made) >= 3 and all(st.top for st in made) and np.mean([st.share for st in made]) >= 0.6, stats
    removed = {}
    for name, m in (("vgn", trained), ("random", build_model("random"))):
        setup = RoundSetup(spec=spec, library=None, model=m, gripper=GRIPPER, physics=physics_of(spec),
                           params=ClutterRemovalParams(objects=2), seed=0)
        rng = np.random.default_rng(3)
        rows = [clutter_round(setup, box_state(box_scene(rng, 2)), np.random.default_rng(r), r)[1] for r in range(3)]
        removed[name] = sum(r["removed"] for r in rows)
    assert removed["vgn"] > removed["random"], removed


@pytest.mark.slow
def test_briefly_trained_vgn_top_grasps_straddle_a_box(spec, trained):
    res = _top_straddle(trained, spec, scenes=4, seed=7)
    assert np.mean([top for top, _ in res]) >= 0.75, res  # the best grasp straddles a box in 3 of 4 unseen scenes
    assert np.mean([share for _, share in res]) >= 0.5, res
