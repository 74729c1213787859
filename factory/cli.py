# ruff: noqa: T201  (a command line prints its results; library code never does)
"""The ``graspfactory`` command line (also ``python -m graspfactory.factory``).

This is the top layer (``docs/ARCHITECTURE.md``): it imports the sub-command modules of the packages below it
(:data:`SUBCOMMAND_MODULES`), each of which adds its parsers with ``register(subparsers)`` and sets ``func``
with ``parser.set_defaults(func=handler)``, where ``handler(args) -> int | None``.

Bad input (a spec error, an output holding another dataset, a missing file) prints one line to
stderr and exits with status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from graspfactory.benchmarks import cli as bench_cli
from graspfactory.factory.converters import ConversionError
from graspfactory.factory.converters import cli as converters_cli
from graspfactory.factory.core.errors import SpecError
from graspfactory.factory.core.registry import RegistryError
from graspfactory.factory.store.writer import StoreError
from graspfactory.models import cli as models_cli
from graspfactory.reports import cli as reports_cli
from graspfactory.reports.viewer import cli as viewer_cli

if TYPE_CHECKING:
    from graspfactory.factory.pipeline.generate import GenerateResult

RELABEL_EXAMPLES = """\
examples:
  graspfactory relabel acronym.zarr --spec scene_specs/single-object.yaml --out acronym-ours.zarr
      ACRONYM's grasps (graspfactory convert acronym) judged by the Franka hand and ACRONYM's shake protocol
  graspfactory relabel data/pile.zarr --spec my_gripper.yaml --out data/pile-mine.zarr
      your own gripper and physics (a YAML with `gripper:` and `labels:` is enough) on a generated dataset

The source's outcome columns are kept in each shard's manifest entry and its spec hash in the provenance;
`graspfactory inspect OUT` shows the new label rates.
"""

GENERATE_EXIT = """\
exit status:
  0  every planned scene was written (or a finished dataset was resumed)
  1  some scenes failed (recorded in the dataset with stage, reason and seed: see inspect), or none was written
  2  bad input (spec, option or output location); nothing is written

"""

EPILOG = """\
examples:
  graspfactory generate scene_specs/quickstart.yaml --out out/quickstart.zarr
  graspfactory generate scene_specs/vgn-pile.yaml --out data/pile.zarr --scenes 1000 --workers 8
  graspfactory generate scene_specs/vgn-pile.yaml --out s3://bucket/pile.zarr --address auto   # a Ray cluster
  graspfactory generate scene_specs/vgn-pile.yaml --out data/pile.zarr --set seed=3 --set camera.views=2
  graspfactory inspect data/pile.zarr                  # spec, counts, failures by stage, sizes, time per stage
  graspfactory inspect data/pile.zarr --json           # the same summary as JSON, for scripts
  graspfactory inspect data/pile.zarr --scene 12 --png scene12.png
  graspfactory inspect cache/datasets/vgn-pile-….zarr --clutter-round 8 --seed 0   # rebuild a clutter round
  graspfactory validate data/pile.zarr                 # schema and value checks; non-zero exit on any problem
  graspfactory view data/pile.zarr --scene 12          # the scene in 3-D in the browser (--html out.html: a file)

Rerunning the same generate command resumes: committed shards are skipped; a larger --scenes grows the
dataset (the spec hash leaves the scene count out). An output that holds a dataset of another spec is
refused; --overwrite replaces it. --debug (anywhere) prints tracebacks, a worker's included.
Datasets are Zarr v3 (docs/DATASET.md);
read them with graspfactory.factory.store.open_dataset(url). Spec keys: docs/SPECS.md.
"""

#: Modules whose ``register(subparsers)`` adds sub-commands, in ``--help`` order.
SUBCOMMAND_MODULES = (models_cli, converters_cli, bench_cli, reports_cli, viewer_cli)


class UsageError(Exception):
    """Bad command-line input detected after parsing (exit 2)."""


def _user_errors() -> tuple[type[BaseException], ...]:
    """Errors that are the user's input, not a bug: one line on stderr, exit 2."""
    return (SpecError, StoreError, UsageError, RegistryError, FileNotFoundError, ConversionError)


# ---------------------------------------------------------------------------------------------- generate

