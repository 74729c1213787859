"""The geometry of the 3-D scene viewer, in pure numpy: what is drawn where, in which colour.

Nothing here knows the drawing library (``reports/viewer/viser_scene.py`` turns these arrays into scene nodes),
so every function is tested on its own against analytic answers. World frame, metres, throughout; rotations are
handed to the drawing side as scalar-first quaternions ``(w, x, y, z)`` (the drawing library's order), converted
once here from the store's scalar-last ``(x, y, z, w)`` through :mod:`graspfactory.factory.core.frames`.

* :func:`gripper_instances` — the spec's gripper (palm and two fingers, :meth:`GripperSpec.boxes`) at each grasp
  pose and stored opening, as instanced boxes: centres, orientations and full extents.
* :func:`grasp_outcomes` / :func:`grasp_reason` — the four outcome classes a grasp is coloured by (held, dropped,
  collision, not run) and the one-line reason shown when it is clicked.
* :func:`cup_mesh`, :func:`z_to_axis_wxyz` — suction cups standing on their surface point, axis along the normal.
* :func:`colormap` — scores / friction to colours; :func:`subsample` — the evenly spaced subset drawn when a layer
  holds more items than the viewer draws fluidly.
* :func:`surface_nets` — the zero level set of a TSDF grid as a triangle mesh (naive surface nets).
* :func:`frustum_params` — field of view and aspect of a pinhole camera for its frustum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat_wxyz, quat_to_matrix, quat_xyzw_to_wxyz
from graspfactory.factory.core.payloads import GraspOutcome
from graspfactory.labelers.gripper import GripperSpec

#: Outcome classes, in legend order; :func:`grasp_outcomes` returns indices into this tuple.
OUTCOMES: tuple[str, ...] = ("held", "dropped", "collision", "not run")
HELD, DROPPED, COLLISION, NOT_RUN = range(4)
#: (4, 3) uint8 RGB per outcome class: green held, orange dropped, red collision, grey not run.
OUTCOME_COLORS = np.array([[30, 170, 60], [240, 150, 20], [215, 35, 35], [150, 150, 165]], dtype=np.uint8)
#: Colour of a value that has no place on a colour scale (μ* = inf: never in force closure; NaN).
NO_VALUE_COLOR = np.array([120, 120, 130], dtype=np.uint8)
#: Parts of one gripper instance group, in order.
GRIPPER_PARTS: tuple[str, ...] = ("palm", "finger_left", "finger_right")

#: Anchor colours of the score scale (viridis-like, dark violet → teal → yellow), evenly spaced on [0, 1].
_SCALE = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=np.float64)
#: Anchors of the predictions' scale (dark magenta → pink), a hue no label colour uses.
_SCALE_PRED = np.array([[110, 0, 90], [200, 20, 150], [255, 80, 200], [255, 200, 240]], dtype=np.float64)

_PHYSICS_DROPPED = frozenset(int(o) for o in GraspOutcome) - {int(GraspOutcome.NOT_RUN), int(GraspOutcome.SUCCESS),
                                                              int(GraspOutcome.COLLIDES_ON_APPROACH)}


@dataclass(frozen=True, eq=False)
class BoxInstances:
    """Boxes to draw as instances of one unit cube (:func:`unit_box`).

    positions : (M, 3) float32, m, world — box centres.
    wxyz : (M, 4) float32 — box orientations, scalar first.
    sizes : (M, 3) float32, m — full extents along the box's own x, y, z.
    owner : (M,) int64 — the input row (grasp) each box belongs to.
    part : (M,) int8 — index into :data:`GRIPPER_PARTS`.
    """

    positions: np.ndarray
    wxyz: np.ndarray
    sizes: np.ndarray
    owner: np.ndarray
    part: np.ndarray

    def __len__(self) -> int:
        return int(self.positions.shape[0])


def unit_box() -> tuple[np.ndarray, np.ndarray]:
    """The unit cube centred at the origin: vertices (8, 3) float32 in [-0.5, 0.5], faces (12, 3) uint32 wound
    counter-clockwise seen from outside (outward normals)."""
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32)
    # vertex index = 4 * (x > 0) + 2 * (y > 0) + (z > 0)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],   # -x, +x
                  [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],   # -y, +y
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],  # -z, +z
                 dtype=np.uint32)
    return v, f


def gripper_local_boxes(gripper: GripperSpec, width: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres and full extents of the gripper's boxes in the grasp frame, for each opening.

    width : (N,) float, m, opening between the pads.
    Returns ``centres (N, 3, 3)`` and ``sizes (N, 3, 3)`` float64, m, parts in :data:`GRIPPER_PARTS` order —
    the same numbers as :meth:`GripperSpec.boxes` (which gives half extents), vectorised over N.
    """
    w = np.asarray(width, dtype=np.float64).reshape(-1)
    n = w.shape[0]
    if gripper.shape != "boxes":  # the maker's convex parts: their boxes at zero opening, the fingers moved by ∓w/2
        base = gripper.boxes(0.0)
        centres = np.repeat(np.stack([c for _, _, c in base])[None], n, axis=0)
        sizes = np.repeat(np.stack([2 * h for _, h, _ in base])[None], n, axis=0)
        centres[:, 1, 0] -= w / 2.0
        centres[:, 2, 0] += w / 2.0
        return centres, sizes
    t, fw, L, p = gripper.finger_thickness, gripper.finger_width, gripper.finger_length, gripper.palm
    fz = gripper.tip_offset - L / 2.0
    centres = np.zeros((n, 3, 3))
    sizes = np.zeros((n, 3, 3))
    centres[:, 0, 2] = gripper.palm_face_z - p.thickness / 2.0
    sizes[:, 0] = np.stack([np.maximum(p.length, w + 2 * t), np.full(n, p.width), np.full(n, p.thickness)], axis=1)
    for j, sgn in ((1, -1.0), (2, 1.0)):
        centres[:, j, 0] = sgn * (w / 2.0 + t / 2.0)
        centres[:, j, 2] = fz
        sizes[:, j] = (t, fw, L)
    return centres, sizes


