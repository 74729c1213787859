"""``graspfactory report``: render stored benchmark results into tables, figures and one HTML page."""

from __future__ import annotations

import argparse
import sys

from graspfactory.benchmarks.results import ResultsError
from graspfactory.reports.build import FORMATS, write_report
from graspfactory.reports.headline import check_committed, render_headline
from graspfactory.reports.tables import TABLES

EPILOG = """\
examples:
  graspfactory report results/quick --out report/            # report.md, tables/*.csv|tex, index.html, figures/*.png|svg,
                                                             # scenes/<dataset>.html (one scene in 3-D per dataset)
  graspfactory report results/vgn --out report/ --format tex --table clutter   # one LaTeX table for the paper
  graspfactory report results/vgn results/vgn-run2 --out report/             # mean ± std over both runs
  graspfactory report results/quick --out report/ --compare baseline=results/old  # delta tables
  graspfactory report benchmarks/reference/results --headline                # the headline table, Markdown
  graspfactory report benchmarks/reference/results --check-headline README.md  # exit 1 if README's is stale

Renders only what `graspfactory bench` stored; never trains, predicts or scores. Tables: {tables}.
"""


def _cmd_headline(args: argparse.Namespace) -> int:
    """--headline: print the headline table; --check-headline FILE: exit 1 with the diff when FILE is stale."""
    if args.check_headline:
        diff = check_committed(args.check_headline, args.results)
        if diff:
            sys.stderr.write(f"graspfactory report: {args.check_headline} differs from the rendered headline:\n{diff}")
            return 1
        sys.stdout.write(f"{args.check_headline}: the headline table equals the rendered one\n")
        return 0
    sys.stdout.write(render_headline(args.results))
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    try:
        if args.headline or args.check_headline:
            return _cmd_headline(args)
        if not args.out:
            raise ResultsError("--out is required (unless --headline or --check-headline)")
        rep = write_report(args.results, args.out, formats=args.format, tables=args.table, compare=args.compare,
                           scenes=not args.no_scenes, papers=not args.no_papers)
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
    p.add_argument("--out", help="output folder (required unless --headline / --check-headline)")
    p.add_argument("--format", action="append", choices=FORMATS + ("all",),
                   help="what to write (repeatable; default all)")
    p.add_argument("--table", action="append", metavar="NAME",
                   help=f"only this table (repeatable): {', '.join(TABLES.names())}")
    p.add_argument("--compare", action="append", default=[], metavar="LABEL=DIR",
                   help="also write delta tables against this earlier results directory (repeatable)")
    p.add_argument("--no-scenes", action="store_true",
                   help="do not write the 3-D scene page of each dataset (scenes/<dataset>.html, linked from index.html)")
    p.add_argument("--no-papers", action="store_true",
                   help="leave out the papers' own published figures (the [paper] rows beside ours)")
    p.add_argument("--headline", action="store_true",
                   help="print the headline table (models × primary metrics, Markdown) to stdout; write nothing")
    p.add_argument("--check-headline", metavar="FILE",
                   help="exit 1 (with the diff) unless FILE's headline table — between the headline markers, or "
                        "the whole file — equals the one rendered from RESULTS")
    p.set_defaults(func=_cmd_report)
