"""Packed layout (VGN "packed"): upright objects placed one at a time at random x, y and yaw, just
above the table; a placement that overlaps an earlier object is rejected (and the object retried
later, within a per-scene budget of placements); then settle.

"Upright" means the asset's own object frame: its +z axis points up (procedural primitives are
built with their axis along z). Overlap is tested with MuJoCo's collision of the convex hulls.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene.mjcf import compile_scene, scene_mjspec
from graspfactory.factory.scene.settle import SceneBuildError, disable_object, finish_scene
from graspfactory.factory.scene.spec import DEFAULT_SETTLE, LAYOUTS, Layout, PackedLayout, SettleSpec
from graspfactory.factory.scene.workspace import Workspace, yaw_rotation

__all__ = ["packed_scene", "build_packed"]


def _lowest_z(asset: ObjectAsset, R: np.ndarray) -> float:
    pts = [np.asarray(h[0]) for h in asset.hulls] or [np.asarray(asset.vertices)]
    v = np.concatenate(pts)
    return float((v @ R.T)[:, 2].min())


def packed_scene(
    assets: Sequence[ObjectAsset],
    rng: np.random.Generator,
    ws: Workspace,
    *,
    margin: float = 0.08,
    clearance: float = 0.002,
    max_attempts: int = 12,
    settle_params: SettleSpec = DEFAULT_SETTLE,
    key: str = "layout",
) -> SceneState:
    """Build a settled packed scene.

    margin : x, y positions are drawn at least ``margin`` (m) inside the workspace edges (VGN: 0.08,
        i.e. [0.08, 0.22] in a 0.3 m workspace).
    clearance : m between the object's lowest point and the table when placed (``drop_gap``).
    max_attempts : placements tried per scene (VGN: 12); a placement that overlaps a placed object is
        undone and that object retried after the others; objects still unplaced are noted in ``removed``.
    """
    import mujoco

    K = len(assets)
    lo_xy = np.asarray(ws.lo[:2], dtype=float) + margin
    hi_xy = np.maximum(np.asarray(ws.hi[:2], dtype=float) - margin, lo_xy)
    cx, cy = ws.table_center
    park = np.tile(np.eye(4), (K, 1, 1))
    park[:, 0, 3] = 100.0 + 2.0 * np.arange(K)
    park[:, 1, 3] = 100.0
    park[:, 2, 3] = 100.0
    spec = scene_mjspec(assets, park, table_size=tuple(ws.table_size), table_center=(cx, cy),
                        timestep=settle_params.timestep)
    sm = compile_scene(spec, K)
    m, d = sm.model, sm.data
    placed = np.zeros(K, dtype=bool)
    notes: list[str] = []

    def overlaps(k: int) -> bool:
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(sm.geom_object[c.geom1]), int(sm.geom_object[c.geom2])
            if (g1 == k and g2 >= 0 and placed[g2]) or (g2 == k and g1 >= 0 and placed[g1]):
                return True
        return False

    # VGN: at most max_attempts placements per scene; an object whose placement overlaps goes to the
    # back of the queue (VGN would draw a new object instead), so every object gets a try first.
    queue = list(range(K))
    attempts = 0
    while queue and attempts < max(1, int(max_attempts)):
        k = queue.pop(0)
        attempts += 1
        a = sm.qpos_adr[k]
        yaw = rng.uniform(0.0, 2.0 * np.pi)
        R = yaw_rotation(yaw)
        xy = rng.uniform(lo_xy, hi_xy)
        z = clearance - _lowest_z(assets[k], R)
        d.qpos[a : a + 3] = (xy[0], xy[1], z)
        d.qpos[a + 3 : a + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        mujoco.mj_forward(m, d)
        if overlaps(k):
            d.qpos[a : a + 3] = park[k, :3, 3]
            d.qpos[a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0)
            queue.append(k)
        else:
            placed[k] = True
    for k in sorted(queue):
        notes.append(
            f"candidate {k} ({assets[k].asset_id}): no overlap-free upright placement within {key}.max_attempts = "
            f"{max_attempts} placements per scene (raise {key}.max_attempts, lower {key}.margin or objects.count)"
        )
    if not placed.any():  # pragma: no cover - the first object can always be placed
        raise SceneBuildError(f"packed: no object could be placed; lower {key}.margin")
    for k in np.flatnonzero(~placed):
        disable_object(sm, int(k))
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    return finish_scene(sm, assets, placed, ws, settle_params, notes, what=f"objects.count / {key}.margin",
                        stage="packed.settle")


def build_packed(layout: PackedLayout, assets: Sequence[ObjectAsset], rng: np.random.Generator, ws: Workspace) -> SceneState:
    """The ``packed`` layout of the spec: :func:`packed_scene` with the keys of ``layout``."""
    return packed_scene(
        assets, rng, ws,
        margin=float(layout.margin),
        clearance=float(layout.drop_gap),
        max_attempts=int(layout.max_attempts),
        settle_params=layout.settle,
    )


LAYOUTS.add(PackedLayout.type, Layout(PackedLayout, build_packed))
