"""LaTeX, one ``.tex`` per table to ``\\input`` into a paper: a ``table`` float with ``\\caption`` and
``\\label{tab:<name>}`` around a booktabs ``tabular`` made by pandas ``Styler.to_latex``. Names are escaped;
numbers are ``\\num{mean \\pm std}`` (siunitx), best values ``\\textbf``. The paper's preamble needs
``\\usepackage{booktabs}`` and ``\\usepackage{siunitx}``."""

from __future__ import annotations

import re

import jinja2
import pandas as pd

from graspfactory.reports.render.common import Markup, display_frame
from graspfactory.reports.tables import BuiltTable

PREAMBLE = ("\\usepackage{booktabs}", "\\usepackage{siunitx}")

_ENV = jinja2.Environment(autoescape=False, keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                          undefined=jinja2.StrictUndefined, block_start_string="((*", block_end_string="*))",
                          variable_start_string="(((", variable_end_string=")))", comment_start_string="((=",
                          comment_end_string="=))")

TABLE_TEMPLATE = _ENV.from_string("""\
% graspfactory report table `((( name )))' — requires \\usepackage{booktabs} and \\usepackage{siunitx}
\\begin{table}[t]
\\centering
\\caption{((( caption )))}
\\label{tab:((( label )))}
((( tabular )))
((* if notes *))
\\par\\smallskip
{\\footnotesize
((* for k, v in notes *))
\\textsuperscript{((( k )))}~((( v )))((* if not loop.last *))\\\\((* endif *))

((* endfor *))
}
((* endif *))
\\end{table}
""")

_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
            "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "<": r"\textless{}",
            ">": r"\textgreater{}", "±": r"$\pm$", "—": r"\textemdash{}", "–": r"\textendash{}", "×": r"$\times$",
            "μ": r"$\mu$", "ε": r"$\varepsilon$", "→": r"$\rightarrow$"}
_SPECIAL_RE = re.compile("|".join(re.escape(k) for k in _SPECIAL))


def tex_escape(s: str) -> str:
    """Escape LaTeX's special characters (and the few non-ASCII signs the captions use) in plain text."""
    return _SPECIAL_RE.sub(lambda m: _SPECIAL[m.group(0)], str(s))


def markup(signed: bool = False) -> Markup:
    return Markup(number=lambda m, s: f"\\num{{{m}}}" if s is None else f"\\num{{{m} \\pm {s}}}",
                  bold=lambda t: f"\\textbf{{{t}}}", mark=lambda t, k: f"{t}\\textsuperscript{{{k}}}",
                  dash="\\textemdash{}", signed=signed)


def label_of(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9:._-]+", "-", name)


def render_tabular(bt: BuiltTable) -> str:
    """The booktabs tabular (pandas Styler): escaped names, right-aligned numbers, grouped header."""
    df = display_frame(bt, markup(bool(bt.delta_of)), tex_escape)
    n_idx = df.index.nlevels
    names = list(df.index.names)
    flat = df.reset_index()  # row keys become the first columns, so their headers sit on the last header row
    if bt.grouped:
        flat.columns = pd.MultiIndex.from_tuples([("", n) for n in names] + list(df.columns))
    # names are escaped already (display_frame): Styler must not escape again
    styler = flat.style.hide(axis="index")
    tex = styler.to_latex(hrules=True, column_format="l" * n_idx + "r" * df.shape[1], multicol_align="c")
    return tex.rstrip("\n")


def render_table(bt: BuiltTable) -> str:
    return TABLE_TEMPLATE.render(name=tex_escape(bt.name), caption=tex_escape(bt.caption), label=label_of(bt.name),
                                 tabular=render_tabular(bt), notes=[(k, tex_escape(v)) for k, v in bt.notes.items()])
