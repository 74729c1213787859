"""The viewer in a real headless Chromium (Debian ``chromium``): the static export opened from disk and the served
page load with no console errors and no request leaving the machine, the screenshot is not blank, the gripper of a
known grasp is drawn where its pose projects, and clicking it on the served page selects its row."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest
from PIL import Image
from viewer_fixtures import EYE, FOV, GRASP_POS, GRASP_WIDTH, LOOK, TOP_DOWN, one_box_record

from graspfactory.labelers.gripper import preset
from graspfactory.reports.viewer import geometry as G
from graspfactory.reports.viewer.scene import scene_model
from graspfactory.reports.viewer.viser_scene import ViewOptions, serve, stop_server, write_html

OPTS = ViewOptions(color_by="outcome", show_cloud=False, max_suction=0, camera_position=EYE, camera_look_at=LOOK,
                   camera_fov=FOV)


@pytest.fixture(scope="module")
def browser():
    if shutil.which("chromium") is None and shutil.which("chromium-browser") is None:
        pytest.skip("chromium not installed (Debian package `chromium`; scripts/install.sh installs it)")
    from graspfactory.reports.viewer import browser as B
    return B


def _palm_pixel(canvas) -> np.ndarray:
    """Where the palm's centre of the known grasp projects in the page (CSS px)."""
    left, top, w, h = canvas
    palm = TOP_DOWN @ preset("franka").boxes(GRASP_WIDTH)[0][2] + GRASP_POS
    px = G.project_look_at([palm], EYE, LOOK, [0, 0, 1], FOV, w, h)[0]
    return px + [left, top]


def _green(png: bytes) -> np.ndarray:
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int32)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return (g > 70) & (g > r + 35) & (g > b + 35)  # the "held" green under any shading


def _check_page(res, served: bool) -> None:
    assert not res.errors, res.errors
    assert res.external == [], f"requests left the machine: {res.external}"
    assert res.requests and all(u.startswith(("file:", "data:", "blob:", "http://127.0.0.1", "ws://127.0.0.1"))
                                for u in res.requests)
    if served:
        assert res.ws_frames > 0
    a = np.asarray(Image.open(io.BytesIO(res.png)).convert("L"), dtype=np.float32)
    assert a.std() > 10 and (a < 120).mean() > 0.002, "screenshot is blank"
    green = _green(res.png)
    assert green.sum() > 300, "no gripper drawn"
    x, y = np.rint(_palm_pixel(res.canvas)).astype(int)
    win = green[y - 6:y + 7, x - 6:x + 7]
    assert win.mean() > 0.5, f"the gripper is not where its pose projects (palm at {x}, {y})"
    if not served:  # (the served page's panel and axes gizmo have green bits of their own)
        ys, xs = np.nonzero(green)
        # every green pixel belongs to the one gripper: all within its projected footprint around the palm
        assert np.abs(xs - x).max() < 0.3 * res.canvas[2] and np.abs(ys - y).max() < 0.4 * res.canvas[3]


def test_static_export_opens_from_disk(browser, tmp_path) -> None:
    page = write_html(scene_model(one_box_record(), preset("franka")), tmp_path / "one-box.html", OPTS)
    res = browser.open_page(page.as_uri(), width=1000, height=700)
    (tmp_path / "shot.png").write_bytes(res.png)
    _check_page(res, served=False)


@pytest.mark.slow
def test_served_page_and_click(browser) -> None:
    server, viewer = serve(scene_model(one_box_record(), preset("franka")), OPTS, port=0)
    try:
        url = f"http://127.0.0.1:{server.get_port()}"
        # the click lands on the palm: the server selects the grasp's row
        probe = browser.open_page(url, width=1000, height=700)
        _check_page(probe, served=True)
        res = browser.open_page(url, width=1000, height=700, click=tuple(_palm_pixel(probe.canvas)))
        assert not res.errors, res.errors
        assert viewer.selected is not None and viewer.selected["row"] == 0
        assert viewer.selected["outcome"] == "held" and viewer.selected["width_m"] == GRASP_WIDTH
    finally:
        stop_server(server)
