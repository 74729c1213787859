"""Pieces shared by the layouts: the workspace box, random rotations, bounding radii, and the final
settle → remove → re-settle loop that turns a simulated model into a :class:`SceneState`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene.mjcf import SceneModel, body_poses
from graspfactory.factory.scene.settle import (
    SceneBuildError,
    SimulationBlowUp,
    disable_object,
    outside_workspace,
    penetrations,
    scene_speed_bound,
    settle,
)
from graspfactory.factory.scene.spec import SettleSpec

__all__ = ["Workspace", "random_rotation", "yaw_rotation", "bounding_radius", "finish_scene", "guarded_settle"]


@dataclass(frozen=True)
class Workspace:
    """World box and table: ``lo``, ``hi`` (3,) float64, m, world corners of the workspace box; ``table_size``
    (2,) float64, m, the table's x, y extent, centred on the workspace centre (its top is z = 0)."""

    lo: np.ndarray
    hi: np.ndarray
    table_size: np.ndarray

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.lo) + np.asarray(self.hi))

    @property
    def table_center(self) -> tuple[float, float]:
        c = self.center
        return float(c[0]), float(c[1])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) rotation uniform on SO(3) (normalised Gaussian quaternion)."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def bounding_radius(asset: ObjectAsset) -> float:
    """Largest distance (m) of a vertex from the object origin (the centre of mass)."""
    v = np.asarray(asset.vertices)
    if len(v) == 0:
        v = np.concatenate([np.asarray(h[0]) for h in asset.hulls]) if asset.hulls else np.zeros((1, 3))
    return float(np.linalg.norm(v, axis=1).max())


def guarded_settle(sm: SceneModel, assets: Sequence[ObjectAsset], active: np.ndarray, z_floor: float,
                   params: SettleSpec, stage: str, *, lin_tol: float | None = None, ang_tol: float | None = None,
                   max_steps: int | None = None, radii: np.ndarray | None = None):
    """:func:`settle` with the speed guard: the bound of ``params.max_speed`` (or automatic, from the top of the
    active objects down to ``z_floor``, m); raises :class:`SimulationBlowUp` naming ``stage`` and the object.
    ``lin_tol`` / ``ang_tol`` / ``max_steps`` override those of ``params``. Returns the :class:`SettleResult`."""
    radii = np.array([bounding_radius(a) for a in assets]) if radii is None else radii
    bound = scene_speed_bound(sm, active, radii, z_floor, getattr(params, "max_speed", None))
    res = settle(sm, active, lin_tol=params.lin_tol if lin_tol is None else lin_tol,
                 ang_tol=params.ang_tol if ang_tol is None else ang_tol,
                 max_steps=params.max_steps if max_steps is None else max_steps, min_steps=params.min_steps,
                 radii=radii, max_speed=bound)
    if res.blowup is not None:
        k = res.blowup.candidate
        raise SimulationBlowUp(stage, k, assets[k].asset_id, res.blowup)
    return res


def finish_scene(
    sm: SceneModel,
    assets: Sequence[ObjectAsset],
    active: np.ndarray,
    ws: Workspace,
    params: SettleSpec,
    notes: list[str],
    steps_so_far: int = 0,
    what: str = "objects.count",
    stage: str = "settle",
) -> SceneState:
    """Settle the active objects, remove those outside the workspace or interpenetrating (deeper than
    ``params.penetration_tol``), re-settle after a removal, and return the :class:`SceneState` of the
    objects that remain (renumbered 0..K'-1 in their original order).

    Raises :class:`SceneBuildError` when the scene does not come to rest within
    ``params.max_steps`` or when no object remains, :class:`SimulationBlowUp` (naming ``stage``) when a body
    outruns the speed guard (``params.max_speed``).
    """
    import mujoco

    active = np.asarray(active, dtype=bool).copy()
    radii = np.array([bounding_radius(a) for a in assets])
    steps = steps_so_far
    # each removal round removes >= 1 object, so K + 1 rounds bound the loop
    for _ in range(len(assets) + 1):
        res = guarded_settle(sm, assets, active, float(ws.lo[2]), params, stage, radii=radii)
        steps += res.steps
        if not res.settled:
            raise SceneBuildError(
                f"scene did not settle within {params.max_steps} steps (largest speeds {res.max_lin:.3g} m/s, "
                f"{res.max_ang:.3g} rad/s; tolerances {params.lin_tol:g} m/s, {params.ang_tol:g} rad/s): "
                f"raise {params.key}.max_steps or loosen {params.key}.lin_tol / {params.key}.ang_tol"
            )
        mujoco.mj_forward(sm.model, sm.data)
        removed_now: set[int] = set()
        lo = np.asarray(ws.lo, dtype=float)
        hi = np.asarray(ws.hi, dtype=float)
        for k in outside_workspace(sm, active, lo, hi):
            p = body_poses(sm)[k, :3, 3]
            notes.append(f"candidate {k} ({assets[k].asset_id}): left the workspace (centre at {np.round(p, 3).tolist()})")
            removed_now.add(int(k))
        for a, b, depth in penetrations(sm):
            if depth <= params.penetration_tol:
                continue
            victim = max(a, b) if b >= 0 else a
            if victim in removed_now or not active[victim]:
                continue
            other = "the table" if b == -1 else (f"candidate {min(a, b)}" if b >= 0 else "a fixture")
            notes.append(
                f"candidate {victim} ({assets[victim].asset_id}): interpenetrates {other} by {depth * 1000:.1f} mm "
                f"(> {params.key}.penetration_tol = {params.penetration_tol * 1000:.1f} mm)"
            )
            removed_now.add(victim)
        if not removed_now:
            break
        for k in sorted(removed_now):
            disable_object(sm, k)
            active[k] = False
        if not active.any():
            break
    keep = np.flatnonzero(active)
    if len(keep) == 0:
        raise SceneBuildError(
            f"no object is left in the workspace after settling ({len(notes)} removed): "
            f"check {what} and the layout's drop region / workspace.size"
        )
    T = body_poses(sm)[keep]
    return SceneState(
        assets=tuple(assets[k] for k in keep),
        T_world_obj=T,
        workspace_min=np.asarray(ws.lo, dtype=np.float64),
        workspace_max=np.asarray(ws.hi, dtype=np.float64),
        table_size=np.asarray(ws.table_size, dtype=np.float64),
        removed=tuple(notes),
        settle_steps=int(steps),
    )