def gripper_instances(gripper: GripperSpec, position: np.ndarray, quat_xyzw: np.ndarray,
                      width: np.ndarray) -> BoxInstances:
    """The gripper at N grasp poses: 3 boxes per grasp (palm, left finger, right finger), world frame.

    position : (N, 3) float, m, world — grasp centres (midway between the pads).
    quat_xyzw : (N, 4) float — grasp frame orientations (z approach, x closing), scalar last.
    width : (N,) float, m — stored opening; the fingers' inner faces sit at x = ±width / 2.
    """
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(-1, 4)
    n = pos.shape[0]
    if q.shape[0] != n or np.asarray(width).reshape(-1).shape[0] != n:
        raise ValueError(f"gripper_instances: {n} positions, {q.shape[0]} quaternions, "
                         f"{np.asarray(width).reshape(-1).shape[0]} widths; they must match")
    if n == 0:
        z = np.zeros((0, 3), np.float32)
        return BoxInstances(z, np.zeros((0, 4), np.float32), z, np.zeros(0, np.int64), np.zeros(0, np.int8))
    R = quat_to_matrix(q)  # (N, 3, 3)
    centres, sizes = gripper_local_boxes(gripper, width)
    world = np.einsum("nij,npj->npi", R, centres) + pos[:, None, :]
    wxyz = np.repeat(quat_xyzw_to_wxyz(q)[:, None, :], 3, axis=1)
    return BoxInstances(positions=world.reshape(-1, 3).astype(np.float32),
                        wxyz=wxyz.reshape(-1, 4).astype(np.float32),
                        sizes=sizes.reshape(-1, 3).astype(np.float32),
                        owner=np.repeat(np.arange(n, dtype=np.int64), 3),
                        part=np.tile(np.arange(3, dtype=np.int8), n))


def grasp_outcomes(collision: np.ndarray, physics: np.ndarray) -> np.ndarray:
    """Outcome class per grasp, (N,) int8 indices into :data:`OUTCOMES`.

    collision : (N,) bool — the hand collides at the pose or on approach (``GraspTable.collision``).
    physics : (N,) uint8 — :class:`GraspOutcome` of the physics trial.
    ``collision`` wins (a colliding grasp is never trialled, or collided on approach); then a trial's success is
    *held*, any other trial outcome *dropped*, and no trial *not run*.
    """
    c = np.asarray(collision, dtype=bool).reshape(-1)
    ph = np.asarray(physics).reshape(-1).astype(np.int64)
    out = np.full(c.shape, NOT_RUN, dtype=np.int8)
    out[ph == int(GraspOutcome.SUCCESS)] = HELD
    out[np.isin(ph, sorted(_PHYSICS_DROPPED))] = DROPPED
    out[c | (ph == int(GraspOutcome.COLLIDES_ON_APPROACH))] = COLLISION
    return out


