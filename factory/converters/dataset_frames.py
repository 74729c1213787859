"""Gripper-frame mappings between graspfactory and the public grasp datasets. Pure numpy.

graspfactory's grasp frame (``factory/core/frames.py``): origin at the grasp centre, midway between the
two finger pads; +z approach (hand → object); +x closing; y = z × x. A pose is ``T_ref_grasp``
(4×4, float64, metres).

Every dataset frame is tied to ours by a fixed rotation ``M`` (``R_ours = R_theirs @ M``) and an
offset of the origin along the approach axis. The mappings, in both directions:

ACRONYM / Contact-GraspNet (Franka Panda hand frame)
    axes: +z approach, +x closing (same as ours), ``M = I``; origin at the hand base (mounting
    flange); the finger pads are centred at ``z = PANDA_PAD_Z = 0.1034``, fingertips at 0.112204::

        T_ours = T_panda @ Tz(+0.1034)          T_panda = T_ours @ Tz(-0.1034)

GraspNet-1Billion (graspnetAPI)
    axes: +x approach, +y closing, z = x × y; origin at the annotated grasp point; the jaws close on
    the line ``depth`` ahead of it (dex-net puts the grasp centre at ``t + depth·x``, graspnetAPI's
    ``eval_utils``), the palm bar sits 0.02 behind. ``x_ours = y_gn, y_ours = z_gn, z_ours = x_gn``::

        R_ours = R_gn @ M_GN,   c = t + depth · R_gn[:, 0]
        R_gn = R_ours @ M_GNᵀ,  t = c − depth · R_ours[:, 2]           M_GN = [[0,0,1],[1,0,0],[0,1,0]]

    ``depth`` is not a column of our grasp table; the exporter writes a fixed ``depth`` (0.02 by default).

VGN / GIGA
    axes: +z approach, +y closing (fingers drawn at y = ±w/2), x = y × z; origin at the TCP, the finger
    root (VGN's ``Gripper``: ``T_body_tcp`` puts it where the fingers leave the hand; the fingers reach
    from z = 0 to ``finger_depth = 0.05``). Our grasp centre is the pads' centre, which sits
    ``finger_length − tip_offset`` ahead of our finger root (:func:`vgn_centre_z` of the gripper spec;
    Franka: 0.05 − 0.0088 = 0.0412 m), so the finger roots and fingertips of both hands coincide.
    ``x_ours = y_vgn, y_ours = −x_vgn`` (``M_VGN = Rz(+90°)``)::

        R_ours = R_vgn @ Rz(90°),   c = p_tcp + d · z        d = vgn_centre_z(gripper) (0.0412 m, Franka)
        R_vgn = R_ours @ Rz(−90°),  p_tcp = c − d · z

SuctionNet-1Billion
    a suction is a surface point and a unit direction pointing **out of** the surface; our
    ``SuctionTable.normal`` is the same outward normal, so the map is the identity (normalised).

Parallel-jaw symmetry (a 180° turn about the approach axis) is not folded by any mapping: each
grasp maps to exactly one grasp.
"""

from __future__ import annotations

import numpy as np

from graspfactory.factory.core.arrays import F64
from graspfactory.factory.core.frames import transform

#: Panda hand (ACRONYM / Contact-GraspNet): hand base → finger-pad centre, along +z (m).
PANDA_PAD_Z = 0.1034
#: Panda hand: hand base → fingertip line (m).
PANDA_TIP_Z = 0.112204
#: Panda finger-pad offset across the closing axis when open (m), per pad.
PANDA_PAD_X = 0.0399
#: Panda maximum opening (m), ``gripper/configuration`` 0.04 per finger.
PANDA_MAX_WIDTH = 0.08

#: VGN finger depth (m): TCP (finger root) → fingertip along +z (VGN's ``Gripper.finger_depth``).
VGN_FINGER_DEPTH = 0.05
#: VGN's ``Gripper.max_opening_width`` (m): the width VGN writes for every failed grasp.
VGN_MAX_OPENING_WIDTH = 0.08

#: graspnetAPI gripper box model (``eval_utils.collision_detection``), metres.
GN_DEPTH_BASE = 0.02
GN_FINGER_WIDTH = 0.01
GN_HEIGHT = 0.02
#: depth written by the GraspNet exporter when the grasp has no depth of its own.
GN_DEFAULT_DEPTH = 0.02

