"""Ray scaling figures: serial vs a private local Ray instance vs a simulated two-node cluster on this machine,
and the per-task costs that decide where a 100-node run saturates (driver, key-value notes, manifest, object
store). Prints figures and ratios against the serial run of the same spec in the same process.

    .venv/bin/python -m graspfactory.benchmarks.perf.ray_scaling [--scenes 8] [--no-cluster] [--s3]

``--s3`` also runs the two-node cluster with ``--out s3://bucket/cluster.zarr`` on a local S3-API server
(``moto_server`` on a free 127.0.0.1 port, needs the dev extra; the nodes inherit its endpoint and credentials)
and times the manifest merge (``finalize``) per entry on it. moto on loopback has no network latency: its
per-request figure is the client/protocol floor, real object stores add their round trip (~10-30 ms per GET).

Uses scene_specs/quickstart.yaml (primitives, convex hulls: no CoACD) at shard_size 1 with 160x120 frames, the
same settings as the Ray tests. Two nodes on one 2-core machine share the same cores: the cluster figure
measures overheads, not extra compute.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import pickle
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid

ROOT = pathlib.Path(__file__).resolve().parents[2]
QUICK = ROOT / "scene_specs" / "quickstart.yaml"
SMALL = ["camera.width=160", "camera.height=120", "camera.fx=135", "camera.fy=135", "camera.cx=80", "camera.cy=60",
         "shard_size=1"]


def _cpu() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_node(ray_tmp: pathlib.Path, head: str | None) -> tuple[subprocess.Popen, str]:
    """``ray start --block`` on 127.0.0.1 with free ports, 1 CPU, in ``ray_tmp``; returns (process, address)."""
    port = _port()
    args = [str(pathlib.Path(sys.executable).with_name("ray")), "start", "--block", "--node-ip-address=127.0.0.1",
            "--num-cpus=1", f"--node-manager-port={_port()}", f"--object-manager-port={_port()}",
            f"--metrics-export-port={_port()}", f"--dashboard-agent-listen-port={_port()}",
            f"--dashboard-agent-grpc-port={_port()}", f"--runtime-env-agent-port={_port()}",
            "--object-store-memory=200000000", "--disable-usage-stats"]
    args += ["--head", f"--port={port}", "--include-dashboard=false"] \
        if head is None else [f"--address={head}"]
    env = {**os.environ, "RAY_TMPDIR": str(ray_tmp), "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    p = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    assert p.stdout is not None
    for line in p.stdout:
        if "Ray runtime started" in line:
            break
    else:
        raise RuntimeError("ray start failed")
    return p, head or f"127.0.0.1:{port}"


def _start_moto(log: pathlib.Path) -> tuple[subprocess.Popen, str]:
    """``moto_server`` on a free loopback port; sets the AWS variables in os.environ (nodes started later inherit
    them); returns (process, endpoint)."""
    import urllib.request
    port = _port()
    moto = pathlib.Path(sys.executable).with_name("moto_server")
    if not moto.exists():
        raise SystemExit("--s3 needs moto_server: pip install 'moto[server]' s3fs (the dev extra)")
    with open(log, "wb") as fh:
        p = subprocess.Popen([str(moto), "-H", "127.0.0.1", "-p", str(port)], stdout=fh, stderr=subprocess.STDOUT,
                             start_new_session=True)  # ended with the nodes, by its process group
    url = f"http://127.0.0.1:{port}"
    os.environ.update({"AWS_ENDPOINT_URL": url, "AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
                       "AWS_DEFAULT_REGION": "us-east-1"})
    deadline = time.monotonic() + 60
    while True:
        try:
            urllib.request.urlopen(url, timeout=2)
            break
        except Exception:  # noqa: BLE001 - not up yet
            if time.monotonic() > deadline or p.poll() is not None:
                raise RuntimeError(f"moto_server did not start: {log.read_text()[-500:]}") from None
            time.sleep(0.2)
    import s3fs
    s3fs.S3FileSystem.clear_instance_cache()
    s3fs.S3FileSystem().mkdir("bucket")
    return p, url


def _digests(url: str) -> dict[str, str]:
    """sha256 of every file under ``url/shards`` (a path or an fsspec URL), keyed by its path below shards/."""
    import hashlib

    import fsspec
    fs, root = fsspec.core.url_to_fs(str(url))
    fs.invalidate_cache()
    base = root.rstrip("/") + "/shards/"
    return {f[len(base):]: hashlib.sha256(fs.cat_file(f)).hexdigest() for f in sorted(fs.find(base))}


def _manifest_nodes(url: str) -> list[int]:
    import fsspec
    fs, root = fsspec.core.url_to_fs(str(url))
    fs.invalidate_cache()
    m = [json.loads(fs.cat_file(f)) for f in sorted(fs.ls(root.rstrip("/") + "/manifest", detail=False))
         if f.rsplit("/", 1)[-1].startswith("shard-")]
    return sorted({n: sum(e["worker"]["node"] == n for e in m) for n in {e["worker"]["node"] for e in m}}.values())


def _run(spec, out, executor=None) -> dict:
    from graspfactory.factory.pipeline import generate
    t0 = time.perf_counter()
    res = generate(spec, str(out), executor=executor, progress=False)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "scenes": res.scenes_written + res.failures, "scenes_per_s": (res.scenes_written + res.failures) / wall,
            "busy_s": sum(res.timings.values())}


def _noop(i: int) -> int:
    return i


def _noter(n: int) -> int:
    from graspfactory.factory.executors import note
    t0 = time.perf_counter()
    for k in range(n):
        note(scene=k, stage="render")
    return int(n / (time.perf_counter() - t0))


def _costs(ex, n_tasks: int) -> dict:
    t0 = time.perf_counter()
    got = dict(ex.map(_noop, list(range(n_tasks))))
    assert len(got) == n_tasks
    tasks_per_s = n_tasks / (time.perf_counter() - t0)
    [(_, notes_per_s)] = list(ex.map(_noter, [2000]))
    return {"driver_tasks_per_s": tasks_per_s, "notes_per_s_one_worker": notes_per_s}


def _cluster_runs(spec, work: pathlib.Path, ray_tmp: pathlib.Path, rows: dict[str, dict], *, cluster: bool,
                  s3: bool, tasks: int) -> tuple[dict | None, float | None]:
    """The simulated two-node cluster (two ``ray start`` nodes on this machine) and, with ``s3``, the same to
    ``s3://`` on a local moto server; adds its rows to ``rows``. Returns (the cluster's per-task costs or None,
    seconds of one manifest ``finalize`` on s3:// or None). Every node it started is killed on the way out."""
    from graspfactory.factory.executors.ray import RayExecutor
    from graspfactory.factory.pipeline import build_object_library
    from graspfactory.factory.store import create_dataset

    nodes: list[subprocess.Popen] = []
    costs, s3_fin = None, None
    try:
        if s3:
            nodes.append(_start_moto(work / "moto.log")[0])
        if not cluster:
            return costs, s3_fin
        head, addr = _start_node(ray_tmp, None)
        nodes.append(head)
        second, _ = _start_node(ray_tmp, addr)
        nodes.append(second)
        t0 = time.perf_counter()
        ex = RayExecutor(address=addr)
        init_c = time.perf_counter() - t0
        out = work / "cluster.zarr"
        rows["ray cluster, 2 nodes x 1 CPU"] = {**_run(spec, out, ex), "init_s": init_c}
        m = [json.loads(p.read_text()) for p in sorted((out / "manifest").glob("shard-*.json"))]
        rows["ray cluster, 2 nodes x 1 CPU"]["shards_per_node"] = sorted(
            {n: sum(e["worker"]["node"] == n for e in m) for n in {e["worker"]["node"] for e in m}}.values())
        if s3:
            url = "s3://bucket/cluster.zarr"
            name = "ray cluster -> s3://, 2 nodes"
            rows[name] = _run(spec, url, ex)
            rows[name]["shards_per_node"] = _manifest_nodes(url)
            rows[name]["equal"] = _digests(url) == _digests(str(work / "serial.zarr"))
            w3 = create_dataset(url, spec=spec, library=build_object_library(spec))
            t0 = time.perf_counter()
            for _ in range(3):
                w3.finalize()
            s3_fin = (time.perf_counter() - t0) / 3
        costs = _costs(ex, tasks)
        ex.close()
        return costs, s3_fin
    finally:
        for p in nodes:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=30)


