"""Scene building: settled pile / packed / single-object scenes in MuJoCo.

>>> state = build_scene(spec, assets, rng)      # doctest: +SKIP

``build_scene`` is a pure, seeded stage: the same spec, assets and generator state give the same
:class:`~factory.core.payloads.SceneState`. Loops are bounded; a bound that is hit raises
:class:`SceneBuildError` naming the spec key to change. Objects removed while building (left the
workspace, interpenetrating, could not be placed) are listed in ``SceneState.removed``.

Guards: an object that cannot be simulated (no collision parts, a degenerate part, a non-physical inertia:
:func:`factory.assets.checks.simulation_problem`) is refused before the drop (:class:`UnsimulatableObject`); a
simulation that outruns the physical speed bound is re-drawn from a deterministic sub-stream
(:mod:`factory.scene.redraw`), each re-draw noted in ``SceneState.removed``.

The spec sections of this package (``workspace``, ``layout``, ``layout.settle``) are in
:mod:`factory.scene.spec`; layouts are the registry :data:`LAYOUTS`, filled by the layout modules
imported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from graspfactory.factory.assets.checks import simulation_problem
from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene import packed as _packed  # noqa: F401 - registers the "packed" layout
from graspfactory.factory.scene import pile as _pile  # noqa: F401 - registers the "pile" layout
from graspfactory.factory.scene import single as _single  # noqa: F401 - registers the "single" layout
from graspfactory.factory.scene.mjcf import SceneModel, body_poses, compile_scene, scene_mjspec, scene_model_from_state
from graspfactory.factory.scene.redraw import REDRAW_PREFIX, build_with_redraws, count_redraws, redraw_rng
from graspfactory.factory.scene.settle import SceneBuildError, SettleResult, SimulationBlowUp, UnsimulatableObject
from graspfactory.factory.scene.spec import (
    DEFAULT_SETTLE,
    LAYOUTS,
    Layout,
    LayoutSpec,
    PackedLayout,
    PileLayout,
    SettleSpec,
    SingleLayout,
    WorkspaceSpec,
    parse_layout,
)
from graspfactory.factory.scene.workspace import Workspace

__all__ = [
    "build_scene",
    "workspace_from_spec",
    "SceneBuildError",
    "SimulationBlowUp",
    "UnsimulatableObject",
    "REDRAW_PREFIX",
    "count_redraws",
    "redraw_rng",
    "SceneModel",
    "Workspace",
    "scene_mjspec",
    "compile_scene",
    "scene_model_from_state",
    "body_poses",
    "SettleResult",
    "LAYOUTS",
    "Layout",
    "LayoutSpec",
    "PileLayout",
    "PackedLayout",
    "SingleLayout",
    "SettleSpec",
    "DEFAULT_SETTLE",
    "WorkspaceSpec",
    "parse_layout",
]

# note: the module ``factory.scene.settle`` holds the settling loop (``factory.scene.settle.settle``);
# the package does not re-export the function, so the submodule name stays importable.


def workspace_from_spec(ws_spec: WorkspaceSpec) -> Workspace:
    """:class:`Workspace` (lo, hi (3,) float64 m world; table_size (2,) m) from a :class:`WorkspaceSpec`."""
    return Workspace(
        lo=np.asarray(ws_spec.workspace_min, dtype=np.float64),
        hi=np.asarray(ws_spec.workspace_max, dtype=np.float64),
        table_size=np.asarray(ws_spec.table_size, dtype=np.float64),
    )


def build_scene(spec: Any, assets: Sequence[ObjectAsset], rng: np.random.Generator) -> SceneState:
    """Build and settle the scene of ``spec.layout`` from ``assets`` (scaled instances, scene order).

    spec : the root scene spec (anything with ``.layout`` and ``.workspace`` sections).
    rng : the scene's generator (stream "scene").
    Returns the settled :class:`SceneState` (object index k = position in ``state.assets``).
    Raises :class:`UnsimulatableObject` (before any simulation) for an object that cannot be simulated, and
    :class:`SceneBuildError` when every draw of ``layout.settle.redraws`` + 1 blew up.
    """
    layout = spec.layout
    assets = tuple(assets)
    if len(assets) == 0:
        raise SceneBuildError("no objects for the scene: objects.count drew 0 (use a count >= 1)")
    problems = [(k, a.asset_id, why) for k, a in enumerate(assets) if (why := simulation_problem(a))]
    if problems:
        raise UnsimulatableObject(problems)
    entry = LAYOUTS.get(layout.type)
    ws = workspace_from_spec(spec.workspace)
    settle_spec = getattr(layout, "settle", None)
    return build_with_redraws(lambda objs, r: entry.build(layout, objs, r, ws), assets, rng,
                              int(getattr(settle_spec, "redraws", 2)), key=f"{getattr(settle_spec, 'key', 'layout.settle')}")
