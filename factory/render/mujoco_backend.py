"""MuJoCo offscreen depth / segmentation / RGB rendering (EGL, OSMesa fallback).

One GL context per process (created on first use and kept); one ``MjrContext`` per model, kept
until a different model is rendered (making one costs ~3 ms with the cheap visual settings of
:func:`factory.scene.mjcf.scene_mjspec`, the GL context itself 0.1-1 s).

Depth and the segmentation come from a *single* render pass with MuJoCo's segmentation colouring
(flat per-geom colours): the depth buffer is the same as in a normal pass, and the colour buffer
encodes the geom. RGB (lit, coloured) needs a second pass and is only made when asked for.

The camera is a model camera with explicit pixel intrinsics (``sensor_size`` / ``focal_pixel`` /
``principal_pixel``), so fx != fy and off-centre principal points are exact.
"""

from __future__ import annotations

import atexit
import os
import threading

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat_wxyz
from graspfactory.factory.core.payloads import SceneState
from graspfactory.factory.scene.mjcf import SceneModel, scene_model_from_state

__all__ = ["MujocoRenderer", "get_renderer", "render_model_for_state", "CAMERA_NAME"]

CAMERA_NAME = "gf_render_cam"
_FLIP = np.diag([1.0, -1.0, -1.0])  # OpenCV camera axes <-> MuJoCo camera axes (-z forward, +y up)
_LOCK = threading.Lock()
_GL: dict[str, object] = {}