M_ACRONYM = np.eye(3)
M_GRASPNET = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
M_VGN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _shift_along_z(T: np.ndarray, d: np.ndarray | float) -> F64:
    """T @ Tz(d): move the origin by d along the frame's own z axis. (..., 4, 4) → (..., 4, 4)."""
    T = np.array(T, dtype=np.float64, copy=True)
    d = np.asarray(d, dtype=np.float64)
    T[..., :3, 3] = T[..., :3, 3] + T[..., :3, 2] * d[..., None]
    return T


# ---------------------------------------------------------------------------------------- ACRONYM / CGN


def panda_to_ours(T_panda: np.ndarray, pad_z: float = PANDA_PAD_Z) -> F64:
    """ACRONYM / Contact-GraspNet hand poses (..., 4, 4) → our grasp poses (..., 4, 4), same reference frame."""
    return _shift_along_z(T_panda, pad_z)


def ours_to_panda(T_grasp: np.ndarray, pad_z: float = PANDA_PAD_Z) -> F64:
    """Our grasp poses (..., 4, 4) → ACRONYM / Contact-GraspNet hand-base poses (..., 4, 4)."""
    return _shift_along_z(T_grasp, -pad_z)


# ---------------------------------------------------------------------------------------- GraspNet


def graspnet_to_ours(R_gn: np.ndarray, t_gn: np.ndarray, depth: np.ndarray | float) -> F64:
    """graspnetAPI grasps → our grasp poses.

    R_gn : (..., 3, 3) rotation, columns [approach x, closing y, height z]; t_gn : (..., 3) grasp point (m);
    depth : (...) m. Returns (..., 4, 4) float64 in the same reference frame.
    """
    R_gn = np.asarray(R_gn, dtype=np.float64)
    c = np.asarray(t_gn, dtype=np.float64) + R_gn[..., :, 0] * np.asarray(depth, dtype=np.float64)[..., None]
    return transform(R_gn @ M_GRASPNET, c)


def ours_to_graspnet(T_grasp: np.ndarray, depth: np.ndarray | float = GN_DEFAULT_DEPTH) -> tuple[F64, F64]:
    """Our grasp poses (..., 4, 4) → graspnetAPI ((..., 3, 3) rotation, (..., 3) translation) for ``depth`` (m)."""
    T = np.asarray(T_grasp, dtype=np.float64)
    R = T[..., :3, :3] @ M_GRASPNET.T
    d = np.asarray(depth, dtype=np.float64)
    t = T[..., :3, 3] - T[..., :3, 2] * np.broadcast_to(d, T.shape[:-2])[..., None]
    return R, t


# ---------------------------------------------------------------------------------------- VGN


def vgn_centre_z(gripper: object = None) -> float:
    """VGN's TCP (the finger root) → our grasp centre (the pads' centre) along +z, m, from a gripper spec:
    ``finger_length − tip_offset`` (= −``palm_face_z``). ``None``: the Franka preset (VGN's own hand is the
    Panda with 5 cm fingers), 0.05 − 0.0088 = 0.0412 m."""
    if gripper is None:
        from graspfactory.labelers.gripper import PRESETS
        gripper = PRESETS["franka"]
    return float(gripper.finger_length - gripper.tip_offset)  # type: ignore[attr-defined]


def vgn_to_ours(T_tcp: np.ndarray, centre_z: float | None = None) -> F64:
    """VGN / GIGA TCP poses (..., 4, 4) → our grasp poses (..., 4, 4), same reference frame.
    centre_z : TCP → grasp centre, m (default :func:`vgn_centre_z` of the Franka preset)."""
    T = np.array(T_tcp, dtype=np.float64, copy=True)
    T[..., :3, :3] = T[..., :3, :3] @ M_VGN
    return _shift_along_z(T, vgn_centre_z() if centre_z is None else centre_z)


def ours_to_vgn(T_grasp: np.ndarray, centre_z: float | None = None) -> F64:
    """Our grasp poses (..., 4, 4) → VGN / GIGA TCP poses (..., 4, 4).
    centre_z : TCP → grasp centre, m (default :func:`vgn_centre_z` of the Franka preset)."""
    T = _shift_along_z(T_grasp, -(vgn_centre_z() if centre_z is None else centre_z))
    T[..., :3, :3] = T[..., :3, :3] @ M_VGN.T
    return T


# ---------------------------------------------------------------------------------------- SuctionNet


def suctionnet_to_ours(point: np.ndarray, direction: np.ndarray) -> tuple[F64, F64]:
    """SuctionNet (point (N, 3) m, outward direction (N, 3)) → our (point, unit outward normal)."""
    d = np.asarray(direction, dtype=np.float64)
    return np.asarray(point, dtype=np.float64), d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)