def grasp_reason(collision: bool, physics: int, min_mu: float) -> str:
    """One line saying why a grasp has its outcome (trial outcome name, collision, force-closure μ*)."""
    ph = GraspOutcome(int(physics))
    fc = ("never in force closure" if not math.isfinite(float(min_mu))
          else f"force closure from μ = {float(min_mu):.2f}")
    if collision:
        return f"collision: the hand hits an object or the table at the pose or on approach; {fc}"
    if ph == GraspOutcome.NOT_RUN:
        return f"no physics trial; {fc}"
    if ph == GraspOutcome.SUCCESS:
        return f"physics trial: held through the lift; {fc}"
    return f"physics trial: {ph.name.lower().replace('_', ' ')}; {fc}"


def _interp(anchors: np.ndarray, t: np.ndarray) -> np.ndarray:
    x = np.clip(t, 0.0, 1.0) * (len(anchors) - 1)
    i = np.minimum(np.floor(x).astype(np.int64), len(anchors) - 2)
    f = (x - i)[:, None]
    return np.rint(anchors[i] * (1 - f) + anchors[i + 1] * f).astype(np.uint8)


def colormap(values: np.ndarray, vmin: float, vmax: float, *, scale: str = "score") -> np.ndarray:
    """(N,) values → (N, 3) uint8 RGB on a perceptual scale from ``vmin`` (dark) to ``vmax`` (bright);
    non-finite values (μ* = inf, NaN) get :data:`NO_VALUE_COLOR`. ``scale``: ``score`` (viridis-like, labels)
    or ``prediction`` (dark magenta → pink, the model's grasps)."""
    anchors = {"score": _SCALE, "prediction": _SCALE_PRED}.get(scale)
    if anchors is None:
        raise ValueError(f"colormap: unknown scale {scale!r}; known: score, prediction")
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    ok = np.isfinite(v)
    span = float(vmax) - float(vmin)
    t = np.where(ok, (v - float(vmin)) / (span if span > 0 else 1.0), 0.0)
    out = np.empty((v.shape[0], 3), dtype=np.uint8)
    out[:] = NO_VALUE_COLOR
    if ok.any():
        out[ok] = _interp(anchors, t[ok])
    return out


def subsample(n: int, max_items: int) -> np.ndarray:
    """Indices of an evenly spaced subset of ``range(n)`` of at most ``max_items`` (all of them when it fits),
    sorted, int64 — deterministic, so the same scene always shows the same subset."""
    if n < 0 or max_items < 0:
        raise ValueError(f"subsample: n and max_items must be >= 0, got {n}, {max_items}")
    if n <= max_items:
        return np.arange(n, dtype=np.int64)
    if max_items == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.floor(np.arange(max_items) * (n / max_items)).astype(np.int64))


