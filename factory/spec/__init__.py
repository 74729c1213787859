"""Scene specs: YAML → frozen, validated :class:`SceneSpec` (see ``docs/SPECS.md``).

>>> from factory.spec import load_spec
>>> spec = load_spec("scene_specs/quickstart.yaml", ["scenes=2"])   # doctest: +SKIP
>>> spec.content_hash()                                              # doctest: +SKIP
"""

from factory.spec import distributions
from factory.spec.distributions import Choice, Constant, Distribution, Normal, Poisson, Uniform, parse_dist
from factory.spec.errors import Ctx, SpecError
from factory.spec.loader import apply_overrides, load_spec, load_yaml_with_lines
from factory.spec.schema import (
    ArcPlacement,
    CameraSpec,
    CapPlacement,
    CloudSpec,
    DecompositionSpec,
    LookAtPlacement,
    MeshDirSource,
    NoiseSpec,
    ObjectsSpec,
    PackedLayout,
    PileLayout,
    PrimitivesSource,
    PybulletSource,
    SceneSpec,
    SettleSpec,
    SingleLayout,
    TSDFSpec,
    WorkspaceSpec,
)

__all__ = [
    "load_spec", "SceneSpec", "SpecError", "Ctx", "distributions", "apply_overrides", "load_yaml_with_lines",
    "Distribution", "Constant", "Uniform", "Choice", "Poisson", "Normal", "parse_dist",
    "WorkspaceSpec", "ObjectsSpec", "PrimitivesSource", "PybulletSource", "MeshDirSource", "DecompositionSpec",
    "SettleSpec", "PileLayout", "PackedLayout", "SingleLayout", "CapPlacement", "ArcPlacement", "LookAtPlacement",
    "NoiseSpec", "CameraSpec", "TSDFSpec", "CloudSpec",
]
