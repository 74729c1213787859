"""The papers' own published figures, printed beside ours in the report tables (issue 25, item 4).

Each :class:`PaperFigure` is one paper's row for one report table: the model of ours it belongs beside, the
values it publishes for that table's columns (in the table's display units), where it was published (paper and
table) and a one-line caveat saying why the two numbers are not measured alike. :func:`with_papers` inserts
the row right after our row of that model, labelled ``<model> [paper]``, with the source and the caveat as its
footnote; a column the paper does not publish is empty with that reason. Paper rows are never "best".

Only figures a paper prints are here (no figure is derived or guessed). Read from the papers' texts:

* VGN, Breyer et al. 2020 (CoRL; arXiv 2101.01132), Table I, simulated clutter removal, GSR / DR (%), 5 objects
  per round; the header of the table as printed reads Blocks | Pile | Packed | Blocks (m=10) | Pile (m=10);
  the row is VGN at ε = 0.90, the threshold the paper recommends.
* SGSIN (Simultaneous Grasp and Suction Inference Network), Table I: GraspNet-1Billion, RealSense, top-50 AP,
  AP0.8, AP0.4 of grasps and suction AP, per test split (seen / similar / novel).
* Contact-GraspTransformer (CGT; the PointNet++ baseline is Contact-GraspNet), Table 3 (test-split total loss)
  and Table 7 (inference time, parameters). It publishes no success *rate*: its Table 4 gives the top-1
  *confidence score* of one scene per category, so our Success@top1 column has no paper value.
* Trans-CNN, Niu et al., "Grasp Detection Combining Self-Attention with CNN in Complex Scenes", Table 2:
  Cornell, image-wise five-fold split, RGB; its GR-ConvNet row (Kumra et al.) was re-timed by those authors.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace

from graspfactory.reports.tables import BuiltTable, Stat, footnote_letter

#: Marks a paper row's label, in every format.
PAPER_TAG = "[paper]"


@dataclass(frozen=True)
class PaperFigure:
    """One paper's published figures for one report table.

    table : report table name (``TABLES``).
    model : our model (registry name) the row sits beside; the row is added only when the table has that model.
    values : column → the paper's value in the table's display units; a column is ``"<group>/<label>"`` (or
        ``"<label>"`` for an ungrouped table), the label without its unit, e.g. ``"pile/GSR"``.
    source : paper and table.
    caveat : one line: why the paper's number and ours are not measured alike.
    """

    table: str
    model: str
    values: Mapping[str, float]
    source: str
    caveat: str

    @property
    def label(self) -> str:
        return f"{self.model} {PAPER_TAG}"

    @property
    def footnote(self) -> str:
        return f"the paper's own figure, not measured here: {self.source}. Caveat: {self.caveat}"


_VGN = "Breyer et al. 2020, VGN (CoRL), Table I: simulated clutter removal, 5 objects per round, VGN at ε = 0.90"
_SGSIN = "SGSIN, Table I: GraspNet-1Billion test splits, RealSense camera, top-50"
_CGT = "Contact-GraspTransformer, Table 3 (test-split total loss) and Table 7 (inference time, parameters)"
_CGT_CAVEAT = ("ACRONYM subset, the paper's loss weights, its hardware (a V100 named for training); ours: our scenes "
               "and loss weights, CPU latency — compare the CGN→CGT direction, not the values; no success rate is "
               "published")
_NIU_CAVEAT = ("real single-object Cornell photographs, timed on an RTX 3080 Ti; ours: rectangles on rendered scenes "
               "of our objects, CPU timing, a CPU training budget")
_NIU = ("Niu et al., Grasp Detection Combining Self-Attention with CNN in Complex Scenes, Table 2: Cornell, "
        "image-wise five-fold split, RGB")

PAPERS: tuple[PaperFigure, ...] = (
    PaperFigure("clutter", "vgn", {"pile/GSR": 62.3, "pile/DR": 46.4, "packed/GSR": 87.6, "packed/DR": 80.4}, _VGN,
                "PyBullet, the paper's 303 CAD models, ~2 M training grasps; ours: MuJoCo, our objects, a "
                "CPU-sized training budget"),
    PaperFigure("graspnet", "sgsin", {"seen/AP": 68.97, "seen/AP0.8": 81.25, "seen/AP0.4": 62.25,
                                      "similar/AP": 58.76, "similar/AP0.8": 72.23, "similar/AP0.4": 47.84,
                                      "novel/AP": 26.69, "novel/AP0.8": 33.33, "novel/AP0.4": 14.53}, _SGSIN,
                "real RealSense scans of 88 objects, AP over μ 0.2–1.0 as it states, ~40 h on one GPU; ours: "
                "rendered scenes of our objects, a CPU training budget"),
    PaperFigure("suction", "sgsin", {"seen/Suction AP": 28.18, "similar/Suction AP": 31.48,
                                     "novel/Suction AP": 8.33}, _SGSIN + " (suction)",
                "real RealSense scans and SuctionNet-1Billion labels; ours: rendered scenes, our suction labels, a "
                "CPU training budget"),
    PaperFigure("joint", "sgsin", {"Grasp AP": 68.97, "Suction AP": 28.18}, _SGSIN + " (test seen)",
                "the paper's test-seen split of real scans; ours: rendered scenes, a CPU training budget; the "
                "paper gives no gripper-choice rate"),
    PaperFigure("cgn_vs_cgt", "contact_graspnet", {"Test loss": 0.82, "Forward": 113.64, "Parameters": 0.8}, _CGT,
                _CGT_CAVEAT),
    PaperFigure("cgn_vs_cgt", "cgt", {"Test loss": 0.75, "Forward": 66.973, "Parameters": 8.8}, _CGT,
                _CGT_CAVEAT),
    PaperFigure("image", "grconvnet", {"Accuracy": 96.6, "Time": 2.8}, _NIU + "; GR-ConvNet (Kumra et al.) re-timed "
                "by Niu et al.", _NIU_CAVEAT),
    PaperFigure("image", "transcnn", {"Accuracy": 97.7, "Time": 4.5}, _NIU,
                _NIU_CAVEAT),
)

_UNIT = re.compile(r" \([^()]*\)$")


def column_name(group: str, label: str) -> str:
    """The name :attr:`PaperFigure.values` uses for a built column: ``group/label`` without the unit."""
    base = _UNIT.sub("", label)
    return f"{group}/{base}" if group else base


def _is_model(row_model: str, model: str) -> bool:
    return row_model == model or any(row_model.startswith(model + s) for s in "-_:@ ")


def _next_letter(notes: Mapping[str, str]) -> str:
    i = len(notes)
    while footnote_letter(i) in notes:
        i += 1
    return footnote_letter(i)


def with_papers(bt: BuiltTable, papers: tuple[PaperFigure, ...] = PAPERS) -> BuiltTable:
    """``bt`` with a ``<model> [paper]`` row after our row(s) of each model a paper publishes figures for (only
    tables keyed by model alone; only papers with at least one value in the table's columns)."""
    if bt.row_names != ("model",) or bt.delta_of:
        return bt
    rows = list(bt.rows)
    cells, marks, notes = dict(bt.cells), dict(bt.marks), dict(bt.notes)
    for pf in (p for p in papers if p.table == bt.name):
        ours = [i for i, r in enumerate(rows) if _is_model(r[0], pf.model) and PAPER_TAG not in r[0]]
        by_col = {c.key: pf.values.get(column_name(c.group, c.label)) for c in bt.columns}
        if not ours or all(v is None for v in by_col.values()):
            continue
        row = (pf.label,)
        letter = _next_letter(notes)
        notes[letter] = pf.footnote
        for c in bt.columns:
            v = by_col[c.key]
            if v is None or not math.isfinite(v):
                reason = f"not published in the paper ({pf.source})"
                k = next((k for k, n in notes.items() if n == reason), None) or _next_letter(notes)
                notes[k] = reason
                cells[(row, c.key)], marks[(row, c.key)] = Stat(note=reason), k
            else:
                cells[(row, c.key)], marks[(row, c.key)] = Stat(mean=float(v), n=1, note=pf.footnote), letter
        rows.insert(ours[-1] + 1, row)
    if len(rows) == len(bt.rows):
        return bt
    return replace(bt, rows=tuple(rows), cells=cells, marks=marks, notes=notes,
                   caption=bt.caption + f" Rows marked {PAPER_TAG} are the papers' own published figures "
                                         "(footnoted with source and caveat), not measured here.")