def z_to_axis_wxyz(axis: np.ndarray) -> np.ndarray:
    """(N, 3) unit vectors → (N, 4) float64 quaternions ``(w, x, y, z)`` of the shortest rotation taking +z onto
    each (the antipode −z maps through a half turn about x)."""
    a = np.asarray(axis, dtype=np.float64).reshape(-1, 3)
    a = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    w = 1.0 + a[:, 2]
    q = np.stack([w, -a[:, 1], a[:, 0], np.zeros(len(a))], axis=1)  # (1 + z·a, z × a)
    flip = w < 1e-9
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def cup_mesh(radius: float, height: float, segments: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A suction cup as an open cone frustum in its own frame: the rim (radius ``radius``) on z = 0, narrowing to
    ``radius / 3`` at z = ``height`` (the stem side; the cup approaches along −z). vertices (2S, 3) float32, m;
    faces (2S, 3) uint32 (draw double-sided)."""
    if not radius > 0 or not height > 0 or segments < 3:
        raise ValueError(f"cup_mesh: radius and height must be > 0 and segments >= 3, got {radius}, {height}, {segments}")
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    rim = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(segments)], axis=1)
    top = np.stack([radius / 3 * np.cos(a), radius / 3 * np.sin(a), np.full(segments, height)], axis=1)
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = np.concatenate([np.stack([i, j, segments + j], axis=1), np.stack([i, segments + j, segments + i], axis=1)])
    return np.concatenate([rim, top]).astype(np.float32), faces.astype(np.uint32)


def frustum_params(K: np.ndarray, width: int, height: int) -> tuple[float, float]:
    """Vertical field of view (rad) and aspect (width / height) of a pinhole camera with intrinsics ``K`` (3, 3)
    and an image of ``width`` × ``height`` pixels."""
    fy = float(np.asarray(K)[1, 1])
    if not fy > 0 or width <= 0 or height <= 0:
        raise ValueError(f"frustum_params: need fy > 0 and a positive image size, got fy={fy}, {width}x{height}")
    return 2.0 * math.atan(height / (2.0 * fy)), width / height


def pose_wxyz(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A (…, 4, 4) rigid transform → orientation ``(…, 4)`` scalar first and translation ``(…, 3)``, float64."""
    T = np.asarray(T, dtype=np.float64)
    return matrix_to_quat_wxyz(T[..., :3, :3]), T[..., :3, 3].copy()


# ----------------------------------------------------------------------------------------- TSDF surface

_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)  # (8, 3)
_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8)
                   if np.abs(_CORNERS[a] - _CORNERS[b]).sum() == 1], dtype=np.int64)  # the cube's 12 edges


