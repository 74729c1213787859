"""The MuJoCo model of a grasp trial's hand: the floating parallel-jaw hand (:func:`add_hand`) and the explicit
contact pairs of its pads (:func:`add_pad_pairs`), added to a scene's ``mujoco.MjSpec``. What the hand is and how it
is driven is in :mod:`labelers.physics` (which runs the trials on this model).
"""

from __future__ import annotations

from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.labelers.gripper import GripperSpec, collision_parts

if TYPE_CHECKING:  # MuJoCo itself is imported on first use (mujoco_module)
    import mujoco

HAND_CONTYPE, HAND_CONAFFINITY = 2, 1
PARK = np.array([0.0, 0.0, 2.0])  #: where the hand waits between trials (far above the table), m
#: The pads' contact softness (``solref``: time constant s, damping ratio) and impedance (``solimp``). Where a pad meets
#: an object these win (:func:`add_pad_pairs`); MuJoCo's default mixing would average the 0.008 with an object's 0.02
#: into 0.014.
PAD_SOLREF = (0.008, 1.0)
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
#: Pad friction besides sliding: torsional (m; the default of ``GripperSpec.torsional_friction``) and rolling (m).
PAD_TORSIONAL, PAD_ROLLING = 0.005, 0.0001


def mujoco_module() -> ModuleType:
    """MuJoCo, imported on first use (a clear error where it is missing)."""
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover
        raise ImportError("physics trials need MuJoCo: pip install mujoco") from e
    return mujoco


def _box_inertial(body: mujoco.MjsBody, mass: float, half: np.ndarray, centre: np.ndarray) -> None:
    """Explicit mass and inertia of a solid box (the scene spec does not infer inertia from geoms)."""
    a, b, c = 2 * np.asarray(half, float)
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = np.asarray(centre, float).tolist()
    body.inertia = [mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12]


def _part_geom(body: mujoco.MjsBody, spec: mujoco.MjSpec, name: str, gripper: GripperSpec, verts: np.ndarray,
               box: tuple[np.ndarray, np.ndarray], **kw: object) -> mujoco.MjsGeom:
    """A hand geom: a box for a ``boxes`` gripper, else a mesh (MuJoCo collides its convex hull) of ``verts``
    (V, 3) given in the body frame."""
    mujoco = mujoco_module()
    if gripper.shape == "boxes":
        h, c = box
        return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=h.tolist(), pos=c.tolist(), **kw)
    spec.add_mesh(name=f"{name}_mesh", uservert=np.asarray(verts, float).ravel().tolist())
    return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}_mesh", **kw)


def add_hand(spec: mujoco.MjSpec, gripper: GripperSpec, *, kp: float = 2000.0) -> None:
    """Add the floating hand (see module docstring) to a ``mujoco.MjSpec``: its convex collision parts
    (:func:`labelers.gripper.collision_parts`, boxes or Franka's meshes) at the open width."""
    mujoco = mujoco_module()
    boxes = {n: (h, c) for n, h, c in gripper.boxes(gripper.max_opening)}
    verts = dict(collision_parts(gripper, gripper.max_opening))
    target = spec.worldbody.add_body(name="gf_target", pos=PARK.tolist(), mocap=True)
    del target
    hand = spec.worldbody.add_body(name="gf_hand", pos=PARK.tolist())
    hand.gravcomp = 1.0
    h, c = boxes["palm"]
    _box_inertial(hand, gripper.mass * 0.8, h, c)
    hand.add_freejoint(name="gf_hand_joint")
    _part_geom(hand, spec, "gf_palm", gripper, verts["palm"], boxes["palm"], mass=gripper.mass * 0.8,
               contype=HAND_CONTYPE, conaffinity=HAND_CONAFFINITY, rgba=[0.2, 0.2, 0.2, 1], group=1)
    half_open = gripper.max_opening / 2
    for side, sgn in (("left", -1.0), ("right", 1.0)):
        h, c = boxes[f"finger_{side}"]
        f = hand.add_body(name=f"gf_finger_{side}", pos=[0, 0, 0])
        f.gravcomp = 1.0
        _box_inertial(f, gripper.mass * 0.1, h, c)
        f.add_joint(name=f"gf_finger_{side}_joint", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-sgn, 0, 0],
                    range=[0, half_open], damping=5.0, armature=0.01)
        _part_geom(f, spec, f"gf_finger_{side}", gripper, verts[f"finger_{side}"], boxes[f"finger_{side}"],
                   mass=gripper.mass * 0.1, friction=[max(gripper.friction, 0.0), gripper.torsional_friction, PAD_ROLLING],
                   condim=4, solref=list(PAD_SOLREF), solimp=list(PAD_SOLIMP), contype=HAND_CONTYPE,
                   conaffinity=HAND_CONAFFINITY, rgba=[0.8, 0.8, 0.8, 1], group=1)
        a = spec.add_actuator(name=f"gf_finger_{side}_act", target=f"gf_finger_{side}_joint",
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=kp, kv=20.0)
        a.ctrlrange = [0, half_open]
        a.forcerange = [-gripper.max_force / 2, gripper.max_force / 2]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="gf_finger_left_joint", name2="gf_finger_right_joint",
                      objtype=mujoco.mjtObj.mjOBJ_JOINT, data=[0, 1, 0, 0, 0] + [0] * 7)
    spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1="gf_target", name2="gf_hand",
                      objtype=mujoco.mjtObj.mjOBJ_BODY, solref=[0.01, 1.0],
                      data=[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0])  # anchor, relpose pos, quat, torquescale
    add_pad_pairs(spec)


def _collides_with_hand(g: mujoco.MjsGeom) -> bool:
    return bool((HAND_CONTYPE & int(g.conaffinity)) or (int(g.contype) & HAND_CONAFFINITY))


def add_pad_pairs(spec: mujoco.MjSpec) -> int:
    """Add one explicit contact ``pair`` between each finger pad and each table/object geom the hand collides with.

    A pair replaces MuJoCo's dynamic contact for those two geoms (same geometry, no duplicate) and carries its own
    parameters: the pads' ``solref``/``solimp`` (:data:`PAD_SOLREF`, :data:`PAD_SOLIMP`), and the friction MuJoCo's
    dynamic rule would give — the element-wise larger of the two geoms' (sliding, torsional, rolling) — at the larger
    condim. Returns the number of pairs. Pairs ignore contype/conaffinity, so freezing an object
    (``labelers.physics.GraspSimulator._isolate``) leaves it touchable by the pads, as the hand's own filter did."""
    geoms = list(spec.geoms)
    pads = [g for g in geoms if g.name in ("gf_finger_left", "gf_finger_right")]
    hand_prefix = "gf_"
    n = 0
    for pad in pads:
        pf = np.asarray(pad.friction, float)
        for g in geoms:
            if g.name.startswith(hand_prefix) or not _collides_with_hand(g):
                continue
            gf = np.asarray(g.friction, float)
            f = np.maximum(pf, gf)
            spec.add_pair(name=f"{pad.name}__{g.name}", geomname1=pad.name, geomname2=g.name,
                          condim=max(int(pad.condim), int(g.condim)), solref=list(PAD_SOLREF),
                          solimp=list(PAD_SOLIMP), friction=[f[0], f[0], f[1], f[2], f[2]])
            n += 1
    return n
