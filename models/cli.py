# ruff: noqa: T201  (a CLI prints its output)
"""``graspfactory models | train | predict``: the model commands of the one CLI.

``factory.cli`` calls :func:`register` with its subparsers; each command sets ``func(args) -> int``.
Bad input (unknown model, bad ``--set``, missing run directory, checkpoint of another architecture)
prints one line on stderr and returns exit code 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from graspfactory.factory.core.tables import ColumnTable
    from graspfactory.models.base import Predictions

log = logging.getLogger(__name__)

#: Exceptions that mean "bad input" (one line on stderr, exit code 2) rather than a bug.
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, KeyError, FileNotFoundError, IndexError, RuntimeError)


def register(subparsers: Any) -> None:
    """Add the ``models``, ``train`` and ``predict`` subcommands to an argparse subparsers object."""
    p = subparsers.add_parser("models", help="list registered models (name, input kind, parameters full / lite)")
    p.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    p.set_defaults(func=cmd_models)

    p = subparsers.add_parser("train", help="train a registered model on a dataset (resumable)")
    p.add_argument("model", help="registered model name (see `graspfactory models`)")
    p.add_argument("--data", required=True, nargs="+", help="dataset URL(s) / path(s)")
    p.add_argument("--config", default="lite", help="model preset: full (the paper's) or lite (default)")
    p.add_argument("--out", required=True, help="run directory (resumed when it holds a checkpoint)")
    p.add_argument("--steps", type=int, default=None, help="total training steps (default: the preset's)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a model or train config key (model.KEY / train.KEY when ambiguous); repeatable")
    p.add_argument("--scenes", default=None, help="scene indices to train on, e.g. 0-99 or 0,3,5 (default: all)")
    p.add_argument("--workers", type=int, default=-1, metavar="N",
                   help="data-loading worker processes (default -1: one on a 2-core machine, else half the cores up "
                        "to 4; 0: load in the trainer's process); the weights do not depend on it")
    p.add_argument("--cache", default="auto", metavar="SIZE",
                   help="memory for decoded scenes (only the fields the model reads), e.g. 2G, 500M, off "
                        "(default auto: a quarter of the available memory, split between the workers)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (the bar shows step, loss, steps/s, the share of time spent waiting for "
                        "data and the ETA)")
    p.add_argument("--fresh", action="store_true", help="refuse to resume: fail if --out already has a checkpoint")
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser("predict", help="predict grasps for one scene with a trained run")
    p.add_argument("run_dir", help="run directory (or a checkpoint file), or the name of an analytic baseline "
                                   "(antipodal, random)")
    p.add_argument("--data", required=True, help="dataset URL / path")
    p.add_argument("--scene", type=int, required=True, help="scene index")
    p.add_argument("--view", type=int, default=0, help="camera view of the observation (image models)")
    p.add_argument("--top", type=int, default=10, help="grasps to print")
    p.add_argument("--png", default=None, help="write a picture of the predictions over the view's depth")
    p.add_argument("--json", action="store_true", help="print the predictions as JSON")
    p.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16", "fp16"],
                   help="inference precision (default auto: bf16 autocast on CPUs with AMX / AVX-512-BF16 and on "
                        "CUDA, else fp32); the plan is printed and stored in the predictions' provenance")
    p.set_defaults(func=cmd_predict)


def _fail(cmd: str, e: BaseException) -> int:
    msg = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
    print(f"graspfactory {cmd}: error: {msg.splitlines()[0] if msg else type(e).__name__}", file=sys.stderr)
    return 2


def parse_overrides(items: list[str]) -> dict[str, str]:
    out = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep or not k.strip():
            raise ValueError(f"--set {it!r}: expected KEY=VALUE")
        out[k.strip()] = v.strip()
    return out


def parse_indices(text: str | None) -> list[int] | None:
    if not text:
        return None
    out: list[int] = []
    for part in text.split(","):
        a, sep, b = part.partition("-")
        try:
            out.extend(range(int(a), int(b) + 1) if sep else [int(a)])
        except ValueError:
            raise ValueError(f"--scenes {text!r}: expected indices like 0-99 or 0,3,5") from None
    return out


def models_table() -> str:
    from graspfactory.models.registry import list_models

    rows = list_models()
    lines = [f"{'name':<18} {'input':<12} {'params full':>12} {'params lite':>12}"]
    for r in rows:
        lines.append(f"{r.name:<18} {r.input_kind:<12} {r.params_full:>12,} {r.params_lite:>12,}"
                     + (f"  ({r.error})" if r.error else ""))
    return "\n".join(lines)


def cmd_models(args: argparse.Namespace) -> int:
    from graspfactory.models.registry import list_models

    if getattr(args, "json", False):
        print(json.dumps([r.to_dict() for r in list_models()], indent=2))
    else:
        print(models_table())
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from graspfactory.models.trainer import CheckpointError, train

    try:
        out = Path(args.out)
        if args.fresh and (out / "checkpoints" / "last.pt").exists():
            raise ValueError(f"{out} already holds a checkpoint (drop --fresh to resume it)")
        data = args.data[0] if len(args.data) == 1 else list(args.data)
        from graspfactory.models.data import cache_budget

        cache = cache_budget(args.cache)  # a bad size fails here, before any model is built
        if args.workers < -1:
            raise ValueError(f"--workers {args.workers}: expected -1 (auto), 0 or a positive number")
        res = train(args.model, data, out, config=args.config, overrides=parse_overrides(args.overrides),
                    steps=args.steps, progress=not args.no_progress, indices=parse_indices(args.scenes),
                    workers=args.workers, cache=cache)
    except (CheckpointError, *USER_ERRORS) as e:
        return _fail("train", e)
    loss = res.last_metrics.get("loss")
    print(f"trained {args.model} steps {res.start_step} -> {res.step}" + (f", loss {loss:.4g}" if loss is not None else "")
          + f"; checkpoint {res.checkpoint}")
    return 0


def predictions_to_dict(pred: Predictions) -> dict[str, Any]:
    """``pred`` as JSON-ready lists: one dict per row of each table (grasps, suction, rectangles), plus the
    chosen effector, the provenance and the stats."""

    def table(t: ColumnTable) -> list[dict[str, Any]]:
        cols = t.to_columns()
        return [{k: np.asarray(v[i]).tolist() for k, v in cols.items()} for i in range(len(t))]

    return {"grasps": table(pred.grasps), "suction": table(pred.suction), "rectangles": table(pred.rectangles),
            "chosen_effector": pred.chosen_effector, "provenance": dict(pred.provenance),
            "stats": dict(getattr(pred, "stats", {}))}


def model_for_predict(run: str) -> tuple[Any, dict[str, Any]]:
    """A trained run (directory or checkpoint), or the registry name of an analytic baseline."""
    from graspfactory.models.trainer import load_model

    if not Path(run).exists():
        from graspfactory.models.base import MODELS
        from graspfactory.models.registry import build_model  # imports models.families: every family registered

        if run in MODELS:
            model = build_model(run, "lite")
            if not getattr(model, "trainable", True):
                return model, {"model_name": run, "step": 0}
            raise FileNotFoundError(f"{run!r} is a trainable model: give the run directory that "
                                    f"`graspfactory train {run} ... --out DIR` wrote")
    return load_model(run)


def cmd_predict(args: argparse.Namespace) -> int:
    from graspfactory.models.base import Observation
    from graspfactory.models.data import open_source
    from graspfactory.models.precision import predict_with_plan
    from graspfactory.models.trainer import CheckpointError

    try:
        model, ck = model_for_predict(args.run_dir)
        ds = open_source(args.data)
        if not 0 <= args.scene < len(ds):
            raise IndexError(f"--scene {args.scene} out of range: the dataset has {len(ds)} scenes")
        record = ds[args.scene]
        if not 0 <= args.view < record.views.num_views:
            raise IndexError(f"--view {args.view} out of range: the scene has {record.views.num_views} views")
        from graspfactory.models.closing import dataset_gripper

        pred = predict_with_plan(model, Observation.from_record(record, view=args.view),
                                 getattr(args, "precision", "auto"), stats=True, gripper=dataset_gripper(ds))
        if args.png:
            render_png(record, args.view, pred, Path(args.png), title=f"{ck['model_name']} scene {args.scene}")
    except (CheckpointError, *USER_ERRORS) as e:
        return _fail("predict", e)
    if args.json:
        print(json.dumps(predictions_to_dict(pred)))
        return 0
    g = pred.grasps
    print(f"{ck['model_name']} (step {ck['step']}): {len(g)} grasps, {len(pred.suction)} suction points, "
          f"{len(pred.rectangles)} rectangles" + (f", chooses {pred.chosen_effector}" if pred.chosen_effector else ""))
    prov = pred.provenance
    if prov:
        print(f"precision {prov.get('precision')} (requested {prov.get('requested')}"
              + (", channels_last" if prov.get("channels_last") else "") + f"): {prov.get('reason', '')}")
    bf = pred.stats.get("between_fingers") if hasattr(pred, "stats") else None
    if bf and bf["proposals"]:
        print(f"between the fingers: {bf['closing']} of {bf['proposals']} grasps ({100 * bf['share']:.0f}%) hold an "
              f"observed object point ({bf['source']}, {bf['gripper']} hand, >= {bf['min_points']} points); the "
              f"top-scored one {'does' if bf['top'] else 'does NOT (it closes on air)'}")
    if len(g):
        print(f"{'#':>3} {'x':>8} {'y':>8} {'z':>8} {'approach':>24} {'width':>7} {'score':>7}")
        from graspfactory.factory.core.frames import quat_to_matrix

        R = quat_to_matrix(g.quat_xyzw)
        for i in range(min(len(g), args.top)):
            a = R[i][:, 2]
            print(f"{i:>3} {g.position[i, 0]:8.4f} {g.position[i, 1]:8.4f} {g.position[i, 2]:8.4f} "
                  f"({a[0]:6.2f},{a[1]:6.2f},{a[2]:6.2f}) {g.width[i]:7.4f} {g.score[i]:7.3f}")
    if args.png:
        print(f"wrote {args.png}")
    return 0


def render_png(record: Any, view: int, pred: Any, path: Path, title: str = "") -> None:
    """Depth of ``view`` with the predicted grasps projected (jaw line + centre), rectangles and suction points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from graspfactory.factory.core.frames import quat_to_matrix

    v = record.views
    K, T = v.K, v.T_world_cam[view]
    T_cw = np.linalg.inv(T)

    def project(p: np.ndarray) -> np.ndarray:
        q = p @ T_cw[:3, :3].T + T_cw[:3, 3]
        z = np.where(np.abs(q[:, 2]) < 1e-9, 1e-9, q[:, 2])
        return np.stack([K[0, 0] * q[:, 0] / z + K[0, 2], K[1, 1] * q[:, 1] / z + K[1, 2]], axis=1)

    fig, ax = plt.subplots(figsize=(8, 6))
    d = np.where(v.depth[view] > 0, v.depth[view], np.nan)
    ax.imshow(d, cmap="gray_r")
    g = pred.grasps
    if len(g):
        R = quat_to_matrix(g.quat_xyzw)
        c = np.asarray(g.position, np.float64)
        half = 0.5 * np.asarray(g.width, np.float64)[:, None] * R[:, :, 0]
        a, b, cc = project(c - half), project(c + half), project(c)
        s = np.asarray(g.score, np.float64)
        colors = plt.cm.viridis((s - s.min()) / (np.ptp(s) + 1e-9))
        for i in range(len(g)):
            ax.plot([a[i, 0], b[i, 0]], [a[i, 1], b[i, 1]], "-", color=colors[i], lw=2)
        ax.scatter(cc[:, 0], cc[:, 1], c=colors, s=12, zorder=3)
    r = pred.rectangles
    for i in range(len(r)):
        th, w, ln = float(r.angle[i]), float(r.width[i]), float(r.length[i])
        e1 = np.array([np.cos(th), -np.sin(th)]) * w / 2
        e2 = np.array([np.sin(th), np.cos(th)]) * ln / 2
        corners = np.array([r.center[i] + e1 + e2, r.center[i] + e1 - e2, r.center[i] - e1 - e2, r.center[i] - e1 + e2,
                            r.center[i] + e1 + e2])
        ax.plot(corners[:, 0], corners[:, 1], "r-", lw=1)
    su = pred.suction
    if len(su):
        p = project(np.asarray(su.point, np.float64))
        ax.scatter(p[:, 0], p[:, 1], marker="x", c="tab:orange", s=16)
    ax.set_xlim(0, d.shape[1])
    ax.set_ylim(d.shape[0], 0)
    ax.set_title(title or "predictions")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (the project's entry point is ``factory.cli:main``)."""
    parser = argparse.ArgumentParser(prog="graspfactory")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
