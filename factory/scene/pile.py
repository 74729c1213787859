"""Pile layout (VGN "pile"): drop the objects at random orientations into a box standing on the table,
let them settle, remove the box, settle again.

Drop positions: x, y uniform in the drop square (VGN: the middle third of the workspace), the centre
of mass at ``drop_height`` above the table; an object whose bounding sphere would overlap an earlier
one in x, y is stacked above it instead (so all objects start apart and fall one after the other).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene.mjcf import compile_scene, scene_mjspec
from graspfactory.factory.scene.settle import SceneBuildError, SimulationBlowUp, finish_scene, guarded_settle
from graspfactory.factory.scene.spec import DEFAULT_SETTLE, LAYOUTS, Layout, PileLayout, SettleSpec
from graspfactory.factory.scene.workspace import Workspace, bounding_radius, random_rotation

__all__ = ["pile_scene", "build_pile"]


def _add_box(spec, center_xy: tuple[float, float], inner: tuple[float, float], height: float,
             wall: float = 0.01) -> list[str]:
    import mujoco

    names = []
    hx = 0.5 * inner[0] + 0.5 * wall
    hy = 0.5 * inner[1] + 0.5 * wall
    for i, (dx, dy, sx, sy) in enumerate(
        [(hx, 0.0, 0.5 * wall, hy + 0.5 * wall), (-hx, 0.0, 0.5 * wall, hy + 0.5 * wall),
         (0.0, hy, hx + 0.5 * wall, 0.5 * wall), (0.0, -hy, hx + 0.5 * wall, 0.5 * wall)]
    ):
        name = f"pile_box{i}"
        spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[sx, sy, 0.5 * height],
            pos=[center_xy[0] + dx, center_xy[1] + dy, 0.5 * height],
            rgba=[0.8, 0.8, 0.8, 0.3],
            friction=[0.0, 0.0, 0.0],
            group=4,
        )
        names.append(name)
    return names


def _drop_poses(rng: np.random.Generator, radii: np.ndarray, center: tuple[float, float],
                area: tuple[float, float], drop_height: float, box: tuple[float, float] | None = None,
                gap: float = 0.005) -> np.ndarray:
    """Start poses (K, 4, 4): random orientation, x, y in the drop area (pulled in so that the bounding
    sphere starts inside the box, where it fits), z at ``drop_height`` or stacked above earlier objects."""
    K = len(radii)
    T = np.tile(np.eye(4), (K, 1, 1))
    for k in range(K):
        off = rng.uniform(-0.5, 0.5, 2) * np.asarray(area)
        if box is not None:
            lim = np.maximum(0.5 * np.asarray(box, dtype=float) - radii[k] - gap, 0.0)
            off = np.clip(off, -lim, lim)
        xy = np.asarray(center) + off
        R = random_rotation(rng)
        z = max(drop_height, radii[k] + gap)
        for j in range(k):  # stack above earlier objects whose bounding spheres would overlap
            if np.linalg.norm(T[j, :2, 3] - xy) < radii[j] + radii[k] + gap:
                z = max(z, T[j, 2, 3] + radii[j] + radii[k] + gap)
        T[k, :3, :3] = R
        T[k, :3, 3] = (xy[0], xy[1], z)
    return T


def pile_scene(
    assets: Sequence[ObjectAsset],
    rng: np.random.Generator,
    ws: Workspace,
    *,
    drop_area: tuple[float, float] | None = None,
    drop_height: float = 0.2,
    box_size: tuple[float, float] | None = (0.13, 0.13),
    box_height: float = 0.15,
    max_attempts: int = 3,
    settle_params: SettleSpec = DEFAULT_SETTLE,
    key: str = "layout",
) -> SceneState:
    """Build a settled pile.

    assets : scaled object instances (scene order). ws : workspace box and table size.
    drop_area : (x, y) extent (m) of the drop positions around the workspace centre (default: a third
        of the workspace, as VGN). drop_height : m above the table of the lowest drop.
    box_size : inner (x, y) size (m) of the box the objects fall into; ``None`` = no box.
    box_height : m (not a spec key); the walls are raised to the top of the highest starting object, so
        nothing bounces out of the box while the pile forms. max_attempts : re-drops (fresh random poses) when no object
        stays in the workspace or the pile does not come to rest.
    """
    K = len(assets)
    if K == 0:
        raise SceneBuildError("pile: no objects to drop; check objects.count")
    sx, sy = float(ws.hi[0] - ws.lo[0]), float(ws.hi[1] - ws.lo[1])
    area = (sx / 3.0, sy / 3.0) if drop_area is None else (float(drop_area[0]), float(drop_area[1]))
    radii = np.array([bounding_radius(a) for a in assets])
    cx, cy = ws.table_center
    last: SceneBuildError | None = None
    for _ in range(max(1, int(max_attempts))):
        # (pulling the drop positions inside the box, _drop_poses(box=...), stacks taller towers that
        # topple out of the workspace more often; measured 85 vs 88 of 90 objects kept on vgn-pile)
        T = _drop_poses(rng, radii, (cx, cy), area, drop_height)
        try:
            return _simulate(assets, T, ws, box_size, box_height, settle_params, key)
        except SimulationBlowUp:  # not slow settling: the caller re-draws from a sub-stream (factory.scene.redraw)
            raise
        except SceneBuildError as e:
            last = e
    raise SceneBuildError(f"pile failed {max_attempts} drops (raise {key}.max_attempts); last error: {last}")


def _simulate(assets, T, ws: Workspace, box_size, box_height: float, settle_params: SettleSpec,
              key: str) -> SceneState:
    import mujoco

    K = len(assets)
    cx, cy = ws.table_center
    walls: list[str] = []

    top = float(np.max(T[:, 2, 3] + np.array([bounding_radius(a) for a in assets]))) if K else 0.0
    height = max(float(box_height), top + 0.02)

    def extra(spec):
        if box_size is not None:
            walls.extend(_add_box(spec, (cx, cy), (float(box_size[0]), float(box_size[1])), height))

    spec = scene_mjspec(
        assets, T, table_size=tuple(ws.table_size), table_center=(cx, cy), timestep=settle_params.timestep, extra=extra
    )
    sm = compile_scene(spec, K)
    active = np.ones(K, dtype=bool)
    notes: list[str] = []
    steps = 0
    if walls:
        # the box only has to hold the pile together while it forms: looser tolerances, half the step cap
        radii = np.array([bounding_radius(a) for a in assets])
        first = guarded_settle(sm, assets, active, float(ws.lo[2]), settle_params, "pile.drop",
                               lin_tol=4 * settle_params.lin_tol, ang_tol=4 * settle_params.ang_tol,
                               max_steps=max(1, settle_params.max_steps // 2), radii=radii)
        steps = first.steps
        # remove the box (no recompile: its geoms stop colliding) and settle again
        for name in walls:
            g = mujoco.mj_name2id(sm.model, mujoco.mjtObj.mjOBJ_GEOM, name)
            sm.model.geom_contype[g] = 0
            sm.model.geom_conaffinity[g] = 0
        if not first.settled:
            notes.append(
                f"pile: still moving when the box was removed after {first.steps} steps "
                f"({first.max_lin:.3g} m/s); raise {settle_params.key}.max_steps to wait longer"
            )
    return finish_scene(sm, assets, active, ws, settle_params, notes, steps_so_far=steps,
                        what=f"objects.count / {key}.drop_area", stage="pile.settle" if walls else "pile.drop")


def build_pile(layout: PileLayout, assets: Sequence[ObjectAsset], rng: np.random.Generator, ws: Workspace) -> SceneState:
    """The ``pile`` layout of the spec: :func:`pile_scene` with the keys of ``layout``."""
    return pile_scene(
        assets, rng, ws,
        drop_area=tuple(layout.drop_area),
        drop_height=float(layout.drop_height),
        box_size=None if layout.box_size is None else tuple(layout.box_size),
        max_attempts=int(layout.max_attempts),
        settle_params=layout.settle,
    )


LAYOUTS.add(PileLayout.type, Layout(PileLayout, build_pile))
