"""Tiny ObjectAssets from trimesh primitives for the scene / render / fusion tests.

Built here rather than through ``factory.assets`` so these tests do not depend on the asset
pipeline (CoACD, caches): one convex hull per primitive, mass and inertia from the density.
"""

from __future__ import annotations

import hashlib

import numpy as np
import trimesh

from factory.payloads import ObjectAsset


def asset_from_mesh(mesh: trimesh.Trimesh, name: str, density: float = 500.0, friction: float = 0.8) -> ObjectAsset:
    mesh = mesh.copy()
    mesh.density = density
    mesh.apply_translation(-mesh.center_mass)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int32)
    hull = mesh.convex_hull
    return ObjectAsset(
        asset_id=f"test/{name}",
        source="test",
        mesh_hash=hashlib.sha256(v.tobytes() + f.tobytes()).hexdigest(),
        vertices=v,
        faces=f,
        hulls=((np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int32)),),
        scale=1.0,
        density=density,
        mass=float(mesh.mass),
        inertia=np.asarray(mesh.moment_inertia, dtype=np.float64),
        friction=friction,
    )


def box(extents=(0.05, 0.05, 0.05), name="box", **kw) -> ObjectAsset:
    return asset_from_mesh(trimesh.creation.box(extents=extents), name, **kw)


def cylinder(radius=0.02, height=0.06, name="cylinder", **kw) -> ObjectAsset:
    return asset_from_mesh(trimesh.creation.cylinder(radius=radius, height=height, sections=24), name, **kw)


def sphere(radius=0.025, name="sphere", **kw) -> ObjectAsset:
    return asset_from_mesh(trimesh.creation.icosphere(subdivisions=2, radius=radius), name, **kw)


def random_convex(rng: np.random.Generator, size=0.05, n=20, name="convex", **kw) -> ObjectAsset:
    pts = rng.normal(size=(n, 3)) * np.array([1.0, 0.8, 0.6])
    pts *= 0.5 * size / np.abs(pts).max()
    return asset_from_mesh(trimesh.convex.convex_hull(pts), name, **kw)


def mixed_set(rng: np.random.Generator, count: int) -> list[ObjectAsset]:
    """A VGN-like mix of blocks, cylinders and irregular convex shapes (4-7 cm)."""
    out = []
    for i in range(count):
        kind = i % 3
        s = rng.uniform(0.04, 0.07)
        if kind == 0:
            out.append(box(tuple(rng.uniform(0.5, 1.0, 3) * s), name=f"box{i}"))
        elif kind == 1:
            out.append(cylinder(radius=0.3 * s, height=s, name=f"cyl{i}"))
        else:
            out.append(random_convex(rng, size=s, name=f"convex{i}"))
    return out
