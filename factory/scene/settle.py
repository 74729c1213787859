"""Settling by a velocity tolerance, with a step cap; removal of objects that left the workspace or
interpenetrate; the final settle → remove → re-settle loop of every layout (:func:`finish_scene`) that turns a
simulated model into a :class:`SceneState`.

Irregular convex hulls on soft contacts creep at about mm/s and rock in place forever, so "at rest"
means: every active object's *mean* linear speed over a window of steps is below ``lin_tol`` (m/s)
and its mean angular speed below ``ang_tol`` (rad/s), for ``consecutive`` windows in a row (one
window could straddle the apex of a bounce). The step cap bounds the loop.

A *speed guard* watches every settle: a body faster than a physical bound (see :func:`speed_bound`: nothing in a
scene adds energy, so no body released at rest can outrun the free fall from the top of the scene) is a
simulation blow-up, not slow settling; :func:`settle` stops at once and reports it (:class:`BlowUp`), and the
layouts raise :class:`SimulationBlowUp` naming the stage and the object (``factory.scene.redraw`` re-draws).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene.mjcf import SceneModel, body_poses
from graspfactory.factory.scene.workspace import Workspace, bounding_radius

if TYPE_CHECKING:
    from graspfactory.factory.scene.spec import SettleSpec

__all__ = ["SceneBuildError", "SimulationBlowUp", "UnsimulatableObject", "BlowUp", "SettleResult", "settle",
           "speed_bound", "scene_speed_bound", "surface_speeds", "disable_object", "penetrations",
           "outside_workspace", "GRAVITY", "guarded_settle", "finish_scene"]

GRAVITY = 9.81  #: m/s², MuJoCo's default gravity (the scene models keep it)


class SceneBuildError(RuntimeError):
    """A bounded loop of scene building hit its bound. The message names the spec parameter to change."""


class UnsimulatableObject(SceneBuildError):
    """An object cannot be dropped (no collision parts, a degenerate part, a non-physical inertia): raised before
    any simulation; ``problems`` lists (candidate index, asset id, reason)."""

    def __init__(self, problems: list[tuple[int, str, str]]) -> None:
        self.problems = list(problems)
        super().__init__("; ".join(f"candidate {k} ({aid}) cannot be simulated: {why}" for k, aid, why in problems))


@dataclass(frozen=True)
class BlowUp:
    """A body above the speed bound during a settle: ``candidate`` (object index k of the model), its ``speed``
    (m/s: centre-of-mass speed, or angular speed × bounding radius / 2 when that is larger; ``inf`` for a
    non-finite state), the ``bound`` (m/s) and the ``step`` (of that settle) at which it was seen."""

    candidate: int
    speed: float
    bound: float
    step: int


class SimulationBlowUp(SceneBuildError):
    """A simulation of scene building exceeded the physical speed bound. ``stage`` names the phase (``pile.drop``,
    ``pile.settle``, ``packed.settle``, ``single.settle``, ``clutter.settle``), ``candidate`` the object index in
    the simulated scene, ``asset_id`` its asset. Re-drawing (``factory.scene.redraw``) is the remedy, not
    retrying the same draw."""

    def __init__(self, stage: str, candidate: int, asset_id: str, blowup: BlowUp) -> None:
        self.stage, self.candidate, self.asset_id = stage, int(candidate), str(asset_id)
        self.speed, self.bound, self.step = float(blowup.speed), float(blowup.bound), int(blowup.step)
        super().__init__(f"[{stage}] candidate {candidate} ({asset_id}) reached {self.speed:.3g} m/s, above the "
                         f"physical bound {self.bound:.3g} m/s, at step {self.step}: a simulation blow-up")


@dataclass(frozen=True)
class SettleResult:
    steps: int
    settled: bool
    max_lin: float  #: m/s, largest linear speed of an active object at the end
    max_ang: float  #: rad/s
    blowup: BlowUp | None = None  #: the first body above ``max_speed`` (the settle stopped there), else None


def speed_bound(drop: float, *, factor: float = 2.0, floor: float = 2.0) -> float:
    """m/s: ``factor`` × the free-fall speed sqrt(2 g ``drop``) (``drop``: m, the largest height a body can fall
    in the scene), at least ``floor``. Energy is conserved or lost in a scene of bodies released at rest, so a
    centre of mass can only exceed sqrt(2 g drop) by taking energy from heavier neighbours; the factor 2 leaves
    room for that, a blow-up (147 m/s after 15 s of free fall through the table) is far above it."""
    return max(float(floor), float(factor) * math.sqrt(2.0 * GRAVITY * max(float(drop), 0.0)))


def scene_speed_bound(sm: SceneModel, active: np.ndarray, radii: np.ndarray | None, z_floor: float,
                      max_speed: float | None = None) -> float:
    """The bound of a settle of ``sm``: ``max_speed`` when given (m/s), else :func:`speed_bound` of the drop from
    the highest top of an active object (centre z + bounding radius) down to ``z_floor`` (m, the workspace floor)."""
    if max_speed is not None:
        return float(max_speed)
    a = np.asarray(active)
    act = np.flatnonzero(a) if a.dtype == bool else a.astype(np.int64)
    if len(act) == 0:
        return speed_bound(0.0)
    z = sm.data.xpos[sm.body_ids[act], 2]
    r = np.zeros(len(act)) if radii is None else np.asarray(radii, dtype=np.float64)[act]
    top = float(np.max(z + r)) if np.all(np.isfinite(z)) else 0.0
    return speed_bound(top - float(z_floor))


def surface_speeds(sm: SceneModel, act: np.ndarray, radii: np.ndarray | None) -> np.ndarray:
    """(len(act),) m/s: per free body, max(|v_com|, |ω| r / 2) from ``data.qvel`` (r: bounding radius, m; 0
    without radii); inf where the state is not finite. Objects without a free joint read 0."""
    d = sm.data
    out = np.zeros(len(act))
    for i, k in enumerate(act):
        a = int(sm.qvel_adr[k])
        if a < 0:
            continue
        v = np.asarray(d.qvel[a:a + 6], dtype=np.float64)
        if not np.all(np.isfinite(v)) or not np.all(np.isfinite(d.xpos[sm.body_ids[k]])):
            out[i] = np.inf
            continue
        r = 0.0 if radii is None else float(radii[i])
        out[i] = max(float(np.linalg.norm(v[:3])), 0.5 * float(np.linalg.norm(v[3:])) * r)
    return out


def _poses(sm: SceneModel, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    b = sm.body_ids[act]
    return sm.data.xpos[b].copy(), sm.data.xquat[b].copy()


def _mean_speeds(p0, q0, p1, q1, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean linear (m/s) and angular (rad/s) speed between two poses ``dt`` seconds apart."""
    lin = np.linalg.norm(p1 - p0, axis=1) / dt
    dot = np.abs(np.sum(q0 * q1, axis=1))
    ang = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0)) / dt
    return lin, ang


