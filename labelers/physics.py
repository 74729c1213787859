"""Physics grasp trials in MuJoCo with a floating parallel-jaw hand.

The model is the scene (``factory.scene.mjcf.scene_mjspec``: plane table, one free body per object with its convex
parts) plus a hand built from the same :class:`GripperSpec` boxes the FCL check uses (:mod:`labelers.hand_model`
builds it; this module runs the trials):

* body ``gf_hand`` (free joint, gravity-compensated, mass ``gripper.mass``), whose frame **is** the grasp
  frame (origin at the grasp centre, +z approach, +x closing); it carries the palm box;
* bodies ``gf_finger_left`` / ``gf_finger_right`` on slide joints along ∓x, coupled 1:1 (VGN's gear
  constraint), each driven by a position actuator whose force is limited to ``max_force / 2``;
* a mocap body ``gf_target`` welded to the hand: the trial moves the target, the weld drags the hand,
  so the hand has real velocities and friction can lift an object.

Hand geoms collide with objects and the table but not with each other (contype 2 / conaffinity 1). One trial
(:meth:`GraspSimulator.trial`; batches: :func:`grasp_trials`) tests a hold: restore the saved scene exactly
(``mj_resetData`` + saved qpos/qvel); sweep the open hand kinematically from ``pregrasp`` m back along −z to the grasp
pose, contact-checking every 2 mm (any hand contact → ``COLLIDES_ON_APPROACH``), so the hand starts at rest exactly at
the pose; close the fingers' targets at a finite speed (0.3 s per stroke: no tunnelling through a 1 cm plate) and
squeeze until they stop under the force limit; lift ``lift`` m in world +z (or VGN's retreat, ``PhysicsSpec.retreat``)
over ``lift_time`` (>= 0.5 s), hold ``hold_time`` (>= 0.25 s), optionally shake, and classify. The trial's rules are
spec fields (``PhysicsSpec``: ``approach_clearance``, ``retreat``, ``success_rule``, ``min_width``,
``contact_margin``; ``docs/LABELERS.md``); the hand is the gripper's convex collision parts
(``labelers.gripper.collision_parts``: boxes, or Franka's own meshes as mesh geoms). Outcomes:
:class:`factory.core.payloads.GraspOutcome`. Friction does not creep: MuJoCo's noslip solver runs
``PhysicsSpec.noslip`` iterations per step, so a held grasp stays held however long the hold (a 2 s hold gives the
outcomes of a 0.25 s one). The pads' contact softness (solref 0.008, :data:`labelers.hand_model.PAD_SOLREF`) wins over
the objects' 0.02 through explicit contact pairs (:func:`labelers.hand_model.add_pad_pairs`: one ``<pair>`` per pad
and table/object geom, carrying the pads' solref/solimp); the pair friction is MuJoCo's own ``max(pad, object)`` — the
pads' 0 leaves each object's own. Pairs mean the same on MuJoCo 3.x and 4.x (4.1 removed ``geom/solmix``, which did
this before).

* ``NO_CONTACT`` — closed on nothing (or to under 10 % of the max opening, VGN's test);
  ``OBJECT_EJECTED`` when, in addition, the target object was pushed more than 2 cm;
* ``TWO_OBJECTS`` — more than one object rose with the hand;
* ``DROPPED_ON_LIFT`` — no finger contact after lifting; ``SLIPPED`` — still touching but the object
  rose less than ``hold · lift``; ``DROPPED_ON_SHAKE`` — lost during the shake;
* ``SUCCESS`` — held, risen >= ``hold · lift`` (and through the shake).

Trials are independent: every one starts from the same saved state with zeroed warm starts, so the same inputs give
the same outcomes (MuJoCo is deterministic on one thread). Speed: objects out of reach of a trial
(``PhysicsSpec.isolate``) are frozen for it (see :meth:`GraspSimulator._isolate`); object contacts use condim 3
(:data:`OBJECT_CONDIM`) and pad contacts condim 4 (sliding + torsional, no rolling friction); closing jumps to the
full stroke once both finger servos push at their force limit (the same clipped force,
:meth:`GraspSimulator._saturated`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat_wxyz
from graspfactory.factory.core.payloads import GraspOutcome, SceneState
from graspfactory.labelers.frozen import FROZEN_DERIVED, FROZEN_MASS_SCALE, scale_derived
from graspfactory.labelers.gripper import GripperSpec, collision_parts
from graspfactory.labelers.hand_model import PARK, add_hand, mujoco_module
from graspfactory.labelers.spec import PhysicsSpec
from graspfactory.labelers.trial_motion import retreat_direction, shake_path

#: How far the free-floating protocol (``PhysicsSpec.gravity`` False) moves the table plane down, m: out of reach.
FAR_TABLE = 100.0
#: Contact dimension of object geoms in trials (sliding friction); pad contacts are condim 4 (sliding + torsional).
OBJECT_CONDIM = 3
#: Closing: the finger targets move FAST_FACTOR × faster until SLOW_MARGIN (m) before the first predicted contact.
FAST_FACTOR, SLOW_MARGIN = 4.0, 0.006


@dataclass(frozen=True)
class TrialResult:
    """Outcomes of N trials: outcome (N,) uint8 GraspOutcome (NOT_RUN where ``max_trials`` left a grasp out);
    width (N,) float64 m, the gap between the surfaces both pads press at the end of closing (the pad opening
    where they did not both touch, the max opening where the trial stopped before closing); closed (N,) bool,
    both pads closed on an object (``width`` is a measured object width there); held (N,) int16 object lifted
    (−1 none); steps (N,) int32 physics steps taken."""

    outcome: np.ndarray
    width: np.ndarray
    held: np.ndarray
    steps: np.ndarray
    closed: np.ndarray | None = None


#: Outcomes of a trial that got past closing with both pads on an object.
CLOSED_OUTCOMES = frozenset({GraspOutcome.SUCCESS, GraspOutcome.SLIPPED, GraspOutcome.DROPPED_ON_LIFT,
                             GraspOutcome.DROPPED_ON_SHAKE, GraspOutcome.TWO_OBJECTS})


def grasp_trials(state: SceneState, gripper: GripperSpec, spec: PhysicsSpec | None, position: np.ndarray,
                 R: np.ndarray, target: np.ndarray | None = None, *, free_travel: np.ndarray | None = None,
                 simulator: GraspSimulator | None = None) -> TrialResult:
    """Grasp trials on one MuJoCo scene state: the entry point for labelers and evaluators.

    state : the settled scene (``SceneState``: assets with convex parts, ``T_world_obj``, workspace, table).
    position : (N, 3) float64 m world, grasp centres (grasp frame of :mod:`factory.core.frames`).
    R : (N, 3, 3) float64, columns (x closing, y, z approach), world. target : (N,) int object index (−1 any).
    spec : trial settings (None = the defaults); ``spec.max_trials`` > 0 runs only the first that many
        (the rest NOT_RUN). free_travel : (N,) m, optional, how far the fingers close before the first contact
        (``FingerContacts.free_travel``): closing covers it faster (see :meth:`GraspSimulator.trial`).
    simulator : a :class:`GraspSimulator` already compiled for ``state`` (reuse it across calls on one scene).

    The scene is compiled once for all N trials; each trial restores the saved state (independent and
    deterministic). Returns a :class:`TrialResult`.
    """
    p = spec or PhysicsSpec()
    position = np.asarray(position, float).reshape(-1, 3)
    R = np.asarray(R, float).reshape(-1, 3, 3)
    N = len(position)
    n_run = N if p.max_trials <= 0 else min(N, p.max_trials)
    out = np.zeros(N, np.uint8)
    width = np.full(N, gripper.max_opening)
    held = np.full(N, -1, np.int16)
    steps = np.zeros(N, np.int32)
    closed = np.zeros(N, bool)
    if n_run:
        sim = simulator or GraspSimulator(state, gripper, p)
        r = sim.run(position[:n_run], R[:n_run], None if target is None else np.asarray(target)[:n_run],
                    free_travel=None if free_travel is None else np.asarray(free_travel, float)[:n_run])
        out[:n_run], width[:n_run], held[:n_run], steps[:n_run] = r.outcome, r.width, r.held, r.steps
        closed[:n_run] = r.closed
    return TrialResult(out, width, held, steps, closed)


class GraspSimulator:
    """MuJoCo model of one scene with a floating hand; runs independent grasp trials."""

    def __init__(self, state: SceneState, gripper: GripperSpec, spec: PhysicsSpec | None = None,
                 settle_time: float = 0.1) -> None:
        mujoco = mujoco_module()
        from graspfactory.factory.scene.mjcf import compile_scene, scene_mjspec

        self.mj = mujoco
        self.gripper = gripper
        self.spec = spec or PhysicsSpec()
        p = self.spec
        centre = 0.5 * (np.asarray(state.workspace_min, float) + np.asarray(state.workspace_max, float))
        mspec = scene_mjspec(state.assets, state.T_world_obj, table_size=tuple(np.asarray(state.table_size, float)),
                             table_center=(float(centre[0]), float(centre[1])), timestep=p.timestep,
                             extra=lambda s: add_hand(s, gripper))
        sm = compile_scene(mspec, len(state.assets))
        # creep-free friction: noslip iterations after the main solver (friction without the soft-constraint drift)
        sm.model.opt.noslip_iterations = int(p.noslip)
        sm.model.opt.impratio = float(p.impratio)
        if p.contact_margin > 0:  # every pair is a pad pair (labelers.hand_model.add_pad_pairs)
            sm.model.pair_margin[:] = float(p.contact_margin)
        self.sm, self.model, self.data = sm, sm.model, sm.data
        m = self.model
        self._index_hand(m)
        self.geom_object = sm.geom_object
        self.K = sm.num_objects
        self._protocol()  # before settling: a free-floating object (no table) stays where it is; then settle once
        mujoco.mj_resetData(m, self.data)
        mujoco.mj_forward(m, self.data)
        for _ in range(int(round(settle_time / p.timestep))):
            mujoco.mj_step(m, self.data)
        self.qpos0 = self.data.qpos.copy()
        self.qvel0 = np.zeros_like(self.data.qvel)
        self.qpos0[self.hand_qadr:self.hand_qadr + 3] = PARK
        self.qpos0[self.hand_qadr + 3:self.hand_qadr + 7] = [1, 0, 0, 0]
        for a in self.finger_qadr:
            self.qpos0[a] = 0.0
        self.obj_z0 = self._obj_pos(self.qpos0)[:, 2] if self.K else np.zeros(0)
        # object boxes at the saved state (for isolating the objects a trial can reach)
        mujoco.mj_resetData(m, self.data)
        self.data.qpos[:] = self.qpos0
        mujoco.mj_forward(m, self.data)
        lo, hi = [], []
        for k, a in enumerate(state.assets):
            b = int(sm.body_ids[k])
            v = np.asarray(a.vertices, float) @ self.data.xmat[b].reshape(3, 3).T + self.data.xpos[b]
            lo.append(v.min(axis=0))
            hi.append(v.max(axis=0))
        self.obj_lo = np.asarray(lo).reshape(-1, 3)
        self.obj_hi = np.asarray(hi).reshape(-1, 3)
        obj_geom = self.geom_object >= 0
        # object contacts slide only (condim 3); MuJoCo takes the larger condim of a pair, so where a pad (condim 4)
        # presses an object the contact keeps its torsional friction. Object-object torsion changed 10 of 308 pile
        # trials (within the trial's own 0.5 mm noise, 0.95) and cost 13 % of a trial.
        m.geom_condim[obj_geom] = np.minimum(m.geom_condim[obj_geom], OBJECT_CONDIM)
        # the table's rolling friction (condim 6) keeps settled piles from rolling apart; in a trial an object-table
        # contact is ``table_condim`` (3: sliding), which halves the cost of a noslip step
        m.geom_condim[self.geom_object == -1] = min(int(p.table_condim), 6)
        self.obj_geoms = [np.flatnonzero(self.geom_object == k) for k in range(self.K)]
        # the pad pairs follow the condims just set, as MuJoCo's dynamic rule (the larger of the two) would
        if m.npair:
            m.pair_dim[:] = np.maximum(m.geom_condim[m.pair_geom1], m.geom_condim[m.pair_geom2])
        self.ct0, self.ca0 = m.geom_contype.copy(), m.geom_conaffinity.copy()
        self.mass0, self.inertia0, self.gravcomp0 = m.body_mass.copy(), m.body_inertia.copy(), m.body_gravcomp.copy()
        # MuJoCo's constants derived from the masses at compile time (mj_setConst): they must follow a frozen object's
        # scaled mass, else its dynamics are wrong (see scale_derived)
        self.derived0 = {f: getattr(m, f).copy() for f in FROZEN_DERIVED}
        self._lift_z = 1.0  # world-z share of the retreat of the current trial (the rise the hold test asks for)
        self._hand_points = np.concatenate([v for _, v in collision_parts(gripper)])  # open hand, grasp frame

    def _index_hand(self, m) -> None:  # noqa: ANN001 - an mujoco.MjModel
        """The hand's ids in model ``m``: body, mocap, joint addresses, actuators, its geoms, the pads (1 / 2)."""
        mujoco = self.mj
        name2id = mujoco.mj_name2id
        self.hand_body = name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gf_hand")
        self.mocap_id = int(m.body_mocapid[name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gf_target")])
        jh = name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "gf_hand_joint")
        self.hand_qadr, self.hand_vadr = int(m.jnt_qposadr[jh]), int(m.jnt_dofadr[jh])
        fj = [name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"gf_finger_{s}_joint") for s in ("left", "right")]
        self.finger_qadr = [int(m.jnt_qposadr[j]) for j in fj]
        self.finger_dof = [int(m.jnt_dofadr[j]) for j in fj]
        self.act = [name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"gf_finger_{s}_act") for s in ("left", "right")]
        hand_bodies = {self.hand_body} | {name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"gf_finger_{s}") for s in
                                          ("left", "right")}
        self.geom_hand = np.isin(m.geom_bodyid, list(hand_bodies))
        self.geom_finger = np.zeros(m.ngeom, np.int8)  # 1 left, 2 right
        self.geom_finger[name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "gf_finger_left")] = 1
        self.geom_finger[name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "gf_finger_right")] = 2

    def _protocol(self) -> None:
        """Before the scene settles: the spec's closing force and, for the free-floating protocol, no gravity and no
        table (the plane moved :data:`FAR_TABLE` m down), so the object stays where the scene put it."""
        m, p, mj = self.model, self.spec, self.mj
        if p.grip_force > 0:  # the spec's closing force (both fingers together) instead of the gripper's
            m.actuator_forcerange[self.act] = [-p.grip_force / 2, p.grip_force / 2]
        if not p.gravity:  # ACRONYM's free-floating object: it floats where it rested, no table under it
            m.opt.gravity[:] = 0.0
            m.geom_pos[mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "table"), 2] -= FAR_TABLE

    # ---------------------------------------------------------------------------------- helpers
    def _obj_pos(self, qpos: np.ndarray) -> np.ndarray:
        adr = self.sm.qpos_adr
        return np.array([qpos[a:a + 3] for a in adr]).reshape(-1, 3)

    def _contacts(self) -> tuple[bool, set[int], set[int]]:
        """(hand touches anything, objects touched by the left finger, by the right finger)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return False, set(), set()
        g = d.contact.geom[:n]
        hand = self.geom_hand[g]
        any_hand = bool(hand.any())
        left, right = set(), set()
        if any_hand:
            for a, b in g[hand.any(axis=1)]:
                for f, o in ((a, b), (b, a)):
                    side = self.geom_finger[f]
                    k = int(self.geom_object[o])
                    if side and k >= 0:
                        (left if side == 1 else right).add(k)
        return any_hand, left, right

    def _set_pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        self.data.mocap_pos[self.mocap_id] = pos
        self.data.mocap_quat[self.mocap_id] = quat

    def _saturated(self, c: float) -> bool:
        """Both finger servos would push at their force limit for target ``c`` (m) at the current state:
        ``kp · (c − q) − kv · q̇ >= max_force / 2``. Then any farther target gives the same clipped force, so
        closing may jump to the full stroke without changing the physics (the squeeze starts sooner)."""
        d, m = self.data, self.model
        for a, q, v in zip(self.act, self.finger_qadr, self.finger_dof, strict=True):
            f = m.actuator_gainprm[a, 0] * c + m.actuator_biasprm[a, 1] * d.qpos[q] + m.actuator_biasprm[a, 2] * d.qvel[v]
            if f < m.actuator_forcerange[a, 1]:
                return False
        return True

    def _width(self) -> float:
        q = self.data.qpos
        return float(self.gripper.max_opening - q[self.finger_qadr[0]] - q[self.finger_qadr[1]])

    def _isolate(self, position: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Freeze the objects out of reach of this trial; returns the (K,) bool mask of objects kept live.

        Reach = the axis-aligned box around the hand's boxes at the pre-grasp pose, the grasp pose and the
        lifted (and shaken) pose, grown by ``isolate``. A frozen object keeps colliding with the hand and the
        live objects, stops colliding with the table and other frozen objects, floats (gravity compensated)
        and is :data:`FROZEN_MASS_SCALE` times heavier (with the mass-derived constants, :func:`scale_derived`), so
        it stays put as an obstacle at a fraction of the cost.
        """
        m, p = self.model, self.spec
        live = np.ones(self.K, bool)
        m.geom_contype[:] = self.ct0
        m.geom_conaffinity[:] = self.ca0
        m.body_mass[:] = self.mass0
        m.body_inertia[:] = self.inertia0
        m.body_gravcomp[:] = self.gravcomp0
        for f, v in self.derived0.items():
            getattr(m, f)[:] = v
        if p.isolate <= 0 or self.K == 0:
            return live
        local = self._hand_points  # grasp frame
        world = local @ R.T + position
        z = R[:, 2]
        shake = (0.02 if p.shake_motion == "sideways" else p.shake_distance + 0.1 * p.shake_angle) if p.shake else 0.0
        path = np.concatenate([world - p.pregrasp * z, world, world + self.retreat_direction(R) * p.lift])
        lo = path.min(axis=0) - p.isolate - shake
        hi = path.max(axis=0) + p.isolate + shake
        live = np.all((self.obj_lo <= hi) & (self.obj_hi >= lo), axis=1)
        for k in np.flatnonzero(~live):
            g = self.obj_geoms[k]
            m.geom_contype[g] = 8
            m.geom_conaffinity[g] = 2
            b = int(self.sm.body_ids[k])
            m.body_mass[b] = self.mass0[b] * FROZEN_MASS_SCALE
            m.body_inertia[b] = self.inertia0[b] * FROZEN_MASS_SCALE
            m.body_gravcomp[b] = 1.0
            scale_derived(m, b, int(self.sm.qvel_adr[k]), FROZEN_MASS_SCALE)
        for k in np.flatnonzero(live):
            m.geom_conaffinity[self.obj_geoms[k]] = self.ca0[self.obj_geoms[k]] | 2 | 8
        return live

    # ---------------------------------------------------------------------------------- one trial
    def _start(self, position: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Restore the saved scene, isolate, park the open hand; returns (approach axis z, quat wxyz)."""
        mj, m, d = self.mj, self.model, self.data
        quat = matrix_to_quat_wxyz(R)
        self._isolate(position, R)
        mj.mj_resetData(m, d)
        d.qpos[:] = self.qpos0
        d.qvel[:] = self.qvel0
        d.ctrl[self.act] = 0.0
        return R[:, 2], quat

    def _place_hand(self, pos: np.ndarray, quat: np.ndarray) -> None:
        q = self.data.qpos
        q[self.hand_qadr:self.hand_qadr + 3] = pos
        q[self.hand_qadr + 3:self.hand_qadr + 7] = quat
        self._set_pose(pos, quat)

    def _sweep_collides(self, position: np.ndarray, z: np.ndarray, quat: np.ndarray) -> bool:
        """Kinematic approach: the open hand placed every ``approach_step`` m from the pre-grasp pose to the
        grasp pose (and at both ends); True at the first hand contact. No dynamics: the hand then sits at the
        grasp pose, at rest, exactly where the candidate says (VGN steps 2 mm increments too)."""
        mj, m, d, p = self.mj, self.model, self.data, self.spec
        n = max(1, int(np.ceil(p.pregrasp / max(p.approach_step, 1e-4))))
        clear = float(p.approach_clearance)
        if clear > 0:  # contacts are reported (and counted) below this distance: VGN's engine's margin
            m.geom_margin[self.geom_hand] = clear
            m.pair_margin[:] = max(clear, float(p.contact_margin))
        try:
            for i in range(n + 1):
                self._place_hand(position - (1.0 - i / n) * p.pregrasp * z, quat)
                mj.mj_kinematics(m, d)
                mj.mj_collision(m, d)
                if self._contacts()[0]:
                    return True
            return False
        finally:
            if clear > 0:
                m.geom_margin[self.geom_hand] = 0.0
                m.pair_margin[:] = float(p.contact_margin)

    def retreat_direction(self, R: np.ndarray) -> np.ndarray:
        """(3,) world: where the hand moves after closing (:func:`labelers.trial_motion.retreat_direction`)."""
        return retreat_direction(self.spec.retreat, R)

    def _finger_gap(self, k: int) -> tuple[float, bool]:
        """(opening between the *surfaces* the pads press, m; both pads touch object ``k``). The pad opening
        plus the pads' penetration into the object (contact softness), so a 4 cm box reads 4 cm."""
        d = self.data
        n = d.ncon
        w = self._width()
        if n == 0 or k < 0:
            return w, False
        g = d.contact.geom[:n]
        dist = d.contact.dist[:n]
        pen = [None, None]
        for (a, b), s in zip(g, dist, strict=True):
            for f, o in ((a, b), (b, a)):
                side = self.geom_finger[f]
                if side and self.geom_object[o] == k:
                    pen[side - 1] = min(pen[side - 1], float(s)) if pen[side - 1] is not None else float(s)
        if pen[0] is None or pen[1] is None:
            return w, False
        return w - min(pen[0], 0.0) - min(pen[1], 0.0), True

    def trial(self, position: np.ndarray, R: np.ndarray, target: int = -1,
              free_travel: float | None = None) -> tuple[int, float, int, int]:
        """Run one trial from the saved scene state; returns (GraspOutcome, width m, held object or −1, steps).

        ``free_travel`` (m, optional): how far the fingers can close before touching anything (ray-cast contacts);
        the finger targets cover all but the last :data:`SLOW_MARGIN` of it at :data:`FAST_FACTOR` × the closing
        speed (nothing to tunnel through there), the rest at the closing speed.

        1. approach: kinematic sweep of the open hand from ``pregrasp`` m back to the pose, contact-checked every
           ``approach_step`` (any hand contact → COLLIDES_ON_APPROACH); the hand starts closing at rest at the pose
           (after ``settle_time`` of simulation with the hand held there);
        2. close: the position targets of the fingers move in at ``max_opening / close_time`` (no tunnelling through
           a 1 cm plate) until fully commanded, then squeeze until the fingers stop (at most ``squeeze_time``);
           ``width`` is measured here (:meth:`_finger_gap`) and never after a failure;
        3. lift ``lift`` m straight up in ``lift_time`` s, then hold ``hold_time`` s; stops at the first decisive
           event (the held object lost by both fingers for 10 ms, or the fingers closed to < 10 % of the opening);
        4. optional shake; judge (see module docstring).

        ``width`` is the gap between the surfaces both pads touch at the end of closing, the max opening where the
        trial stopped before closing, and the pad opening where the pads did not both touch (NO_CONTACT).
        """
        position = np.asarray(position, float)
        R = np.asarray(R, float)
        wmax = self.gripper.max_opening
        z, quat = self._start(position, R)
        if not self.spec.approach_check:  # ACRONYM: the hand is placed at the grasp; FCL decided the collision
            self._place_hand(position, quat)
        elif self._sweep_collides(position, z, quat):
            return int(GraspOutcome.COLLIDES_ON_APPROACH), wmax, -1, 0
        steps = self._settle_at_pose()
        if steps < 0:
            return int(GraspOutcome.COLLIDES_ON_APPROACH), wmax, -1, -steps
        steps += self._close(free_travel)
        held, width, touched = self._grip(target)
        if width < self.spec.min_width * wmax or not touched:
            return int(self._missed(target)), self._width(), -1, steps
        out, held, width, n = self._lift_and_hold(R, quat, held, width)
        return out, width, held, steps + n

    def _settle_at_pose(self) -> int:
        """Step 1's end: hold the open hand at the pose for ``settle_time`` s from rest. Returns the steps taken, or
        minus them where the hand touched anything (a collision on approach)."""
        mj, m, d = self.mj, self.model, self.data
        d.qvel[:] = self.qvel0
        mj.mj_forward(m, d)
        steps = 0
        for _ in range(int(round(self.spec.settle_time / self.spec.timestep))):
            mj.mj_step(m, d)
            steps += 1
            if self.spec.approach_check and self._contacts()[0]:
                return -steps
        return steps

    def _close(self, free_travel: float | None) -> int:
        """Step 2: move the finger targets in at a finite speed (faster over ``free_travel`` m but its last
        :data:`SLOW_MARGIN`; the full stroke at once where both servos already saturate), then squeeze until the
        fingers stop (at most ``squeeze_time``) or close past every object. Returns the steps taken."""
        mj, m, d, p = self.mj, self.model, self.data, self.spec
        dt = p.timestep
        wmax = self.gripper.max_opening
        half = 0.5 * wmax
        v = half / max(p.close_time, dt) * dt  # target travel per step, m
        fv = self.finger_dof
        c = 0.0
        c_slow = 0.0 if free_travel is None or not np.isfinite(free_travel) else \
            float(np.clip(free_travel - SLOW_MARGIN, 0.0, half))
        n_max = int(np.ceil(half / v)) + int(round(p.squeeze_time / dt))
        still = 0
        steps = 0
        for _ in range(n_max):
            c = min(half, c + (FAST_FACTOR * v if c + FAST_FACTOR * v <= c_slow else v))
            if c < half and self._saturated(c):
                c = half  # both servos already push at the force limit: a farther target gives the same force
            d.ctrl[self.act] = c
            mj.mj_step(m, d)
            steps += 1
            if c >= half:
                if abs(d.qvel[fv[0]]) < 2e-3 and abs(d.qvel[fv[1]]) < 2e-3:
                    still += 1
                    if still >= 3:
                        break
                else:
                    still = 0
            if self._width() < p.min_width * wmax and not self._contacts()[0]:
                break  # closed past every object: nothing between the pads
        return steps

    def _grip(self, target: int) -> tuple[int, float, set[int]]:
        """After closing: (the object held, −1 none; the width, m, :meth:`_finger_gap`; the objects the rule counts as
        gripped — both pads' for ``held``, either pad's for VGN's ``contact`` rule)."""
        _, left, right = self._contacts()
        both = left & right
        if self.spec.success_rule == "contact":  # VGN's rule: any finger contact; the pads need not hold one object
            touched = left | right
            held = target if target in touched else (min(touched) if touched else -1)
            width, pads = self._finger_gap(held)
            return held, (width if pads else self._width()), touched
        held = target if target in both else (min(both) if both else -1)
        return held, self._finger_gap(held)[0], both

    def _missed(self, target: int) -> GraspOutcome:
        """Closed on nothing: OBJECT_EJECTED where the target object was pushed more than 2 cm, else NO_CONTACT."""
        moved = 0.0
        if 0 <= target < self.K:
            moved = float(np.linalg.norm(self._obj_pos(self.data.qpos)[target] - self._obj_pos(self.qpos0)[target]))
        return GraspOutcome.OBJECT_EJECTED if moved > 0.02 else GraspOutcome.NO_CONTACT

    def _lift_and_hold(self, R: np.ndarray, quat: np.ndarray, held: int, width: float) -> tuple[int, int, float, int]:
        """Steps 3–4: retreat ``lift`` m over ``lift_time``, hold ``hold_time`` (stop once the held object, or with
        the ``contact`` rule every object, is lost for 10 ms), judge, optionally shake. Returns (GraspOutcome,
        held object or −1, width m, steps)."""
        mj, m, d, p = self.mj, self.model, self.data, self.spec
        dt = p.timestep
        contact_rule = p.success_rule == "contact"
        start = d.mocap_pos[self.mocap_id].copy()
        up = self.retreat_direction(R)
        n_lift = max(1, int(round(p.lift_time / dt))) if up.any() else 0  # retreat none: hold still
        n_hold = max(1, int(round(p.hold_time / dt)))
        lost = 0
        lost_after = max(1, int(round(0.01 / dt)))
        steps = 0
        for i in range(1, n_lift + n_hold + 1):
            self._set_pose(start + up * (p.lift * min(1.0, i / max(n_lift, 1))), quat)
            mj.mj_step(m, d)
            steps += 1
            _, l2, r2 = self._contacts()
            if (not (l2 or r2)) if contact_rule else (held not in l2 and held not in r2):
                lost += 1
                if lost >= lost_after:
                    break
            else:
                lost = 0
        self._lift_z = float(up[2])
        out, held = self._judge_rule(held)
        if out != GraspOutcome.SUCCESS or not p.shake:
            return int(out), held, width, steps
        out, held, n_sh = self._shake(start + up * p.lift, R, held, dt)
        return int(out), held, width, steps + n_sh

    def _judge_rule(self, held: int) -> tuple[GraspOutcome, int]:
        """The spec's success rule (``PhysicsSpec.success_rule``) on the current state."""
        rule = self.spec.success_rule
        if rule == "contact":
            return self._judge_contact(held)
        if rule == "both_fingers":
            return self._judge_fingers(held)
        return self._judge(held, lifted_by=self.spec.lift * self._lift_z)

    def _judge_fingers(self, held: int) -> tuple[GraspOutcome, int]:
        """ACRONYM's rule: both pads still touch the held object (SLIPPED where one does, DROPPED_ON_LIFT where none;
        the ``min_width`` rule where it is on)."""
        _, left, right = self._contacts()
        if held not in left and held not in right:
            return GraspOutcome.DROPPED_ON_LIFT, -1
        if held not in left or held not in right:
            return GraspOutcome.SLIPPED, -1
        if self._finger_gap(held)[0] < self.spec.min_width * self.gripper.max_opening:
            return GraspOutcome.SLIPPED, -1
        return GraspOutcome.SUCCESS, held

    def _shake(self, start: np.ndarray, R: np.ndarray, held: int, dt: float) -> tuple[GraspOutcome, int, int]:
        """Shake the hand about ``start`` (the pose after the retreat) along :func:`labelers.trial_motion.shake_path`
        (``physics.shake_motion``), then judge again: (SUCCESS or DROPPED_ON_SHAKE, held object or −1, steps taken)."""
        mj, m, d = self.mj, self.model, self.data
        n_sh = 0
        for pos, q in shake_path(self.spec, start, R, dt):
            self._set_pose(pos, q)
            mj.mj_step(m, d)
            n_sh += 1
        out, held2 = self._judge_rule(held)
        if out != GraspOutcome.SUCCESS:
            return GraspOutcome.DROPPED_ON_SHAKE, -1, n_sh
        return GraspOutcome.SUCCESS, held2, n_sh

    def _judge(self, held: int, lifted_by: float) -> tuple[GraspOutcome, int]:
        _, left, right = self._contacts()
        touching = left | right
        rise = self._obj_pos(self.data.qpos)[:, 2] - self.obj_z0
        need = self.spec.hold * lifted_by
        up = {k for k in np.flatnonzero(rise >= need).tolist()}
        if len(up & touching) > 1 or (held in up and len(up) > 1 and touching):
            return GraspOutcome.TWO_OBJECTS, held
        if held not in touching:
            return GraspOutcome.DROPPED_ON_LIFT, -1
        if rise[held] < need:
            return GraspOutcome.SLIPPED, -1
        if self._finger_gap(held)[0] < self.spec.min_width * self.gripper.max_opening:  # VGN's 10 % rule, pressed surfaces
            return GraspOutcome.SLIPPED, -1
        return GraspOutcome.SUCCESS, held

    def _judge_contact(self, held: int) -> tuple[GraspOutcome, int]:
        """VGN's success rule (``check_success``): the hand still touches an object after the retreat and the fingers
        are open wider than ``min_width`` of the max opening. No rise test: an object dragged along counts."""
        d = self.data
        n = d.ncon
        touching: set[int] = set()
        if n:
            for a, b in d.contact.geom[:n]:
                for h, o in ((a, b), (b, a)):
                    if self.geom_hand[h] and self.geom_object[o] >= 0:
                        touching.add(int(self.geom_object[o]))
        if not touching:
            return GraspOutcome.DROPPED_ON_LIFT, -1
        if self._width() < self.spec.min_width * self.gripper.max_opening:
            return GraspOutcome.SLIPPED, -1
        return GraspOutcome.SUCCESS, held if held in touching else min(touching)

    def run(self, position: np.ndarray, R: np.ndarray, target: np.ndarray | None = None,
            free_travel: np.ndarray | None = None) -> TrialResult:
        """Trials for N grasps (position (N, 3), R (N, 3, 3), target (N,) object index or None; free_travel (N,) m
        or None, see :meth:`trial`), each by :meth:`trial`."""
        N = len(position)
        out = np.zeros(N, np.uint8)
        width = np.zeros(N)
        held = np.full(N, -1, np.int16)
        steps = np.zeros(N, np.int32)
        mj = mujoco_module()
        bad = (int(mj.mjtWarning.mjWARN_BADQACC), int(mj.mjtWarning.mjWARN_BADQVEL), int(mj.mjtWarning.mjWARN_BADQPOS))
        for i in range(N):
            t = -1 if target is None else int(target[i])
            ft = None if free_travel is None else float(free_travel[i])
            out[i], width[i], held[i], steps[i] = self.trial(position[i], R[i], t, ft)
            # a diverged step auto-resets MuJoCo's state, so whatever the trial judged afterwards is meaningless
            # (mj_resetData at the start of each trial clears these counters)
            if any(self.data.warning[w].number for w in bad):
                out[i], held[i] = int(GraspOutcome.SIM_UNSTABLE), -1
        closed = np.isin(out, [int(o) for o in CLOSED_OUTCOMES])
        return TrialResult(out, width, held, steps, closed)