def _print_runs(rows: dict[str, dict]) -> None:
    """One line per run: wall seconds, scenes/s, against the serial run, the executor's start-up seconds."""
    base = rows["serial"]["scenes_per_s"]
    print(f"\n{'run':32s} {'wall s':>7s} {'scenes/s':>9s} {'vs serial':>9s} {'init s':>7s}")
    for name, r in rows.items():
        print(f"{name:32s} {r['wall_s']:7.1f} {r['scenes_per_s']:9.2f} {r['scenes_per_s'] / base:9.2f} "
              f"{r.get('init_s', 0):7.1f}" + (f"   shards per node {r['shards_per_node']}" if "shards_per_node" in r else "")
              + (f", bytes equal serial: {r['equal']}" if "equal" in r else ""))


def _fixed_costs(spec, work: pathlib.Path) -> dict[str, float]:
    """The costs that do not shrink with more nodes, on the serial dataset: the pickled task arguments (bytes),
    one manifest ``finalize`` and one ``pending()`` listing (s, mean of 5)."""
    from graspfactory.factory.pipeline import build_object_library
    from graspfactory.factory.store import create_dataset

    lib = build_object_library(spec)
    w = create_dataset(str(work / "serial.zarr"), spec=spec, library=lib)
    args_bytes = len(pickle.dumps((w, spec, lib)))
    t0 = time.perf_counter()
    for _ in range(5):
        w.finalize()
    fin = (time.perf_counter() - t0) / 5
    t0 = time.perf_counter()
    for _ in range(5):
        w.pending()
    return {"args_bytes": args_bytes, "finalize_s": fin, "pending_s": (time.perf_counter() - t0) / 5}


