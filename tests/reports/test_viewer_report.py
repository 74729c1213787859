"""The benchmark report's HTML page links one self-contained 3-D scene page per dataset its results name."""

from __future__ import annotations

import re

from report_fixtures import MATRIX, write_cell
from viewer_fixtures import write_one_box

from graspfactory.benchmarks.results import ResultsWriter
from graspfactory.reports.build import write_report
from graspfactory.reports.viewer.viser_scene import read_embedded_scene


def test_report_links_a_scene_page_per_dataset(tmp_path) -> None:
    data = write_one_box(str(tmp_path / "one-box.zarr"))
    res = str(tmp_path / "res")
    w = ResultsWriter.create(res, matrix=MATRIX, matrix_hash="m1", planned=[],
                             provenance={"git": "abc", "datasets": {
                                 "pile": {"url": data, "spec_hash": "aaaa", "scenes": 1},
                                 "packed": {"url": str(tmp_path / "moved.zarr"), "spec_hash": "bbbb"}}})
    write_cell(w, "pile", "vgn", 0, "clutter_removal", {("gsr", "all"): 0.8, ("dr", "all"): 0.7})
    w.consolidate()
    rep = write_report([res], tmp_path / "out", formats=["html"])
    assert "scenes/pile.html" in rep.files
    page = (tmp_path / "out" / "index.html").read_text()
    assert re.search(r'<a href="scenes/pile.html">pile</a> — one-box — scene 0', page)
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)
    msgs = read_embedded_scene((tmp_path / "out" / "scenes" / "pile.html").read_text())
    assert any(m.get("name") == "/grasps/labels" for m in msgs)
    assert not any(m.get("name") == "/grasps/predictions" for m in msgs)  # stored data only: nothing predicted
    assert any("scene page of dataset packed" in n and "moved.zarr" in n for n in rep.notes)
    rep2 = write_report([res], tmp_path / "out2", formats=["html"], scenes=False)
    assert not any(f.startswith("scenes/") for f in rep2.files)
