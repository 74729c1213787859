"""Loading at the model's speed: each model reads only the record fields it declares, a byte-bounded LRU cache,
batches made in worker processes (the same weights for any worker count), and VGN's (scene, grasp) pairs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspfactory.factory.core.rng import stream_rng
from graspfactory.factory.store.fields import ALL_FIELDS, project_record, record_nbytes
from graspfactory.factory.testing.scenes import BoxSpec, grasp_table, synthetic_scene
from graspfactory.models.data import (
    STATS_KEY,
    BatchPlan,
    LoaderConfig,
    RecordCache,
    SceneDataset,
    StepBatches,
    cache_budget,
    grasp_pairs,
    iterate_batches,
    model_fields,
)
from graspfactory.models.registry import build_model, list_models
from graspfactory.models.trainer import TrainConfig, Trainer

TRAINABLE = [r.name for r in list_models() if r.params_lite > 0]


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=True) for k in a)


@pytest.mark.parametrize("name", TRAINABLE)
def test_each_model_reads_only_the_fields_it_declares(name, box_record):
    """make_sample on the record projected to the model's declared fields equals make_sample on the full record,
    so a store that reads only those arrays feeds the model exactly what it fed before."""
    for preset in ("lite", "full"):
        model = build_model(name, preset)
        fields = model_fields(model)
        assert fields < ALL_FIELDS, f"{name} declares no projection"
        full = model.make_sample(box_record, np.random.default_rng(4), True)
        proj = model.make_sample(project_record(box_record, fields), np.random.default_rng(4), True)
        assert _same(full, proj), f"{name} ({preset}) reads a field it does not declare ({sorted(fields)})"
        if getattr(model, "sampler", "scenes") == "pairs":
            g = box_record.labels.grasps
            for row in range(len(g)):
                a = model.make_pair_sample(box_record, row, np.random.default_rng(row), True)
                b = model.make_pair_sample(project_record(box_record, fields), row, np.random.default_rng(row), True)
                assert _same(a, b)


def test_fields_of_the_image_models_follow_their_input():
    assert model_fields(build_model("grconvnet", {"input": "depth"})) == {"depth", "grasps"}
    assert model_fields(build_model("grconvnet", {"input": "rgbd"})) == {"depth", "rgb", "grasps"}
    assert model_fields(build_model("vgn", "full")) == {"tsdf", "grasps"}


# ---------------------------------------------------------------------------------------------- cache


def test_cache_is_lru_by_bytes():
    c = RecordCache(100)
    assert c.put("a", "A", 40) and c.put("b", "B", 40)
    assert c.get("a") == "A"  # a is now the most recent
    assert c.put("c", "C", 40)  # 120 > 100: the least recent (b) goes
    assert "b" not in c and "a" in c and "c" in c and c.nbytes == 80 and c.evictions == 1
    assert not c.put("big", "X", 101)  # larger than the whole budget: not kept, nothing evicted
    assert len(c) == 2 and c.nbytes == 80
    c.resize(50)
    assert c.nbytes <= 50 and list(c._items) == ["c"]
    assert c.get("b") is None and c.stats()["misses"] == 1 and c.stats()["hits"] == 1


def test_the_cache_never_exceeds_its_byte_budget():
    rng = np.random.default_rng(0)
    sizes = rng.integers(1, 400, size=50)
    c = RecordCache(1000)
    for key in rng.integers(0, 50, size=2000):
        if c.get(int(key)) is None:
            c.put(int(key), key, int(sizes[key]))
        assert c.nbytes <= 1000 and c.nbytes == sum(n for _, n in c._items.values())


def test_dataset_cache_holds_projected_records_within_budget(tiny_records):
    model = build_model("vgn", "lite")
    one = record_nbytes(project_record(tiny_records[0], model_fields(model)))
    assert one < record_nbytes(tiny_records[0]) / 2  # the TSDF and the grasps are a small part of a scene
    budget = int(2.5 * max(record_nbytes(project_record(r, model_fields(model))) for r in tiny_records))
    ds = SceneDataset(tiny_records, model, cache=budget)
    for i in [0, 1, 2, 3, 0, 1, 3, 2, 2, 1, 0]:
        ds.sample(i, 0)
        assert ds.cache.nbytes <= budget and len(ds.cache) <= 2
    assert ds.cache.hits > 0 and ds.cache.evictions > 0
    # a warm cache reads nothing: a budget that holds everything, two passes
    ds = SceneDataset(tiny_records, model, cache="1G")
    for i in range(4):
        ds.sample(i, 0)
    misses = ds.cache.misses
    for i in range(4):
        ds.sample(i, 1)
    assert ds.cache.misses == misses == 4 and ds.cache.hits == 4
    # off: nothing kept
    ds = SceneDataset(tiny_records, model, cache="off")
    ds.sample(0, 0)
    assert len(ds.cache) == 0


def test_cache_budget_sizes():
    assert cache_budget("off") == cache_budget("0") == cache_budget(0) == 0
    assert cache_budget("512M") == 512 << 20 and cache_budget("1.5GiB") == int(1.5 * (1 << 30))
    assert cache_budget(1234) == 1234
    assert 0 < cache_budget("auto") == cache_budget(None)
    with pytest.raises(ValueError, match="expected auto, off"):
        cache_budget("lots")


# ---------------------------------------------------------------------------------------------- workers


def _run(records, tmp_path, name, workers, steps=3, config="lite", cache="auto"):
    torch.manual_seed(0)
    model = build_model(name, config)
    cfg = TrainConfig(steps=steps, batch_size=2, lr=1e-3, checkpoint_every=0, seed=3)
    ds = SceneDataset(records, model, seed=cfg.seed, cache=cache)
    t = Trainer(model, ds, cfg, tmp_path / f"{name}-{config}-w{workers}-{cache}", loader=LoaderConfig(workers=workers))
    t.fit(progress=False)
    return {k: v.clone() for k, v in t.model.state_dict().items()}, t


@pytest.mark.parametrize("name,config", [("vgn", "lite"), ("vgn", "full"), ("grconvnet", "lite")])
def test_one_and_two_workers_give_identical_weights(tiny_records, tmp_path, name, config):
    w1, t1 = _run(tiny_records, tmp_path, name, 1, config=config)
    w2, _ = _run(tiny_records, tmp_path, name, 2, config=config)
    w0, _ = _run(tiny_records, tmp_path, name, 0, config=config, cache="off")  # in-process, no cache: the old path
    assert all(torch.equal(w1[k], w2[k]) and torch.equal(w1[k], w0[k]) for k in w1)
    assert not all(torch.equal(w1[k], t1.model.state_dict()[k] * 0) for k in w1)  # it trained something


def test_batches_come_from_worker_processes_in_step_order(tiny_records):
    import os

    model = build_model("vgn", "lite")
    ds = SceneDataset(tiny_records, model, seed=1)
    plan = BatchPlan(len(ds), 2, 1)
    sb = StepBatches(ds, plan)
    here = [sb[s] for s in range(5)]
    got = list(iterate_batches(sb, range(5), LoaderConfig(workers=2, prefetch=2)))
    pids = {b[STATS_KEY]["pid"] for b in got}
    assert os.getpid() not in pids and len(pids) == 2
    for a, b in zip(here, got, strict=True):
        assert all(torch.equal(a[k], b[k]) for k in a if k != STATS_KEY)


class _Broken:
    name = "broken"

    def record_fields(self):
        return {"tsdf"}

    def make_sample(self, record, rng, train):
        raise ValueError("broken: this sample cannot be made")


def test_a_worker_error_is_raised_with_its_own_message(tiny_records):
    ds = SceneDataset(tiny_records, _Broken())
    with pytest.raises(ValueError, match="this sample cannot be made"):
        list(iterate_batches(StepBatches(ds, BatchPlan(len(ds), 2, 0)), range(3), LoaderConfig(workers=1)))


# ---------------------------------------------------------------------------------------------- pairs


def _labelled_scenes():
    """Three scenes with known labels: 2 positives + 5 negatives, 1 positive + 1 negative (+1 outside the
    workspace), 0 positives + 4 negatives."""
    recs = []
    down = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    for i, (npos, nneg, out) in enumerate([(2, 5, 0), (1, 1, 1), (0, 4, 0)]):
        n = npos + nneg + out
        pos = np.array([[0.1 + 0.01 * k, 0.15, 0.05] for k in range(n)])
        if out:
            pos[-1] = [0.15, 0.15, 0.5]  # above the 0.3 m workspace
        succ = np.array([True] * npos + [False] * (nneg + out))
        recs.append(synthetic_scene([BoxSpec()], grasps=grasp_table(pos, [down] * n, [0.05] * n, succ), index=i,
                                    resolution=16, image_size=(40, 30)))
    return recs


def test_pair_sampler_is_seeded_and_class_balanced():
    recs = _labelled_scenes()
    idx = np.arange(3)
    a, b = grasp_pairs(recs, idx, seed=7, balance=True), grasp_pairs(recs, idx, seed=7, balance=True)
    assert np.array_equal(a.pairs, b.pairs)  # same seed, same pairs
    assert a.positives == 3 and a.negatives_total == 10 and a.outside == 1
    assert a.negatives == 3 and int(a.label.sum()) == 3 and len(a) == 6  # balanced: as many negatives as positives
    # every positive is kept, negatives are the seeded draw
    pos = {(0, 0), (0, 1), (1, 0)}
    assert {tuple(p) for p, lab in zip(a.pairs.tolist(), a.label, strict=True) if lab} == pos
    negs = np.array([(s, r) for s, n0, n in [(0, 2, 7), (1, 1, 2), (2, 0, 4)] for r in range(n0, n)])
    chosen = np.sort(stream_rng(7, "pairs").choice(np.arange(10) + 0, size=3, replace=False))
    assert {tuple(x) for x in negs[chosen].tolist()} == {tuple(p) for p, lab in zip(a.pairs.tolist(), a.label,
                                                                                   strict=True) if not lab}
    assert (2, 4) not in {tuple(p) for p in a.pairs.tolist()}  # outside the workspace: left out (scene 1, row 2)
    assert (1, 2) not in {tuple(p) for p in a.pairs.tolist()}
    others = [grasp_pairs(recs, idx, seed=s, balance=True).pairs for s in range(8, 16)]
    assert any(not np.array_equal(o, a.pairs) for o in others)  # another seed, other negatives
    every = grasp_pairs(recs, idx, seed=7, balance=False)
    assert len(every) == 13 and every.negatives == 10


def test_vgn_trains_on_pairs_covering_many_scenes(tiny_records):
    model = build_model("vgn", "full")
    assert model.sampler == "pairs"
    ds = SceneDataset(tiny_records, model, seed=2)
    p = ds.pairs
    assert len(ds) == len(p) and p.negatives == min(p.positives, p.negatives_total)  # at most as many as positives
    plan = BatchPlan(len(ds), 8, 2)
    epoch, items = plan(0)
    scenes = {int(ds.pairs.pairs[i][0]) for i in items}
    assert len(scenes) > 1  # one batch draws grasps of several scenes
    batch = StepBatches(ds, plan)[0]
    assert batch["tsdf"].shape[0] == 8 and batch["index"].shape == (8, 1, 3)
    assert torch.equal(batch["label"][:, 0], torch.as_tensor(ds.pairs.label[items], dtype=torch.float32))
    assert bool((batch["valid"] == 1).all())  # augmentation keeps each grasp inside the grid


def test_vgn_pair_sample_is_the_grasp_voxel(box_record):
    """Without augmentation, the pair sample's voxel is floor((p - origin) / voxel) of the grasp centre and its
    targets are the grasp's own (quaternion up to sign, width in voxels, label)."""
    model = build_model("vgn", "full")
    g, t = box_record.labels.grasps, box_record.tsdf
    for row in range(len(g)):
        s = model.make_pair_sample(box_record, row, np.random.default_rng(0), False)
        ijk = np.floor((g.position[row] - t.origin) / t.voxel_size).astype(np.int64)
        assert np.array_equal(s["index"][0], ijk) and s["valid"][0] == 1.0
        assert s["label"][0] == float(g.success[row])
        assert abs(abs(float(np.dot(s["quat"][0], g.quat_xyzw[row]))) - 1.0) < 1e-5
        assert np.isclose(s["width"][0], g.width[row] / t.voxel_size)
    # with augmentation the grasp stays inside the grid and the TSDF moves with it
    for seed in range(20):
        s = model.make_pair_sample(box_record, 0, np.random.default_rng(seed), True)
        assert s["valid"][0] == 1.0


