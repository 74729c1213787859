"""The grasp labels and their speed under two (or more) MuJoCo releases, in one run.

Each interpreter is a virtual environment with graspfactory and one MuJoCo release installed; every one runs the same
``labelers_throughput --grasp-recipe SPEC`` (same scenes, same seed) in turn, one process at a time on one core, and
the figures are printed side by side, with each release's speed as a ratio of the first's:

    # a MuJoCo 3.17 environment beside the locked one (4.x), from a copy of it:
    cp -a .venv /tmp/venv-mj3 && /tmp/venv-mj3/bin/python -m pip uninstall -y mujoco mujoco-core mujoco-studio \\
        mujoco-studio-wasm && /tmp/venv-mj3/bin/python -m pip install mujoco==3.17.0
    python -m graspfactory.benchmarks.perf.mujoco_versions --python /tmp/venv-mj3/bin/python .venv/bin/python \\
        --grasp-recipe vgn-pile --scenes 6

The physics differ between releases (solver and collision changes), so the label figures (positives per point, held
given free, analytic agreement) are compared too, not only the speed. Concurrent load distorts timings: the load
average before and after each run is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
from typing import Any

#: (key in labelers_throughput's grasp-recipe JSON, label, format)
ROWS = (
    ("scene_s_mean", "s per labelled scene (mean)", "{:.2f}"),
    ("scene_s_max", "s per labelled scene (max)", "{:.2f}"),
    ("trials_per_s", "trials/s (hold-testing trial)", "{:.1f}"),
    ("per_point", "positive per point", "{:.3f}"),
    ("per_trial", "positive per candidate", "{:.3f}"),
    ("held_given_free", "held given collision-free", "{:.3f}"),
    ("agreement_at_pair_mu", "analytic vs trial agreement", "{:.3f}"),
    ("physics_self_agreement_shift_0.5mm", "trial vs itself, 0.5 mm shift", "{:.3f}"),
)
SPEED = ("trials_per_s",)
TIME = ("scene_s_mean", "scene_s_max")


def run_one(python: str, recipe: str, scenes: int, overrides: list[str]) -> dict[str, Any]:
    """One ``labelers_throughput --grasp-recipe`` run under ``python``; returns its JSON plus the MuJoCo version."""
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "res.json"
        cmd = [python, "-m", "graspfactory.benchmarks.perf.labelers_throughput", "--grasp-recipe", recipe,
               "--scenes", str(scenes), "--json", str(out)]
        for o in overrides:
            cmd += ["--override", o]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        load0 = os.getloadavg()[0]
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
        res = json.loads(out.read_text())
    version = subprocess.run([python, "-c", "import mujoco; print(mujoco.__version__)"], check=True,
                             capture_output=True, text=True).stdout.strip()
    res["mujoco"], res["load"] = version, (load0, os.getloadavg()[0])
    return res


def table(results: list[dict[str, Any]]) -> str:
    """Markdown table: one row per figure, one column per release; speed rows carry the ratio to the first."""
    head = "| figure | " + " | ".join(f"MuJoCo {r['mujoco']}" for r in results) + " |"
    lines = [head, "|---|" + "---|" * len(results)]
    base = results[0]
    for key, label, fmt in ROWS:
        cells = []
        for r in results:
            v = r.get(key)
            cell = "-" if v is None else fmt.format(v)
            b = base.get(key)
            if r is not base and v and b:
                ratio = (v / b) if key in SPEED else (b / v) if key in TIME else None
                if ratio is not None:
                    cell += f" ({ratio:.2f}x)"
            cells.append(cell)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| load average (before, after) | " + " | ".join(
        f"{r['load'][0]:.2f}, {r['load'][1]:.2f}" for r in results) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", nargs="+", required=True, metavar="PY",
                    help="interpreters of environments that differ in their MuJoCo release (the first is the base)")
    ap.add_argument("--grasp-recipe", default="vgn-pile", metavar="SPEC", help="shipped spec (default vgn-pile)")
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--override", action="append", default=[], help="spec override passed to every run")
    ap.add_argument("--json", type=pathlib.Path, help="also write every run's figures as JSON")
    args = ap.parse_args(argv)
    with open("/proc/cpuinfo", encoding="utf-8") as f:
        cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "unknown")
    print(f"CPU: {cpu}; {args.scenes} scenes of {args.grasp_recipe}; one process at a time, OMP_NUM_THREADS=1")
    results = []
    for py in args.python:
        print(f"running under {py} ...", file=sys.stderr)
        results.append(run_one(py, args.grasp_recipe, args.scenes, args.override))
    print(table(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
