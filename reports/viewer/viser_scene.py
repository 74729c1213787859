"""The viewer's drawing side, on `viser <https://viser.studio>`_: a :class:`SceneModel` as viser scene nodes,
the GUI that filters it (served page), and the static one-file export.

viser ships its web client inside the wheel as one self-contained ``index.html`` (code, styles and its zstd
WebAssembly decoder inlined), so the served page and the exported file load with no network at all. The exported page carries a caption (``#gf-notes``): what is drawn,
what was left out (subsets) and the colour legend; the served page shows the same in its control panel.

Scene tree (names a test or a user can rely on)::

    /table                      the table slab (top at z = 0)
    /objects/<k>/mesh           object k's mesh at its pose;  /objects/<k>/hulls/<h>  its convex parts (hidden)
    /cloud                      the fused point cloud           /tsdf   the TSDF's zero surface (hidden)
    /cameras/<i>                the camera frusta
    /grasps/labels              labelled grasps: 3 instanced boxes each (palm, left, right finger)
    /grasps/predictions         the model's predicted grasps (with --run)
    /suction/cups, /suction/axes  suction cups and their approach axes
"""

from __future__ import annotations

import contextlib
import io
import math
import pathlib
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspfactory.reports.viewer import geometry as G
from graspfactory.reports.viewer.scene import TABLE_COLOR, GraspLayer, SceneModel

INSTALL_HINT = "the 3-D viewer needs viser: pip install 'viser>=1.1.1,<2' (a core dependency of graspfactory)"


class ViewerError(Exception):
    """The viewer cannot run (viser missing, bad option)."""


@dataclass(frozen=True)
class ViewOptions:
    """What the viewer draws at most per layer (evenly spaced subsets beyond, with a visible note) and the initial
    visibility of the optional layers. ``color_by``: ``outcome`` | ``mu`` | ``auto`` (outcome when the scene had
    physics trials, else μ*). ``camera_position`` / ``camera_look_at`` (m, world) and ``camera_fov`` (rad,
    vertical) set the initial view (default: from the front left, looking at the objects' centre, 50°)."""

    max_grasps: int = 3000
    max_suction: int = 2000
    show_hulls: bool = False
    show_tsdf: bool = False
    show_cloud: bool = True
    color_by: str = "auto"
    camera_position: tuple[float, float, float] | None = None
    camera_look_at: tuple[float, float, float] | None = None
    camera_fov: float = math.radians(50.0)

    def __post_init__(self) -> None:
        if self.max_grasps < 0 or self.max_suction < 0:
            raise ViewerError(f"max_grasps and max_suction must be >= 0, got {self.max_grasps}, {self.max_suction}")
        if self.color_by not in ("auto", "outcome", "mu"):
            raise ViewerError(f"color_by {self.color_by!r}: allowed auto, outcome, mu")


