"""Write a whole report: ``report.md``, ``headline.md`` (models × primary metrics, :mod:`.headline`),
``tables/<name>.csv`` and ``.tex``, ``figures/<name>.png`` and ``.svg``,
``index.html`` and ``scenes/<dataset>.html`` (one stored scene of each dataset the results name, drawn by the 3-D
viewer as a self-contained page) — from one or more result sets (pooled: mean ± std over seeds and runs), optionally with
delta tables against labelled baselines (``--compare LABEL=DIR``).

Only the HTML page carries the generation time (in its provenance section); md, csv and tex are functions of
the results alone, so the same results give byte-identical files.
"""

from __future__ import annotations

import datetime as _dt
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import jinja2

from graspfactory.benchmarks.results import ResultsError, ResultSet, open_results
from graspfactory.reports.figures import make_all, save
from graspfactory.reports.headline import headline_table
from graspfactory.reports.papers import with_papers
from graspfactory.reports.provenance import Provenance, summarize
from graspfactory.reports.render import csv as csv_r
from graspfactory.reports.render import html as html_r
from graspfactory.reports.render import latex as tex_r
from graspfactory.reports.render import markdown as md_r
from graspfactory.reports.render.markdown import md_escape
from graspfactory.reports.scaling import by_training_size
from graspfactory.reports.tables import TABLES, BuiltTable, build_all, build_table, delta_table

FORMATS = ("md", "csv", "tex", "html", "png", "svg")

_ENV = jinja2.Environment(autoescape=False, keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                          undefined=jinja2.StrictUndefined)
REPORT_MD = _ENV.from_string("""\
# {{ title }}

Result sets: {{ urls | join(", ") }}.

## Tables

{% for t in tables %}
{{ t }}
{% endfor %}
{% for s in skipped %}
- {{ s }}
{% endfor %}
{% if figures or figure_notes %}

## Figures

{% for f in figures %}
![{{ f }}](figures/{{ f }}.png)

{% endfor %}
{% for s in figure_notes %}
- {{ s }}
{% endfor %}
{% endif %}

## Provenance

{% for p in provenance %}
### `{{ p.url }}`

{% for k, v in p.items %}
- **{{ k }}**: {{ v }}
{% endfor %}

| dataset | scene | spec hash | recorded |
| :-- | :-- | :-- | :-- |
{% for d in p.datasets %}
| {{ d | join(" | ") }} |
{% endfor %}

{% endfor %}
""")


@dataclass
class ReportFiles:
    """What was written (paths relative to the output folder) and the notes on what was left out."""

    out: pathlib.Path
    files: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def parse_formats(formats: Sequence[str] | None) -> tuple[str, ...]:
    fs = list(formats or ["all"])
    if "all" in fs:
        return FORMATS
    bad = sorted(set(fs) - set(FORMATS))
    if bad:
        raise ResultsError(f"--format: unknown {', '.join(bad)}; allowed: {', '.join(FORMATS)}, all")
    return tuple(f for f in FORMATS if f in fs)


def parse_compare(specs: Sequence[str]) -> list[tuple[str, str]]:
    out = []
    for s in specs or ():
        label, sep, url = s.partition("=")
        if not sep or not label or not url:
            raise ResultsError(f"--compare {s!r}: expected LABEL=DIR, e.g. baseline=results/old")
        out.append((label, url))
    return out


def _tables(sets: Sequence[ResultSet], names: Sequence[str] | None,
            compare: Sequence[tuple[str, Sequence[ResultSet]]], papers: bool = True) -> tuple[list[BuiltTable], list[str]]:
    if names:
        for n in names:
            TABLES.get(n)  # unknown name: RegistryError listing the known tables
    sets = [by_training_size(rs) for rs in sets]  # a row per training-set size where a model has several
    tables, skipped = build_all(sets, names)
    out: list[BuiltTable] = []
    for t in tables:
        out.append(with_papers(t) if papers else t)
        for label, base in compare:
            out.append(delta_table(t, build_table(TABLES.get(t.name), [by_training_size(b) for b in base]), label))
    return out, skipped


def render_markdown(tables: Sequence[BuiltTable], skipped: Sequence[str], provenance: Sequence[Provenance],
                    figures: Sequence[str] = (), figure_notes: Sequence[str] = (), title: str = "Benchmark report") -> str:
    return REPORT_MD.render(title=title, urls=[f"`{p.url}`" for p in provenance],
                            tables=[md_r.render_table(t) for t in tables], skipped=list(skipped),
                            figures=list(figures), figure_notes=list(figure_notes),
                            provenance=[Provenance(url=p.url, items=tuple((md_escape(k), md_escape(v)) for k, v in p.items),
                                                   datasets=tuple(tuple(md_escape(x) for x in d) for d in p.datasets))
                                        for p in provenance])


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name)) or "dataset"


