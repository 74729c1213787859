"""Image side of the planar grasp models (GR-ConvNet, Trans-CNN): crops, targets, decoding.

Conventions
-----------
* Pixels (u, v): u = column (right), v = row (down); a pixel's centre has integer coordinates.
* Rectangle angle θ = atan2(−Δv, Δu) of the closing direction (counter-clockwise on screen, the
  Cornell/GR-ConvNet convention), wrapped to (−π/2, π/2]; the 180° jaw symmetry makes θ and θ + π equal,
  hence the cos 2θ / sin 2θ encoding.
* Rectangle "width" = opening along the closing direction (px); "length" = jaw size across it (px).
* A 6-DoF grasp becomes a rectangle when its approach is within ``max_approach_angle`` of the camera
  axis: its centre is projected, its closing axis gives θ and its opening the width. Back from a
  rectangle: approach = camera +z, closing = (cos θ, −sin θ, 0) in the camera frame, centre =
  back-projection of the rectangle centre at the observed depth + ``depth_offset`` (the grasp centre
  lies that far behind the visible surface), width_m = width_px · z / f(θ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.frames import frame_from_axes, matrix_to_quat, quat_to_matrix
from graspfactory.factory.core.payloads import GraspTable
from graspfactory.models.augment import similarity_affine, warp_image
from graspfactory.models.base import GraspPredictions, RectanglePredictions


@dataclass(frozen=True)
class Rects:
    """Rectangles in some image: centre (N, 2) px (u, v), angle (N,) rad, width (N,) px, length (N,) px."""

    center: np.ndarray
    angle: np.ndarray
    width: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return int(len(self.angle))

    def transform(self, A: np.ndarray) -> Rects:
        """Through a similarity ``A`` (2×3, src → dst): centres mapped, angles turned, sizes scaled."""
        L = np.asarray(A, np.float64)[:, :2]
        scale = float(np.sqrt(abs(np.linalg.det(L))))
        c = self.center @ L.T + A[:, 2]
        d = np.stack([np.cos(self.angle), -np.sin(self.angle)], axis=1) @ L.T
        return Rects(c, wrap_angle(np.arctan2(-d[:, 1], d[:, 0])), self.width * scale, self.length * scale)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (−π/2, π/2] (period π)."""
    a = np.asarray(a, dtype=np.float64)
    return np.pi / 2 - np.mod(np.pi / 2 - a, np.pi)


def fill_depth(depth: np.ndarray) -> np.ndarray:
    """Depth (H, W) with holes (0 / non-finite) filled by the nearest valid pixel. Raises if all are holes."""
    from scipy import ndimage

    bad = ~np.isfinite(depth) | (depth <= 0)
    if not bad.any():
        return depth.astype(np.float32)
    if bad.all():
        raise ValueError("the depth image has no valid pixel")
    idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
    return depth[tuple(idx)].astype(np.float32)


def crop_affine(shape: tuple[int, int], crop_size: int, out_size: int, *, shift: tuple[float, float] = (0.0, 0.0),
                angle: float = 0.0, zoom: float = 1.0) -> np.ndarray:
    """Affine (src → network input) of a square crop (``crop_size`` px, 0 = the shorter side) around the
    image centre moved by ``shift`` px, turned by ``angle`` and zoomed by ``zoom``."""
    H, W = shape
    side = crop_size if crop_size > 0 else min(H, W)
    centre = np.array([(W - 1) / 2.0 + shift[0], (H - 1) / 2.0 + shift[1]])
    return similarity_affine(centre, angle, zoom * out_size / side, out_size)


def image_input(depth: np.ndarray | None, rgb: np.ndarray | None, mode: str, A: np.ndarray,
                out_size: int) -> np.ndarray:
    """Network input (C, S, S) float32: depth (filled, warped, mean-subtracted, clipped to [−1, 1]) and/or
    RGB (/255, per-channel mean subtracted); C = 1 (depth), 3 (rgb), 4 (rgbd: depth then RGB)."""
    chans = []
    if mode in ("depth", "rgbd"):
        if depth is None:
            raise ValueError(f"input mode {mode!r} needs a depth image")
        d = fill_depth(np.asarray(depth))
        dw = warp_image(d, A, out_size, order=1, cval=float(np.median(d)))
        chans.append(np.clip(dw - dw.mean(), -1.0, 1.0)[None])
    if mode in ("rgb", "rgbd"):
        if rgb is None:
            raise ValueError(f"input mode {mode!r} needs RGB images; render the dataset with camera.rgb: true "
                             "or use the depth input (--set input=depth)")
        im = warp_image(np.asarray(rgb, dtype=np.float32) / 255.0, A, out_size, order=1, cval=0.0)
        chans.append((im - im.reshape(-1, 3).mean(0)).transpose(2, 0, 1))
    if not chans:
        raise ValueError(f"unknown image input mode {mode!r}; known: depth, rgb, rgbd")
    return np.concatenate(chans, axis=0).astype(np.float32)


