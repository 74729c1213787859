# ruff: noqa: T201  (a command line prints its results)
"""``graspfactory view``: one stored scene in 3-D in the browser — served on localhost with its controls, or
exported as one HTML file that opens from disk with no server and no network.

This is the CLI layer: with ``--run`` it loads the trained run (or names an analytic baseline) and predicts the
scene, as ``graspfactory predict`` does, and hands the predicted grasps to the viewer, which only draws.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time
from typing import Any

EPILOG = """\
examples:
  graspfactory view data/pile.zarr --scene 3                      # serve on http://127.0.0.1:8080 (Ctrl-C stops)
  graspfactory view data/pile.zarr --scene 3 --run runs/vgn       # the model's predicted grasps beside the labels
  graspfactory view data/pile.zarr --scene 3 --run antipodal      # an analytic baseline needs no run directory
  graspfactory view data/pile.zarr --scene 3 --html scene3.html   # one self-contained page: no server, no network
  graspfactory view data/pile.zarr --scene 3 --html pages/        # a folder: pages/<dataset>-scene0003.html
  graspfactory view data/pile.zarr --scene 3 --png scene3.png     # a screenshot through headless Chromium
  graspfactory view data/pile.zarr --scene 3 --png ui.png --served --json   # the served page; timings as JSON

