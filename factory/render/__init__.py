"""Depth rendering of settled scenes: camera placement, depth (z, m), masks, optional RGB, noise.

>>> views = render_views(spec, state, rng)      # doctest: +SKIP

Back ends (``camera.renderer``): ``mujoco`` (offscreen OpenGL, EGL with an OSMesa fallback; fast)
and ``open3d`` (CPU ray casting; no GL needed). Both give z-depth in metres with 0 = no return
(nothing hit, or outside [znear, zfar]), and masks holding the object index k, -1 for the table,
-2 for nothing. Masks are ground truth: the noise model changes depth only.

Random draws, in order: the view count, the camera poses, then the noise of each view.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from factory.camera import views_from_spec
from factory.payloads import DepthViews, SceneState
from factory.registry import Registry
from factory.render.noise import apply_noise

__all__ = ["RENDERERS", "render_views", "render_depth"]

RenderFn = Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray | None]]

#: name -> function(state, T_world_cam (V,4,4), K, width, height, znear, zfar, *, rgb, masks)
RENDERERS: Registry[RenderFn] = Registry("renderer")


@RENDERERS.register("mujoco")
def _mujoco(*args, **kwargs):
    from factory.render.mujoco_backend import render_mujoco

    return render_mujoco(*args, **kwargs)


@RENDERERS.register("open3d")
def _open3d(*args, **kwargs):
    from factory.render.open3d_backend import render_open3d

    return render_open3d(*args, **kwargs)


def render_depth(state: SceneState, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int, *,
                 znear: float = 0.1, zfar: float = 2.0, renderer: str = "mujoco", rgb: bool = False,
                 masks: bool = True):
    """Noise-free depth (V, H, W) float32, masks (V, H, W) int16, rgb (V, H, W, 3) uint8 or None."""
    T = np.asarray(T_world_cam, dtype=np.float64).reshape(-1, 4, 4)
    return RENDERERS.get(renderer)(state, T, np.asarray(K, dtype=np.float64), int(width), int(height),
                                   float(znear), float(zfar), rgb=rgb, masks=masks)


def render_views(spec, state: SceneState, rng: np.random.Generator) -> DepthViews:
    """Place the cameras of ``spec.camera``, render every view and apply the noise model.

    spec : ``factory.spec.SceneSpec``. rng : the scene's generator (stream "render").
    """
    cam = spec.camera
    T = views_from_spec(cam, rng)
    K = np.asarray(cam.K, dtype=np.float64)
    depth, mask, rgb = render_depth(state, T, K, cam.width, cam.height, znear=cam.znear, zfar=cam.zfar,
                                    renderer=cam.renderer, rgb=bool(cam.rgb), masks=bool(cam.masks))
    depth = apply_noise(depth, cam.noise, rng)
    return DepthViews(K=K, T_world_cam=T, depth=depth.astype(np.float32), mask=mask.astype(np.int16), rgb=rgb)