def grasps_to_rects(grasps: GraspTable, K: np.ndarray, T_world_cam: np.ndarray, max_approach_angle: float,
                    jaw_size: float, *, only_success: bool = True) -> tuple[Rects, np.ndarray]:
    """Project near-top-down grasps into the image. Returns (rects, rows of ``grasps`` used).

    A grasp is used when (optionally) successful, its approach is within ``max_approach_angle`` rad of
    the camera +z axis and its centre lies in front of the camera.
    """
    if len(grasps) == 0:
        return Rects(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0)), np.zeros(0, np.int64)
    R = quat_to_matrix(grasps.quat_xyzw)
    cam_z = T_world_cam[:3, 2]
    cosang = R[:, :, 2] @ cam_z
    ok = cosang >= np.cos(max_approach_angle)
    if only_success:
        ok &= np.asarray(grasps.success, bool)
    T_cw = np.linalg.inv(T_world_cam)
    p = np.asarray(grasps.position, np.float64) @ T_cw[:3, :3].T + T_cw[:3, 3]
    ok &= p[:, 2] > 1e-6
    rows = np.flatnonzero(ok)
    p = p[rows]
    x = R[rows, :, 0] @ T_cw[:3, :3].T
    w = np.asarray(grasps.width, np.float64)[rows]

    def proj(q: np.ndarray) -> np.ndarray:
        return np.stack([K[0, 0] * q[:, 0] / q[:, 2] + K[0, 2], K[1, 1] * q[:, 1] / q[:, 2] + K[1, 2]], axis=1)

    c = proj(p)
    a, b = proj(p - 0.5 * w[:, None] * x), proj(p + 0.5 * w[:, None] * x)
    d = b - a
    angle = wrap_angle(np.arctan2(-d[:, 1], d[:, 0]))
    f = 0.5 * (K[0, 0] + K[1, 1])
    return Rects(c, angle, np.linalg.norm(d, axis=1), f * jaw_size / p[:, 2]), rows


def rect_maps(rects: Rects, size: int, *, gaussian: bool = False, width_scale: float = 1.0) -> dict[str, np.ndarray]:
    """GR-ConvNet target maps (S, S) float32: quality, cos 2θ, sin 2θ, width (px / width_scale, clipped to [0, 1]).

    ``gaussian=False``: quality 1 inside each rectangle's middle third (|along| ≤ width/6, |across| ≤
    length/2), as GR-ConvNet. ``gaussian=True``: the Trans-CNN 2-D Gaussian kernel oriented with the
    rectangle, σ_along = width/6, σ_across = length/2, peak 1 (the paper's density is rescaled so its
    maximum is 1). Where rectangles overlap, the one with the larger quality sets angle and width.
    The angle map is 0 (cos 2θ = 1, sin 2θ = 0) where no rectangle is.
    """
    q = np.zeros((size, size), np.float64)
    ang = np.zeros((size, size), np.float64)
    wid = np.zeros((size, size), np.float64)
    for i in range(len(rects)):
        cu, cv = rects.center[i]
        th, w, ln = rects.angle[i], max(rects.width[i], 1.0), max(rects.length[i], 1.0)
        r = 3.0 * max(w / 6.0, ln / 2.0) if gaussian else 0.5 * np.hypot(w / 3.0, ln) + 1.0
        u0, u1 = int(max(np.floor(cu - r), 0)), int(min(np.ceil(cu + r), size - 1))
        v0, v1 = int(max(np.floor(cv - r), 0)), int(min(np.ceil(cv + r), size - 1))
        if u0 > u1 or v0 > v1:
            continue
        vv, uu = np.mgrid[v0:v1 + 1, u0:u1 + 1].astype(np.float64)
        du, dv = uu - cu, vv - cv
        along = du * np.cos(th) - dv * np.sin(th)
        across = du * np.sin(th) + dv * np.cos(th)
        if gaussian:
            val = np.exp(-0.5 * ((along / (w / 6.0)) ** 2 + (across / (ln / 2.0)) ** 2))
            val[val < 1e-2] = 0.0
        else:
            val = ((np.abs(along) <= w / 6.0) & (np.abs(across) <= ln / 2.0)).astype(np.float64)
        sl = (slice(v0, v1 + 1), slice(u0, u1 + 1))
        better = val > q[sl]
        q[sl] = np.where(better, val, q[sl])
        ang[sl] = np.where(better, th, ang[sl])
        wid[sl] = np.where(better, w, wid[sl])
    return {"quality": q.astype(np.float32), "cos": np.cos(2 * ang).astype(np.float32),
            "sin": np.sin(2 * ang).astype(np.float32),
            "width": np.clip(wid / width_scale, 0.0, 1.0).astype(np.float32)}


