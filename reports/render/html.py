"""One self-contained HTML page (jinja2, autoescaped): every table (pandas ``Styler.to_html``), every figure
embedded as a ``data:`` URI, notes on figures that could not be drawn, and the provenance of each result
set. No script, no stylesheet or font from the network: the page opens offline."""

from __future__ import annotations

import base64
import html as _html
from collections.abc import Sequence

import jinja2

from graspfactory.reports.papers import PAPER_TAG
from graspfactory.reports.provenance import Provenance
from graspfactory.reports.render.common import Markup, display_frame
from graspfactory.reports.tables import BuiltTable

#: How a paper's row (``<model> [paper]``) is set apart from ours.
PAPER_CSS = "font-style: italic; color: #555; background-color: #f6f6f6"

_ENV = jinja2.Environment(autoescape=True, keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                          undefined=jinja2.StrictUndefined)

PAGE = _ENV.from_string("""\
<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{{ title }}</title>
<style>
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; color: #222; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.5em 0 0.3em; font-variant-numeric: tabular-nums; }
th, td { padding: 0.25em 0.7em; border-bottom: 1px solid #ddd; }
thead th { border-bottom: 2px solid #444; text-align: center; }
td { text-align: right; } th.row_heading, th.index_name, td.rowkey { text-align: left; }
caption { caption-side: top; text-align: left; font-size: 0.9em; color: #444; padding-bottom: 0.4em; }
.notes { font-size: 0.85em; color: #555; margin: 0 0 1.5em; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #eee; }
dl.prov { display: grid; grid-template-columns: max-content auto; gap: 0.2em 1em; font-size: 0.9em; }
dl.prov dt { font-weight: 600; } dl.prov dd { margin: 0; word-break: break-word; }
</style>
</head>
<body>
<h1>{{ title }}</h1>
<p>Result sets: {% for p in provenance %}<code>{{ p.url }}</code>{% if not loop.last %}, {% endif %}{% endfor %}.
Tables: {% for t in tables %}<a href="#tab-{{ t.name }}">{{ t.name }}</a>{% if not loop.last %}, {% endif %}{% endfor %}.</p>
<h2>Tables</h2>
{% for t in tables %}
<section id="tab-{{ t.name }}">
<h3>{{ t.title }} <small>(<code>{{ t.name }}</code>)</small></h3>
{{ t.html | safe }}
{% if t.notes %}
<p class="notes">{% for k, v in t.notes %}<sup>{{ k }}</sup> {{ v }}{% if not loop.last %}<br>{% endif %}{% endfor %}</p>
{% endif %}
</section>
{% endfor %}
{% if skipped %}
<p class="notes">{% for s in skipped %}{{ s }}{% if not loop.last %}<br>{% endif %}{% endfor %}</p>
{% endif %}
<h2>Figures</h2>
{% for f in figures %}
<figure id="fig-{{ f.name }}"><img src="{{ f.src }}" alt="{{ f.name }}"><figcaption>{{ f.name }}</figcaption></figure>
{% endfor %}
{% if figure_notes %}
<p class="notes">{% for s in figure_notes %}{{ s }}{% if not loop.last %}<br>{% endif %}{% endfor %}</p>
{% endif %}
{% if scenes %}
<h2>Scenes in 3-D</h2>
<p class="notes">One stored scene per dataset, drawn by <code>graspfactory view</code>: the objects, the fused cloud, the
cameras, the labelled grasps and suction cups. Each page is self-contained: it opens from disk with no server and
no network.</p>
<ul>
{% for s in scenes %}<li><a href="{{ s.href }}">{{ s.dataset }}</a> — {{ s.title }}</li>
{% endfor %}
</ul>
{% endif %}
<h2>Provenance</h2>
<p>Generated {{ generated }}.</p>
{% for p in provenance %}
<h3><code>{{ p.url }}</code></h3>
<dl class="prov">
{% for k, v in p.items %}<dt>{{ k }}</dt><dd>{{ v }}</dd>
{% endfor %}
</dl>
<table><caption>Datasets</caption>
<thead><tr><th>dataset</th><th>scene</th><th>spec hash</th><th>recorded</th></tr></thead>
<tbody>
{% for d in p.datasets %}<tr><td class="rowkey">{{ d[0] }}</td><td class="rowkey">{{ d[1] }}</td><td class="rowkey"><code>{{ d[2] }}</code></td><td class="rowkey">{{ d[3] }}</td></tr>
{% endfor %}
</tbody></table>
{% endfor %}
</body>
</html>
""")


def markup(signed: bool = False) -> Markup:
    return Markup(number=lambda m, s: m if s is None else f"{m} ± {s}", bold=lambda t: f"<strong>{t}</strong>",
                  mark=lambda t, k: f"{t}<sup>{_html.escape(k)}</sup>", signed=signed)


def render_table(bt: BuiltTable) -> str:
    """The table element (Styler.to_html) with its caption; names escaped, best values in <strong>."""
    df = display_frame(bt, markup(bool(bt.delta_of)), _html.escape)
    styler = df.style.set_caption(_html.escape(bt.caption)).set_table_attributes(f'class="report" id="t-{bt.name}"')
    paper = [PAPER_TAG in r[0] for r in bt.rows]
    if any(paper):  # the papers' own figures (reports/papers.py): set apart from ours
        styler = styler.apply(lambda col: [PAPER_CSS if p else "" for p in paper], axis=0)
        styler = styler.apply_index(lambda idx: [PAPER_CSS if p else "" for p in paper], axis=0, level=0)
    return styler.to_html(table_uuid=bt.name, exclude_styles=False)


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def render_page(title: str, tables: Sequence[BuiltTable], figures: Sequence[tuple[str, bytes]],
                figure_notes: Sequence[str], skipped: Sequence[str], provenance: Sequence[Provenance],
                generated: str, scenes: Sequence[dict[str, str]] = ()) -> str:
    """``scenes``: links to the scene pages (``dataset``, ``title``, ``href`` relative to the page)."""
    return PAGE.render(title=title, generated=generated, skipped=list(skipped), figure_notes=list(figure_notes),
                       scenes=list(scenes),
                       tables=[{"name": t.name, "title": t.title, "html": render_table(t),
                                "notes": list(t.notes.items())} for t in tables],
                       figures=[{"name": n, "src": data_uri(b)} for n, b in figures],
                       provenance=provenance)
