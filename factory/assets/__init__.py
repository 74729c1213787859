"""Object assets: sources (primitives, pybullet_data, mesh_dir), preparation, cached convex decomposition.

The spec section ``objects`` is :mod:`factory.assets.spec`.

>>> from factory.assets import build_library
>>> lib = build_library(spec.objects, base_dir=spec_dir, cache_dir=cache)       # doctest: +SKIP
>>> objs = lib.sample(rng, 5, spec.objects.size, spec.objects.density, spec.objects.friction)  # doctest: +SKIP
"""

from graspfactory.factory.assets.checks import clean_parts, simulation_problem, sliver_reason
from graspfactory.factory.assets.decompose import (
    DECOMPOSITIONS,
    HullCache,
    convex_hull,
    decompose,
    default_cache_dir,
    run_coacd,
)
from graspfactory.factory.assets.library import (
    ObjectLibrary,
    build_library,
    checked_parts,
    complete_hulls,
    scale_asset,
    split_of,
)
from graspfactory.factory.assets.mesh import (
    MeshRejected,
    PreparedMesh,
    load_mesh_file,
    mass_properties,
    mesh_hash,
    prepare_mesh,
)
from graspfactory.factory.assets.sources import RawAsset, primitive_mesh, pybullet_data_path
from graspfactory.factory.assets.spec import (
    SOURCES,
    DecompositionSpec,
    MeshDirSource,
    ObjectSource,
    ObjectsSpec,
    PrimitivesSource,
    PybulletSource,
)

__all__ = [
    "build_library", "ObjectLibrary", "scale_asset", "split_of", "HullCache", "decompose", "convex_hull",
    "run_coacd", "default_cache_dir", "MeshRejected", "PreparedMesh", "load_mesh_file", "prepare_mesh",
    "mass_properties", "mesh_hash", "SOURCES", "RawAsset", "primitive_mesh", "pybullet_data_path", "DECOMPOSITIONS",
    "ObjectSource", "ObjectsSpec", "PrimitivesSource", "PybulletSource", "MeshDirSource", "DecompositionSpec",
    "complete_hulls", "checked_parts", "clean_parts", "simulation_problem", "sliver_reason",
]
