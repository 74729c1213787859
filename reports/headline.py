"""The headline table of a result set (models × primary metrics, one Markdown table) and the check that a
committed copy of it (e.g. the README's) still equals what ``graspfactory report`` renders (issue 25, item 3).

The headline is built from the report tables (:mod:`graspfactory.reports.tables`), so its numbers are theirs:
:data:`HEADLINE` names, per table, the metrics it takes (every column group of each: pile / packed, seen /
novel, one per device for latency). A committed copy may sit inside a larger Markdown file between
:data:`BEGIN` and :data:`END`; :func:`check_committed` compares that part (or the whole file when it has no
markers) with a fresh render, and :func:`splice` writes a fresh render between the markers.
"""

from __future__ import annotations

import difflib
import pathlib
from collections.abc import Sequence

from graspfactory.benchmarks.results import ResultSet, open_results
from graspfactory.reports.papers import column_name
from graspfactory.reports.render import markdown as md_r
from graspfactory.reports.scaling import by_training_size
from graspfactory.reports.tables import (
    NOT_APPLICABLE,
    TABLES,
    BuiltColumn,
    BuiltTable,
    Stat,
    build_table,
    footnote_letter,
    natural_key,
)

#: (table, metric labels without unit): the headline's columns, in order.
HEADLINE: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("clutter", ("GSR", "DR")),
    ("graspnet", ("AP",)),
    ("suction", ("Suction AP",)),
    ("image", ("Accuracy",)),
    ("cgn_vs_cgt", ("Test loss", "Success@top1")),
    ("latency", ("Forward median",)),
)
SHORT = {"clutter": "Clutter", "graspnet": "GraspNet", "suction": "Suction", "image": "Rectangle",
         "cgn_vs_cgt": "CGN", "latency": "Latency"}
BEGIN = "<!-- graspfactory headline: begin -->"
END = "<!-- graspfactory headline: end -->"


def _picked(bt: BuiltTable, labels: Sequence[str]) -> list[BuiltColumn]:
    return [c for c in bt.columns if column_name("", c.label) in labels]


def _by_model(bt: BuiltTable, col: BuiltColumn) -> list[tuple[str, str, BuiltColumn, dict[str, Stat], set[str]]]:
    """(key, header, column, model → stat, best models) for ``col``; a (model, device) table gives one per device."""
    if bt.row_names == ("model",):
        head = " ".join(x for x in (SHORT.get(bt.name, bt.name), col.group, col.label) if x)
        return [(f"{bt.name}:{col.key}", head, col, {r[0]: bt.cells[(r, col.key)] for r in bt.rows},
                 {r[0] for r in bt.rows if (r, col.key) in bt.best})]
    out = []
    for dev in sorted({r[1] for r in bt.rows}):
        rows = [r for r in bt.rows if r[1] == dev]
        head = f"{SHORT.get(bt.name, bt.name)} {col.label} {dev}"
        out.append((f"{bt.name}:{dev}/{col.key}", head, col, {r[0]: bt.cells[(r, col.key)] for r in rows},
                    {r[0] for r in rows if (r, col.key) in bt.best}))
    return out


def headline_table(sets: Sequence[ResultSet]) -> BuiltTable:
    """Models × headline metrics, every value a cell of a report table (mean ± std over seeds; best as there); a
    model trained on several training-set sizes has a row per size (:func:`.scaling.by_training_size`)."""
    sets = [by_training_size(rs) for rs in sets]
    parts = []
    for name, labels in HEADLINE:
        bt = build_table(TABLES.get(name), sets)
        if bt.rows:
            for col in _picked(bt, labels):
                parts += _by_model(bt, col)
    models = sorted({m for *_, stats, _ in parts for m in stats}, key=lambda m: natural_key((m,)))
    rows = tuple((m,) for m in models)
    notes: dict[str, str] = {}
    cells, marks, best, columns = {}, {}, set(), []
    for key, head, col, stats, top in parts:
        columns.append(BuiltColumn(key=key, group="", label=head, higher_is_better=col.higher_is_better,
                                   digits=col.digits))
        for m in models:
            st = stats.get(m, Stat(note=NOT_APPLICABLE))
            cells[((m,), key)] = st
            if st.empty:
                k = next((k for k, v in notes.items() if v == st.note), footnote_letter(len(notes)))
                notes[k] = st.note
                marks[((m,), key)] = k
            elif m in top:
                best.add(((m,), key))
    caption = ("Headline: each model's primary metrics (mean ± std over seeds), each a cell of the report table "
               "it is named after, where its protocol, datasets and counts are given. Best per column in bold.")
    return BuiltTable(name="headline", title="Headline results", caption=caption, row_names=("model",), rows=rows,
                      columns=tuple(columns), cells=cells, best=frozenset(best), notes=notes, marks=marks)


def _sets(results: Sequence[str | ResultSet] | str | ResultSet) -> list[ResultSet]:
    items = [results] if isinstance(results, str | ResultSet) else list(results)
    return [r if isinstance(r, ResultSet) else open_results(str(r)) for r in items]


def render_headline(results: Sequence[str | ResultSet] | str | ResultSet) -> str:
    """The headline table of ``results`` (urls or opened sets, pooled) as Markdown."""
    return md_r.render_table(headline_table(_sets(results)))


def committed_part(text: str) -> str:
    """The headline part of a committed Markdown text: between :data:`BEGIN` and :data:`END`, else all of it."""
    if BEGIN in text and END in text:
        text = text.split(BEGIN, 1)[1].split(END, 1)[0]
    return text.strip("\n") + "\n"


def check_committed(committed: str | pathlib.Path, results: Sequence[str | ResultSet] | str | ResultSet) -> str:
    """A unified diff (committed → fresh render) of the headline; empty when the committed table is current."""
    path = pathlib.Path(committed)
    old = committed_part(path.read_text(encoding="utf-8"))
    new = committed_part(render_headline(results))
    return "".join(difflib.unified_diff(old.splitlines(keepends=True), new.splitlines(keepends=True),
                                        fromfile=str(path), tofile="graspfactory report --headline"))


def splice(text: str, table: str) -> str:
    """``text`` with ``table`` between the markers (appended with the markers when ``text`` has none)."""
    block = f"{BEGIN}\n{table.strip(chr(10))}\n{END}"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        return head + block + rest.split(END, 1)[1]
    return text.rstrip("\n") + ("\n\n" if text.strip() else "") + block + "\n"