The page shows the table, the objects (their convex parts on a toggle), the fused point cloud, the TSDF surface
(toggle), the camera frusta, the labelled grasps drawn as the dataset's gripper at the stored opening — coloured
by outcome (green held, orange dropped, red collision, grey not run) or, without physics trials, by the friction
μ* from which they hold — suction cups with their approach axes coloured by score, and with --run the predicted
grasps (dark magenta to pink by score). Served, it has sliders on μ* and the prediction score, filters per outcome and
per object, and clicking a grasp or a cup shows its stored row. Layers holding more than --max-grasps /
--max-suction items show an evenly spaced subset, and the page says so.
"""


class ViewUsageError(Exception):
    """Bad command-line input (exit 2)."""


def _predict(run: str, url: str, scene: int, view: int, precision: str) -> tuple[Any, str]:
    """The run's (or baseline's) predicted grasps for the scene, and a label naming the run."""
    from graspfactory.factory.store import open_dataset
    from graspfactory.models.base import Observation
    from graspfactory.models.cli import model_for_predict
    from graspfactory.models.precision import predict_with_plan
    from graspfactory.reports.viewer.scene import prediction_layer

    model, ck = model_for_predict(run)
    rec = open_dataset(url).by_scene_index(scene)
    if rec.views.num_views and not 0 <= view < rec.views.num_views:
        raise ViewUsageError(f"--view {view} out of range: the scene has {rec.views.num_views} views")
    pred = predict_with_plan(model, Observation.from_record(rec, view=view), precision)
    g = pred.grasps
    label = f"{ck.get('model_name', run)}" + (f" step {ck['step']}" if ck.get("step") else "")
    return prediction_layer(g.position, g.quat_xyzw, g.width, g.score), label


def _cmd_view(args: argparse.Namespace) -> int:
    from graspfactory.reports.viewer.scene import dataset_scene
    from graspfactory.reports.viewer.viser_scene import ViewerError, ViewOptions

    try:
        opts = ViewOptions(max_grasps=args.max_grasps, max_suction=args.max_suction, show_hulls=args.hulls,
                           show_tsdf=args.tsdf, show_cloud=not args.no_cloud, color_by=args.color_by)
        if args.max_points < 0:
            raise ViewUsageError(f"--max-points must be >= 0, got {args.max_points}")
        if not 0 <= args.port < 65536:
            raise ViewUsageError(f"--port {args.port}: must be in 0-65535 (0 picks a free port)")
        t0 = time.perf_counter()
        pred, source = (None, "")
        if args.run:
            pred, source = _predict(args.run, args.data, args.scene, args.view, args.precision)
        model = dataset_scene(args.data, args.scene, predictions=pred, prediction_source=source,
                              max_points=args.max_points)
        t_load = time.perf_counter() - t0
    except (ViewUsageError, ViewerError, KeyError, FileNotFoundError, ValueError, IndexError, RuntimeError) as e:
        msg = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
        print(f"graspfactory view: error: {msg}", file=sys.stderr)
        return 2
    if args.html or args.png:
        return _export(args, model, opts, t_load)
    return _serve(args, model, opts, t_load)


def _default_name(args: argparse.Namespace) -> str:
    stem = pathlib.Path(str(args.data).rstrip("/")).name.removesuffix(".zarr") or "scene"
    return f"{stem}-scene{args.scene:04d}.html"


def _export(args: argparse.Namespace, model: Any, opts: Any, t_load: float) -> int:
    import tempfile

    from graspfactory.reports.viewer.viser_scene import export_html

    t0 = time.perf_counter()
    html, viewer = export_html(model, opts)
    written = []
    if args.html:
        p = pathlib.Path(args.html)
        if p.suffix.lower() not in (".html", ".htm"):
            p.mkdir(parents=True, exist_ok=True)
            p = p / _default_name(args)
        else:
            p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(html, encoding="utf-8")
        written.append(p)
    t_export = time.perf_counter() - t0
    page_info: dict[str, Any] = {}
    if args.png:
        from graspfactory.reports.viewer.browser import BrowserError, open_page
        from graspfactory.reports.viewer.viser_scene import serve, stop_server

        with tempfile.TemporaryDirectory() as tmp:
            try:
                if args.served:
                    server, _ = serve(model, opts, port=0)
                    try:
                        res = open_page(f"http://127.0.0.1:{server.get_port()}", width=args.width, height=args.height)
                    finally:
                        stop_server(server)
                else:
                    page = pathlib.Path(tmp) / "scene.html"
                    page.write_text(html, encoding="utf-8")
                    res = open_page(page.as_uri(), width=args.width, height=args.height)
            except BrowserError as e:
                print(f"graspfactory view: error: {e}", file=sys.stderr)
                return 2
        png = pathlib.Path(args.png)
        png.parent.mkdir(parents=True, exist_ok=True)
        png.write_bytes(res.png)
        written.append(png)
        page_info = {"served": bool(args.served), "load_s": res.load_s, "data_s": res.data_s, "errors": res.errors,
                     "external": res.external, "requests": len(res.requests), "ws_frames": res.ws_frames}
        for e in res.errors:
            print(f"  page console error: {e}", file=sys.stderr)
    if args.json:
        print(json.dumps({"files": [str(p) for p in written], "notes": viewer.notes, "load_s": t_load,
                          "export_s": t_export, "shown": {k: len(v) for k, v in viewer.shown.items()}, "page": page_info}, indent=1))
        return 0
    for line in [*model.notes, *viewer.notes.values()]:
        print(f"  {line}")
    for p in written:
        print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")
    return 0


def _serve(args: argparse.Namespace, model: Any, opts: Any, t_load: float) -> int:
    from graspfactory.reports.viewer.viser_scene import ViewerError, serve, stop_server

    try:
        server, viewer = serve(model, opts, host=args.host, port=args.port)
    except (ViewerError, OSError) as e:
        print(f"graspfactory view: error: {e}", file=sys.stderr)
        return 2
    port = server.get_port()
    for line in [*model.notes, *viewer.notes.values()]:
        print(f"  {line}")
    moved = f" (port {args.port} was busy)" if args.port and port != args.port else ""
    print(f"serving {model.title} at http://{args.host}:{port}{moved}; loaded in {t_load:.1f} s; Ctrl-C stops",
          flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        stop_server(server)
    return 0


def register(sub: Any) -> None:
    p = sub.add_parser("view", help="see a stored scene in 3-D in the browser: grasps, suction, predictions",
                       description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", metavar="DATA", help="dataset path or URL (what `graspfactory generate` wrote)")
    p.add_argument("--scene", type=int, required=True, metavar="N", help="scene index (see `graspfactory inspect`)")
    p.add_argument("--run", default=None, metavar="RUN",
                   help="also draw this trained run's predicted grasps (run directory or checkpoint, or an analytic "
                        "baseline: antipodal, random)")
    p.add_argument("--view", type=int, default=0, help="camera view the model observes with --run (default 0)")
    p.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16", "fp16"],
                   help="inference precision with --run (default auto)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080; 0 picks a free one)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--html", default=None, metavar="OUT",
                   help="write a self-contained page instead of serving: OUT.html, or a folder")
    p.add_argument("--png", default=None, metavar="OUT.png", help="write a screenshot (headless Chromium) instead")
    p.add_argument("--served", action="store_true", help="--png of the served page (with its controls) instead")
    p.add_argument("--width", type=int, default=1280, help="--png width, px")
    p.add_argument("--height", type=int, default=800, help="--png height, px")
    p.add_argument("--max-grasps", type=int, default=3000, metavar="K",
                   help="grasps drawn at most per layer; more show as an evenly spaced subset (default 3000)")
    p.add_argument("--max-suction", type=int, default=2000, metavar="K", help="suction cups drawn at most (2000)")
    p.add_argument("--max-points", type=int, default=60000, metavar="K", help="cloud points drawn at most (60000)")
    p.add_argument("--hulls", action="store_true", help="show the convex parts at start (a toggle when served)")
    p.add_argument("--tsdf", action="store_true", help="show the TSDF surface at start (a toggle when served)")
    p.add_argument("--no-cloud", action="store_true", help="hide the point cloud at start")
    p.add_argument("--color-by", default="auto", choices=["auto", "outcome", "mu"],
                   help="colour labelled grasps by outcome or by μ*; auto: outcome when the scene had physics "
                        "trials, else μ*")
    p.add_argument("--json", action="store_true", help="with --html/--png: print what was written as JSON")
    p.set_defaults(func=_cmd_view)