def test_trainer_over_a_store_reads_each_scene_once(tiny_store, tmp_path):
    """Two epochs over a store with a cache that holds every projected scene: the second epoch reads nothing."""
    from graspfactory.models.metrics_log import read_metrics
    from graspfactory.models.trainer import train

    res = train("vgn", tiny_store, tmp_path / "s", steps=4, overrides={"batch_size": "2"}, progress=False,
                workers=1, cache="1G")
    m = read_metrics(res.run_dir)
    assert m["cache_misses"].iloc[-1] == 4 and m["cache_hits"].iloc[-1] == 4  # 4 scenes read once, then cached
    assert m["read_s"].iloc[2:].sum() == 0.0 and (m["data_s"] >= 0).all()


# ---------------------------------------------------------------------------------------------- progress


def test_train_and_bench_show_a_step_bar(tiny_store, tmp_path, capsys):
    """The trainer's bar names the step, the loss, steps/s, the data share and the ETA; the benchmark runner's
    training shows the same bar when it trains in the driver."""
    from graspfactory.benchmarks.checkpoints import TrainJob, run_training
    from graspfactory.models.trainer import train

    train("vgn", tiny_store, tmp_path / "p", steps=2, overrides={"batch_size": "2"}, workers=0)
    err = capsys.readouterr().err
    assert "train vgn" in err and "step 2/2" in err and "steps/s" in err and "loss " in err and "data " in err
    job = TrainJob(key="k" * 64, model="vgn", config="lite", overrides=(("batch_size", 2),), steps=2, seed=0,
                   data_url=tiny_store, data_hash="h", device="cpu", threads=1, run_dir=str(tmp_path / "b"),
                   progress=True)
    run_training(job)
    err = capsys.readouterr().err
    assert "step 2/2" in err and "steps/s" in err
