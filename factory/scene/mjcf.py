"""Programmatic MuJoCo models of a tabletop scene (``mujoco.MjSpec``), shared by scene building,
the MuJoCo depth renderer and the labelers' physics trials.

World frame: metres, +z up, table top at z = 0. The table is a plane geom (infinite for
collision, rendered as a ``table_size`` rectangle centred on ``table_center``).

Naming (so that other parts can find things by name):

* object k: body ``obj{k}`` with a free joint ``obj{k}_joint`` (or no joint when ``free=False``);
  collision geoms ``obj{k}_hull{j}`` (one mesh geom per convex hull, MuJoCo collides a mesh geom as
  its convex hull); with ``visual=True`` one extra non-colliding geom ``obj{k}_visual`` showing
  the full (possibly concave) mesh, in geom group 2 (hull geoms are in group 3).
* table: geom ``table`` in group 0.

The body frame of object k *is* the asset's object frame (origin at the centre of mass), so
``data.xpos / data.xquat`` of the body give ``T_world_obj`` directly. Mass and inertia come from
the asset (not recomputed by MuJoCo).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat_wxyz
from graspfactory.factory.core.payloads import ObjectAsset, SceneState

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "HULL_GROUP",
    "VISUAL_GROUP",
    "SceneModel",
    "scene_mjspec",
    "compile_scene",
    "scene_model_from_state",
    "body_poses",
]

HULL_GROUP = 3
VISUAL_GROUP = 2
TABLE_NAME = "table"
#: torsional (m) friction of object geoms (object contacts have condim 4: sliding + torsional).
TORSIONAL_FRICTION = 0.005
#: rolling friction (m) of the table. The table geom has condim 6 and MuJoCo combines two geoms with
#: the larger condim and the element-wise larger friction, so object-table contacts resist rolling
#: (spheres, capsules and cylinders on their side stop after a few cm instead of rolling out of the
#: workspace) while object-object and hand-object contacts stay condim 4.
TABLE_ROLLING_FRICTION = 0.003


def _mujoco():
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover
        raise ImportError("the scene builder needs MuJoCo: pip install mujoco") from e
    return mujoco


def _inertia_fields(inertia: np.ndarray) -> list[float]:
    """MuJoCo ``fullinertia`` (ixx, iyy, izz, ixy, ixz, iyz), with a floor so it stays positive definite."""
    sym = 0.5 * (np.asarray(inertia, dtype=np.float64) + np.asarray(inertia, dtype=np.float64).T)
    w, V = np.linalg.eigh(sym)
    floor = max(1e-12, 1e-6 * float(w.max()))
    w = np.maximum(w, floor)
    full = (V * w) @ V.T
    return [full[0, 0], full[1, 1], full[2, 2], full[0, 1], full[0, 2], full[1, 2]]


def scene_mjspec(
    assets: Sequence[ObjectAsset] | SceneState,
    T_world_obj: np.ndarray | None = None,
    *,
    table_size: Sequence[float] | None = None,
    table_center: Sequence[float] | None = None,
    table_friction: float | None = None,
    free: bool = True,
    collision: bool = True,
    visual: bool = False,
    timestep: float = 0.002,
    offscreen: tuple[int, int] = (640, 480),
    znear: float = 0.01,
    zfar: float = 5.0,
    extra: Callable[[mujoco.MjSpec], None] | None = None,
) -> mujoco.MjSpec:
    """Build (not compile) a ``mujoco.MjSpec`` of a table plus objects.

    assets : the objects (scene order = object index k), or a :class:`SceneState` (then its assets,
        poses, table size and workspace centre are used unless given explicitly).
    T_world_obj : (K, 4, 4) initial poses (identity at the table centre when None).
    table_size / table_center : m, the table's (x, y) extent and centre (default (0.6, 0.6) at (0.15, 0.15)).
    table_friction : sliding friction of the table; ``None`` = 0, so MuJoCo's max-combination makes
        each object's own friction govern its contact with the table (see ``TABLE_ROLLING_FRICTION``).
    free : objects get free joints (physics) or are welded to the world (rendering).
    collision / visual : add the convex-hull collision geoms / a full-mesh visual geom per object.
    offscreen : (width, height) of the offscreen framebuffer for rendering.
    znear, zfar : clip planes in metres (the model's ``stat.extent`` is pinned to 1 so these are absolute).
    extra : callback ``extra(spec)`` adding further bodies (e.g. a gripper) before compiling.
    """
    mujoco = _mujoco()
    assets, T_world_obj, table_size, table_center = _scene_inputs(assets, T_world_obj, table_size, table_center)
    if not (collision or visual):
        raise ValueError("scene_mjspec: at least one of collision / visual must be set")
    spec = _empty_spec(mujoco, table_center, timestep, offscreen, znear, zfar)
    _add_table(spec, mujoco, table_size, table_center, table_friction)
    for k, a in enumerate(assets):
        _add_object(spec, mujoco, k, a, T_world_obj[k], free=free, collision=collision, visual=visual)
    if extra is not None:
        extra(spec)
    return spec


def _scene_inputs(assets: Sequence[ObjectAsset] | SceneState, T_world_obj: np.ndarray | None,
                  table_size: Sequence[float] | None, table_center: Sequence[float] | None
                  ) -> tuple[Sequence[ObjectAsset], np.ndarray, Sequence[float], Sequence[float]]:
    """The arguments of :func:`scene_mjspec` with a :class:`SceneState` unpacked and the defaults filled in:
    (assets, T_world_obj (K, 4, 4) float64 m world, table size (x, y) m, table centre (x, y) m)."""
    if isinstance(assets, SceneState):
        state = assets
        assets = state.assets
        if T_world_obj is None:
            T_world_obj = state.T_world_obj
        centre = 0.5 * (np.asarray(state.workspace_min) + np.asarray(state.workspace_max))
        table_size = tuple(float(x) for x in state.table_size) if table_size is None else table_size
        table_center = (float(centre[0]), float(centre[1])) if table_center is None else table_center
    table_size = (0.6, 0.6) if table_size is None else table_size
    table_center = (0.15, 0.15) if table_center is None else table_center
    K = len(assets)
    if T_world_obj is None:
        T_world_obj = np.tile(np.eye(4), (K, 1, 1))
        T_world_obj[:, :2, 3] = np.asarray(table_center)[:2]
    T_world_obj = np.asarray(T_world_obj, dtype=np.float64).reshape(K, 4, 4)
    return assets, T_world_obj, table_size, table_center


def _empty_spec(mujoco: ModuleType, table_center: Sequence[float], timestep: float, offscreen: tuple[int, int],
                znear: float, zfar: float) -> mujoco.MjSpec:
    """A spec with the compiler, solver and visual settings of every scene, and no bodies yet."""
    spec = mujoco.MjSpec()
    spec.modelname = "graspfactory_scene"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True
    spec.option.timestep = float(timestep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.stat.extent = 1.0
    spec.stat.center = [float(table_center[0]), float(table_center[1]), 0.0]
    spec.visual.map.znear = float(znear)
    spec.visual.map.zfar = float(zfar)
    spec.visual.global_.offwidth = int(offscreen[0])
    spec.visual.global_.offheight = int(offscreen[1])
    # cheap GL context: no multisampling (it would blend depths at edges), tiny shadow map
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 64
    spec.visual.quality.numslices = 8
    spec.visual.quality.numstacks = 8
    return spec


def _add_table(spec: mujoco.MjSpec, mujoco: ModuleType, table_size: Sequence[float], table_center: Sequence[float],
               table_friction: float | None) -> None:
    """The table (a plane, top z = 0, ``table_size`` m centred on ``table_center``) and a light above it."""
    tf = 0.0 if table_friction is None else float(table_friction)
    spec.worldbody.add_geom(
        name=TABLE_NAME,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.5 * float(table_size[0]), 0.5 * float(table_size[1]), 0.01],
        pos=[float(table_center[0]), float(table_center[1]), 0.0],
        friction=[tf, 0.0, TABLE_ROLLING_FRICTION],
        condim=6,
        rgba=[0.6, 0.6, 0.6, 1.0],
        group=0,
    )
    spec.worldbody.add_light(pos=[float(table_center[0]), float(table_center[1]), 2.0], dir=[0, 0, -1])


def _add_object(spec: mujoco.MjSpec, mujoco: ModuleType, k: int, a: ObjectAsset, T: np.ndarray, *, free: bool,
                collision: bool, visual: bool) -> None:
    """Object ``k``: body ``obj<k>`` at ``T`` (4, 4) m world, its mass and inertia, a free joint (``free``), its
    convex hulls as collision geoms (``collision``) and its mesh as a visual geom (``visual``)."""
    body = spec.worldbody.add_body(
        name=f"obj{k}", pos=T[:3, 3].tolist(), quat=matrix_to_quat_wxyz(T[:3, :3]).tolist()
    )
    body.explicitinertial = True
    body.mass = float(max(a.mass, 1e-6))
    body.ipos = [0.0, 0.0, 0.0]
    body.fullinertia = _inertia_fields(a.inertia)
    if free:
        body.add_freejoint(name=f"obj{k}_joint")
    rgba = [0.3 + 0.6 * ((k * 37) % 10) / 10, 0.3 + 0.6 * ((k * 61) % 10) / 10, 0.8, 1.0]
    if collision:
        for j, (hv, hf) in enumerate(a.hulls):
            mname = f"obj{k}_hull{j}"
            spec.add_mesh(
                name=mname,
                uservert=np.asarray(hv, dtype=np.float64).ravel().tolist(),
                userface=np.asarray(hf, dtype=np.int32).ravel().tolist(),
            )
            body.add_geom(
                name=mname,
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=mname,
                friction=[float(a.friction), TORSIONAL_FRICTION, 0.0],
                condim=4,
                group=HULL_GROUP,
                rgba=rgba,
                contype=1,
                conaffinity=1,
            )
    if visual:
        mname = f"obj{k}_visual"
        spec.add_mesh(
            name=mname,
            uservert=np.asarray(a.vertices, dtype=np.float64).ravel().tolist(),
            userface=np.asarray(a.faces, dtype=np.int32).ravel().tolist(),
        )
        body.add_geom(
            name=mname,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mname,
            group=VISUAL_GROUP,
            rgba=rgba,
            contype=0,
            conaffinity=0,
        )


@dataclass(eq=False)
class SceneModel:
    """A compiled scene: the spec, model and data, and index maps.

    body_ids : (K,) int, body id of object k.  qpos_adr / qvel_adr : (K,) int, free-joint addresses
    (-1 when the objects are not free).  geom_object : (ngeom,) int16, object index k of each geom,
    -1 for the table, -3 for anything else (walls, extra bodies).
    """

    spec: object
    model: object
    data: object
    body_ids: np.ndarray
    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    geom_object: np.ndarray

    @property
    def num_objects(self) -> int:
        return len(self.body_ids)


def compile_scene(spec, num_objects: int) -> SceneModel:
    """Compile a spec from :func:`scene_mjspec` (with ``num_objects`` objects) and build the index maps."""
    mujoco = _mujoco()
    model = spec.compile()
    data = mujoco.MjData(model)
    body_ids = np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj{k}") for k in range(num_objects)], dtype=np.int64
    )
    qpos_adr = np.full(num_objects, -1, dtype=np.int64)
    qvel_adr = np.full(num_objects, -1, dtype=np.int64)
    for k, b in enumerate(body_ids):
        if model.body_jntnum[b] > 0:
            j = model.body_jntadr[b]
            qpos_adr[k] = model.jnt_qposadr[j]
            qvel_adr[k] = model.jnt_dofadr[j]
    geom_object = np.full(model.ngeom, -3, dtype=np.int16)
    lut = {int(b): k for k, b in enumerate(body_ids)}
    for g in range(model.ngeom):
        k = lut.get(int(model.geom_bodyid[g]))
        if k is not None:
            geom_object[g] = k
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, TABLE_NAME)
    if tid >= 0:
        geom_object[tid] = -1
    mujoco.mj_forward(model, data)
    return SceneModel(spec, model, data, body_ids, qpos_adr, qvel_adr, geom_object)


def scene_model_from_state(state: SceneState, **kwargs) -> SceneModel:
    """Compile the model of a settled scene (objects at ``state.T_world_obj``). Keyword arguments go
    to :func:`scene_mjspec` (e.g. ``free=False, collision=False, visual=True`` for rendering,
    ``extra=add_gripper`` for grasp trials)."""
    spec = scene_mjspec(state, **kwargs)
    return compile_scene(spec, len(state.assets))


def body_poses(sm: SceneModel) -> np.ndarray:
    """(K, 4, 4) float64 world poses of the objects from ``sm.data`` (after ``mj_forward`` / ``mj_step``)."""
    K = sm.num_objects
    T = np.tile(np.eye(4), (K, 1, 1))
    if K:
        T[:, :3, :3] = sm.data.xmat[sm.body_ids].reshape(K, 3, 3)
        T[:, :3, 3] = sm.data.xpos[sm.body_ids]
    return T
