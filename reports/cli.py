"""``graspfactory report``: render stored benchmark results into tables, figures and one HTML page."""

from __future__ import annotations

import argparse
import sys

from graspfactory.benchmarks.results import ResultsError
from graspfactory.reports.build import FORMATS, write_report
from graspfactory.reports.tables import TABLES

EPILOG = """\
examples:
  graspfactory report results/quick --out report/            # report.md, tables/*.csv|tex, index.html, figures/*.png|svg,
                                                             # scenes/<dataset>.html (one scene in 3-D per dataset)
  graspfactory report results/vgn --out report/ --format tex --table clutter   # one LaTeX table for the paper
  graspfactory report results/vgn results/vgn-run2 --out report/             # mean ± std over both runs
  graspfactory report results/quick --out report/ --compare baseline=results/old  # delta tables

Renders only what `graspfactory bench` stored; never trains, predicts or scores. Tables: {tables}.
"""


def _cmd_report(args: argparse.Namespace) -> int:
    try:
        rep = write_report(args.results, args.out, formats=args.format, tables=args.table, compare=args.compare,
                           scenes=not args.no_scenes)
    except ResultsError as e:
        sys.stderr.write(f"graspfactory report: {e}\n")
        return 2
    for n in rep.notes:
        sys.stderr.write(f"note: {n}\n")
    sys.stdout.write(f"wrote {len(rep.files)} files to {rep.out}: " + ", ".join(rep.files) + "\n")
    return 0


def register(sub) -> None:
    p = sub.add_parser("report", help="render benchmark results as tables (md/csv/tex), figures and an HTML page",
                       description=__doc__, epilog=EPILOG.format(tables=", ".join(TABLES.names())),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+", metavar="RESULTS", help="results directories (paths or fsspec URLs)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--format", action="append", choices=FORMATS + ("all",),
                   help="what to write (repeatable; default all)")
    p.add_argument("--table", action="append", metavar="NAME",
                   help=f"only this table (repeatable): {', '.join(TABLES.names())}")
    p.add_argument("--compare", action="append", default=[], metavar="LABEL=DIR",
                   help="also write delta tables against this earlier results directory (repeatable)")
    p.add_argument("--no-scenes", action="store_true",
                   help="do not write the 3-D scene page of each dataset (scenes/<dataset>.html, linked from index.html)")
    p.set_defaults(func=_cmd_report)
