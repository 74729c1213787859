"""A thin-walled cup made in code, for the ACRONYM protocol and thin-wall collision tests (a uniquely named module,
since several test folders have a conftest)."""

from __future__ import annotations

import numpy as np


def cup_asset(radius: float = 0.04, height: float = 0.08, wall: float = 0.004, sections: int = 24, *,
              one_hull: bool = False, density: float = 150.0, friction: float = 1.0):
    """A thin-walled cup made in code (ACRONYM's mug, simplified): an open cylinder of outer ``radius``, ``wall``
    thick, ``height`` tall, on a bottom disk ``wall`` thick. Its convex parts are the wall's ``sections`` sectors and
    the bottom, exactly the mesh; ``one_hull`` gives it a single convex hull instead (an imported asset)."""
    import hashlib

    import trimesh

    from graspfactory.factory.core.payloads import ObjectAsset

    r_in = radius - wall
    shell = trimesh.creation.annulus(r_min=r_in, r_max=radius, height=height, sections=sections)
    shell.apply_translation([0, 0, height / 2])
    bottom = trimesh.creation.cylinder(radius=r_in, height=wall, sections=sections)
    bottom.apply_translation([0, 0, wall / 2])
    mesh = trimesh.util.concatenate([shell, bottom])
    mesh.density = density
    com = np.asarray(mesh.center_mass)
    mesh.apply_translation(-com)
    a = np.linspace(0, 2 * np.pi, sections + 1)
    parts = []
    for a0, a1 in zip(a[:-1], a[1:], strict=True):
        ring = [[r * np.cos(t), r * np.sin(t), z] for r in (r_in, radius) for t in (a0, a1) for z in (0.0, height)]
        parts.append(trimesh.convex.convex_hull(np.asarray(ring) - com))
    parts.append(trimesh.convex.convex_hull(np.asarray(bottom.vertices) - com))
    if one_hull:
        parts = [mesh.convex_hull]
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.int32)
    return ObjectAsset(asset_id=f"test/cup{'-hull' if one_hull else ''}", source="test",
                       mesh_hash=hashlib.sha256(v.tobytes() + f.tobytes()).hexdigest(), vertices=v, faces=f,
                       hulls=tuple((np.asarray(p.vertices, np.float64), np.asarray(p.faces, np.int32)) for p in parts),
                       scale=1.0, density=density, mass=float(mesh.mass), inertia=np.asarray(mesh.moment_inertia),
                       friction=friction)