def scene_pages(sets: Sequence[ResultSet], write: Any, notes: list[str]) -> list[dict[str, str]]:
    """One 3-D page per dataset the result sets' provenance names with a readable ``url``: its first stored scene,
    labels only (stored data; nothing is predicted). Written through ``write(rel, text)`` as
    ``scenes/<dataset>.html``; a dataset that cannot be drawn gets a note instead."""
    wanted: dict[str, str] = {}
    for rs in sets:
        recorded = rs.meta.get("provenance", {}).get("datasets", {})
        if not isinstance(recorded, Mapping):
            continue
        for name in sorted(recorded, key=str):
            d = recorded[name]
            url = d.get("url") if isinstance(d, Mapping) else None
            if url and name not in wanted:
                wanted[name] = str(url)
    if not wanted:
        return []
    from graspfactory.factory.store import open_dataset
    from graspfactory.reports.viewer.scene import dataset_scene
    from graspfactory.reports.viewer.viser_scene import export_html

    pages: dict[str, dict[str, str]] = {}
    for name, url in wanted.items():
        try:
            stored = open_dataset(str(url)).scene_indices
            if not stored:
                notes.append(f"scene page of dataset {name}: {url} holds no scene")
                continue
            model = dataset_scene(str(url), stored[0])
            html, _ = export_html(model)
        except Exception as e:  # noqa: BLE001 - a moved or unreadable dataset costs its page, not the report
            notes.append(f"scene page of dataset {name}: {url} could not be drawn ({type(e).__name__}: {e})")
            continue
        rel = f"scenes/{_safe_name(name)}.html"
        write(rel, html)
        pages[name] = {"dataset": str(name), "title": model.title, "href": rel}
    return list(pages.values())


def write_report(results: Sequence[str | ResultSet], out: str | pathlib.Path, formats: Sequence[str] | None = None,
                 tables: Sequence[str] | None = None, compare: Sequence[str] = (),
                 now: _dt.datetime | None = None, scenes: bool = True, papers: bool = True) -> ReportFiles:
    """Render ``results`` (urls or opened sets) into ``out``. Raises ``ResultsError`` for a bad results dir or
    option, ``RegistryError`` for an unknown table name. ``scenes``: with the HTML page, also write and link one
    3-D scene page per dataset (:func:`scene_pages`). ``papers``: print each paper's own published figure beside
    ours (:mod:`graspfactory.reports.papers`)."""
    fmts = parse_formats(formats)
    pairs = parse_compare(compare)
    sets = [r if isinstance(r, ResultSet) else open_results(str(r)) for r in results]
    if not sets:
        raise ResultsError("no results given: pass one or more results directories")
    base = [(label, [open_results(url)]) for label, url in pairs]
    outp = pathlib.Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    rep = ReportFiles(out=outp)
    built, skipped = _tables(sets, tables, base, papers)
    rep.notes += skipped
    prov = [summarize(rs) for rs in sets]

    def write(rel: str, data: str | bytes) -> None:
        p = outp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            p.write_text(data, encoding="utf-8", newline="\n")
        else:
            p.write_bytes(data)
        rep.files.append(rel)

    figs, fig_notes, pngs = {}, [], []
    if {"png", "svg", "html", "md"} & set(fmts) and not tables:
        fr = make_all([by_training_size(rs) for rs in sets])
        figs, fig_notes = fr.figures, fr.notes
        rep.notes += fig_notes
        for name in sorted(figs):
            png = save(figs[name], "png")
            pngs.append((name, png))
            if "png" in fmts:
                write(f"figures/{name}.png", png)
            if "svg" in fmts:
                write(f"figures/{name}.svg", save(figs[name], "svg"))
    for t in built:
        if "csv" in fmts:
            write(f"tables/{t.name}.csv", csv_r.render_table(t))
        if "tex" in fmts:
            write(f"tables/{t.name}.tex", tex_r.render_table(t))
    if "md" in fmts and not tables:
        write("headline.md", md_r.render_table(headline_table(sets)))
    if "md" in fmts:
        write("report.md", render_markdown(built, skipped, prov, figures=sorted(figs) if "png" in fmts else (),
                                           figure_notes=fig_notes))
    if "html" in fmts:
        stamp = (now or _dt.datetime.now(_dt.timezone.utc)).strftime("%Y-%m-%d %H:%M:%S %Z")
        pages = scene_pages(sets, write, rep.notes) if scenes and not tables else []
        write("index.html", html_r.render_page("Benchmark report", built, pngs, fig_notes, skipped, prov, stamp,
                                               scenes=pages))
    return rep
