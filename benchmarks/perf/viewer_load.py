"""How long a scene takes to appear in the 3-D viewer (``graspfactory view``), in a real headless Chromium.

For one stored scene (default: the 12-object graspnet-tabletop scene with all its labels — 184k grasps, 1024 suction
points, a 20k-point cloud, an 80³ TSDF) it measures, each as the median of ``--repeats`` runs:

* ``model``: reading the scene from the store and building the viewer's arrays (incl. the TSDF surface), s;
* ``export``: drawing it with viser and writing the one-file page, s, and the page's size;
* ``static``: the exported page opened from disk — navigation start → scene data decoded (``data``) and → the
  picture settled (``load``: two identical screenshots in a row; the first one's time);
* ``served``: the same for the page served on localhost (data = the websocket's initial burst);
* the same ``static`` load of a one-box scene (the tests' fixture), the floor every page pays (Chromium start-up
  is not counted; the viewer client's own start-up is), and the ratio of the big scene to it.

It drives ``graspfactory view --png --json`` in a subprocess per measurement (the viewer is the reports layer, above
``benchmarks``; the command reports its own timings), so each run is what a user's command does.

Layers beyond ``--max-grasps`` (default 3000, the viewer's) are drawn as an evenly spaced subset, and the page says
so. Run::

    graspfactory generate scene_specs/graspnet-tabletop.yaml --out data/gn12.zarr --scenes 1 --set objects.count=12
    python benchmarks/perf/viewer_load.py --data data/gn12.zarr --scene 0 --repeats 3

Prints the CPU, the load average, and one line per figure (``--json`` for a machine-readable record).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile


def _cpu() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _view(data: str, scene: int, png: pathlib.Path, *extra: str) -> dict:
    cmd = [sys.executable, "-m", "graspfactory.factory", "view", data, "--scene", str(scene), "--png", str(png),
           "--json", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout)


def _one_box(url: str) -> str:
    from graspfactory.factory.store import write_records
    from graspfactory.factory.testing.scenes import BoxSpec, synthetic_scene

    rec = synthetic_scene((BoxSpec(),))
    write_records(url, [rec], spec_dict={"name": "one-box", "version": 1}, library_assets=list(rec.scene.assets),
                  overwrite=True)
    return url


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="dataset (e.g. one graspnet-tabletop scene with 12 objects)")
    ap.add_argument("--scene", type=int, default=0)
    ap.add_argument("--max-grasps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-served", action="store_true", help="skip the served page")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    info: dict = {"cpu": _cpu(), "cores": os.cpu_count(), "loadavg_start": os.getloadavg(), "data": args.data,
                  "scene": args.scene, "max_grasps": args.max_grasps}
    runs: dict[str, list[float]] = {}

    def add(k: str, v: float) -> None:
        runs.setdefault(k, []).append(float(v))

    cap = ["--max-grasps", str(args.max_grasps)]
    with tempfile.TemporaryDirectory() as tmp:
        t = pathlib.Path(tmp)
        floor = _one_box(str(t / "one-box.zarr"))
        for _ in range(args.repeats):
            st = _view(args.data, args.scene, t / "static.png", "--html", str(t / "scene.html"), *cap)
            add("model_s", st["load_s"])
            add("export_s", st["export_s"])
            add("static_data_s", st["page"]["data_s"])
            add("static_load_s", st["page"]["load_s"])
            info["notes"] = st["notes"]
            info["page_problems"] = {"errors": st["page"]["errors"], "external": st["page"]["external"]}
            if not args.no_served:
                sv = _view(args.data, args.scene, t / "served.png", "--served", *cap)
                add("served_data_s", sv["page"]["data_s"])
                add("served_load_s", sv["page"]["load_s"])
            add("floor_load_s", _view(floor, 0, t / "floor.png")["page"]["load_s"])
        info["page_mb"] = round((t / "scene.html").stat().st_size / 1e6, 2)
    med = {k: statistics.median(v) for k, v in runs.items()}
    info.update(loadavg_end=os.getloadavg(), median=med, runs=runs)
    if med.get("floor_load_s"):
        info["static_over_floor"] = med["static_load_s"] / med["floor_load_s"]
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"CPU {info['cpu']} ({info['cores']} cores); load average at start {info['loadavg_start']}, "
          f"at end {info['loadavg_end']}")
    print(f"{args.data} scene {args.scene}, at most {args.max_grasps} grasps drawn per layer")
    for n in info["notes"].values():
        print(f"  note on the page: {n}")
    for k, v in med.items():
        print(f"  {k:<16} median {v:7.2f} s   runs {', '.join(f'{x:.2f}' for x in runs[k])}")
    if "static_over_floor" in info:
        print(f"  static page load / one-box page load: {info['static_over_floor']:.2f}x")
    if info["page_problems"]["errors"] or info["page_problems"]["external"]:
        print(f"  PAGE PROBLEMS: {info['page_problems']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
