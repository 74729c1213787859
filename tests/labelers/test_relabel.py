"""``graspfactory relabel``: a store made in code (a 4 × 10 × 5 cm box on the table), its grasp poses judged again.

Known answers: a top-down grasp closing across the 4 cm side holds; closing across the 10 cm side (wider than the
8 cm opening) drives the fingers through the box (collision); a grasp 3 cm above the top closes on air. The source's
outcome columns are deliberately wrong (all success) so the new ones are seen to replace them, and the originals
are read back beside them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from graspfactory.factory.cli import main
from graspfactory.factory.core.errors import SpecError
from graspfactory.factory.core.frames import frame_from_axes
from graspfactory.factory.core.payloads import GraspOutcome, LabelSet
from graspfactory.factory.pipeline.relabel import load_relabel_spec, original_outcomes, relabel
from graspfactory.factory.store import open_dataset
from graspfactory.factory.store.writer import write_records
from graspfactory.factory.testing.labelers import box_asset, make_record, make_state, resting
from graspfactory.factory.testing.scenes import grasp_table

BOX = (0.04, 0.10, 0.05)
SPEC = """\
name: judge
gripper: franka
labels:
  grasps:
    collision: true
    force_closure: {mu: [0.2, 0.5, 1.0]}
    physics: {lift: 0.05}
"""


def _source(tmp_path, scenes: int = 2):
    box = box_asset(BOX, friction=1.0)
    recs = []
    down = np.array([0.0, 0.0, -1.0])
    for i in range(scenes):
        rec = make_record(make_state([(box, resting(box, 0.15, 0.15))]), cloud_points=500, index=i)
        P = [[0.15, 0.15, 0.04], [0.15, 0.15, 0.04], [0.15, 0.15, 0.08]]
        R = [frame_from_axes(down, np.array([1.0, 0, 0])), frame_from_axes(down, np.array([0, 1.0, 0])),
             frame_from_axes(down, np.array([1.0, 0, 0]))]
        g = grasp_table(P, R, [0.04, 0.08, 0.08], [True, True, True], object_index=np.array([0, 0, -1]))
        recs.append(dataclasses.replace(rec, labels=LabelSet(grasps=g)))
    url = str(tmp_path / "src.zarr")
    write_records(url, recs, spec_dict={"version": 1, "name": "box", "converter": {"format": "test"}},
                  library_assets=[box], shard_size=1)
    spec = tmp_path / "judge.yaml"
    spec.write_text(SPEC)
    return url, spec


def test_relabel_judges_the_kept_poses_and_keeps_the_originals(tmp_path):
    src, spec = _source(tmp_path)
    out = str(tmp_path / "new.zarr")
    r = relabel(src, load_relabel_spec(spec), out, progress=False)
    assert (r.scenes, r.grasps, r.shards_written) == (2, 6, 2)
    ds, s0 = open_dataset(out), open_dataset(src)
    for i in range(2):
        g, g0 = ds[i].labels.grasps, s0[i].labels.grasps
        np.testing.assert_array_equal(g.position, g0.position)  # poses kept, row for row
        np.testing.assert_array_equal(g.quat_xyzw, g0.quat_xyzw)
        assert g.success.tolist() == [True, False, False]
        assert g.collision.tolist() == [False, True, False]
        assert g.physics[0] == GraspOutcome.SUCCESS and g.physics[1] == GraspOutcome.NOT_RUN
        assert abs(float(g.width[0]) - 0.04) < 2e-3  # the measured box width
        orig = original_outcomes(ds, ds.scene_indices[i])
        assert orig["success"].tolist() == [True, True, True]  # the source's (wrong) outcomes, beside the new
        np.testing.assert_allclose(orig["width"], [0.04, 0.08, 0.08], atol=1e-6)
    prov = ds.provenance["relabel"]
    assert prov["source_spec_hash"] == s0.spec_hash and ds.spec_hash != s0.spec_hash
    assert ds.spec_dict["gripper"] == "franka" and ds.spec_dict["labels"]["grasps"]["physics"]["lift"] == 0.05
    assert ds.spec_dict["name"] == "box-relabel-judge" and ds.spec_dict["converter"] == {"format": "test"}
    # a rerun resumes: both shards are committed, nothing is judged again
    r2 = relabel(src, load_relabel_spec(spec), out, progress=False)
    assert (r2.shards_written, r2.shards_skipped) == (0, 2)


def test_relabel_cli_and_errors(tmp_path, capsys):
    src, _ = _source(tmp_path, scenes=1)
    spec = tmp_path / "fc.yaml"
    spec.write_text("gripper: franka\nlabels:\n  grasps: {collision: true, force_closure: true, physics: false}\n")
    out = str(tmp_path / "fc.zarr")
    assert main(["relabel", src, "--spec", str(spec), "--out", out, "--quiet"]) == 0
    assert "relabelled 1 scenes, 3 grasps" in capsys.readouterr().out
    g = open_dataset(out)[0].labels.grasps
    assert g.success.tolist() == [True, False, False]  # force closure alone: μ* 0 across the 4 cm side
    bad = tmp_path / "bad.yaml"
    bad.write_text("labels:\n  grasps: {physics: {lift: -1}}\n")
    with pytest.raises(SpecError) as e:
        load_relabel_spec(bad)
    assert "bad.yaml" in str(e.value) and "lift" in str(e.value)
    nolab = tmp_path / "nolabels.yaml"
    nolab.write_text("gripper: franka\n")
    assert main(["relabel", src, "--spec", str(nolab), "--out", str(tmp_path / "x.zarr")]) == 2
    err = capsys.readouterr().err
    assert "nolabels.yaml" in err and "labels" in err
    assert main(["relabel", src, "--spec", str(spec), "--out", src]) == 2  # never over the source
    json.dumps(open_dataset(out).provenance)  # provenance stays JSON


CUP_SPEC = """\
name: acronym
objects:
  decomposition: {method: coacd, threshold: 0.05, max_convex_hull: 32}