def _import_mujoco():
    """Import mujoco with a headless GL back end: EGL unless MUJOCO_GL is set; OSMesa if EGL fails."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    return mujoco


def _gl_context(width: int, height: int):
    """The process-wide GL context (EGL, or OSMesa when EGL cannot start), created once.

    MuJoCo renders into its own offscreen framebuffer (sized by the model's ``offwidth`` /
    ``offheight``), so one context serves every image size."""
    ctx = _GL.get("ctx")
    if ctx is not None:
        return ctx
    _import_mujoco()
    errors = []
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    for name in ([backend] + [b for b in ("egl", "osmesa") if b != backend]):
        try:
            if name == "egl":
                from mujoco.egl import GLContext  # type: ignore
            elif name == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
                from mujoco.osmesa import GLContext  # type: ignore
            else:
                from mujoco.glfw import GLContext  # type: ignore
            ctx = GLContext(max(int(width), 640), max(int(height), 480))
            ctx.make_current()
            _GL.update(ctx=ctx, backend=name)
            # registered after the context: atexit runs last-in first-out, so this frees our contexts before the
            # hook MuJoCo's EGL module registers while creating one (eglTerminate); freed in the other order,
            # the context's __del__ fails at shutdown with EGL_NOT_INITIALIZED ("Exception ignored in ...")
            atexit.register(_release)
            return ctx
        except Exception as e:  # noqa: BLE001 - try the next back end
            errors.append(f"{name}: {type(e).__name__}: {e}")
    raise RuntimeError(
        "MuJoCo could not create an offscreen GL context (" + "; ".join(errors) + "). Install the EGL "
        "libraries (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or OSMesa (apt-get install "
        "libosmesa6), or use camera.renderer: open3d"
    )


def _add_camera(width: int, height: int, K: np.ndarray):
    def extra(spec):
        cam = spec.worldbody.add_camera(name=CAMERA_NAME, pos=[0.0, 0.0, 1.0])
        cam.sensor_size = [float(width), float(height)]  # "pixel" sensor: 1 length unit per pixel
        cam.resolution = [int(width), int(height)]
        cam.focal_pixel = [float(K[0, 0]), float(K[1, 1])]
        # MuJoCo's principal offset is measured from the image centre, in pixels, with the opposite
        # sign of OpenCV's in both axes (verified against ray casting in tests/factory/test_render.py);
        # OpenCV's cx, cy are pixel indices of the principal point (centre of pixel 0 at 0).
        cam.principal_pixel = [float((width - 1) / 2.0 - K[0, 2]), float((height - 1) / 2.0 - K[1, 2])]

    return extra


def render_model_for_state(state: SceneState, width: int, height: int, K: np.ndarray, znear: float,
                           zfar: float) -> SceneModel:
    """Static render model of a settled scene: full (concave) object meshes, the table, one camera."""
    return scene_model_from_state(
        state, free=False, collision=False, visual=True, offscreen=(width, height), znear=znear, zfar=zfar,
        extra=_add_camera(width, height, K),
    )


class MujocoRenderer:
    """Renders depth (z, m), masks and optionally RGB of a :class:`SceneModel` with a named camera.

    Reuse one instance per process (:func:`get_renderer`); :meth:`set_model` swaps the model and
    keeps the GL context.
    """

    def __init__(self, width: int, height: int) -> None:
        self.mujoco = _import_mujoco()
        self.width, self.height = int(width), int(height)
        self._gl = None
        self._sm: SceneModel | None = None
        self._ctx = None
        self._scene = None
        self._opt = None
        self._cam = None
        self._rect = None
        self._depth_buf = np.empty((self.height, self.width), dtype=np.float32)
        self._rgb_buf = np.empty((self.height, self.width, 3), dtype=np.uint8)

    # ---------------------------------------------------------------- model
    def set_model(self, sm: SceneModel) -> None:
        mj = self.mujoco
        if self._sm is sm:
            return
        m = sm.model
        if m.vis.global_.offwidth < self.width or m.vis.global_.offheight < self.height:
            raise ValueError(f"model offscreen buffer {m.vis.global_.offwidth}x{m.vis.global_.offheight} "
                             f"is smaller than {self.width}x{self.height}")
        self._gl = _gl_context(self.width, self.height)
        self._gl.make_current()
        if self._ctx is not None:
            self._ctx.free()
        self._ctx = mj.MjrContext(m, mj.mjtFontScale.mjFONTSCALE_50.value)
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mj.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mj.MjvScene(m, maxgeom=max(100, 2 * m.ngeom + 10))
        self._opt = mj.MjvOption()
        cam_id = mj.mj_name2id(m, mj.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        if cam_id < 0:
            raise ValueError(f"render model has no camera named {CAMERA_NAME!r}")
        self._cam = mj.MjvCamera()
        self._cam.type = mj.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam_id
        self._cam_id = cam_id
        self._rect = mj.MjrRect(0, 0, self.width, self.height)
        self._sm = sm
        # segmentation id -> object index lookup is rebuilt per render (scene geom order may vary)

    def close(self) -> None:
        if self._ctx is not None:
            if self._gl is not None:
                self._gl.make_current()
            self._ctx.free()
        self._ctx = None
        self._gl = None
        self._sm = None

    # ---------------------------------------------------------------- render
    def render(self, T_world_cam: np.ndarray, *, rgb: bool = False, masks: bool = True
               ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """One view: ``depth`` (H, W) float32 z-depth m (0 = no return), ``mask`` (H, W) int16 (object
        index k, -1 table, -2 nothing) or None, ``rgb`` (H, W, 3) uint8 or None."""
        mj = self.mujoco
        sm = self._sm
        if sm is None:
            raise RuntimeError("MujocoRenderer.render: call set_model first")
        m, d = sm.model, sm.data
        m.cam_pos[self._cam_id] = T_world_cam[:3, 3]
        m.cam_quat[self._cam_id] = matrix_to_quat_wxyz(T_world_cam[:3, :3] @ _FLIP)
        mj.mj_kinematics(m, d)
        mj.mj_camlight(m, d)
        self._gl.make_current()
        scn = self._scene
        mj.mjv_updateScene(m, d, self._opt, None, self._cam, mj.mjtCatBit.mjCAT_ALL.value, scn)
        flags = scn.flags
        flags[mj.mjtRndFlag.mjRND_SEGMENT] = True
        flags[mj.mjtRndFlag.mjRND_IDCOLOR] = True
        mj.mjr_render(self._rect, scn, self._ctx)
        mj.mjr_readPixels(self._rgb_buf if masks else None, self._depth_buf, self._rect, self._ctx)
        near = m.vis.map.znear * m.stat.extent
        far = m.vis.map.zfar * m.stat.extent
        raw = self._depth_buf[::-1]
        # same linearisation as mujoco.Renderer (ZEROFAR depth map); float32 is exact to ~1e-7 m here
        c = np.float32(-0.5 * (-(far + near) / (far - near)) - 0.5)
        dco = np.float32(-0.5 * (-(2.0 * far * near) / (far - near)))
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = dco / (raw + c)
        depth[~np.isfinite(depth) | (depth >= np.float32(far * (1.0 - 1e-5))) | (depth <= 0)] = 0.0
        mask = None
        if masks:
            rgbf = self._rgb_buf[::-1]
            ng = scn.ngeom
            if ng + 2 < 65536:  # ids fit the red and green channels
                segimg = (rgbf[..., 1].astype(np.uint16) << 8) | rgbf[..., 0]
            else:  # pragma: no cover - huge scenes
                segimg = rgbf[..., 0].astype(np.int64) | (rgbf[..., 1].astype(np.int64) << 8) | (rgbf[..., 2].astype(np.int64) << 16)
            lut = np.full(ng + 2, -2, dtype=np.int16)
            geom_type = int(mj.mjtObj.mjOBJ_GEOM)
            for i in range(ng):
                g = scn.geoms[i]
                if g.segid >= 0 and g.objtype == geom_type and g.objid >= 0:
                    k = int(sm.geom_object[g.objid])
                    lut[g.segid + 1] = k if k >= -1 else -2
            mask = lut[np.minimum(segimg, ng + 1)]
            mask[depth == 0] = -2
        image = None
        if rgb:
            flags[mj.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mj.mjtRndFlag.mjRND_IDCOLOR] = False
            mj.mjr_render(self._rect, scn, self._ctx)
            mj.mjr_readPixels(self._rgb_buf, None, self._rect, self._ctx)
            image = self._rgb_buf[::-1].copy()
        return depth, mask, image


_RENDERERS: dict[tuple[int, int], MujocoRenderer] = {}


def _release() -> None:
    """Free the renderers and the GL context before interpreter shutdown (registered by :func:`_gl_context`):
    a context left to its ``__del__`` fails once EGL was terminated or PyOpenGL torn down."""
    atexit.unregister(_release)
    for r in list(_RENDERERS.values()):
        try:
            r.close()
        except Exception:  # noqa: BLE001 - best effort at exit
            pass
    _RENDERERS.clear()
    _GL.pop("backend", None)
    ctx = _GL.pop("ctx", None)
    if ctx is not None:
        try:
            ctx.free()
        except Exception:  # noqa: BLE001 - best effort at exit
            pass


def get_renderer(width: int, height: int) -> MujocoRenderer:
    """The process-wide renderer for this image size (created on first use)."""
    with _LOCK:
        r = _RENDERERS.get((width, height))
        if r is None:
            r = MujocoRenderer(width, height)
            _RENDERERS[(width, height)] = r
        return r


def render_mujoco(state: SceneState, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int,
                  znear: float, zfar: float, *, rgb: bool = False, masks: bool = True):
    """Render all views of a scene. Returns depth (V, H, W) float32, mask (V, H, W) int16, rgb or None."""
    sm = render_model_for_state(state, width, height, K, znear, zfar)
    r = get_renderer(width, height)
    r.set_model(sm)
    return render_on(r, T_world_cam, rgb=rgb, masks=masks)


def render_on(r: MujocoRenderer, T_world_cam: np.ndarray, *, rgb: bool = False, masks: bool = True):
    """Render every view (``T_world_cam`` (V, 4, 4), OpenCV camera → world) with renderer ``r`` on its current
    model. Returns depth (V, H, W) float32 m, mask (V, H, W) int16 (object index, −1 table, −2 nothing), rgb
    (V, H, W, 3) uint8 or None."""
    V, height, width = len(T_world_cam), r.height, r.width
    depth = np.zeros((V, height, width), dtype=np.float32)
    mask = np.full((V, height, width), -2, dtype=np.int16)
    images = np.zeros((V, height, width, 3), dtype=np.uint8) if rgb else None
    for i in range(V):
        dpt, msk, img = r.render(T_world_cam[i], rgb=rgb, masks=masks)
        depth[i] = dpt
        if msk is not None:
            mask[i] = msk
        if images is not None:
            images[i] = img
    return depth, mask, images