def _viser() -> Any:
    try:
        import viser
    except ImportError as e:  # pragma: no cover - viser is a core dependency
        raise ViewerError(INSTALL_HINT) from e
    return viser


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """viser prints a banner on start and a line on stop; the CLI prints its own."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def make_server(host: str = "127.0.0.1", port: int = 0) -> Any:
    """A viser server bound to ``host:port`` (0: any free port; a busy port moves to the next free one —
    :meth:`get_port` says which)."""
    viser = _viser()
    with _quiet():
        return viser.ViserServer(host=host, port=port, verbose=False, label="graspfactory view")


def stop_server(server: Any) -> None:
    with _quiet():
        server.stop()


@dataclass
class _Filters:
    max_mu: float
    show_never: bool
    min_score: float
    min_suction: float
    objects: set[int]
    outcomes: set[int]
    color_by: str
    max_grasps: int


class SceneViewer:
    """Draws ``model`` into ``server``'s scene; with ``gui`` also the controls (layer toggles, μ* / score sliders,
    per-object and per-outcome filters, a click panel showing the clicked grasp's row).

    ``shown[kind]`` holds the rows of the grasps drawn now (instance ``3 i + part`` of ``/grasps/<kind>`` belongs
    to row ``shown[kind][i]``).
    """

    def __init__(self, server: Any, model: SceneModel, options: ViewOptions | None = None, *, gui: bool = True) -> None:
        self.server = server
        self.model = model
        self.opts = options or ViewOptions()
        lab = model.labels
        finite = lab.min_mu[np.isfinite(lab.min_mu)]
        self.mu_top = float(finite.max()) if len(finite) else 1.0
        color_by = self.opts.color_by
        if color_by == "auto":
            color_by = "outcome" if lab.physics_run else "mu"
        pred = model.predictions
        smin = float(np.nanmin(pred.score)) if pred is not None and len(pred) else 0.0
        self.score_range = (smin, float(np.nanmax(pred.score)) if pred is not None and len(pred) else 1.0)
        self.filters = _Filters(max_mu=self.mu_top, show_never=True, min_score=smin, min_suction=0.0,
                                objects=set(range(-1, len(model.objects))), outcomes=set(range(len(G.OUTCOMES))),
                                color_by=color_by, max_grasps=self.opts.max_grasps)
        self.shown: dict[str, np.ndarray] = {}
        self.notes: dict[str, str] = {}
        self.selected: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._gui: dict[str, Any] = {}
        self._handles: dict[str, Any] = {}
        self._visible: dict[str, bool] = {}
        self._box_v, self._box_f = G.unit_box()
        self._set_camera()
        self._add_static()
        self.redraw()
        if gui:
            self._add_gui()

    # ------------------------------------------------------------------------------------------ scene
    def _set_camera(self) -> None:
        m = self.model
        d = max(m.extent, 0.2)
        cam = self.server.initial_camera
        o = self.opts
        look = np.asarray(o.camera_look_at if o.camera_look_at is not None else m.focus, np.float64)
        pos = np.asarray(o.camera_position if o.camera_position is not None
                         else m.focus + np.array([-0.45, -0.7, 0.65]) * d, np.float64)
        cam.look_at = tuple(float(x) for x in look)
        cam.position = tuple(float(x) for x in pos)
        cam.up = (0.0, 0.0, 1.0)
        cam.fov = float(o.camera_fov)

    def _add_static(self) -> None:
        sc, m = self.server.scene, self.model
        sc.set_up_direction("+z")
        # no environment map: viser fades the canvas in over many frames while it loads one (seconds under
        # software WebGL), and image-based lighting is the costliest part of a frame; plain lights, no shadows
        sc.configure_environment_map(hdri=None)
        sc.configure_default_lights(enabled=True, cast_shadow=False)
        sc.add_light_hemisphere("/light/sky", sky_color=(255, 255, 255), ground_color=(120, 120, 130), intensity=1.2)
        hs = self._handles
        hs["/table"] = sc.add_box("/table", color=TABLE_COLOR, dimensions=tuple(float(x) for x in m.table_size),
                   position=tuple(float(x) for x in m.table_center), cast_shadow=False)
        for o in m.objects:
            sc.add_frame(f"/objects/{o.index}", show_axes=False, wxyz=o.wxyz, position=o.position)
            hs[f"/objects/{o.index}/mesh"] = sc.add_mesh_simple(f"/objects/{o.index}/mesh", o.vertices, o.faces, color=o.color, cast_shadow=False)
            shades = G.colormap(np.linspace(0.2, 0.9, max(len(o.hulls), 1)), 0.0, 1.0)
            for h, (hv, hf) in enumerate(o.hulls):
                hs[f"/objects/{o.index}/hulls/{h}"] = sc.add_mesh_simple(f"/objects/{o.index}/hulls/{h}", hv, hf, color=tuple(int(c) for c in shades[h]),
                                   opacity=0.85, flat_shading=True, visible=self.opts.show_hulls, cast_shadow=False)
        if len(m.cloud_points):
            hs["/cloud"] = sc.add_point_cloud("/cloud", m.cloud_points, m.cloud_colors, point_size=0.0025, point_shape="circle",
                               visible=self.opts.show_cloud)
        if len(m.tsdf_faces):
            hs["/tsdf"] = sc.add_mesh_simple("/tsdf", m.tsdf_vertices, m.tsdf_faces, color=(160, 200, 235), opacity=0.55,
                               side="double", visible=self.opts.show_tsdf, cast_shadow=False)
        for c in m.cameras:
            hs[f"/cameras/{c.index}"] = sc.add_camera_frustum(f"/cameras/{c.index}", fov=c.fov, aspect=c.aspect, scale=0.04, thickness=0.0015,
                                  color=(40, 40, 40), wxyz=c.wxyz, position=c.position, cast_shadow=False)

    def _grasp_colors(self, layer: GraspLayer, rows: np.ndarray) -> np.ndarray:
        if layer.kind == "predictions":
            return G.colormap(layer.score[rows], *self.score_range, scale="prediction")
        if self.filters.color_by == "outcome":
            return G.OUTCOME_COLORS[layer.outcome[rows]]
        col = G.colormap(layer.min_mu[rows], 0.0, self.mu_top)
        col[layer.outcome[rows] == G.COLLISION] = G.OUTCOME_COLORS[G.COLLISION]
        return col

    def select(self, layer: GraspLayer) -> np.ndarray:
        """Rows of ``layer`` passing the current filters (before subsampling)."""
        f = self.filters
        if layer.kind == "predictions":
            return layer.select(min_score=f.min_score)
        rows = layer.select(objects=sorted(f.objects), outcomes=sorted(f.outcomes))
        mu = layer.min_mu[rows]
        keep = (mu <= f.max_mu + 1e-6) | (np.isinf(mu) & f.show_never)  # float32 μ*
        return rows[keep]

    def _draw_grasps(self, layer: GraspLayer | None) -> None:
        if layer is None:
            return
        name = f"/grasps/{layer.kind}"
        rows = self.select(layer)
        pick = rows[G.stratified_subsample(layer.outcome[rows], self.filters.max_grasps)]
        self.shown[layer.kind] = pick
        what = "predicted grasps" if layer.kind == "predictions" else "labelled grasps"
        self.notes[layer.kind] = (f"{what}: {len(pick):,} shown of {len(rows):,} passing the filters"
                                  + (f" (of {len(layer):,})" if len(rows) != len(layer) else "")
                                  + (f" — subset of at most {self.filters.max_grasps:,}, shared equally by the "
                                     "outcome classes, evenly spaced in each" if len(pick) < len(rows) else ""))
        if len(pick) == 0:
            with contextlib.suppress(Exception):
                self._handles.pop(name).remove()
            return
        inst = G.gripper_instances(self.model.gripper, layer.position[pick], layer.quat_xyzw[pick], layer.width[pick])
        colors = np.repeat(self._grasp_colors(layer, pick), 3, axis=0)
        h = self.server.scene.add_batched_meshes_simple(
            name, self._box_v, self._box_f, batched_wxyzs=inst.wxyz, batched_positions=inst.positions,
            batched_scales=inst.sizes, batched_colors=colors, cast_shadow=False, receive_shadow=False,
            flat_shading=True, lod="off", visible=self._visible.get(name, True))
        self._handles[name] = h
        kind = layer.kind

        @h.on_click
        def _(event: Any, kind: str = kind) -> None:
            if event.instance_index is not None:
                self.click(kind, int(event.instance_index))

    def _draw_suction(self) -> None:
        su = self.model.suction
        if len(su) == 0:
            return
        rows = np.flatnonzero(su.score >= self.filters.min_suction)
        pick = rows[G.subsample(len(rows), self.opts.max_suction)]
        self.shown["suction"] = pick
        self.notes["suction"] = (f"suction points: {len(pick):,} shown of {len(rows):,}"
                                 + (f" (of {len(su):,})" if len(rows) != len(su) else "")
                                 + (" — evenly spaced subset" if len(pick) < len(rows) else ""))
        sc = self.server.scene
        for n in ("/suction/cups", "/suction/axes"):
            with contextlib.suppress(Exception):
                self._handles.pop(n).remove()
        if len(pick) == 0:
            return
        r = self.model.cup_radius
        cv, cf = G.cup_mesh(r, r)
        col = G.colormap(su.score[pick], 0.0, 1.0)
        self._handles["/suction/cups"] = sc.add_batched_meshes_simple(
            "/suction/cups", cv, cf, batched_wxyzs=G.z_to_axis_wxyz(su.normal[pick]).astype(np.float32),
            batched_positions=su.point[pick].astype(np.float32), batched_colors=col, side="double",
            cast_shadow=False, receive_shadow=False, lod="off", visible=self._visible.get("/suction/cups", True))
        seg = np.stack([su.point[pick], su.point[pick] + su.normal[pick] * 4 * r], axis=1).astype(np.float32)
        self._handles["/suction/axes"] = sc.add_line_segments("/suction/axes", seg, np.repeat(col[:, None], 2, 1),
                                                              thickness=0.0012,
                                                              visible=self._visible.get("/suction/axes", True))
        cups = self._handles["/suction/cups"]

        @cups.on_click
        def _(event: Any) -> None:
            if event.instance_index is not None:
                self.click("suction", int(event.instance_index))

    def legend(self) -> str:
        if self.filters.color_by == "outcome":
            lab = "labels by outcome: green held, orange dropped, red collision, grey not run"
        else:
            lab = (f"labels by μ* (force closure from μ): dark 0 → yellow {self.mu_top:.2f}, grey never, "
                   "red collision")
        parts = [lab, "suction cups by score: dark 0 → yellow 1"]
        if self.model.predictions is not None:
            parts.append(f"predictions ({self.model.prediction_source}) by score: dark magenta low → pink high")
        return "; ".join(parts)

    def note_text(self) -> str:
        return "\n".join([self.model.title, *self.model.notes, *self.notes.values(), self.legend()])

    def redraw(self) -> None:
        """(Re)draw the grasp and suction layers for the current filters, and the note."""
        with self._lock:
            self._draw_grasps(self.model.labels)
            self._draw_grasps(self.model.predictions)
            self._draw_suction()
            if "notes" in self._gui:
                self._gui["notes"].content = self._notes_md()

    # ------------------------------------------------------------------------------------------ clicks
    def click(self, kind: str, instance: int) -> dict[str, Any]:
        """Select instance ``instance`` of layer ``kind`` (``labels``, ``predictions``: 3 instances per grasp;
        ``suction``: one per cup); returns the row shown in the click panel."""
        if kind == "suction":
            row = self.model.suction.row(int(self.shown["suction"][instance]))
            pos = np.asarray(row["point_m"])
            wxyz = G.z_to_axis_wxyz(np.asarray([row["normal"]]))[0]
        else:
            layer = self.model.labels if kind == "labels" else self.model.predictions
            assert layer is not None
            i = int(self.shown[kind][instance // 3])
            row = layer.row(i, self.model.object_names)
            pos = layer.position[i]
            wxyz = np.asarray(layer.quat_xyzw[i])[[3, 0, 1, 2]]
        self.selected = row
        self.server.scene.add_frame("/selected", axes_length=0.03, axes_radius=0.0015, wxyz=wxyz,
                                    position=tuple(float(x) for x in pos))
        if "selection" in self._gui:
            self._gui["selection"].content = self._row_md(row)
        return row

    @staticmethod
    def _row_md(row: dict[str, Any]) -> str:
        return "\n".join(f"- **{k}**: `{v}`" for k, v in row.items())

    def _notes_md(self) -> str:
        return "\n\n".join([f"**{self.model.title}**", *self.model.notes, *self.notes.values(), self.legend()])

    # ------------------------------------------------------------------------------------------ GUI
    def _add_gui(self) -> None:
        gui, m, f = self.server.gui, self.model, self.filters
        self._gui["notes"] = gui.add_markdown(self._notes_md())
        with gui.add_folder("Layers"):
            def toggle(label: str, names: list[str], initial: bool) -> None:
                cb = gui.add_checkbox(label, initial)

                @cb.on_update
                def _(_: Any) -> None:
                    for n in names:
                        self._visible[n] = bool(cb.value)
                        with contextlib.suppress(KeyError):
                            self._node(n).visible = cb.value

            toggle("objects", [f"/objects/{o.index}/mesh" for o in m.objects], True)
            toggle("convex parts", [f"/objects/{o.index}/hulls/{h}" for o in m.objects for h in range(len(o.hulls))],
                   self.opts.show_hulls)
            toggle("point cloud", ["/cloud"], self.opts.show_cloud)
            toggle("TSDF surface", ["/tsdf"], self.opts.show_tsdf)
            toggle("cameras", [f"/cameras/{c.index}" for c in m.cameras], True)
            toggle("table", ["/table"], True)
            toggle("labelled grasps", ["/grasps/labels"], True)
            if m.predictions is not None:
                toggle("predicted grasps", ["/grasps/predictions"], True)
            toggle("suction", ["/suction/cups", "/suction/axes"], True)
        with gui.add_folder("Grasps"):
            color = gui.add_dropdown("colour labels by", ("outcome", "mu"), initial_value=f.color_by)
            top = math.ceil(max(self.mu_top, 0.05) / 0.05 - 1e-4) * 0.05  # the slider's grid holds the largest μ*
            mu = gui.add_slider("μ* at most", 0.0, round(top, 2), 0.05, round(top, 2),
                                hint="show grasps in force closure at this friction or less")
            never = gui.add_checkbox("never in force closure", True, hint="grasps with μ* = inf")
            outs = [gui.add_checkbox(name, True) for name in G.OUTCOMES]
            cap = gui.add_number("at most (per layer)", f.max_grasps, min=0, max=200000, step=500)
            score = None
            if m.predictions is not None and len(m.predictions):
                lo, hi = self.score_range
                step = max((hi - lo) / 100, 1e-4)
                score = gui.add_slider("prediction score at least", float(lo), float(max(hi, lo + step)), float(step),
                                       float(lo))
        with gui.add_folder("Grasps on objects", expand_by_default=False):
            objs = {-1: gui.add_checkbox("-1: table / unknown", True)}
            for o in m.objects:
                objs[o.index] = gui.add_checkbox(f"{o.index}: {o.name}", True)
        with gui.add_folder("Suction"):
            suc = gui.add_slider("score at least", 0.0, 1.0, 0.01, 0.0)
        with gui.add_folder("Selection"):
            self._gui["selection"] = gui.add_markdown("click a grasp or a suction cup")

        def update(_: Any) -> None:
            f.color_by = color.value
            f.max_mu = float(mu.value)
            f.show_never = bool(never.value)
            f.outcomes = {i for i, c in enumerate(outs) if c.value}
            f.max_grasps = max(0, int(cap.value))
            f.objects = {k for k, c in objs.items() if c.value}
            f.min_suction = float(suc.value)
            if score is not None:
                f.min_score = float(score.value)
            self.redraw()

        for h in [color, mu, never, cap, suc, *outs, *objs.values(), *([score] if score is not None else [])]:
            h.on_update(update)

    def _node(self, name: str) -> Any:
        if name in self._handles:
            return self._handles[name]
        raise KeyError(name)


def export_html(model: SceneModel, options: ViewOptions | None = None) -> tuple[str, SceneViewer]:
    """One self-contained HTML page of the scene (viser's client with the scene embedded): opens from disk with no
    server and no network. Returns the page and the viewer that drew it (its ``shown`` / ``notes``)."""
    server = make_server()
    try:
        viewer = SceneViewer(server, model, options, gui=False)
        html = server.get_scene_serializer().as_html()
    finally:
        stop_server(server)
    return _with_notes(html, viewer.note_text()), viewer


#: The static page's caption: what is drawn, what was left out, the colour legend (the served page shows the same
#: text in its control panel).
NOTES_STYLE = ("position:fixed;left:8px;bottom:8px;max-width:52em;background:rgba(255,255,255,0.88);color:#222;"
               "font:12px/1.4 system-ui,sans-serif;padding:6px 9px;border-radius:4px;z-index:1000;"
               "white-space:pre-wrap;pointer-events:none;box-shadow:0 1px 3px rgba(0,0,0,0.2)")


def _with_notes(html: str, text: str) -> str:
    import html as _html

    div = f'<div id="gf-notes" style="{NOTES_STYLE}">{_html.escape(text)}</div>'
    at = html.rfind("</body>")
    return html[:at] + div + html[at:] if at >= 0 else html + div


def write_html(model: SceneModel, out: str | pathlib.Path, options: ViewOptions | None = None,
               default_name: str = "scene.html") -> pathlib.Path:
    """Write :func:`export_html` to ``out``: a file ending in ``.html``, else a folder (created) that gets
    ``default_name``. Returns the file written."""
    p = pathlib.Path(out)
    if p.suffix.lower() not in (".html", ".htm"):
        p.mkdir(parents=True, exist_ok=True)
        p = p / default_name
    else:
        p.parent.mkdir(parents=True, exist_ok=True)
    html, _ = export_html(model, options)
    p.write_text(html, encoding="utf-8")
    return p


def serve(model: SceneModel, options: ViewOptions | None = None, *, host: str = "127.0.0.1",
          port: int = 8080) -> tuple[Any, SceneViewer]:
    """Start a viser server showing ``model`` with its GUI; returns ``(server, viewer)``. The server runs in its
    own threads until :func:`stop_server`. ``port`` 0 picks a free port; a busy one moves to the next free one."""
    if not 0 <= port < 65536:
        raise ViewerError(f"port {port}: must be in 0-65535 (0 picks a free port)")
    server = make_server(host, port)
    viewer = SceneViewer(server, model, options, gui=True)
    return server, viewer


def scene_state_summary(viewer: SceneViewer) -> dict[str, Any]:
    """What is drawn, in plain numbers (for tests and ``--json``): per grasp layer the rows shown and the world
    centres of their palm and finger boxes."""
    out: dict[str, Any] = {"notes": dict(viewer.notes)}
    for kind, rows in viewer.shown.items():
        out[kind] = {"rows": [int(r) for r in rows]}
    return out


def read_embedded_scene(html: str) -> list[dict[str, Any]]:
    """The scene messages embedded in an exported page (viser's ``.viser`` format inside
    ``window.__VISER_EMBED_DATA__``), binary arrays as flat numpy arrays — what the browser will draw, for tests
    and for checking a page without opening it."""
    import base64
    import re

    import msgspec
    import zstandard

    m = re.search(r'window\.__VISER_EMBED_DATA__="([^"]+)"', html)
    if m is None:
        raise ViewerError("not an exported viewer page: no embedded scene data")
    raw = base64.b64decode(m.group(1))
    size = int.from_bytes(raw[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    meta = msgspec.msgpack.decode(inner[8:8 + n])
    off, bufs = 8 + n, []
    for length in meta["binaryBufferLengths"]:
        off += (8 - off % 8) % 8
        bufs.append(inner[off:off + length])
        off += length

    def fill(x: Any) -> Any:
        if isinstance(x, dict):
            if "__binary_index" in x and "dtype" in x:
                return np.frombuffer(bufs[x["__binary_index"]], dtype=np.dtype(x["dtype"]))
            return {k: fill(v) for k, v in x.items()}
        if isinstance(x, list):
            return [fill(v) for v in x]
        return x

    return [fill(msg) for _, msg in meta["messages"]]