def ours_to_suctionnet(point: np.ndarray, normal: np.ndarray) -> tuple[F64, F64]:
    """Our (point, outward normal) → SuctionNet (point, direction). The direction points out of the surface."""
    return suctionnet_to_ours(point, normal)


# ---------------------------------------------------------------------------------------- GraspNet grid


def graspnet_views(n: int = 300) -> np.ndarray:
    """graspnetAPI ``generate_views``: (n, 3) float32 unit vectors on a Fibonacci lattice (z ascending)."""
    phi = (np.sqrt(5) - 1) / 2
    i = np.arange(n, dtype=np.float32)
    z = (2 * i + 1) / n - 1
    r = np.sqrt(1 - z**2)
    x = r * np.cos(2 * i * np.pi * phi)
    y = r * np.sin(2 * i * np.pi * phi)
    return np.stack([x, y, z], axis=1).astype(np.float32)


def graspnet_view_matrix(towards: np.ndarray, angle: np.ndarray) -> F64:
    """graspnetAPI ``batch_viewpoint_params_to_matrix``: (N, 3) approach vectors and (N,) in-plane angles (rad)
    → (N, 3, 3) rotations (columns approach x, closing y, z = x × y), in-plane turn about x.

    The approach of label view v is ``-views[v]``. Computed in float64 (the API uses float32).
    """
    ax = np.asarray(towards, dtype=np.float64)
    ay = np.stack([-ax[:, 1], ax[:, 0], np.zeros(len(ax))], axis=-1)
    deg = np.linalg.norm(ay, axis=-1) == 0
    ay[deg] = (0.0, 1.0, 0.0)
    ax = ax / np.linalg.norm(ax, axis=-1, keepdims=True)
    ay = ay / np.linalg.norm(ay, axis=-1, keepdims=True)
    az = np.cross(ax, ay)
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones(len(ax)), np.zeros(len(ax))
    R1 = np.stack([one, zero, zero, zero, c, -s, zero, s, c], axis=-1).reshape(-1, 3, 3)
    R2 = np.stack([ax, ay, az], axis=-1)
    return R2 @ R1


# ---------------------------------------------------------------------------------------- gripper key points


def ours_pad_points(width: np.ndarray) -> F64:
    """Finger-pad centres in our grasp frame: (N, 2, 3) at (∓w/2, 0, 0) — index 0 at −x, 1 at +x."""
    w = np.asarray(width, dtype=np.float64).reshape(-1)
    p = np.zeros((len(w), 2, 3))
    p[:, 0, 0], p[:, 1, 0] = -w / 2, w / 2
    return p


def panda_pad_points(width: np.ndarray, pad_z: float = PANDA_PAD_Z) -> F64:
    """Panda pad centres in the ACRONYM hand frame, fingers closed to ``width``: (N, 2, 3) at (∓w/2, 0, 0.1034)."""
    p = ours_pad_points(width)
    p[:, :, 2] = pad_z
    return p


def graspnet_contact_points(width: np.ndarray, depth: np.ndarray) -> F64:
    """graspnetAPI jaw points on the closing line in the GraspNet grasp frame: (N, 2, 3) at (depth, ∓w/2, 0)."""
    w = np.asarray(width, dtype=np.float64).reshape(-1)
    d = np.broadcast_to(np.asarray(depth, dtype=np.float64).reshape(-1), w.shape)
    p = np.zeros((len(w), 2, 3))
    p[:, :, 0] = d[:, None]
    p[:, 0, 1], p[:, 1, 1] = -w / 2, w / 2
    return p


def vgn_finger_points(width: np.ndarray, centre_z: float = VGN_FINGER_DEPTH / 2.0) -> F64:
    """VGN finger centres (vis.draw_grasp) in the VGN TCP frame: (N, 2, 3) at (0, ∓w/2, finger_depth/2);
    ``centre_z=VGN_FINGER_DEPTH`` gives the fingertips."""
    w = np.asarray(width, dtype=np.float64).reshape(-1)
    p = np.zeros((len(w), 2, 3))
    p[:, :, 2] = centre_z
    p[:, 0, 1], p[:, 1, 1] = -w / 2, w / 2
    return p


def apply(T: np.ndarray, points: np.ndarray) -> F64:
    """Points (N, P, 3) in frames T (N, 4, 4) → (N, P, 3) in the reference frame."""
    T = np.asarray(T, dtype=np.float64)
    return np.einsum("nij,npj->npi", T[:, :3, :3], points) + T[:, None, :3, 3]
