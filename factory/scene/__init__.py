"""Scene building: settled pile / packed / single-object scenes in MuJoCo.

>>> state = build_scene(spec, assets, rng)      # doctest: +SKIP

``build_scene`` is a pure, seeded stage: the same spec, assets and generator state give the same
:class:`~factory.payloads.SceneState`. Loops are bounded; a bound that is hit raises
:class:`SceneBuildError` naming the spec key to change. Objects removed while building (left the
workspace, interpenetrating, could not be placed) are listed in ``SceneState.removed``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from factory.payloads import ObjectAsset, SceneState
from factory.scene.common import SettleParams, Workspace
from factory.scene.mjcf import SceneModel, body_poses, compile_scene, scene_mjspec, scene_model_from_state
from factory.scene.settle import SceneBuildError, SettleResult

__all__ = [
    "build_scene",
    "workspace_from_spec",
    "settle_params_from_spec",
    "SceneBuildError",
    "SceneModel",
    "SettleParams",
    "Workspace",
    "scene_mjspec",
    "compile_scene",
    "scene_model_from_state",
    "body_poses",
    "SettleResult",
]

# note: the module ``factory.scene.settle`` holds the settling loop (``factory.scene.settle.settle``);
# the package does not re-export the function, so the submodule name stays importable.


def workspace_from_spec(ws_spec) -> Workspace:
    """:class:`Workspace` from a ``factory.spec.WorkspaceSpec``."""
    return Workspace(
        lo=np.asarray(ws_spec.workspace_min, dtype=np.float64),
        hi=np.asarray(ws_spec.workspace_max, dtype=np.float64),
        table_size=np.asarray(ws_spec.table_size, dtype=np.float64),
    )


def settle_params_from_spec(s) -> SettleParams:
    """:class:`SettleParams` from a ``factory.spec.SettleSpec``."""
    return SettleParams(
        lin_tol=float(s.lin_tol),
        ang_tol=float(s.ang_tol),
        max_steps=int(s.max_steps),
        min_steps=int(getattr(s, "min_steps", 100)),
        timestep=float(s.timestep),
        penetration_tol=float(s.penetration_tol),
        key="layout.settle",
    )


def build_scene(spec, assets: Sequence[ObjectAsset], rng: np.random.Generator) -> SceneState:
    """Build and settle the scene of ``spec.layout`` from ``assets`` (scaled instances, scene order).

    spec : ``factory.spec.SceneSpec``. rng : the scene's generator (stream "scene").
    Returns the settled :class:`SceneState` (object index k = position in ``state.assets``).
    """
    from factory.scene.packed import packed_scene
    from factory.scene.pile import pile_scene
    from factory.scene.single import single_scene

    layout = spec.layout
    ws = workspace_from_spec(spec.workspace)
    params = settle_params_from_spec(layout.settle)
    assets = tuple(assets)
    if len(assets) == 0:
        raise SceneBuildError("no objects for the scene: objects.count drew 0 (use a count >= 1)")
    t = layout.type
    if t == "pile":
        return pile_scene(
            assets, rng, ws,
            drop_area=tuple(layout.drop_area),
            drop_height=float(layout.drop_height),
            box_size=None if layout.box_size is None else tuple(layout.box_size),
            max_attempts=int(layout.max_attempts),
            settle_params=params,
        )
    if t == "packed":
        return packed_scene(
            assets, rng, ws,
            margin=float(layout.margin),
            clearance=float(layout.drop_gap),
            max_attempts=int(layout.max_attempts),
            settle_params=params,
        )
    if t == "single":
        return single_scene(
            assets, rng, ws,
            position=tuple(layout.position),
            stable_pose=bool(layout.stable_pose),
            random_yaw=bool(layout.random_yaw),
            settle_params=params,
        )
    raise SceneBuildError(f"unknown layout.type {t!r}; known: pile, packed, single")
