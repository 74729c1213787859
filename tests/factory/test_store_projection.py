"""Reading a projection of the store: only the arrays of the requested record fields, equal to the full record's."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from graspfactory.factory.store import create_dataset, open_dataset, spec_dict_hash
from graspfactory.factory.store.codec import scene_requests
from graspfactory.factory.store.fields import ALL_FIELDS, RECORD_FIELDS, check_fields, project_record, record_nbytes
from graspfactory.factory.testing.store import assert_records_equal, box_library, synthetic_record

LIB = box_library(3)


@pytest.fixture(scope="module", params=[False, True], ids=["depth-only", "rgb"])
def store(request, tmp_path_factory):
    rgb = request.param
    spec = {"name": "projection", "seed": 7, "scenes": 3, "shard_size": 2}
    h = spec_dict_hash(spec)
    rng = np.random.default_rng(1)
    recs = [synthetic_record(rng, i, h, LIB, rgb=rgb, seed=7) for i in range(3)]
    url = str(tmp_path_factory.mktemp("proj") / "d.zarr")
    w = create_dataset(url, spec=spec, provenance={}, library=LIB)
    for k in w.pending():
        w.write_shard(k, [r for r in recs if r.index in w.shard_scenes(k)], [], {})
    w.finalize()
    return open_dataset(url), recs


# every single field, a few pairs the models use, and the empty projection
PROJECTIONS = [frozenset([f]) for f in RECORD_FIELDS] + [
    frozenset(p) for p in ({"tsdf", "grasps"}, {"depth", "rgb", "grasps"}, {"cloud", "grasps", "suction"}, set())]


@pytest.mark.parametrize("fields", PROJECTIONS, ids=lambda f: "+".join(sorted(f)) or "none")
def test_projected_record_equals_the_full_records_fields(store, fields):
    ds, recs = store
    for i, full in enumerate(recs):
        got = ds.read(i, fields)
        assert_records_equal(project_record(full, fields), got)  # the placeholders are the documented ones
        # and every requested part is the stored one, array for array
        if "tsdf" in fields:
            assert np.array_equal(got.tsdf.tsdf, full.tsdf.tsdf) and np.array_equal(got.tsdf.weight, full.tsdf.weight)
        else:
            assert got.tsdf.tsdf.shape == (0, 0, 0)
        if "grasps" in fields:
            assert got.labels.grasps == full.labels.grasps
        else:
            assert len(got.labels.grasps) == 0
        assert got.views.num_views == full.views.num_views  # camera poses are always there
        assert np.array_equal(got.views.T_world_cam, full.views.T_world_cam)
        assert (got.views.rgb is None) == (full.views.rgb is None)  # "has colour" survives any projection
        assert np.array_equal(got.tsdf.origin, full.tsdf.origin) and got.index == full.index


def test_all_fields_is_the_full_record(store):
    ds, recs = store
    for i, full in enumerate(recs):
        assert_records_equal(full, ds.read(i, ALL_FIELDS))
        assert_records_equal(full, ds.read(i, None))
        assert_records_equal(full, ds.projected(ALL_FIELDS)[i])


def test_a_projection_requests_only_its_arrays(store):
    ds, _ = store
    sh = ds.shard(0)
    req = scene_requests(sh.small, 0, sh.has_rgb, {"tsdf", "grasps"})
    assert set(req) == {"views/T_world_cam", "tsdf/tsdf", "tsdf/weight"} | {
        p for p in req if p.startswith("tables/grasps/")}
    assert not any(p.startswith(("views/depth", "views/mask", "tables/cloud", "objects/")) for p in req)
    everything = scene_requests(sh.small, 0, sh.has_rgb, None)
    assert set(req) < set(everything)


def test_projection_shrinks_the_record(store):
    ds, recs = store
    full = record_nbytes(recs[0])
    small = record_nbytes(ds.read(0, {"tsdf", "grasps"}))
    assert 0 < small < full
    # bytes add up field by field: the projections of a partition of the fields sum to the full record
    # (less what every projection holds: intrinsics, camera poses, the TSDF origin)
    always = record_nbytes(project_record(recs[0], []))
    assert always == recs[0].views.T_world_cam.nbytes + recs[0].views.K.nbytes + recs[0].tsdf.origin.nbytes
    parts = sum(record_nbytes(project_record(recs[0], [f])) - always for f in RECORD_FIELDS)
    assert parts + always == full


def test_table_columns_reads_the_labels_of_every_scene(store):
    ds, recs = store
    rows = ds.table_columns("grasps", ["success", "position"])
    assert len(rows) == len(recs)
    for r, full in zip(rows, recs, strict=True):
        assert np.array_equal(r["success"], full.labels.grasps.success)
        assert np.array_equal(r["position"], full.labels.grasps.position)
    with pytest.raises(ValueError, match="no column"):
        ds.table_columns("grasps", ["nope"])
    with pytest.raises(ValueError, match="unknown table"):
        ds.table_columns("nope", ["x"])


def test_unknown_fields_are_named():
    with pytest.raises(ValueError, match=r"unknown record field\(s\) \['tsdff'\]; known: tsdf, depth"):
        check_fields(["tsdf", "tsdff"])
    with pytest.raises(TypeError, match="string"):
        check_fields("tsdf")
    assert check_fields(None) == ALL_FIELDS
    assert len(list(itertools.chain(RECORD_FIELDS))) == len(ALL_FIELDS)