def _print_costs(fixed: dict[str, float], costs: dict, costs_local: dict, per_scene: float, scenes: int,
                 s3_fin: float | None) -> None:
    """The measured per-task costs: task arguments, driver task rate, notes, manifest (local disk and s3://)."""
    args_bytes, fin, listing = fixed["args_bytes"], fixed["finalize_s"], fixed["pending_s"]
    print(f"\nper scene (serial, summed stages) {per_scene:.2f} s; task arguments (writer, spec, library) "
          f"{args_bytes / 1e3:.0f} kB, put once per run")
    print(f"driver: {costs['driver_tasks_per_s']:.0f} no-op tasks/s ({'cluster' if costs is not costs_local else 'local'});"
          f" local {costs_local['driver_tasks_per_s']:.0f}/s")
    print(f"notes (scene/stage breadcrumbs, one KV put each): {costs['notes_per_s_one_worker']:.0f}/s from one worker")
    print(f"manifest: finalize {fin * 1e3:.1f} ms for {scenes} entries ({fin / scenes * 1e3:.2f} ms/entry local disk); "
          f"pending() listing {listing * 1e3:.1f} ms")
    if s3_fin is not None:
        print(f"manifest on s3:// (moto, loopback): finalize {s3_fin * 1e3:.0f} ms for {scenes} entries "
              f"({s3_fin / scenes * 1e3:.1f} ms/entry, {s3_fin / fin:.0f}x local disk)")