def surface_nets(tsdf: np.ndarray, weight: np.ndarray, origin: np.ndarray,
                 voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero level set of a TSDF grid as a triangle mesh (naive surface nets), world frame.

    tsdf : (R, R, R) float32, indexed [x, y, z], positive outside; weight : (R, R, R), 0 = never observed (those
    voxels take part in no cell). Voxel (i, j, k) has its centre at ``origin + (ijk + 0.5) * voxel_size``.
    One vertex per cell (8 neighbouring voxel centres) whose corners change sign — the mean of the linear
    zero crossings on its edges — and one quad (two triangles) per voxel edge that changes sign, joining the
    four cells around it, wound so the normal points to the positive (outside) side.
    Returns vertices (V, 3) float32, m, world and faces (F, 3) uint32; both empty when nothing crosses zero.
    """
    f = np.asarray(tsdf, dtype=np.float64)
    if f.ndim != 3:
        raise ValueError(f"surface_nets: tsdf must be (R, R, R), got shape {f.shape}")
    valid = np.asarray(weight) > 0
    if valid.shape != f.shape:
        raise ValueError(f"surface_nets: weight shape {valid.shape} differs from tsdf shape {f.shape}")
    empty = (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32))
    if min(f.shape) < 2:
        return empty
    cs = tuple(s - 1 for s in f.shape)  # cells per axis
    corner_vals = np.stack([f[i:i + cs[0], j:j + cs[1], k:k + cs[2]] for i, j, k in _CORNERS], axis=-1)
    corner_ok = np.stack([valid[i:i + cs[0], j:j + cs[1], k:k + cs[2]] for i, j, k in _CORNERS], axis=-1)
    pos = corner_vals > 0
    active = corner_ok.all(-1) & pos.any(-1) & ~pos.all(-1)
    cells = np.argwhere(active)  # (A, 3)
    if len(cells) == 0:
        return empty
    vals = corner_vals[active]  # (A, 8)
    va, vb = vals[:, _EDGES[:, 0]], vals[:, _EDGES[:, 1]]  # (A, 12)
    cross = (va > 0) != (vb > 0)
    t = np.where(cross, va / np.where(cross, va - vb, 1.0), 0.0)
    pa, pb = _CORNERS[_EDGES[:, 0]].astype(np.float64), _CORNERS[_EDGES[:, 1]].astype(np.float64)  # (12, 3)
    pts = pa[None] + t[..., None] * (pb - pa)[None]  # (A, 12, 3)
    local = (pts * cross[..., None]).sum(1) / cross.sum(1, keepdims=True)
    verts = origin + (cells + local + 0.5) * float(voxel_size)
    cell_id = np.full(cs, -1, dtype=np.int64)
    cell_id[active] = np.arange(len(cells))
    faces = []
    for axis in range(3):
        o1, o2 = [a for a in range(3) if a != axis]
        sl_a = [slice(None)] * 3
        sl_b = [slice(None)] * 3
        sl_a[axis], sl_b[axis] = slice(0, -1), slice(1, None)
        fa, fb = f[tuple(sl_a)], f[tuple(sl_b)]
        ok = valid[tuple(sl_a)] & valid[tuple(sl_b)] & ((fa > 0) != (fb > 0))
        e = np.argwhere(ok)  # voxel p with an edge p → p + e_axis crossing zero
        # the four cells around the edge: p - {0, 1} along o1 and o2; all must exist (inside the grid)
        inner = (e[:, o1] >= 1) & (e[:, o2] >= 1) & (e[:, o1] < cs[o1]) & (e[:, o2] < cs[o2])
        e = e[inner]
        if len(e) == 0:
            continue
        quad = []
        for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
            c = e.copy()
            c[:, o1] -= d1
            c[:, o2] -= d2
            quad.append(cell_id[c[:, 0], c[:, 1], c[:, 2]])
        q = np.stack(quad, axis=1)
        q = q[(q >= 0).all(1)]
        if len(q) == 0:
            continue
        faces.append(np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))
    if not faces:
        return empty
    F = np.concatenate(faces)
    # orient every triangle so its normal points up the TSDF gradient (towards the positive, outside side)
    tri = verts[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    g = np.stack(np.gradient(f), axis=-1)
    centre = (tri.mean(1) - origin) / float(voxel_size) - 0.5
    ijk = np.clip(np.rint(centre).astype(np.int64), 0, np.array(f.shape) - 1)
    flip = (n * g[ijk[:, 0], ijk[:, 1], ijk[:, 2]]).sum(1) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return verts.astype(np.float32), F.astype(np.uint32)


def stratified_subsample(classes: np.ndarray, max_items: int) -> np.ndarray:
    """Indices (sorted int64) of at most ``max_items`` rows, the budget shared equally between the classes present
    (a class with fewer rows than its share gives the rest to the others), each class's rows evenly spaced
    (:func:`subsample`). Keeps a rare class visible when another class holds most rows (the collision-free 3 % of
    a dense grid)."""
    c = np.asarray(classes).reshape(-1)
    if len(c) <= max_items:
        return np.arange(len(c), dtype=np.int64)
    values, counts = np.unique(c, return_counts=True)
    share = np.zeros(len(values), dtype=np.int64)
    left, open_ = int(max_items), list(range(len(values)))
    while left > 0 and open_:
        each = max(left // len(open_), 1)
        for j in list(open_):
            add = min(each, int(counts[j] - share[j]), left)
            share[j] += add
            left -= add
            if share[j] >= counts[j]:
                open_.remove(j)
            if left == 0:
                break
    out = [np.flatnonzero(c == v)[subsample(int(counts[j]), int(share[j]))] for j, v in enumerate(values)]
    return np.sort(np.concatenate(out)) if out else np.zeros(0, dtype=np.int64)


def project_look_at(points: np.ndarray, eye: np.ndarray, target: np.ndarray, up: np.ndarray, fov: float,
                    width: float, height: float) -> np.ndarray:
    """Pixel coordinates (N, 2) float64 — (x right, y down) from the viewport's top-left corner — of world points
    (N, 3) m seen by a perspective camera at ``eye`` looking at ``target`` with ``up`` kept up, vertical field of
    view ``fov`` rad, on a ``width`` × ``height`` px viewport (the browser's camera of the viewer page).
    Points behind the camera get NaN."""
    e, t, u = (np.asarray(a, np.float64) for a in (eye, target, up))
    f = (t - e) / np.linalg.norm(t - e)
    r = np.cross(f, u)
    r /= np.linalg.norm(r)
    v = np.cross(r, f)
    d = np.asarray(points, np.float64).reshape(-1, 3) - e
    z = d @ f
    k = math.tan(fov / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        nx = (d @ r) / (z * k * (width / height))
        ny = (d @ v) / (z * k)
    px = np.stack([(nx + 1) / 2 * width, (1 - ny) / 2 * height], axis=1)
    px[z <= 0] = np.nan
    return px
