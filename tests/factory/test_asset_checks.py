"""Asset checks before the drop (issue 29): sliver meshes are rejected with their reason in the library; zero-volume
and sliver convex parts are dropped (noted in ``ObjectLibrary.repaired``) so MuJoCo never sees them; a stored
library's undecomposed assets get their parts from the same cache entry generation used."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from graspfactory.factory.assets import (  # noqa: E402
    HullCache,
    build_library,
    complete_hulls,
    prepare_mesh,
    simulation_problem,
)
from graspfactory.factory.assets.checks import clean_parts, part_problem, thinnest_width  # noqa: E402
from graspfactory.factory.assets.mesh import normalised_mesh  # noqa: E402
from graspfactory.factory.scene import UnsimulatableObject, build_scene  # noqa: E402
from graspfactory.factory.scene.spec import PileLayout, WorkspaceSpec  # noqa: E402
from graspfactory.factory.spec import SceneSpec  # noqa: E402

PILE = types.SimpleNamespace(layout=PileLayout(), workspace=WorkspaceSpec())


def objects_spec(sources, **kw):
    d = {"version": 1, "name": "t", "objects": {"sources": sources, "split": "all", **kw}}
    return SceneSpec.from_dict(d).objects


def l_shape():
    a = trimesh.creation.box([0.06, 0.02, 0.02])
    b = trimesh.creation.box([0.02, 0.06, 0.02])
    b.apply_translation([0.02, 0.02, 0.0])
    return trimesh.boolean.union([a, b], engine="manifold")


def _flat_part(z=0.0):
    """Four coplanar points closed as a tetrahedron: a zero-volume hull (MuJoCo: 'coplanar vertices')."""
    v = np.array([[-0.3, -0.3, z], [0.3, -0.3, z], [0.0, 0.3, z], [0.0, 0.0, z]])
    return v, np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3], [2, 0, 3]], np.int32)


def _sliver_part(t=1e-5):
    b = trimesh.creation.box([0.5, 0.5, t])
    return np.asarray(b.vertices, np.float64), np.asarray(b.faces, np.int32)


def test_thinnest_width_and_part_problems_are_analytic():
    b = trimesh.creation.box([0.08, 0.05, 0.002])
    assert thinnest_width(b.vertices) == pytest.approx(0.002)
    box = (np.asarray(b.vertices), np.asarray(b.faces, np.int32))
    assert part_problem(box, 0.08) == ""
    assert part_problem(_flat_part(), 1.0).startswith("zero-volume part")
    assert part_problem(_sliver_part(), 1.0).startswith("sliver part")
    keep, notes = clean_parts([box, _flat_part(), _sliver_part()], 0.08)
    assert len(keep) == 1 and [n.split(":")[0] for n in notes] == ["part 1", "part 2"]


def test_a_sliver_mesh_is_rejected_with_its_reason_in_the_library(tmp_path):
    d = tmp_path / "m"
    d.mkdir()
    trimesh.creation.box([0.08, 0.08, 0.0002]).export(d / "card.obj")  # 0.2 mm: 1/400 of its extent
    trimesh.creation.box([0.05, 0.03, 0.02]).export(d / "box.obj")
    lib = build_library(objects_spec([{"type": "mesh_dir", "path": str(d)}], decomposition="convex_hull"),
                        cache_dir=tmp_path / "c")
    assert [a.asset_id for a in lib.assets] == ["mesh_dir/m/box.obj"]
    (src, name, reason), = lib.rejected
    assert name == "card.obj" and reason.startswith("sliver: thinnest width 0.2 mm")
    prepare_mesh(trimesh.creation.box([0.08, 0.08, 0.002]))  # 2 mm (1/40) is a plate, not a sliver


def test_zero_volume_and_sliver_parts_are_dropped_before_the_drop_and_noted(tmp_path):
    """A decomposition (here planted in the hull cache, as CoACD could have written it) with a flat and a sliver
    part: as decomposed, MuJoCo cannot even compile the object; the library keeps the good part and says why."""
    d = tmp_path / "m"
    d.mkdir()
    l_shape().export(d / "ell.obj")
    spec = objects_spec([{"type": "mesh_dir", "path": str(d)}])  # coacd
    p = prepare_mesh(trimesh.load(d / "ell.obj", force="mesh"))
    vn, fn, centre, extent, h = normalised_mesh(p.vertices, p.faces)
    cache = HullCache(tmp_path / "cache")
    good = trimesh.convex.convex_hull(vn)
    parts = [(np.asarray(good.vertices), np.asarray(good.faces, np.int32)), _flat_part(), _sliver_part()]
    cache.store(cache.key(h, spec.decomposition.coacd_params()), parts)
    for lazy in (False, True):
        lib = build_library(spec, cache_dir=cache, lazy=lazy)
        if lazy:
            assert lib.assets[0].hulls == ()
            lib = lib.with_hulls([0])
        a = lib.assets[0]
        assert len(a.hulls) == 1 and simulation_problem(a) == ""
        assert [(aid, n.split(" (")[0]) for _s, aid, n in lib.repaired] == [
            ("mesh_dir/m/ell.obj", "part 1: zero-volume part"), ("mesh_dir/m/ell.obj", "part 2: sliver part")]
    raw = dataclasses.replace(a, hulls=tuple((v * extent + centre, f) for v, f in parts))
    with pytest.raises(ValueError, match="coplanar"):  # what the drop did with such a part
        from graspfactory.factory.scene import compile_scene, scene_mjspec
        compile_scene(scene_mjspec([raw]), 1)
    with pytest.raises(UnsimulatableObject, match="zero-volume part"):  # now refused before the drop
        build_scene(PILE, [raw], np.random.default_rng(0))
    state = build_scene(PILE, [a], np.random.default_rng(0))
    assert len(state.assets) == 1 and abs(state.T_world_obj[0, 2, 3]) < 0.05


def test_a_stored_librarys_undecomposed_assets_get_the_parts_generation_would_give(tmp_path):
    pytest.importorskip("coacd")
    d = tmp_path / "m"
    d.mkdir()
    l_shape().export(d / "ell.obj")
    trimesh.creation.box([0.05, 0.03, 0.02]).export(d / "box.obj")
    spec = objects_spec([{"type": "mesh_dir", "path": str(d)}])
    cache = HullCache(tmp_path / "cache")
    full = build_library(spec, cache_dir=cache)  # CoACD once for the L
    stored = types.SimpleNamespace(assets=tuple(dataclasses.replace(a, hulls=()) if "ell" in a.asset_id else a
                                                for a in full.assets), rejected=())
    assert simulation_problem(stored.assets[full.index_of("mesh_dir/m/ell.obj")]).startswith("no collision parts")
    cache2 = HullCache(tmp_path / "cache")
    done = complete_hulls(stored, spec.decomposition, cache_dir=cache2)
    assert (cache2.hits, cache2.misses) == (1, 0)  # the entry generation wrote: no CoACD run
    for a, b in zip(full.assets, done.assets, strict=True):
        assert a.asset_id == b.asset_id and len(a.hulls) == len(b.hulls) >= 1
        for (v1, f1), (v2, f2) in zip(a.hulls, b.hulls, strict=True):
            np.testing.assert_allclose(v1, v2, atol=1e-12)
            assert np.array_equal(f1, f2)
    assert done.assets[full.index_of("mesh_dir/m/box.obj")].hulls is stored.assets[full.index_of("mesh_dir/m/box.obj")].hulls
