"""Scene-factory throughput: per-stage time per scene, scenes/s per core, 1 → N worker scaling,
peak memory per worker, and store write/read MB/s. Prints a table (figures, not assertions).

    python -m benchmarks.perf.factory_throughput                       # vgn-pile + vgn-packed, 8 scenes each
    python -m benchmarks.perf.factory_throughput --scenes 20 --workers 2 --specs scene_specs/vgn-pile.yaml
    python -m benchmarks.perf.factory_throughput --store-only          # just the store MB/s

Goals on the 2-core dev machine (issue 2): >= 2 scenes/s/core for vgn-pile (warm asset cache, no labels),
>= 85 % scaling efficiency 1 -> 2 workers, <= 1.5 GiB peak per worker, store writes >= 100 MB/s.
Run it on an otherwise idle machine: concurrent load distorts every figure (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import tempfile
import time
from typing import Any

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_SPECS = ("scene_specs/vgn-pile.yaml", "scene_specs/vgn-packed.yaml")


# ---------------------------------------------------------------------------------------------- store

def store_throughput(url: str, *, scenes: int = 32, shard_size: int = 16, image: tuple[int, int] = (480, 640),
                     views: int = 3, resolution: int = 40, seed: int = 0, source: str | None = None) -> dict[str, float]:
    """Write then read ``scenes`` synthetic VGN-sized scenes; MB/s of uncompressed array bytes.

    The synthetic depth is smooth (a tilted plane plus blobs, like rendered depth), not white noise, so the
    compression work resembles real data. With ``source`` (a dataset URL) its scenes are written again instead,
    repeated up to ``scenes``.
    """
    import dataclasses

    from factory.store import create_dataset, open_dataset, spec_dict_hash
    from factory.store.codec import encode_shard
    from factory.store.testing import box_library, synthetic_record

    lib: Any = box_library(4)
    spec = {"name": "store-bench", "seed": seed, "scenes": scenes, "shard_size": shard_size}
    h = spec_dict_hash(spec)
    rng = np.random.default_rng(seed)
    H, W = image
    yy, xx = np.mgrid[0:H, 0:W]
    recs = []
    if source is not None:
        src = open_dataset(source)
        lib = src.library.assets
        recs = [dataclasses.replace(src[i % len(src)], index=i, spec_hash=h) for i in range(scenes)]
    for i in range(scenes if source is None else 0):
        r = synthetic_record(rng, i, h, lib, views=views, resolution=resolution, image=image)
        depth = (0.5 + 0.0003 * yy + 0.0001 * xx)[None].repeat(views, 0).astype(np.float32)
        cx, cy = rng.uniform(100, W - 100, 2)
        blob = (np.hypot(xx - cx, yy - cy) < 60)
        depth[:, blob] -= 0.05
        mask = np.where(blob, 0, -1).astype(np.int16)[None].repeat(views, 0)
        tsdf = np.clip(np.linspace(-1, 1, resolution)[None, None, :] + rng.normal(0, 0.02, (resolution,) * 3), -1, 1)
        r = dataclasses.replace(r, views=dataclasses.replace(r.views, depth=depth, mask=mask),
                                tsdf=dataclasses.replace(r.tsdf, tsdf=tsdf.astype(np.float32)))
        recs.append(r)
    asset_index = {a.asset_id: i for i, a in enumerate(lib)}
    raw = 0
    for k in range(-(-scenes // shard_size)):
        arrays = encode_shard(recs[k * shard_size:(k + 1) * shard_size], asset_index)
        raw += sum(a.nbytes for a in arrays.values() if a.dtype.kind not in "UOT")
    w = create_dataset(url, spec=spec, provenance={}, library=lib, overwrite=True)
    t0, c0 = time.perf_counter(), time.process_time()
    for k in w.pending():
        w.write_shard(k, recs[k * shard_size:(k + 1) * shard_size])
    t_write, c_write = time.perf_counter() - t0, time.process_time() - c0
    ds = open_dataset(url)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(len(ds)):
        ds[i]
    t_read, c_read = time.perf_counter() - t0, time.process_time() - c0
    stored = ds.summary()["bytes"]
    return {"scenes": scenes, "raw_MB": raw / 1e6, "stored_MB": stored / 1e6, "write_s": t_write, "read_s": t_read,
            "write_MBps": raw / 1e6 / t_write, "read_MBps": raw / 1e6 / t_read,
            "write_MB_per_cpu_s": raw / 1e6 / c_write, "read_MB_per_cpu_s": raw / 1e6 / c_read,
            "read_ms_per_scene": 1000 * t_read / scenes}


# ---------------------------------------------------------------------------------------------- pipeline

def _views_of(url: str) -> int:
    from factory.store import open_dataset
    return int(open_dataset(url).summary()["rows"]["views"])


def pipeline_figures(spec_path: str, scenes: int, workers: int, tmp: pathlib.Path, use_ray: bool,
                     overrides: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """Serial run (per-stage times, scenes/s on one core), then ``workers`` on Ray (scaling, peak RSS)."""
    from factory.pipeline import build_object_library, generate
    from factory.spec import load_spec

    spec = load_spec(spec_path, [*overrides, f"scenes={scenes}", f"shard_size={max(1, scenes // max(2, 2 * workers))}"])
    build_object_library(spec)  # warm the hull cache
    t0 = time.perf_counter()
    lib = build_object_library(spec)
    t_lib = time.perf_counter() - t0
    out1 = str(tmp / f"{spec.name}-1.zarr")
    t0, c0 = time.perf_counter(), time.process_time()
    r1 = generate(spec, out1, library=lib, progress=False, overwrite=True)
    wall1, cpu1 = time.perf_counter() - t0, time.process_time() - c0
    done = max(1, r1.scenes_written + r1.failures)
    nviews = max(1, _views_of(out1))
    tim = r1.timings
    fig: dict[str, Any] = {
        "spec": spec.name, "scenes": r1.scenes_written, "failures": r1.failures,
        "assets_warm_s": t_lib, "sample_ms": 1000 * tim.get("assets", 0) / done,
        "build_settle_ms": 1000 * tim.get("scene", 0) / done,
        "render_ms_per_view": 1000 * tim.get("render", 0) / nviews, "fuse_ms_per_view": 1000 * tim.get("fuse", 0) / nviews,
        "label_ms": 1000 * tim.get("label", 0) / done, "write_ms": 1000 * tim.get("write", 0) / done,
        "views_per_scene": nviews / max(1, r1.scenes_written),
        "scenes_per_s_1": done / wall1, "scenes_per_cpu_s_1": done / cpu1, "peak_rss_1_GiB": r1.peak_rss_bytes / 2**30, "dataset": out1,
    }
    if use_ray and workers > 1:
        from factory.pipeline.ray_executor import RayExecutor
        ex = RayExecutor(workers=workers, temp_dir=str(pathlib.Path("/tmp") / f"gf-ray-bench-{os.getpid()}"))
        try:
            # warm the workers (imports, renderer) outside the timed run
            generate(load_spec(spec_path, [*overrides, "scenes=2", "shard_size=1"]), str(tmp / "warm.zarr"), library=lib,
                     executor=ex, progress=False, overwrite=True)
            outn = str(tmp / f"{spec.name}-{workers}.zarr")
            t0 = time.perf_counter()
            rn = generate(spec, outn, library=lib, executor=ex, progress=False, overwrite=True)
            walln = time.perf_counter() - t0
        finally:
            ex.close()
        fig[f"scenes_per_s_{workers}"] = (rn.scenes_written + rn.failures) / walln
        fig["scaling_efficiency"] = fig[f"scenes_per_s_{workers}"] / (workers * fig["scenes_per_s_1"])
        fig["peak_rss_worker_GiB"] = rn.peak_rss_bytes / 2**30
    return fig


def _table(rows: list[dict[str, Any]]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    w0 = max(len(k) for k in keys)
    lines = [f"{'':{w0}}  " + "  ".join(f"{str(r.get('spec', '')):>14}" for r in rows)]
    for k in keys:
        if k == "spec":
            continue
        cells = []
        for r in rows:
            v = r.get(k, "")
            cells.append(f"{v:>14.3f}" if isinstance(v, float) else f"{v!s:>14}")
        lines.append(f"{k:{w0}}  " + "  ".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--specs", nargs="*", default=list(DEFAULT_SPECS))
    ap.add_argument("--scenes", type=int, default=8, help="scenes per spec and run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-ray", action="store_true", help="skip the multi-worker run")
    ap.add_argument("--store-only", action="store_true")
    ap.add_argument("--store-scenes", type=int, default=32)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="spec override for every spec, e.g. objects.decomposition.method=convex_hull (cold cache)")
    ap.add_argument("--tmp", help="scratch folder (default: a temporary one, removed afterwards)")
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    tmp = pathlib.Path(a.tmp) if a.tmp else pathlib.Path(tempfile.mkdtemp(prefix="gf-bench-"))
    try:
        print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        rows = []
        if not a.store_only:
            rows = []
            for s in a.specs:
                p = pathlib.Path(s) if pathlib.Path(s).is_absolute() else ROOT / s
                if not p.exists():
                    print(f"\n(skipping {s}: not found)")
                    continue
                rows.append(pipeline_figures(str(p), a.scenes, a.workers, tmp, not a.no_ray, a.set))
            if rows:
                print(f"\npipeline (per scene unless noted; {a.scenes} scenes per run; 1 worker = 1 core)")
                print(_table([{k: v for k, v in r.items() if k != "dataset"} for r in rows]))
        st = [{"spec": "synthetic", **store_throughput(str(tmp / "store.zarr"), scenes=a.store_scenes)}]
        for r in rows:
            st.append({"spec": r["spec"], **store_throughput(str(tmp / f"store-{r['spec']}.zarr"),
                                                              scenes=a.store_scenes, source=r["dataset"])})
        print(f"\nstore write/read of {a.store_scenes} scenes, 16 scenes per shard (MB = uncompressed array bytes;"
              " synthetic = 3 views 640x480 + 40^3 TSDF; others = that spec's scenes written again)")
        print(_table(st))
        print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    finally:
        if not a.tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