def _print_prediction(fixed: dict[str, float], costs: dict, per_scene: float, shard_size: int, scenes: int,
                      s3_fin: float | None) -> None:
    """Where a 100-node x 16-CPU run saturates, from the measured costs: driver, notes, manifest, object store."""
    args_bytes, fin = fixed["args_bytes"], fixed["finalize_s"]
    cpus = 100 * 16
    shard_s = per_scene * shard_size
    print(f"\nprediction, 100 nodes x 16 CPUs = {cpus} workers, shards of 1 scene of {per_scene:.2f} s:")
    print(f"  driver: {cpus / shard_s:.0f} task completions/s needed vs {costs['driver_tasks_per_s']:.0f}/s measured"
          f" -> {'OK' if costs['driver_tasks_per_s'] > cpus / shard_s else 'BOTTLENECK: raise shard_size'};"
          f" shard_size >= {max(1, int(cpus / costs['driver_tasks_per_s'] / per_scene) + 1)} keeps it under the rate")
    notes_needed = cpus * 6 / per_scene
    print(f"  notes: {notes_needed:.0f} KV puts/s into the GCS (6 per scene)")
    n_shards = 100_000
    s3_line = (f"; on s3:// (moto, loopback, measured) ~{s3_fin / scenes * n_shards / 60:.0f} min"
               if s3_fin is not None else "")
    print(f"  manifest of {n_shards} shards: finalize ~{fin / scenes * n_shards:.0f} s on local disk{s3_line}; at 30 ms"
          f" per object-store GET (a real store's round trip, assumed) ~{0.03 * n_shards / 60:.0f} min sequential")
    print(f"  object store: {args_bytes / 1e3:.0f} kB of arguments fetched once per node ({args_bytes * 100 / 1e6:.1f} MB"
          " for 100 nodes); results are manifest entries of ~1-2 kB")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--tasks", type=int, default=500, help="no-op tasks for the driver's task rate")
    ap.add_argument("--no-cluster", action="store_true", help="skip the simulated two-node cluster")
    ap.add_argument("--s3", action="store_true", help="also run the cluster to s3:// on a local moto server")
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    from graspfactory.factory.executors.ray import RayExecutor
    from graspfactory.factory.spec import load_spec

    work = pathlib.Path(tempfile.mkdtemp(prefix="gf-rayscale-"))
    ray_tmp = pathlib.Path("/tmp") / f"gfr-{uuid.uuid4().hex[:8]}"
    ray_tmp.mkdir()
    spec = load_spec(QUICK, [f"objects.cache_dir={work / 'cache'}", *SMALL, f"scenes={a.scenes}"])
    print(f"CPU: {_cpu()}, {os.cpu_count()} cores; load average at start {os.getloadavg()}")
    print(f"spec: quickstart, {a.scenes} scenes, shard_size 1, 160x120, {spec.camera.views} views")
    rows: dict[str, dict] = {}
    _run(spec, work / "warm.zarr")  # library build, imports, caches
    rows["serial"] = _run(spec, work / "serial.zarr")
    t0 = time.perf_counter()
    ex = RayExecutor(workers=2, temp_dir=str(ray_tmp / "local"))
    init_local = time.perf_counter() - t0
    rows["ray local, 2 workers"] = {**_run(spec, work / "local.zarr", ex), "init_s": init_local}
    costs_local = _costs(ex, a.tasks)
    ex.close()
    costs, s3_fin = _cluster_runs(spec, work, ray_tmp, rows, cluster=not a.no_cluster, s3=a.s3, tasks=a.tasks)
    costs = costs or costs_local
    _print_runs(rows)
    fixed = _fixed_costs(spec, work)
    per_scene = rows["serial"]["busy_s"] / rows["serial"]["scenes"]
    _print_costs(fixed, costs, costs_local, per_scene, a.scenes, s3_fin)
    _print_prediction(fixed, costs, per_scene, spec.shard_size, a.scenes, s3_fin)
    print(f"load average at end {os.getloadavg()}")
    shutil.rmtree(work, ignore_errors=True)
    shutil.rmtree(ray_tmp, ignore_errors=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