def settle(
    sm: SceneModel,
    active: np.ndarray,
    *,
    lin_tol: float = 5e-3,
    ang_tol: float = 0.05,
    max_steps: int = 3000,
    min_steps: int = 50,
    check_every: int = 25,
    consecutive: int = 2,
    radii: np.ndarray | None = None,
    max_speed: float | None = None,
    speed_radii: np.ndarray | None = None,
) -> SettleResult:
    """Step ``sm`` until the objects ``active`` ((K,) bool or indices) are at rest, or ``max_steps``.

    The speeds tested are *mean* speeds over each window of ``check_every`` steps (net displacement
    and net rotation angle divided by the window's duration), not instantaneous velocities: contact
    jitter and rocking of irregular hulls average out, real creep and motion do not.
    With ``radii`` ((K,) m, bounding radius of every object) the angular test also passes when the
    fastest surface point of an object turns slower than ``lin_tol`` (ang · r < lin_tol): small flat
    hulls spin-creep at ~0.1 rad/s on soft contacts, which moves their surface by only ~mm/s.
    With ``max_speed`` (m/s) every check also reads each active body's speed (:func:`surface_speeds`, with
    ``speed_radii`` (K,) m, default ``radii``); the first body above it (or a non-finite state) stops the settle,
    reported in ``SettleResult.blowup``. The guard only reads the state: it never changes a settle that stays
    below the bound.
    Returns the step count, whether the tolerance was met and the last window's largest speeds.
    Never raises; the caller decides what an unsettled or blown-up scene means.
    """
    import mujoco

    a = np.asarray(active)
    act = np.flatnonzero(a) if a.dtype == bool else a.astype(np.int64)
    m, d = sm.model, sm.data
    if len(act) == 0:
        return SettleResult(0, True, 0.0, 0.0)
    steps = 0
    calm = 0
    lin = ang = np.array([np.inf])
    check_every = max(1, int(check_every))
    rad = None if radii is None else np.asarray(radii, dtype=np.float64)[act]
    srad = rad if speed_radii is None else np.asarray(speed_radii, dtype=np.float64)[act]
    p0, q0 = _poses(sm, act)
    while steps < max_steps:
        n = min(check_every, max_steps - steps)
        mujoco.mj_step(m, d, nstep=n)
        steps += n
        p1, q1 = _poses(sm, act)
        lin, ang = _mean_speeds(p0, q0, p1, q1, n * m.opt.timestep)
        p0, q0 = p1, q1
        if max_speed is not None:
            v = surface_speeds(sm, act, srad)
            bad = np.flatnonzero(~(v <= max_speed))
            if len(bad):
                i = int(bad[np.argmax(np.where(np.isfinite(v[bad]), v[bad], np.inf))])
                return SettleResult(steps, False, float(np.max(lin)), float(np.max(ang)),
                                    BlowUp(int(act[i]), float(v[i]), float(max_speed), steps))
        if not (np.all(np.isfinite(lin)) and np.all(np.isfinite(ang))):
            break
        ang_ok = ang < ang_tol
        if rad is not None:
            ang_ok |= ang * rad < lin_tol
        if steps >= min_steps and lin.max() < lin_tol and ang_ok.all():
            calm += 1
            if calm >= consecutive:
                return SettleResult(steps, True, float(lin.max()), float(ang.max()))
        else:
            calm = 0
    return SettleResult(steps, False, float(np.max(lin)), float(np.max(ang)))