def _cmd_generate(args: argparse.Namespace) -> int:
    from graspfactory.factory.pipeline import generate
    from graspfactory.factory.spec import load_spec

    overrides = list(args.set or [])
    if args.scenes is not None:
        if args.scenes < 1:
            raise UsageError(f"--scenes must be >= 1, got {args.scenes}")
        overrides.append(f"scenes={args.scenes}")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    spec = load_spec(args.spec, overrides)
    res = generate(spec, args.out, workers=args.workers, address=args.address, overwrite=args.overwrite,
                   progress=not args.quiet, command=sys.argv)
    if args.json:
        print(json.dumps(res.to_dict(), indent=1, sort_keys=True))
        return _generate_status(res)
    done = res.scenes_written
    per_scene = {k: v / max(1, done + res.failures) for k, v in res.timings.items()}
    print(f"{res.url}: wrote {done} scenes in {res.shards_written} shards"
          + (f" (resumed: {res.shards_skipped} shards already committed)" if res.shards_skipped else "")
          + f"; {res.scenes_planned} planned")
    print(f"  failures: {res.failures}" + (f"  by stage: {res.failures_by_stage}" if res.failures else ""))
    n_redrawn = sum(res.redraws_by_stage.values())
    if n_redrawn:
        print(f"  drops re-drawn (simulation above the speed bound): {n_redrawn}  by stage: {res.redraws_by_stage}  "
              f"by object: {res.redraws_by_object}")
    print(f"  objects: {res.objects} in the library, {res.rejected_objects} rejected"
          + ("  (graspfactory inspect shows why)" if res.rejected_objects else ""))
    print(f"  bytes written: {_mb(res.bytes_written)}; wall {res.wall_s:.1f} s (library {res.library_s:.1f} s)"
          + (f"; {done / res.wall_s:.2f} scenes/s" if res.wall_s > 0 and done else ""))
    if per_scene:
        print("  time per scene: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in per_scene.items()))
    return _generate_status(res)


def _generate_status(res: GenerateResult) -> int:
    """Exit status of ``generate``: 0 when every planned scene was written, else 1 with the reason on stderr
    (the failed scenes are recorded in the dataset; ``inspect`` lists them)."""
    if res.ok:
        return 0
    if res.failures:
        print(f"graspfactory generate: {res.failures} of {res.scenes_planned} scenes failed"
              f" (by stage: {res.failures_by_stage}); first: {res.first_failure}"
              f"\n  graspfactory inspect {res.url} lists every failure with its seed and traceback", file=sys.stderr)
    else:
        print(f"graspfactory generate: wrote 0 scenes to {res.url}", file=sys.stderr)
    return 1


def _mb(n: float) -> str:
    return f"{n / 1e6:.2f} MB"


# ---------------------------------------------------------------------------------------------- relabel

def _cmd_relabel(args: argparse.Namespace) -> int:
    from graspfactory.factory.pipeline.relabel import load_relabel_spec, relabel

    r = relabel(args.data, load_relabel_spec(args.spec), args.out, overwrite=args.overwrite, progress=not args.quiet,
                command=sys.argv)
    print(f"{r.url}: relabelled {r.scenes} scenes, {r.grasps} grasps of {r.source} in {r.shards_written} shards"
          + (f" (resumed: {r.shards_skipped} already committed)" if r.shards_skipped else "")
          + f"; success {r.success_before:.3f} -> {r.success_after:.3f}; failures {r.failures}; wall {r.wall_s:.1f} s")
    return 0 if r.scenes or r.shards_skipped else 1


# ---------------------------------------------------------------------------------------------- inspect

def _cmd_inspect(args: argparse.Namespace) -> int:
    from graspfactory.factory.store import open_dataset
    from graspfactory.labelers.stats import dataset_label_summary

    if args.clutter_round is not None:
        return _inspect_clutter_round(args)
    ds = open_dataset(args.url)
    if args.png and args.scene is None:
        raise UsageError("--png needs --scene N")
    if args.scene is not None:
        try:
            rec = ds.by_scene_index(args.scene)
        except KeyError:
            failed = [f for f in ds.failures if f.scene_index == args.scene]
            why = f"it failed in {failed[0].stage}: {failed[0].reason}" if failed else "it is not stored"
            raise UsageError(f"scene {args.scene}: {why} (stored scenes: {_ranges(ds.scene_indices)})") from None
        if args.png:
            from graspfactory.factory.store.picture import scene_picture
            out = scene_picture(rec, args.png)
            print(f"wrote {out}")
            return 0
        info = {"index": rec.index, "seed": rec.seed, "objects": [a.asset_id for a in rec.scene.assets],
                "views": rec.views.num_views, "image": list(rec.views.depth.shape[1:]),
                "tsdf_resolution": rec.tsdf.resolution, "cloud": len(rec.cloud), "view_clouds": len(rec.view_clouds),
                "grasps": len(rec.labels.grasps), "suction": len(rec.labels.suction),
                "removed": list(rec.scene.removed)}
        print(json.dumps(info, indent=1) if args.json else "\n".join(f"{k}: {v}" for k, v in info.items()))
        return 0
    s = ds.summary()
    s["labels"] = dataset_label_summary(ds, observed=True)
    if args.json:
        print(json.dumps(s, indent=1, sort_keys=True, default=str))
        return 0
    print(f"{s['url']}: {s['name']}  spec {s['spec_hash'][:12]}  seed {s['seed']}  schema v{s['schema_version']}")
    print(f"  scenes: {s['scenes']} stored of {s['scenes_planned']} planned; shards {s['shards']}/{s['shards_planned']}"
          + ("" if s["complete"] else "  (incomplete: rerun generate to resume)"))
    print(f"  failures: {s['failures']}" + (f"  by stage: {s['failures_by_stage']}" if s["failures"] else ""))
    for f in s["failure_log"][:10]:
        print(f"    scene {f['scene_index']} [{f['stage']}] {f['reason']}")
    print(f"  objects: {s['objects']} in the library, {s['rejected_objects']} rejected")
    for r in s["rejected"][:20]:
        print(f"    rejected {r['source']}/{r['name']}: {r['reason']}")
    print("  rows: " + ", ".join(f"{k} {v}" for k, v in s["rows"].items()))
    print(f"  bytes: {_mb(s['bytes'])} stored ({_mb(s['raw_bytes'])} uncompressed)")
    _print_labels(s["labels"])
    if s["time_per_scene_s"]:
        print("  time per scene: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in s["time_per_scene_s"].items()))
    prov = s.get("provenance", {})
    if prov:
        print(f"  made by graspfactory {prov.get('packages', {}).get('graspfactory')} "
              f"git {str(prov.get('git_revision'))[:10]} on {prov.get('created_at')}")
    return 0


def _inspect_clutter_round(args: argparse.Namespace) -> int:
    """``inspect TEST_DATASET --clutter-round N --seed S --objects K``: rebuild one clutter-removal round."""
    from graspfactory.benchmarks.evaluators.clutter_removal import inspect_round

    if args.scene is not None or args.png:
        raise UsageError("--clutter-round takes no --scene / --png")
    if args.clutter_round < 0 or args.objects < 1:
        raise UsageError("--clutter-round must be >= 0 and --objects >= 1")
    r = inspect_round(args.url, args.clutter_round, seed=args.seed, objects=args.objects,
                      build_retries=args.build_retries, max_redraws=args.max_redraws)
    if args.json:
        print(json.dumps(r, indent=1))
        return 0
    print(f"clutter_removal round {r['round']} (seed {r['seed']}) of {args.url}: "
          + (f"SKIPPED: {r['skipped']}" if r["skipped"] else
             f"built from sub-stream {r['substream']} in {r['build_s']:.1f} s, {r['settle_steps']} settle steps"))
    for why in r["redraws"]:
        print(f"  abandoned {why}")
    print(f"  objects drawn: {r['objects']}")
    if not r["skipped"]:
        print(f"  placed: {', '.join(r['placed'])}")
        for n in r["notes"]:
            print(f"  note: {n}")
    for _src, aid, note in r["library"]["repaired"]:
        print(f"  library repaired {aid}: {note}")
    print(f"  reproduce: {r['command']}")
    return 0


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _print_labels(lab: dict[str, Any]) -> None:
    """Label counts, positive rates per labeler, analytic-vs-physics agreement and failure reasons."""
    g, a, su, pt = lab["grasps"], lab["agreement"], lab["suction"], lab["points"]
    if not (g["rows"] or su["rows"] or pt["rows"]):
        print("  labels: none (the spec has no labels section)")
        return
    if lab.get("scene_type"):
        print(f"  labels of {lab['scene_type']} scenes" + (f" ({lab['spec_name']})" if lab.get("spec_name") else "") + ":")
    print(f"  grasps: {g['rows']} rows; collision-free {_pct(g['collision_free_rate'])}, force closure at "
          f"mu <= {a['mu']} {_pct(g['force_closure_rate'])}, physics trials {g['physics_run']} "
          f"({_pct(g['physics_success_rate'])} held), final positives {_pct(g['success_rate'])}")
    if a["trials"]:
        print(f"  analytic vs physics: agree on {_pct(a['analytic_vs_physics'])} of {a['trials']} trials "
              f"(tp {a['tp']}, fp {a['fp']}, fn {a['fn']}, tn {a['tn']}) with the analytic label at mu <= {a['mu']}")
    ap = lab.get("agreement_at_pair_mu")
    if ap and ap["trials"]:
        print(f"  analytic vs physics at the SIMULATED pair mu (the friction each trial ran at): agree on "
              f"{_pct(ap['analytic_vs_physics'])} of {ap['trials']} trials "
              f"(tp {ap['tp']}, fp {ap['fp']}, fn {ap['fn']}, tn {ap['tn']})")
    reasons = {k: v for k, v in lab["outcomes"].items() if v and k not in ("NOT_RUN", "SUCCESS")}
    if reasons:
        print("  physics failure reasons: " + ", ".join(f"{k.lower()} {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])))
    if su["rows"]:
        obs = "" if su.get("observed") is None else f"on the observed surface {_pct(su['observed'] / su['rows'])}, "
        print(f"  suction: {su['rows']} points; {obs}score > 0.5 {_pct(su['score_gt_0.5'] / su['rows'])}, "
              f"approach blocked {_pct(su['collision'] / su['rows'])}, mean score {su['mean_score']:.3f}")
        if su.get("score_hist"):
            e = su["score_edges"]
            print("  suction score distribution: " + ", ".join(
                f"[{e[i]:.1f}, {e[i + 1]:.1f}{']' if i == len(e) - 2 else ')'} {_pct(c / su['rows'])}"
                for i, c in enumerate(su["score_hist"])))
    if pt["rows"]:
        gs = pt.get("graspable_object_share")
        gtxt = f", graspable (graspness > 0.1) {_pct(gs)} of object points" if gs is not None else ""
        print(f"  per-point: {pt['rows']} points; contact positives {_pct(pt['contact'] / pt['rows'])}, "
              f"mean graspness {pt['mean_graspness']:.3f}{gtxt}")


def _ranges(xs: Sequence[int]) -> str:
    if not xs:
        return "none"
    xs = sorted(xs)
    out, lo, prev = [], xs[0], xs[0]
    for x in xs[1:] + [None]:  # type: ignore[list-item]
        if x is not None and x == prev + 1:
            prev = x
            continue
        out.append(f"{lo}" if lo == prev else f"{lo}-{prev}")
        if x is not None:
            lo = prev = x
    return ",".join(out)


# ---------------------------------------------------------------------------------------------- validate

def _cmd_validate(args: argparse.Namespace) -> int:
    from graspfactory.factory.store import validate

    problems = validate(args.url, values=not args.schema_only)
    if args.json:
        print(json.dumps({"url": args.url, "ok": not problems, "problems": problems}, indent=1))
    else:
        for p in problems:
            print(p)
        if not problems:
            from graspfactory.factory.store import open_dataset
            ds = open_dataset(args.url)
            print(f"{args.url}: OK ({len(ds)} scenes in {len(ds.entries)} shards, {len(ds.failures)} recorded failures)")
        else:
            print(f"{args.url}: {len(problems)} problem(s)", file=sys.stderr)
    return 1 if problems else 0


# ---------------------------------------------------------------------------------------------- parser

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse's usage block is noise here)
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="graspfactory", description="Manufacture robotic-grasping datasets from a YAML scene spec: "
                "settled clutter in MuJoCo, depth views, TSDFs, grasp and suction labels, in Zarr shards.",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks (also a worker's) and debug logging; "
                   "accepted after the sub-command too")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    g = sub.add_parser("generate", help="generate a dataset from a scene spec (resumes an interrupted run)",
                       description="Generate scenes from SPEC into the dataset at --out. Rerunning resumes.",
                       epilog=GENERATE_EXIT + EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("spec", metavar="SPEC", help="YAML scene spec, e.g. scene_specs/quickstart.yaml")
    g.add_argument("--out", required=True, metavar="URL", help="dataset location: a path or an fsspec URL (s3://…)")
    g.add_argument("--scenes", type=int, metavar="N", help="number of scenes (overrides the spec's scenes); on an "
                   "existing dataset a larger N grows it (appends shards), a smaller one is refused")
    g.add_argument("--workers", type=int, default=1, metavar="N", help="parallel workers; > 1 runs on local Ray (default 1: serial)")
    g.add_argument("--address", metavar="ADDR", help="Ray cluster address (e.g. auto or ray://head:10001)")
    g.add_argument("--overwrite", action="store_true", help="replace a dataset of another spec at --out")
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a spec key before validation, e.g. --set camera.views=2 (repeatable)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--json", action="store_true", help="print the run summary as JSON")
    g.set_defaults(func=_cmd_generate)

    i = sub.add_parser("inspect", help="summary of a dataset (or one scene, or a picture of it)",
                       description="Spec, counts, failures by stage, rejected objects, rows per table, sizes, "
                       "time per stage. With --scene N: that scene; with --png FILE: a picture of it.")
    i.add_argument("url", metavar="URL")
    i.add_argument("--json", action="store_true", help="machine-readable summary")
    i.add_argument("--scene", type=int, metavar="N", help="global scene index")
    i.add_argument("--png", metavar="FILE", help="write a PNG: depth views, TSDF slice, object outlines, best grasps")
    i.add_argument("--clutter-round", type=int, metavar="N",
                   help="URL is a clutter_removal test dataset: rebuild round N as the evaluator does (the objects "
                        "drawn, the sub-stream that built, why others were abandoned)")
    i.add_argument("--seed", type=int, default=0, help="with --clutter-round: the cell's seed (default 0)")
    i.add_argument("--objects", type=int, default=5, help="with --clutter-round: objects per round (default 5)")
    i.add_argument("--build-retries", type=int, default=3, help="with --clutter-round: draws per sub-stream (3)")
    i.add_argument("--max-redraws", type=int, default=3, help="with --clutter-round: re-draw sub-streams (3)")
    i.set_defaults(func=_cmd_inspect)

    v = sub.add_parser("validate", help="schema and value checks; exit status 1 on any problem",
                       description="Check dtypes, shapes, offsets, finite values, quaternion norms and the manifest "
                       "against the shards. Prints one line per problem; exit 1 when there is any.")
    v.add_argument("url", metavar="URL")
    v.add_argument("--json", action="store_true")
    v.add_argument("--schema-only", action="store_true", help="skip the value checks (faster)")
    v.set_defaults(func=_cmd_validate)

    r = sub.add_parser("relabel", help="judge a dataset's grasps again with a spec's gripper and labels.grasps",
                       description="Keep DATA's scenes and grasp poses; write at --out a dataset whose grasp outcomes "
                       "(collision, force closure, trial) are SPEC's (docs/LABELERS.md). Rerunning resumes.",
                       epilog=RELABEL_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("data", metavar="DATA", help="source dataset (generated or converted)")
    r.add_argument("--spec", required=True, metavar="SPEC", help="YAML with gripper and labels (a scene spec will do)")
    r.add_argument("--out", required=True, metavar="URL", help="new dataset location")
    r.add_argument("--overwrite", action="store_true", help="replace a dataset of another spec at --out")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_relabel)

    for mod in SUBCOMMAND_MODULES:
        mod.register(sub)
    return p


def _route_mujoco_warnings() -> None:
    """MuJoCo prints warnings (e.g. an unstable step in a grasp trial) straight to stderr, in the middle of the
    progress bar. Send them to the ``mujoco`` logger at debug level instead (``--debug`` shows them): the code
    that steps the simulation reads MuJoCo's warning counters and records the consequence (a trial whose
    simulation diverged is stored as ``GraspOutcome.SIM_UNSTABLE``)."""
    try:
        import mujoco
    except ImportError:
        return
    log = logging.getLogger("mujoco")
    mujoco.set_mju_user_warning(lambda msg: log.debug("%s", str(msg).strip()))


def _split_debug(argv: list[str]) -> tuple[list[str], bool]:
    """``--debug`` is accepted anywhere before a ``--`` (``graspfactory --debug generate …`` or
    ``graspfactory generate … --debug``, as users type it): removed from the arguments, returned as a flag."""
    end = argv.index("--") if "--" in argv else len(argv)
    debug = "--debug" in argv[:end]
    return [a for i, a in enumerate(argv) if not (i < end and a == "--debug")], debug


def _print_worker_traceback(e: BaseException) -> None:
    """A failure that happened in a worker (executor ``TaskError``) carries the worker's traceback: print it."""
    tb = getattr(e, "traceback", "") or ""
    if tb:
        print("worker traceback (the cause, recorded where the task ran):\n" + tb.rstrip(), file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    argv, debug = _split_debug(list(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=logging.DEBUG if debug else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if args.command in ("generate", "convert", "relabel"):
        _route_mujoco_warnings()
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except _user_errors() as e:
        if debug:
            raise
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"graspfactory: error: {msg}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - one line for users; --debug for the traceback
        if debug:
            _print_worker_traceback(e)
            raise
        print(f"graspfactory: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''} (rerun with --debug "
              "for the traceback)", file=sys.stderr)
        return 1
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
