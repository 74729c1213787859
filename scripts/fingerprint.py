"""What the product computes, as one JSON file, so a refactor can show that it changed nothing.

    python scripts/fingerprint.py --out before.json                 # on the old revision
    python scripts/fingerprint.py --out after.json --compare before.json   # on the new one: exit 1 on any difference

Three parts:

* ``spec_hashes``: the content hash of every shipped spec (``scene_specs/*.yaml``), the key that names its dataset;
* ``datasets``: sha256 of every shard file of a small dataset generated from every shipped spec
  (``--scenes`` scenes, the spec's own settings otherwise; the object hull cache in ``--cache`` is reused);
* ``matrix``: every metric value of the quick benchmark matrix (``benchmarks/matrices/quick.yaml``) per cell and
  split, except those that measure time (latency, seconds), which no two runs share.

Timing-free and machine-independent on one CPU model and one set of package versions (the lock).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: metrics that measure time or memory on this machine, not what the product computed
TIMED = ("_ms", "_s", "per_s", "latency", "gflops", "rss", "bytes", "wall")


def _cli(*args: str) -> None:
    r = subprocess.run([sys.executable, "-m", "graspfactory.factory", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"graspfactory {' '.join(args)} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}")


def spec_hashes() -> dict[str, str]:
    from graspfactory.factory.spec import load_spec
    return {p.name: load_spec(p).content_hash() for p in sorted((ROOT / "scene_specs").glob("*.yaml"))}


def _shard_digest(url: pathlib.Path) -> str:
    h = hashlib.sha256()
    base = url / "shards"
    for p in sorted(base.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(base)).encode() + b"\0" + hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def datasets(work: pathlib.Path, cache: pathlib.Path, scenes: int) -> dict[str, str]:
    out = {}
    for p in sorted((ROOT / "scene_specs").glob("*.yaml")):
        d = work / p.stem
        print(f"[fingerprint] generate {p.name} ({scenes} scene(s))", flush=True)
        _cli("generate", str(p), "--out", str(d), "--scenes", str(scenes), f"--set=objects.cache_dir={cache}", "--quiet")
        out[p.name] = _shard_digest(d)
    return out


def matrix(work: pathlib.Path, cache: pathlib.Path) -> dict[str, float | None]:
    from graspfactory.benchmarks.results import open_results
    print("[fingerprint] bench benchmarks/matrices/quick.yaml", flush=True)
    _cli("bench", str(ROOT / "benchmarks/matrices/quick.yaml"), "--out", str(work / "quick"), "--cache",
         str(cache), "--no-progress")
    t = open_results(str(work / "quick")).table
    out: dict[str, float | None] = {}
    for r in t.itertuples():
        if any(k in r.metric for k in TIMED) or r.evaluator == "latency":
            continue
        v = float(r.value)
        out[f"{r.cell}/{r.metric}/{r.split}"] = None if v != v else round(v, 12)
    return dict(sorted(out.items()))


def compare(a: dict, b: dict) -> list[str]:
    diffs = []
    for part in ("spec_hashes", "datasets", "matrix"):
        x, y = a.get(part, {}), b.get(part, {})
        for k in sorted(set(x) | set(y)):
            if x.get(k, "<missing>") != y.get(k, "<missing>"):
                diffs.append(f"{part}: {k}: {x.get(k, '<missing>')} -> {y.get(k, '<missing>')}")
    return diffs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="where to write the fingerprint JSON")
    ap.add_argument("--compare", help="an earlier fingerprint: print every difference, exit 1 if any")
    ap.add_argument("--scenes", type=int, default=1, help="scenes generated per shipped spec (default 1)")
    ap.add_argument("--cache", default=str(pathlib.Path(tempfile.gettempdir()) / "gf-fingerprint-cache"),
                    help="hull and checkpoint cache shared between runs (default: a folder in the temp dir)")
    ap.add_argument("--skip", nargs="*", default=(), choices=("datasets", "matrix"), help="parts to leave out")
    args = ap.parse_args(argv)
    cache = pathlib.Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    fp: dict = {"spec_hashes": spec_hashes()}
    with tempfile.TemporaryDirectory(prefix="gf-fingerprint-") as tmp:
        work = pathlib.Path(tmp)
        if "datasets" not in args.skip:
            fp["datasets"] = datasets(work, cache / "hulls", args.scenes)
        if "matrix" not in args.skip:
            # a fresh checkpoint cache per run: a cached checkpoint would hide a change in training
            fp["matrix"] = matrix(work, work / "bench-cache")
    pathlib.Path(args.out).write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
    print(f"[fingerprint] {len(fp['spec_hashes'])} spec hashes, {len(fp.get('datasets', {}))} datasets, "
          f"{len(fp.get('matrix', {}))} matrix values -> {args.out}")
    if args.compare:
        diffs = compare(json.loads(pathlib.Path(args.compare).read_text()), fp)
        print("\n".join(diffs) if diffs else f"[fingerprint] identical to {args.compare}")
        return 1 if diffs else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
