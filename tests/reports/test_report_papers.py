"""The papers' own published figures beside ours: a ``<model> [paper]`` row after our row of that model, with the
paper's source and caveat as its footnote, in md / csv / tex / html alike, never marked best, absent where we
have no row of that model; each figure is the one the paper prints (spot-checked against its table)."""

from __future__ import annotations

import io
import math

import pandas as pd
import pytest
from report_fixtures import write_cell

from graspfactory.benchmarks.results import ResultsWriter, open_results
from graspfactory.reports.build import write_report
from graspfactory.reports.papers import PAPERS, column_name, with_papers
from graspfactory.reports.render import csv as csv_r
from graspfactory.reports.render import html as html_r
from graspfactory.reports.render import latex as tex_r
from graspfactory.reports.render import markdown as md_r
from graspfactory.reports.tables import TABLES, build_table

VGN_ROW = ("vgn [paper]",)


@pytest.fixture
def clutter(result_set):
    return with_papers(build_table(TABLES.get("clutter"), [result_set]))


def test_paper_row_follows_ours_with_its_published_values(clutter, result_set) -> None:
    rows = [r[0] for r in clutter.rows]
    assert rows[rows.index("vgn") + 1] == "vgn [paper]"
    # Breyer et al. 2020, Table I, VGN at eps = 0.90: pile 62.3 / 46.4, packed 87.6 / 80.4
    got = {k: clutter.cells[(VGN_ROW, k)].mean for k in ("pile/GSR (%)", "pile/DR (%)", "packed/GSR (%)", "packed/DR (%)")}
    assert got == {"pile/GSR (%)": 62.3, "pile/DR (%)": 46.4, "packed/GSR (%)": 87.6, "packed/DR (%)": 80.4}
    assert not {k for r, k in clutter.best if r == VGN_ROW}            # the paper's number is never "best"
    assert clutter.best == build_table(TABLES.get("clutter"), [result_set]).best
    note = clutter.notes[clutter.marks[(VGN_ROW, "pile/GSR (%)")]]
    assert "Breyer et al. 2020" in note and "Table I" in note and "Caveat:" in note and "MuJoCo" in note


def test_every_format_prints_the_paper_row_and_caveat(clutter) -> None:
    md = md_r.render_table(clutter)
    assert "| vgn [paper] | 62.3<sup>" in md and "Caveat: PyBullet" in md and "not measured here" in md
    tex = tex_r.render_table(clutter)
    assert "vgn [paper] & \\num{62.3}\\textsuperscript{" in tex and "$\\varepsilon$ = 0.90" in tex
    html = html_r.render_table(clutter)
    assert "vgn [paper]" in html and "62.3<sup>" in html
    frame = pd.read_csv(io.StringIO(csv_r.render_table(clutter)))
    row = frame[frame["Method"] == "vgn [paper]"].iloc[0]
    assert row["packed/DR (%) mean"] == 80.4 and "Caveat:" in row["packed/DR (%) note"]
    assert not row["packed/DR (%) best"]


def test_no_paper_row_without_our_model(result_set) -> None:
    bt = build_table(TABLES.get("image"), [result_set])        # no grconvnet / transcnn in the tiny set
    assert with_papers(bt) is bt
    lat = build_table(TABLES.get("latency"), [result_set])     # rows are (model, device): no paper rows
    assert with_papers(lat) is lat


def test_an_unpublished_column_says_so(tmp_path) -> None:
    w = ResultsWriter.create(str(tmp_path / "r"), matrix={"name": "c"}, matrix_hash="m")
    for model, loss in (("contact_graspnet", 0.9), ("cgt", 0.8)):
        write_cell(w, "gn", model, 0, "contact_coverage", {("test_loss", "all"): loss, ("success", "all"): 0.5})
    w.consolidate()
    bt = with_papers(build_table(TABLES.get("cgn_vs_cgt"), [open_results(str(tmp_path / "r"))]))
    assert [r[0] for r in bt.rows] == ["cgt", "cgt [paper]", "contact_graspnet", "contact_graspnet [paper]"]
    assert bt.cells[(("cgt [paper]",), "Test loss")].mean == 0.75           # CGT paper, Table 3
    assert bt.cells[(("contact_graspnet [paper]",), "Forward (ms)")].mean == 113.64   # Table 7
    s = bt.cells[(("cgt [paper]",), "Success@top1 (%)")]
    assert s.empty and s.note.startswith("not published in the paper")


def test_the_papers_table_is_well_formed() -> None:
    for p in PAPERS:
        tdef = TABLES.get(p.table)
        labels = {c.label for c in tdef.columns}
        for k, v in p.values.items():
            assert column_name("", k.rsplit("/", 1)[-1]) in labels, (p.table, k)
            assert math.isfinite(v)
        assert p.source and p.caveat and "\n" not in p.caveat


def test_html_page_sets_the_paper_row_apart(results_dir, tmp_path) -> None:
    page = (write_report([results_dir], tmp_path / "h", formats=["html"], scenes=False).out / "index.html").read_text()
    assert "vgn [paper]" in page and "Caveat: PyBullet, the paper" in page
    assert html_r.PAPER_CSS.split(";")[0] in page                      # italic: not one of ours


def test_report_can_leave_papers_out(results_dir, tmp_path) -> None:
    with_p = write_report([results_dir], tmp_path / "a", formats=["md"], scenes=False)
    without = write_report([results_dir], tmp_path / "b", formats=["md"], scenes=False, papers=False)
    assert "vgn [paper]" in (with_p.out / "report.md").read_text()
    assert "[paper]" not in (without.out / "report.md").read_text()


def test_image_and_graspnet_rows_carry_their_tables_figures(tmp_path) -> None:
    w = ResultsWriter.create(str(tmp_path / "r"), matrix={"name": "i"}, matrix_hash="m")
    for model in ("grconvnet", "transcnn"):
        write_cell(w, "gn", model, 0, "rectangle", {("accuracy", "all"): 0.5})
    write_cell(w, "gn", "sgsin", 0, "graspnet_ap", {("ap", "seen"): 0.3, ("ap", "novel"): 0.1})
    w.consolidate()
    rs = open_results(str(tmp_path / "r"))
    img = with_papers(build_table(TABLES.get("image"), [rs]))
    # Niu et al., Table 2 (Cornell): GR-ConvNet 96.6 % / 2.8 ms, Trans-CNN 97.7 % / 4.5 ms
    assert img.cells[(("grconvnet [paper]",), "Accuracy (%)")].mean == 96.6
    assert img.cells[(("transcnn [paper]",), "Time (ms)")].mean == 4.5
    assert "Cornell" in img.notes[img.marks[(("grconvnet [paper]",), "Accuracy (%)")]]
    gn = with_papers(build_table(TABLES.get("graspnet"), [rs]))
    # SGSIN, Table I (RealSense): seen AP 68.97, novel AP 26.69; only the splits the table shows
    assert gn.cells[(("sgsin [paper]",), "seen/AP (%)")].mean == 68.97
    assert gn.cells[(("sgsin [paper]",), "novel/AP (%)")].mean == 26.69
    assert not any(c.group == "similar" for c in gn.columns)
