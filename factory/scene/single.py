"""Single-object layout (ACRONYM-like): one object resting in a stable pose at the workspace centre.

The stable poses of the object's convex hull and their probabilities come from trimesh
(``compute_stable_poses``, quasi-static, deterministic); one is drawn by probability, turned by a
random yaw, placed just above the table and settled in MuJoCo.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene.mjcf import compile_scene, scene_mjspec
from graspfactory.factory.scene.settle import SceneBuildError, finish_scene
from graspfactory.factory.scene.spec import DEFAULT_SETTLE, LAYOUTS, Layout, SettleSpec, SingleLayout
from graspfactory.factory.scene.workspace import Workspace, random_rotation, yaw_rotation

__all__ = ["stable_rotations", "single_scene", "build_single"]


def stable_rotations(asset: ObjectAsset, max_poses: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Resting rotations (P, 3, 3) of the object on a plane and their probabilities (P,), summing to 1."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(asset.vertices), np.asarray(asset.faces), process=False)
    hull = mesh.convex_hull
    try:
        Ts, probs = trimesh.poses.compute_stable_poses(hull, center_mass=np.zeros(3), n_samples=1, threshold=0.0)
    except Exception:  # degenerate hulls: fall back to the asset's own frame
        Ts, probs = np.eye(4)[None], np.ones(1)
    if len(Ts) == 0:
        Ts, probs = np.eye(4)[None], np.ones(1)
    Ts = np.asarray(Ts)[:max_poses]
    probs = np.asarray(probs, dtype=np.float64)[:max_poses]
    probs = probs / probs.sum() if probs.sum() > 0 else np.full(len(Ts), 1.0 / len(Ts))
    return Ts[:, :3, :3], probs


def single_scene(
    assets: Sequence[ObjectAsset],
    rng: np.random.Generator,
    ws: Workspace,
    *,
    position: tuple[float, float] | None = None,
    stable_pose: bool = True,
    random_yaw: bool = True,
    clearance: float = 0.002,
    settle_params: SettleSpec = DEFAULT_SETTLE,
    key: str = "layout",
) -> SceneState:
    """One object (``assets`` must hold exactly one) at ``position`` (x, y, m; default the workspace
    centre): in a stable pose drawn by probability (``stable_pose``), or dropped from a random
    orientation and settled; turned by a random yaw when ``random_yaw``."""
    if len(assets) != 1:
        raise SceneBuildError(f"the single layout takes exactly one object, got {len(assets)}: set objects.count: 1")
    a = assets[0]
    if stable_pose:
        Rs, probs = stable_rotations(a)
        R0 = Rs[int(rng.choice(len(Rs), p=probs))]
    else:
        R0 = random_rotation(rng)
    R = (yaw_rotation(rng.uniform(0.0, 2.0 * np.pi)) if random_yaw else np.eye(3)) @ R0
    pts = np.concatenate([np.asarray(h[0]) for h in a.hulls]) if a.hulls else np.asarray(a.vertices)
    cx, cy = ws.table_center if position is None else (float(position[0]), float(position[1]))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (cx, cy, clearance - float((pts @ R.T)[:, 2].min()))
    spec = scene_mjspec([a], T[None], table_size=tuple(ws.table_size), table_center=ws.table_center,
                        timestep=settle_params.timestep)
    sm = compile_scene(spec, 1)
    return finish_scene(sm, [a], np.ones(1, dtype=bool), ws, settle_params, [], what=f"{key} / objects.size",
                        stage="single.settle")


def build_single(layout: SingleLayout, assets: Sequence[ObjectAsset], rng: np.random.Generator, ws: Workspace) -> SceneState:
    """The ``single`` layout of the spec: :func:`single_scene` with the keys of ``layout``."""
    return single_scene(
        assets, rng, ws,
        position=tuple(layout.position),
        stable_pose=bool(layout.stable_pose),
        random_yaw=bool(layout.random_yaw),
        settle_params=layout.settle,
    )


LAYOUTS.add(SingleLayout.type, Layout(SingleLayout, build_single))