def disable_object(sm: SceneModel, k: int, park: tuple[float, float, float] | None = None) -> None:
    """Take object k out of the simulation: no collisions, parked far away at rest, no gravity effect
    on others. Its geoms stay in the model (nothing is recompiled)."""
    import mujoco

    m, d = sm.model, sm.data
    geoms = np.flatnonzero(sm.geom_object == k)
    m.geom_contype[geoms] = 0
    m.geom_conaffinity[geoms] = 0
    if sm.qpos_adr[k] >= 0:
        a = sm.qpos_adr[k]
        p = park if park is not None else (100.0 + 2.0 * k, 100.0, 100.0)
        d.qpos[a : a + 3] = p
        d.qpos[a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0)
        v = sm.qvel_adr[k]
        d.qvel[v : v + 6] = 0.0
    mujoco.mj_forward(m, d)


def penetrations(sm: SceneModel) -> list[tuple[int, int, float]]:
    """Contacts of the current state as (object a, object b or -1 table / -3 other, depth m > 0) with
    depth = -dist, for contacts that involve at least one object. Call after ``mj_forward``/``mj_step``."""
    d = sm.data
    out = []
    for i in range(d.ncon):
        c = d.contact[i]
        a = int(sm.geom_object[c.geom1])
        b = int(sm.geom_object[c.geom2])
        if a < 0 and b < 0:
            continue
        if a < 0:
            a, b = b, a
        out.append((a, b, float(-c.dist)))
    return out


def outside_workspace(sm: SceneModel, active: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Indices of active objects whose centre of mass is outside the box [lo, hi] (world, m)."""
    act = np.flatnonzero(active)
    T = body_poses(sm)
    p = T[act, :3, 3]
    bad = np.any((p < np.asarray(lo)) | (p > np.asarray(hi)), axis=1) | ~np.all(np.isfinite(p), axis=1)
    return act[bad]


def guarded_settle(sm: SceneModel, assets: Sequence[ObjectAsset], active: np.ndarray, z_floor: float,
                   params: SettleSpec, stage: str, *, lin_tol: float | None = None, ang_tol: float | None = None,
                   max_steps: int | None = None, radii: np.ndarray | None = None) -> SettleResult:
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