def find_peaks(q: np.ndarray, min_distance: int, threshold: float, num_peaks: int) -> np.ndarray:
    """(N, 2) integer (v, u) local maxima of ``q`` ≥ ``threshold``, best first, pairwise farther than
    ``min_distance`` px (Chebyshev), like ``skimage.feature.peak_local_max``."""
    from scipy import ndimage

    size = 2 * min_distance + 1
    peaks = (q >= threshold) & (q == ndimage.maximum_filter(q, size=size, mode="constant", cval=-np.inf))
    vu = np.argwhere(peaks)
    if len(vu) == 0:
        return vu.reshape(0, 2)
    vu = vu[np.argsort(-q[tuple(vu.T)], kind="stable")]
    kept: list[np.ndarray] = []
    for p in vu:
        if all(np.max(np.abs(p - k)) > min_distance for k in kept):
            kept.append(p)
            if len(kept) >= num_peaks:
                break
    return np.array(kept).reshape(-1, 2)


def decode_maps(maps: dict[str, np.ndarray], *, q_sigma: float, angle_sigma: float, width_sigma: float,
                width_scale: float, min_distance: int, threshold: float, num_peaks: int) -> tuple[Rects, np.ndarray]:
    """Peaks of the (smoothed) quality map → rectangles in map pixels and their scores.

    Angle and width are read from quality-weighted Gaussian averages of cos 2θ, sin 2θ and width
    around each pixel (σ = ``angle_sigma`` / ``width_sigma``; 0 reads the raw pixel), so that pixels
    outside a grasp region (angle 0, width 0 by construction of the targets) do not bias the estimate.
    The rectangle length (jaw size) is width / 2, as GR-ConvNet draws it.
    """
    from scipy import ndimage

    q = np.asarray(maps["quality"], np.float64)
    qs = ndimage.gaussian_filter(q, q_sigma) if q_sigma > 0 else q
    wq = np.clip(q, 1e-6, None)

    def wavg(x: np.ndarray, sigma: float) -> np.ndarray:
        if sigma <= 0:
            return np.asarray(x, np.float64)
        return ndimage.gaussian_filter(wq * x, sigma) / ndimage.gaussian_filter(wq, sigma)

    cos, sin = wavg(maps["cos"], angle_sigma), wavg(maps["sin"], angle_sigma)
    width = wavg(maps["width"], width_sigma) * width_scale
    vu = find_peaks(qs, min_distance, threshold, num_peaks)
    if len(vu) == 0:
        e = np.zeros(0)
        return Rects(np.zeros((0, 2)), e, e, e), e
    idx = tuple(vu.T)
    angle = wrap_angle(0.5 * np.arctan2(sin[idx], cos[idx]))
    w = np.maximum(width[idx], 0.0)
    return Rects(vu[:, ::-1].astype(np.float64), angle, w, w / 2.0), qs[idx]


