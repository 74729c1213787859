"""The headline table (models × primary metrics) and the check that a committed copy equals what
``graspfactory report`` renders: against the tiny fixture always, against the committed reference results
(``benchmarks/reference/``) once they are in the repository."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

from graspfactory.reports.build import write_report
from graspfactory.reports.headline import BEGIN, END, check_committed, headline_table, render_headline, splice

ROOT = pathlib.Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "benchmarks" / "reference"
#: the committed results and the committed copies of their headline table (the README's between the markers)
REFERENCE_RESULTS = REFERENCE / "results"
REFERENCE_TABLES = (REFERENCE / "report" / "headline.md", ROOT / "README.md")


def test_headline_values_are_the_report_tables_cells(result_set) -> None:
    bt = headline_table([result_set])
    assert [r[0] for r in bt.rows] == ["cgn", "my_model&v2", "sgsin", "vgn"]
    assert bt.cells[(("vgn",), "clutter:pile/GSR (%)")].mean == pytest.approx(85.0)      # (0.80 + 0.90) / 2
    assert bt.cells[(("vgn",), "graspnet:novel/AP (%)")].mean == pytest.approx(20.0)
    assert bt.cells[(("vgn",), "latency:cpu: Test CPU/Forward median (ms)")].mean == 2.0
    assert (("vgn",), "clutter:pile/GSR (%)") in bt.best
    assert bt.notes[bt.marks[(("cgn",), "graspnet:seen/AP (%)")]] == "failed: RuntimeError: CUDA out of memory"
    md = render_headline([result_set])
    assert "| vgn | **85.0 ± 7.1** |" in md and "[paper]" not in md


def _committed(tmp_path, results_dir) -> pathlib.Path:
    rep = write_report([results_dir], tmp_path / "report", formats=["md"], scenes=False)
    return rep.out / "headline.md"


CASES = [pytest.param("fixture", id="fixture"),
         pytest.param("reference", id="reference", marks=pytest.mark.skipif(
             not REFERENCE_RESULTS.is_dir(),
             reason=f"{REFERENCE_RESULTS.relative_to(ROOT)} is not committed yet (issue 25, item 3)"))]


@pytest.mark.parametrize("case", CASES)
def test_committed_table_equals_the_rendered_one(case, tmp_path, results_dir) -> None:
    if case == "fixture":
        results, tables = results_dir, [_committed(tmp_path, results_dir)]
    else:
        results = str(REFERENCE_RESULTS)
        tables = [p for p in REFERENCE_TABLES if p.is_file() and (p.name != "README.md" or BEGIN in p.read_text())]
        assert tables, f"no committed headline table among {[str(p) for p in REFERENCE_TABLES]}"
    for t in tables:
        diff = check_committed(t, results)
        assert diff == "", f"{t} is stale: rerun `graspfactory report {results} --headline`\n{diff}"


def test_a_stale_table_shows_the_diff(tmp_path, results_dir) -> None:
    committed = _committed(tmp_path, results_dir)
    committed.write_text(committed.read_text().replace("85.0 ± 7.1", "86.0 ± 7.1"))
    diff = check_committed(committed, results_dir)
    assert "-| vgn | **86.0 ± 7.1**" in diff and "+| vgn | **85.0 ± 7.1**" in diff


def test_readme_markers_splice_and_check(tmp_path, results_dir) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# Tool\n\nIntro.\n\n## Results\n\nold table\n")
    text = splice(readme.read_text(), "stale")
    text = splice(text, render_headline(results_dir))                  # the second splice replaces the first
    readme.write_text(text + "\nMore text.\n")
    assert text.count(BEGIN) == 1 and "stale" not in text and text.startswith("# Tool\n")
    assert check_committed(readme, results_dir) == ""
    exe = [sys.executable, "-m", "graspfactory.factory", "report", results_dir]
    ok = subprocess.run(exe + ["--check-headline", str(readme)], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    readme.write_text(readme.read_text().replace(END, "| extra | row |\n" + END))
    bad = subprocess.run(exe + ["--check-headline", str(readme)], capture_output=True, text=True)
    assert bad.returncode == 1 and "-| extra | row |" in bad.stderr
    out = subprocess.run(exe + ["--headline"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout == render_headline(results_dir)
