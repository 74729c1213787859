"""run_labels end to end on small clutters of primitives: tables, semantics, determinism."""

import numpy as np
import pytest

from graspfactory.factory.core.errors import Ctx
from graspfactory.factory.core.payloads import NEVER_MU, GraspOutcome, GraspTable, LabelSet, Sampler
from graspfactory.factory.testing.labelers import make_record
from graspfactory.labelers import LABELERS, SAMPLERS, run_labels
from graspfactory.labelers.spec import parse_labels


def _spec(**grasps):
    g = {"sampler": {"type": "surface_normal", "points": 40, "yaws": 6}, "collision": True,
         "force_closure": {"mu": [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}}
    g.update(grasps)
    return parse_labels({"grasps": g, "suction": {"points": 300}, "graspness": {"points": 48, "views": 12,
                                                                                 "angles": 4}}, Ctx())


@pytest.mark.sim
def test_clutter_gives_positive_and_negative_labels_deterministically(clutter_record, franka):
    spec = _spec(physics={"lift": 0.1, "shake": True})
    ls = run_labels(spec, franka, clutter_record, np.random.default_rng(7))
    assert isinstance(ls, LabelSet)
    G = ls.grasps
    assert len(G) == 240 and np.all(G.sampler == Sampler.SURFACE_NORMAL)
    assert G.success.any() and (~G.success).any()
    assert G.collision.any() and (~G.collision).any()
    # every candidate is decided: FCL where it collides (no trial), a trial where the pads can reach an object,
    # else no contacts (μ* = inf, negative)
    assert np.all(G.physics[G.collision] == GraspOutcome.NOT_RUN)
    skipped = ~G.collision & (G.physics == GraspOutcome.NOT_RUN)
    assert (~G.collision & ~skipped).any() and np.all(G.min_mu[skipped] == NEVER_MU) and not G.success[skipped].any()
    assert np.array_equal(G.success, ~G.collision & (G.physics == GraspOutcome.SUCCESS))
    assert np.all(G.min_mu[G.collision] == NEVER_MU)
    listed = set(np.float32([0.2, 0.4, 0.6, 0.8, 1.0, 1.2]).tolist())  # past 1.2 the list extends by μ* itself
    assert all(m in listed or m > 1.2 for m in np.unique(G.min_mu[np.isfinite(G.min_mu)]).tolist())
    assert np.allclose(np.linalg.norm(G.quat_xyzw, axis=1), 1.0, atol=1e-6) and np.all(G.quat_xyzw[:, 3] >= 0)
    assert np.isfinite(G.contacts[G.success]).all(axis=(1, 2)).mean() >= 0.8  # rays can miss what pads touch
    assert np.all(G.object_index[G.success] >= 0)
    S = ls.suction
    assert len(S) == 300 and (S.score > 0.5).any() and (S.score == 0).any()
    assert np.all(S.score[S.collision] == 0)
    P = ls.point_labels
    assert len(P) == len(clutter_record.cloud)
    assert np.all((P.graspness >= 0) & (P.graspness <= 1)) and P.graspness.max() > 0
    assert np.all(P.graspness[clutter_record.cloud.object_index < 0] == 0)
    assert P.contact.any() and np.all(G.success[P.grasp_index[P.contact]])
    assert np.all(P.grasp_index[~P.contact] == -1)
    # same rng seed → identical labels
    again = run_labels(spec, franka, clutter_record, np.random.default_rng(7))
    assert again.grasps == G and again.suction == S and again.point_labels == P


def test_analytic_only_and_vgn_rule(clutter_record, franka):
    spec = _spec(sampler={"type": "surface_normal", "points": 40, "yaws": 6, "keep": "widest_run"})
    ls = run_labels(spec, franka, clutter_record, np.random.default_rng(1))
    G = ls.grasps
    assert len(G) == 40  # one row per sampled point
    assert np.all(G.physics == GraspOutcome.NOT_RUN)
    assert np.array_equal(G.success, ~G.collision & (G.min_mu <= 0.4))


def test_antipodal_and_grid_samplers_and_cloud_source(clutter_record, franka):
    a = run_labels(_spec(sampler={"type": "antipodal", "pairs": 60, "rolls": 3}), franka, clutter_record,
                   np.random.default_rng(0)).grasps
    assert len(a) == 180 and np.all(a.sampler == Sampler.ANTIPODAL)
    assert a.success.any() and (~a.success).any()
    # antipodal pairs give low min μ more often than random surface grasps
    free = ~a.collision
    assert np.isfinite(a.min_mu[free]).mean() > 0.3
    g = run_labels(_spec(sampler={"type": "grid", "points": 4, "views": 12, "angles": 4, "depths": [0.01, 0.03]}),
                   franka, clutter_record, np.random.default_rng(0)).grasps
    assert len(g) == 4 * 12 * 4 * 2 and np.all(g.sampler == Sampler.GRID)
    c = run_labels(_spec(sampler={"type": "surface_normal", "points": 30, "yaws": 3, "surface": "cloud"}), franka,
                   clutter_record, np.random.default_rng(0)).grasps
    assert len(c) == 90


def test_disabled_labelers_give_empty_tables(clutter_record, franka):
    spec = parse_labels({"grasps": False}, Ctx())
    ls = run_labels(spec, franka, clutter_record, np.random.default_rng(0))
    assert len(ls.grasps) == 0 and len(ls.suction) == 0 and len(ls.point_labels) == 0
    with pytest.raises(TypeError):
        run_labels(spec, franka, clutter_record, 0)


def test_registries_list_names():
    assert set(SAMPLERS.names()) == {"surface_normal", "antipodal", "grid"}
    assert set(LABELERS.names()) == {"grasps", "suction", "graspness"}
    with pytest.raises(KeyError, match="surface_normal"):
        SAMPLERS.get("random")


def test_contact_labels_follow_positive_grasps(box_scene, franka):
    from graspfactory.labelers.graspness import point_labels
    from graspfactory.labelers.run import LabelContext
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.spec import GraspnessSpec

    rec = make_record(box_scene, cloud_points=1500)
    geom = SceneGeometry(box_scene)
    ctx = LabelContext(parse_labels({}, Ctx()), franka, rec, geom)
    contacts = np.array([[[0.15 - 0.0225, 0.15, 0.03], [0.15 + 0.0225, 0.15, 0.03]]], np.float32)
    G = GraspTable(position=np.array([[0.15, 0.15, 0.025]]), quat_xyzw=np.array([[1.0, 0, 0, 0]]),
                   width=[0.045], object_index=[0], collision=[False], min_mu=[0.2], physics=[0],
                   sampler=[1], contacts=contacts, success=[True])
    spec = GraspnessSpec(points=64, views=12, angles=4, depths=(0.01, 0.03), contact_radius=0.005)
    P = point_labels(geom, ctx.collider, franka, rec.cloud, G, spec, np.random.default_rng(0))
    d = np.min(np.linalg.norm(rec.cloud.points[:, None, :] - contacts[0][None], axis=2), axis=1)
    assert np.array_equal(P.contact, d <= 0.005) and P.contact.any()
    assert np.all(P.grasp_index[P.contact] == 0)
    # the box's points are graspable from some directions; table points never
    top = (rec.cloud.object_index == 0)
    assert P.graspness[top].max() > 0 and np.all(P.graspness[~top] == 0)


def test_empty_scene_and_default_gripper():
    from graspfactory.factory.testing.labelers import make_state

    rec = make_record(make_state([]), cloud_points=100)
    spec = parse_labels({"grasps": {"physics": {"lift": 0.1}}, "suction": {"surface": "cloud"}, "graspness": True}, Ctx())
    ls = run_labels(spec, None, rec, np.random.default_rng(0))  # gripper None = franka
    assert len(ls.grasps) == 0 and len(ls.point_labels) == len(rec.cloud)
    assert len(ls.suction) == 0  # SuctionNet labels object points only, and this cloud has table points only


def test_label_summary_counts(clutter_record, franka):
    import json

    from graspfactory.labelers.stats import label_summary

    ls = run_labels(_spec(), franka, clutter_record, np.random.default_rng(3))
    s = label_summary([ls, ls])
    assert s["scenes"] == 2 and s["grasps"]["rows"] == 2 * len(ls.grasps)
    assert s["grasps"]["success"] == 2 * int(ls.grasps.success.sum())
    assert s["outcomes"]["NOT_RUN"] == 2 * len(ls.grasps) and s["agreement"]["trials"] == 0
    assert s["suction"]["rows"] == 600 and s["points"]["rows"] == 2 * len(clutter_record.cloud)
    json.dumps(s)
    empty = label_summary([])
    assert empty["scenes"] == 0 and empty["grasps"]["success_rate"] is None


def test_dataset_label_summary_reads_only_the_label_tables(clutter_record, franka):
    from graspfactory.labelers.stats import dataset_label_summary, label_summary

    ls = run_labels(_spec(), franka, clutter_record, np.random.default_rng(3))

    class Stored:  # what a factory.store.Dataset offers: iter_labels()
        def iter_labels(self):
            yield from (ls, ls)

    assert dataset_label_summary(Stored()) == label_summary([ls, ls])


def test_sampler_registry_drives_the_spec_and_the_dispatch():
    from graspfactory.factory.core.errors import Ctx, SpecError
    from graspfactory.labelers.samplers import SamplerType
    from graspfactory.labelers.spec import SamplerSpec, parse_sampler

    for name in SAMPLERS:
        kind = SAMPLERS.get(name)
        assert isinstance(kind, SamplerType) and callable(kind)
        s = parse_sampler({"type": name}, Ctx())
        assert tuple(s.to_dict()) == ("type", *kind.keys)
        assert all(getattr(s, k) == v for k, v in kind.defaults.items())
        assert kind.pool(s) > 0 and set(kind.arguments(s, franka_spec(), 4, None)) <= set(
            kind.fn.__code__.co_varnames[: kind.fn.__code__.co_argcount + kind.fn.__code__.co_kwonlyargcount])
    with pytest.raises(SpecError, match="antipodal, grid, surface_normal"):
        parse_sampler({"type": "magic"}, Ctx())
    assert SamplerSpec(type="grid").to_dict()["type"] == "grid"


def franka_spec():
    from graspfactory.labelers.gripper import preset

    return preset("franka")