labels:
  grasps:
    collision: {table: false, geometry: mesh}
    force_closure: false
    physics: {gravity: false, retreat: none, success_rule: both_fingers, min_width: 0.0, shake: true,
              shake_motion: acronym}
"""


@pytest.mark.slow
def test_relabel_decomposes_an_imported_single_hull(tmp_path):
    """An imported cup (one convex hull, as `convert acronym` makes it): its rim grasp collides in the trial as
    imported; relabelled with a spec that names a decomposition (CoACD), the trial collides the parts and it holds."""
    from cup_fixtures import cup_asset

    cup = cup_asset(one_hull=True)
    rec = make_record(make_state([(cup, resting(cup, 0.15, 0.15))]), cloud_points=300)
    P = [[0.188, 0.15, 0.07]]
    R = [frame_from_axes(np.array([0.0, 0, -1.0]), np.array([1.0, 0, 0]))]
    rec = dataclasses.replace(rec, labels=LabelSet(grasps=grasp_table(P, R, [0.004], [True], np.array([0]))))
    src = str(tmp_path / "cup.zarr")
    write_records(src, [rec], spec_dict={"version": 1, "name": "cup", "converter": {"format": "test"}},
                  library_assets=[cup], shard_size=1)
    spec = tmp_path / "acr.yaml"
    spec.write_text(CUP_SPEC)
    plain = tmp_path / "plain.yaml"
    plain.write_text(CUP_SPEC.replace("objects:\n  decomposition: {method: coacd, threshold: 0.05, max_convex_hull: 32}\n", ""))
    relabel(src, load_relabel_spec(plain), str(tmp_path / "a.zarr"), progress=False)
    a = open_dataset(str(tmp_path / "a.zarr"))[0].labels.grasps
    assert not a.collision[0] and a.physics[0] == GraspOutcome.COLLIDES_ON_APPROACH  # FCL on the mesh: free
    relabel(src, load_relabel_spec(spec), str(tmp_path / "b.zarr"), progress=False)
    ds = open_dataset(str(tmp_path / "b.zarr"))
    assert len(ds.library.assets[0].hulls) > 4 and len(ds[0].scene.assets[0].hulls) == len(ds.library.assets[0].hulls)
    assert ds[0].labels.grasps.physics[0] == GraspOutcome.SUCCESS
    assert ds.spec_dict["converter"]["decomposition"]["threshold"] == 0.05