def rects_to_grasps(rects: Rects, scores: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
                    depth_offset: float) -> GraspPredictions:
    """Source-image rectangles → 6-DoF grasps (project frame, world), through the (hole-filled) depth."""
    if len(rects) == 0:
        return GraspPredictions.empty()
    d = fill_depth(np.asarray(depth))
    H, W = d.shape
    u = np.clip(np.rint(rects.center[:, 0]).astype(int), 0, W - 1)
    v = np.clip(np.rint(rects.center[:, 1]).astype(int), 0, H - 1)
    z = d[v, u].astype(np.float64) + depth_offset
    p_cam = np.stack([(rects.center[:, 0] - K[0, 2]) / K[0, 0] * z, (rects.center[:, 1] - K[1, 2]) / K[1, 1] * z, z], 1)
    c, s = np.cos(rects.angle), np.sin(rects.angle)
    closing = np.stack([c, -s, np.zeros_like(c)], axis=1)
    approach = np.tile([0.0, 0.0, 1.0], (len(c), 1))
    R = T_world_cam[:3, :3] @ frame_from_axes(approach, closing)
    pos = p_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    f_theta = np.hypot(K[0, 0] * c, K[1, 1] * s)
    order = np.argsort(-scores, kind="stable")
    return GraspPredictions(position=pos[order], quat_xyzw=matrix_to_quat(R[order]),
                            width=(rects.width * z / f_theta)[order], score=scores[order])


def rect_predictions(rects: Rects, scores: np.ndarray) -> RectanglePredictions:
    order = np.argsort(-scores, kind="stable")
    return RectanglePredictions(center=rects.center[order], angle=rects.angle[order], width=rects.width[order],
                                length=rects.length[order], score=scores[order])


# ============================================================================================ rectangle metric


def rect_corners(center: np.ndarray, angle: float, width: float, length: float) -> np.ndarray:
    """(4, 2) corners (u, v) counter-clockwise on screen: ±width/2 along (cos θ, −sin θ), ±length/2 across."""
    e1 = np.array([np.cos(angle), -np.sin(angle)]) * width / 2.0
    e2 = np.array([np.sin(angle), np.cos(angle)]) * length / 2.0
    c = np.asarray(center, np.float64)
    return np.array([c - e1 - e2, c + e1 - e2, c + e1 + e2, c - e1 + e2])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _clip(subject: np.ndarray, clipper: np.ndarray) -> np.ndarray:
    """Sutherland–Hodgman: convex ``subject`` ∩ convex ``clipper`` (both (N, 2), same orientation)."""
    sign = np.sign(_cross(clipper[1] - clipper[0], clipper[2] - clipper[1])) or 1.0
    out = list(subject)
    for i in range(len(clipper)):
        a, b = clipper[i], clipper[(i + 1) % len(clipper)]
        inp, out = out, []
        if not inp:
            break

        def inside(p: np.ndarray, a: np.ndarray = a, b: np.ndarray = b) -> bool:
            return sign * _cross(b - a, p - a) >= -1e-12

        for j in range(len(inp)):
            p, q = inp[j], inp[(j + 1) % len(inp)]
            pin, qin = inside(p), inside(q)
            if pin:
                out.append(p)
            if pin != qin:
                d = q - p
                t = _cross(b - a, a - p) / _cross(b - a, d)
                out.append(p + t * d)
    return np.array(out).reshape(-1, 2)


def rect_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Exact IoU of two rectangles given as (4, 2) corner arrays (convex polygons).

    GR-ConvNet rasterises both polygons on a pixel canvas (``skimage.draw.polygon``); the exact value
    differs from that by the pixelisation only.
    """
    inter = _area(_clip(np.asarray(a, np.float64), np.asarray(b, np.float64)))
    union = _area(np.asarray(a)) + _area(np.asarray(b)) - inter
    return inter / union if union > 0 else 0.0


def rectangle_success(pred: Rects, gt: Rects, *, top_n: int = 1, iou_threshold: float = 0.25,
                      max_angle: float = np.pi / 6) -> bool:
    """The Cornell/Jacquard rectangle metric: any of the first ``top_n`` predictions has, against any
    ground-truth rectangle, |Δθ| ≤ ``max_angle`` (wrapped to (−π/2, π/2]) and IoU > ``iou_threshold``."""
    for i in range(min(top_n, len(pred))):
        pc = rect_corners(pred.center[i], pred.angle[i], pred.width[i], pred.length[i])
        for j in range(len(gt)):
            if abs(wrap_angle(pred.angle[i] - gt.angle[j])) > max_angle:
                continue
            if rect_iou(pc, rect_corners(gt.center[j], gt.angle[j], gt.width[j], gt.length[j])) > iou_threshold:
                return True
    return False
