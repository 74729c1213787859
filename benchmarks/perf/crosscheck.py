"""Cross-simulator check: a dataset's physics-trialled grasps replayed in another simulator, VGN's.

    python -m graspfactory.benchmarks.perf.crosscheck DATA --sim pybullet              # a dataset's trialled grasps
    python -m graspfactory.benchmarks.perf.crosscheck DATA --sim pybullet --scenes 6 --json out.json
    python -m graspfactory.benchmarks.perf.crosscheck --recipe vgn-pile --scenes 6     # build + label 6 scenes of a
        # shipped spec here (no dataset needed), then replay; prints the recipe's positive rates too
    python -m graspfactory.benchmarks.perf.crosscheck --recipe vgn-pile --scenes 6 \\
        --override labels.grasps.physics.success_rule=held          # the same scenes under another trial rule
    python -m graspfactory.benchmarks.perf.crosscheck --probe-clearance   # where each simulator stops an approach

Both sides get the same inputs: the scene's objects as their stored convex parts (``ObjectAsset.hulls``, CoACD
for the shipped specs), masses, inertias (principal axes), frictions and settled poses; the hand as the dataset's
gripper's convex collision parts (``labelers.gripper.collision_parts``: for the ``franka`` preset Franka's own
collision meshes, the ones VGN's ``hand.urdf`` uses); the grasp poses of the stored rows. The MuJoCo side is the
stored outcome (``GraspTable.physics``; ``--rerun`` re-runs :mod:`labelers.physics` on the rows); the pybullet side
follows VGN's published trial procedure (``ethz-asl/vgn``: ``simulation.py`` ``execute_grasp`` / ``Gripper``,
``utils/btsim.py``), written here from its description:

* pybullet, 1/240 s steps, 150 solver iterations, gravity −9.81; the hand a free body held by a fixed constraint
  (max force 300 N) whose target moves, its fingers position-controlled at their effort limit (``max_force / 2``) and
  coupled by a gear constraint (ratio −1, erp 0.1, max force 50); the fingers' contact parameters as VGN's URDF
  (lateral friction 1, spinning 0.1, stiffness 3·10⁴, damping 10³);
* open hand placed 5 cm back along the approach; a contact there fails (VGN's check reads contacts of the last
  step, which after placing the hand are none; this module runs the collision detection first, VGN's intent);
* move to the grasp in 2 mm increments at 0.1 m/s, aborting at the first contact; any contact then fails
  (``allow_contact`` False, as VGN's data generation);
* close (finger targets 0) for 0.5 s; retreat 0.1 m: back along the approach when the approach is within 60° of
  straight down, else world-up, in 2 mm increments at 0.1 m/s, not aborting;
* success: the hand still touches something and the fingers are open wider than 10 % of the max opening.

Printed: the confusion table (MuJoCo success × VGN success), agreement and Cohen's κ, each simulator's success
rate, VGN's failure reasons (by MuJoCo outcome), and the noise floor: each simulator against itself with every
grasp centre moved 0.5 mm in a random direction. Pair frictions match: pybullet multiplies two bodies' frictions
and MuJoCo takes the larger, so the table and the pads are 1.0 in pybullet (0 in MuJoCo) and each object's own
friction governs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import tempfile
from typing import Any

import numpy as np

#: VGN's trial constants (``simulation.py``, ``btsim.py``): step s, solver iterations, pre-grasp m, increment m,
#: speed m/s, close s, retreat m, hand constraint N, gear constraint N, minimum width (fraction of the max).
VGN = {"dt": 1.0 / 240.0, "solver_iterations": 150, "pregrasp": 0.05, "eef_step": 0.002, "vel": 0.10,
       "close_time": 0.5, "retreat": 0.10, "hand_force": 300.0, "gear_force": 50.0, "min_width": 0.1}
#: VGN's finger contact parameters (its ``hand.urdf``).
VGN_FINGER_CONTACT = {"lateral_friction": 1.0, "spinning_friction": 0.1, "stiffness": 30000.0, "damping": 1000.0}
#: Grasp-centre shift (m) of the noise-floor check.
SHIFT = 0.0005
#: Why a VGN trial failed (``PybulletTrials.trial``), or ``success``.
REASONS = ("success", "pregrasp_contact", "approach_contact", "no_contact", "closed")
#: Where the hand waits between trials, m.
PARK = (0.0, 0.0, 2.0)


# ------------------------------------------------------------------------------------------------ files

def _write_obj(path: str, parts: list[np.ndarray]) -> None:
    """A Wavefront OBJ with one object (``o``) per convex part: its hull's vertices and outward faces. pybullet
    builds a compound of one convex hull per object of such a file."""
    import trimesh

    lines, base = [], 1
    for i, v in enumerate(parts):
        h = trimesh.convex.convex_hull(np.asarray(v, float))
        lines.append(f"o part{i}")
        lines += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in h.vertices]
        lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in h.faces]
        base += len(h.vertices)
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")


def hand_urdf(gripper: Any, folder: str) -> str:
    """Write the hand of ``gripper`` (a ``GripperSpec``) as a URDF in ``folder``; returns its path.

    Base link frame = the grasp frame (origin at the pads' centre, +z approach, +x closing), its inertial frame there
    too (so pybullet's base pose is the grasp pose); the palm is its convex collision part; two prismatic fingers
    (joint 0 the x > 0 finger along +x, joint 1 the x < 0 finger along −x), pads at x = ±q, q ∈ [0, max/2], effort
    ``max_force / 2``, VGN's finger contact parameters and inertias (0.1 kg, 0.1 kg·m²)."""
    from graspfactory.labelers.gripper import collision_parts

    parts = dict(collision_parts(gripper, 0.0))  # fingers with their pads at x = 0: the joint sets the opening
    for name, v in parts.items():
        _write_obj(os.path.join(folder, f"{name}.obj"), [v])
    c = VGN_FINGER_CONTACT
    contact = (f'<contact><friction_anchor/><stiffness value="{c["stiffness"]}"/><damping value="{c["damping"]}"/>'
               f'<spinning_friction value="{c["spinning_friction"]}"/>'
               f'<lateral_friction value="{c["lateral_friction"]}"/></contact>')
    inertia = '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>'
    half = gripper.max_opening / 2
    effort = gripper.max_force / 2

    def link(name: str, mass: float, extra: str = "") -> str:
        return (f'<link name="{name}">{extra}<inertial><origin xyz="0 0 0"/><mass value="{mass}"/>{inertia}'
                f'</inertial><collision><geometry><mesh filename="{name}.obj"/></geometry></collision></link>')

    def joint(name: str, child: str, axis: str) -> str:
        return (f'<joint name="{name}" type="prismatic"><parent link="palm"/><child link="{child}"/>'
                f'<origin xyz="0 0 0"/><axis xyz="{axis}"/>'
                f'<limit effort="{effort}" lower="0.0" upper="{half}" velocity="0.2"/></joint>')

    text = ('<?xml version="1.0"?><robot name="gf_hand">' + link("palm", 0.81)
            + joint("finger_right_joint", "finger_right", "1 0 0") + link("finger_right", 0.1, contact)
            + joint("finger_left_joint", "finger_left", "-1 0 0") + link("finger_left", 0.1, contact) + "</robot>")
    path = os.path.join(folder, "hand.urdf")
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path


# --------------------------------------------------------------------------------------------- simulator

def _quat_xyzw(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, float)).as_quat().tolist()


class PybulletTrials:
    """One scene in pybullet (DIRECT) with the hand of ``gripper``; runs VGN's trial (see module docstring).

    state : ``SceneState`` (objects with convex parts, masses, inertias, frictions, settled poses; table top z = 0).
    settle : s simulated (hand parked) before the state every trial restores is saved (MuJoCo's trial settles 0.1 s).
    """

    def __init__(self, state: Any, gripper: Any, settle: float = 0.1) -> None:
        import pybullet
        from pybullet_utils import bullet_client

        self.pb = pybullet
        self.p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.g = gripper
        self.tmp = tempfile.TemporaryDirectory(prefix="gf_crosscheck_")
        p = self.p
        p.setPhysicsEngineParameter(fixedTimeStep=VGN["dt"], numSolverIterations=VGN["solver_iterations"])
        p.setGravity(0.0, 0.0, -9.81)
        plane = p.createCollisionShape(pybullet.GEOM_PLANE)
        self.table = p.createMultiBody(0.0, plane, basePosition=[0.0, 0.0, 0.0])
        p.changeDynamics(self.table, -1, lateralFriction=1.0)
        self.objects = [self._add_object(k, a, np.asarray(state.T_world_obj[k], float))
                        for k, a in enumerate(state.assets)]
        self.hand = p.loadURDF(hand_urdf(gripper, self.tmp.name), list(PARK), [0, 0, 0, 1])
        self.fingers = (0, 1)
        self.hold = p.createConstraint(self.hand, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0], [0, 0, 0], list(PARK))
        gear = p.createConstraint(self.hand, 0, self.hand, 1, pybullet.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0])
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=VGN["gear_force"])
        self._open()
        for _ in range(int(round(settle / VGN["dt"]))):
            p.stepSimulation()
        self.saved = p.saveState()

    def close(self) -> None:
        self.p.disconnect()
        self.tmp.cleanup()

    def _add_object(self, k: int, a: Any, T: np.ndarray) -> int:
        """A free body of asset ``a`` at pose ``T``: its convex parts, mass, principal inertia, friction."""
        p = self.p
        w, V = np.linalg.eigh(np.asarray(a.inertia, float))
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        hulls = [np.asarray(h[0], float) for h in a.hulls] if len(a.hulls) else [np.asarray(a.vertices, float)]
        path = os.path.join(self.tmp.name, f"object{k}.obj")
        _write_obj(path, [h @ V for h in hulls])  # vertices in the principal frame: the inertial frame is the link's
        shape = p.createCollisionShape(self.pb.GEOM_MESH, fileName=path)
        R = T[:3, :3] @ V
        body = p.createMultiBody(float(a.mass), shape, basePosition=T[:3, 3].tolist(), baseOrientation=_quat_xyzw(R))
        p.changeDynamics(body, -1, lateralFriction=float(a.friction), localInertiaDiagonal=np.maximum(w, 1e-9).tolist())
        return body

    # ------------------------------------------------------------------------------------------ helpers
    def _open(self) -> None:
        for j in self.fingers:
            self.p.resetJointState(self.hand, j, self.g.max_opening / 2)
            self._target(j, self.g.max_opening / 2)

    def _target(self, j: int, q: float) -> None:
        self.p.setJointMotorControl2(self.hand, j, self.pb.POSITION_CONTROL, targetPosition=q,
                                     force=self.g.max_force / 2)

    def _hold_at(self, pos: np.ndarray, quat: list[float]) -> None:
        self.p.changeConstraint(self.hold, jointChildPivot=list(map(float, pos)), jointChildFrameOrientation=quat,
                                maxForce=VGN["hand_force"])

    def _contact(self) -> bool:
        return len(self.p.getContactPoints(bodyA=self.hand)) > 0

    def width(self) -> float:
        return float(sum(self.p.getJointState(self.hand, j)[0] for j in self.fingers))

    def _move(self, target: np.ndarray, quat: list[float], abort: bool) -> bool:
        """VGN's ``move_tcp_xyz``: from where the hand is, in ``eef_step`` increments at ``vel``; True when it
        stopped at a contact (``abort``)."""
        pos = np.asarray(self.p.getBasePositionAndOrientation(self.hand)[0], float)
        diff = np.asarray(target, float) - pos
        n = int(np.linalg.norm(diff) / VGN["eef_step"])
        if n == 0:
            return False
        step = diff / n
        sub = int((np.linalg.norm(step) / VGN["vel"]) / VGN["dt"])
        for _ in range(n):
            pos = pos + step
            self._hold_at(pos, quat)
            for _ in range(sub):
                self.p.stepSimulation()
            if abort and self._contact():
                return True
        return False

    # -------------------------------------------------------------------------------------------- trial
    def trial(self, position: np.ndarray, R: np.ndarray) -> tuple[bool, str, float]:
        """One grasp (centre (3,) m world, R (3, 3) columns x closing, y, z approach) from the saved state:
        (success, reason of :data:`REASONS`, width m: the finger opening at the end, the max opening on failure)."""
        p = self.p
        p.restoreState(self.saved)
        position = np.asarray(position, float)
        R = np.asarray(R, float)
        z = R[:, 2]
        quat = _quat_xyzw(R)
        pre = position - VGN["pregrasp"] * z
        p.resetBasePositionAndOrientation(self.hand, pre.tolist(), quat)
        p.resetBaseVelocity(self.hand, [0, 0, 0], [0, 0, 0])
        self._open()
        self._hold_at(pre, quat)
        p.performCollisionDetection()
        wmax = self.g.max_opening
        if self._contact():
            return False, "pregrasp_contact", wmax
        self._move(position, quat, abort=True)
        if self._contact():
            return False, "approach_contact", wmax
        for j in self.fingers:
            self._target(j, 0.0)
        for _ in range(int(VGN["close_time"] / VGN["dt"])):
            p.stepSimulation()
        angle = float(np.arccos(np.clip(np.dot(z, [0.0, 0.0, -1.0]), -1.0, 1.0)))
        retreat = position + [0.0, 0.0, VGN["retreat"]] if angle > np.pi / 3 else position - VGN["retreat"] * z
        self._move(retreat, quat, abort=False)
        w = self.width()
        if not self._contact():
            return False, "no_contact", wmax
        if w <= VGN["min_width"] * wmax:
            return False, "closed", wmax
        return True, "success", w

    def run(self, position: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """N trials: (success (N,) bool, reason (N,) str, width (N,) m)."""
        out = [self.trial(position[i], R[i]) for i in range(len(position))]
        return (np.array([o[0] for o in out], bool), np.array([o[1] for o in out], dtype=object),
                np.array([o[2] for o in out], float))


# ---------------------------------------------------------------------------------------------- figures

def cohen_kappa(a: np.ndarray, b: np.ndarray) -> float:
    """Cohen's κ of two boolean labellings of the same items (nan when undefined)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    n = len(a)
    if n == 0:
        return float("nan")
    po = float(np.mean(a == b))
    pa, pb = float(a.mean()), float(b.mean())
    pe = pa * pb + (1 - pa) * (1 - pb)
    return float("nan") if pe >= 1.0 else (po - pe) / (1.0 - pe)


def _rows(record: Any) -> np.ndarray:
    from graspfactory.factory.core.payloads import GraspOutcome

    G = record.labels.grasps
    return np.flatnonzero(np.asarray(G.physics) != int(GraspOutcome.NOT_RUN))


def _R(quat_xyzw: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(quat_xyzw, float).reshape(-1, 4)).as_matrix()


def crosscheck(records: list, gripper: Any, physics: Any, *, rerun: bool = False, shift: float = SHIFT,
               noise: bool = True, progress: bool = True) -> dict[str, Any]:
    """Replay the physics-trialled rows of ``records`` (``SceneRecord`` with grasp labels) in pybullet (VGN's
    trial) and compare with MuJoCo's outcome (stored, or re-run with ``physics`` when ``rerun``); ``noise`` also
    runs both simulators on every row moved ``shift`` m. Returns the figures (see :func:`format_report`)."""
    from graspfactory.factory.core.payloads import GraspOutcome as O
    from graspfactory.labelers.physics import GraspSimulator

    mj_ok, vgn_ok, reasons, mj_out, scene = [], [], [], [], []
    mj_same, vgn_same = [], []
    todo = [(r, _rows(r)) for r in records]
    total = sum(len(i) for _, i in todo)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="crosscheck", unit="grasp", file=sys.stderr)
    for r, idx in todo:
        if len(idx) == 0:
            continue
        G = r.labels.grasps
        pos = np.asarray(G.position, float)[idx]
        R = _R(np.asarray(G.quat_xyzw)[idx])
        tgt = np.asarray(G.object_index)[idx]
        sim = GraspSimulator(r.scene, gripper, physics) if (rerun or noise) else None
        out = sim.run(pos, R, tgt).outcome if rerun else np.asarray(G.physics)[idx]
        pb = PybulletTrials(r.scene, gripper)
        try:
            ok, why, _ = pb.run(pos, R)
            if noise:
                d = np.random.default_rng(int(r.index)).normal(size=(len(idx), 3))
                d *= shift / np.linalg.norm(d, axis=1, keepdims=True)
                ok2, _, _ = pb.run(pos + d, R)
                out2 = sim.run(pos + d, R, tgt).outcome
                vgn_same += (ok2 == ok).tolist()
                mj_same += ((out2 == O.SUCCESS) == (out == O.SUCCESS)).tolist()
        finally:
            pb.close()
        mj_ok += (out == O.SUCCESS).tolist()
        mj_out += [O(int(o)).name for o in out]
        vgn_ok += ok.tolist()
        reasons += why.tolist()
        scene += [int(r.index)] * len(idx)
        if bar is not None:
            bar.update(len(idx))
    if bar is not None:
        bar.close()
    a, b = np.asarray(mj_ok, bool), np.asarray(vgn_ok, bool)
    why, mo = np.asarray(reasons, dtype=object), np.asarray(mj_out, dtype=object)
    n = len(a)
    by_reason: dict[str, dict[str, int]] = {}
    for k in REASONS:
        m = why == k
        if m.any():
            by_reason[k] = {o: int(np.sum(mo[m] == o)) for o in sorted(set(mo[m].tolist()))}
    return {
        "scenes": len(records), "rows": n,
        "confusion": {"both_success": int((a & b).sum()), "mujoco_only": int((a & ~b).sum()),
                      "vgn_only": int((~a & b).sum()), "both_fail": int((~a & ~b).sum())},
        "agreement": float(np.mean(a == b)) if n else float("nan"), "kappa": cohen_kappa(a, b),
        "success_mujoco": float(a.mean()) if n else float("nan"),
        "success_vgn": float(b.mean()) if n else float("nan"),
        "vgn_reasons": {k: int(np.sum(why == k)) for k in REASONS},
        "vgn_reason_by_mujoco_outcome": by_reason,
        "noise_floor_mujoco": float(np.mean(mj_same)) if mj_same else float("nan"),
        "noise_floor_vgn": float(np.mean(vgn_same)) if vgn_same else float("nan"),
        "shift_m": shift if noise else 0.0,
    }


def recipe_rates(records: list, yaws: int) -> dict[str, float]:
    """Positive rates of labelled records: per row, per sampled point (any of its ``yaws`` rows; VGN's 7.8–10 %),
    held given free (successes among the collision-free rows that pass the approach; VGN 49–59 %)."""
    from graspfactory.factory.core.payloads import GraspOutcome as O

    rows = pos = pts = pos_pts = passed = held = 0
    for r in records:
        G = r.labels.grasps
        rows += len(G)
        pos += int(np.sum(G.success))
        if yaws and len(G) % yaws == 0 and len(G):
            s = np.asarray(G.success).reshape(-1, yaws).any(axis=1)
            pts += len(s)
            pos_pts += int(s.sum())
        ok = ~np.asarray(G.collision) & (np.asarray(G.physics) != int(O.COLLIDES_ON_APPROACH))
        passed += int(ok.sum())
        held += int((np.asarray(G.success) & ok).sum())
    div = lambda x, y: x / y if y else float("nan")  # noqa: E731
    return {"per_row": div(pos, rows), "per_point": div(pos_pts, pts), "held_given_free": div(held, passed),
            "rows": rows, "points": pts}


def format_report(res: dict[str, Any], title: str = "") -> str:
    c = res["confusion"]
    lines = [title] if title else []
    lines += [
        f"{res['rows']} physics-trialled grasps on {res['scenes']} scenes, MuJoCo (ours) vs pybullet (VGN's trial)",
        "",
        "|                | VGN success | VGN failure |",
        "|---|---|---|",
        f"| MuJoCo success | {c['both_success']} | {c['mujoco_only']} |",
        f"| MuJoCo failure | {c['vgn_only']} | {c['both_fail']} |",
        "",
        f"agreement {res['agreement']:.3f}, Cohen's kappa {res['kappa']:.3f}; success MuJoCo "
        f"{100 * res['success_mujoco']:.1f} %, VGN {100 * res['success_vgn']:.1f} %",
        "VGN outcomes: " + ", ".join(f"{k} {v}" for k, v in res["vgn_reasons"].items() if v),
        "VGN outcome by MuJoCo outcome: " + "; ".join(
            f"{k}: " + ", ".join(f"{o.lower()} {v}" for o, v in d.items()) for k, d in res["vgn_reason_by_mujoco_outcome"].items()),
    ]
    if res.get("shift_m"):
        lines.append(f"noise floor (each against itself, grasp centres moved {1000 * res['shift_m']:.1f} mm): "
                     f"MuJoCo {res['noise_floor_mujoco']:.3f}, VGN {res['noise_floor_vgn']:.3f}")
    if "recipe" in res:
        q = res["recipe"]
        lines.append(f"recipe: positives per row {100 * q['per_row']:.1f} %, per point {100 * q['per_point']:.1f} % "
                     f"(VGN 7.8-10 %), held given free {100 * q['held_given_free']:.1f} % (VGN 49-59 %)")
    return "\n".join(lines)


def clearance_probe(gripper: Any, gaps_mm: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.2, 2.5, 3.0),
                    clearances: tuple[float, ...] = (0.0, 0.001, 0.0025)) -> list[dict[str, Any]]:
    """Where each simulator stops an approach short of a surface: a 4 × 10 × 6 cm box, approached top-down along
    its 10 cm side so that the fingertips end ``gap`` above its top. Per gap: whether VGN's trial stops on approach
    (pybullet reports a contact) and whether our trial does at each ``approach_clearance`` (m). The clearance whose
    stops match VGN's is the VGN-compatible one (``vgn-*`` specs: 0.0025)."""
    from graspfactory.factory.core.payloads import GraspOutcome as O
    from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_state, resting
    from graspfactory.labelers.physics import GraspSimulator
    from graspfactory.labelers.spec import PhysicsSpec

    box = box_asset((0.04, 0.10, 0.06), friction=1.0)
    st = make_state([(box, resting(box, 0.15, 0.15))])
    R = TOP_DOWN @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sims = {c: GraspSimulator(st, gripper, PhysicsSpec(approach_clearance=c)) for c in clearances}
    pb = PybulletTrials(st, gripper)
    out = []
    try:
        for gap in gaps_mm:
            p = np.array([0.15, 0.15, 0.06 + gap / 1000 + gripper.tip_offset])
            row = {"gap_mm": gap, "vgn_stops": pb.trial(p, R)[1] in ("approach_contact", "pregrasp_contact")}
            for c, sim in sims.items():
                row[f"ours_{1000 * c:g}mm_stops"] = O(sim.trial(p, R, 0)[0]) == O.COLLIDES_ON_APPROACH
            out.append(row)
    finally:
        pb.close()
    return out


# ---------------------------------------------------------------------------------------------------- cli

def _dataset_records(url: str, scenes: int) -> tuple[list, Any, Any]:
    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.factory.store import open_dataset
    from graspfactory.labelers.gripper import preset

    ds = open_dataset(url)
    spec = SceneSpec.from_dict(ds.spec_dict)
    n = len(ds) if scenes <= 0 else min(scenes, len(ds))
    records = [ds[i] for i in range(n)]
    g = spec.gripper or preset("franka")
    phys = spec.labels.grasps.physics if spec.labels and spec.labels.grasps else None
    return records, g, phys


def _recipe_records(name: str, scenes: int, overrides: list[str]) -> tuple[list, Any, Any, int]:
    from graspfactory.benchmarks.perf.label_studies import shipped_records
    from graspfactory.labelers import run_labels

    spec, bare = shipped_records(max(scenes, 1), name, tuple(overrides))
    labels = dataclasses.replace(spec.labels, suction=None, graspness=None)
    out = []
    for r in bare:
        ls = run_labels(labels, spec.gripper, r, np.random.default_rng(r.index))
        out.append(dataclasses.replace(r, labels=ls))
    return out, spec.gripper, labels.grasps.physics, labels.grasps.sampler.yaws


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m graspfactory.benchmarks.perf.crosscheck",
        description="Replay a dataset's physics-trialled grasps in VGN's simulator (pybullet) and compare outcomes: "
                    "confusion table, agreement, Cohen's kappa, success rates, VGN's failure reasons, noise floor.")
    ap.add_argument("data", nargs="?", default=None, help="dataset URL or folder (graspfactory generate ... --out)")
    ap.add_argument("--sim", choices=("pybullet",), default="pybullet", help="the other simulator (VGN's: pybullet)")
    ap.add_argument("--recipe", metavar="SPEC", default=None,
                    help="instead of DATA: build and label the first --scenes scenes of a shipped spec (e.g. vgn-pile)")
    ap.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                    help="spec override for --recipe (e.g. labels.grasps.physics.success_rule=held)")
    ap.add_argument("--scenes", type=int, default=6, help="scenes to check (0 = all of DATA)")
    ap.add_argument("--rerun", action="store_true", help="re-run the MuJoCo trial instead of reading stored outcomes")
    ap.add_argument("--no-noise", action="store_true", help="skip the 0.5 mm noise-floor runs (halves the time)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write the figures as JSON")
    ap.add_argument("--probe-clearance", action="store_true",
                    help="only print where each simulator stops an approach short of a box (calibrates "
                         "physics.approach_clearance against VGN's contact reporting)")
    args = ap.parse_args(argv)
    if args.probe_clearance:
        from graspfactory.labelers.gripper import preset

        rows = clearance_probe(preset("franka"))
        keys = list(rows[0])
        print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
        for r in rows:
            print("| " + " | ".join(str(r[k]) for k in keys) + " |")
        return 0
    if (args.data is None) == (args.recipe is None):
        ap.error("give DATA or --recipe SPEC (one of them)")
    yaws = 0
    if args.recipe:
        records, g, phys, yaws = _recipe_records(args.recipe, args.scenes, args.override)
        title = f"recipe {args.recipe}, {args.scenes} scenes" + (f", overrides {args.override}" if args.override else "")
    else:
        if args.override:
            ap.error("--override needs --recipe")
        records, g, phys = _dataset_records(args.data, args.scenes)
        title = f"dataset {args.data}"
    if phys is None:
        print("the dataset's spec runs no physics trials: nothing to replay", file=sys.stderr)
        return 2
    res = crosscheck(records, g, phys, rerun=args.rerun, noise=not args.no_noise)
    if args.recipe:
        res["recipe"] = recipe_rates(records, yaws)
    res["gripper"] = g.name
    res["physics"] = phys.to_dict()
    print(format_report(res, title))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
