"""The ``twinrig report`` sub-command: its options and what it runs (the CLI adds it with
:func:`add_report_command`; nothing heavy is imported until the command runs)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

DESCRIPTION = """\
Draw the thesis's figures of a plan or a run as PNGs (matplotlib, no display needed) and write
one self-contained report.html beside them: the figures embedded, the metrics with their units,
and where the plan and run came from.

DIR is a plan folder (plan.csv + plan.json), a run folder (run.csv + metrics.json, from
twinrig sim, twinrig run or twinrig regress --out) or a scenario folder of regress --out.
A run's plan (for the limits and the provenance) is the folder it was played from, recorded
in metrics.json, or a folder named plan next to it, or --plan DIR.

figures: belt (ch. 2) command, motor/load velocity and acceleration, positions and errors;
arms (ch. 3) relative locus, joints with limits and torques, contour errors; gantries
(Figs 4.7-4.14) locus and paths, A's share and the tangential speed, per-axis velocity and
acceleration with the bang-bang limits, contour and per-axis errors.
"""


def add_report_command(sub: Any, formatter: type[argparse.HelpFormatter]) -> None:
    """Add ``report`` to the CLI's sub-parsers ``sub``."""
    p = sub.add_parser("report", help="PNG figures and an HTML page of a plan or run folder",
                       description=DESCRIPTION, formatter_class=formatter)
    p.add_argument("folder", metavar="DIR", help="plan, run or scenario folder")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder to write the PNGs and report.html into (default DIR/report)")
    p.add_argument("--plan", default=None, metavar="DIR",
                   help="the plan folder a run folder played (default: the one recorded in its "
                        "metrics.json, else DIR/../plan)")
    p.set_defaults(func=cmd_report)


def cmd_report(args: argparse.Namespace) -> int:
    """``twinrig report DIR [--out DIR] [--plan DIR]``."""
    from twinrig.figures.build import check_out_dir
    from twinrig.figures.source import classify

    folder = Path(args.folder)
    classify(folder)                                      # what it is, before any work
    out = check_out_dir(args.out if args.out is not None else folder / "report")
    if args.plan is not None:
        classify(Path(args.plan))
    t0 = time.perf_counter()
    from twinrig.figures.build import write_report
    from twinrig.figures.source import open_source
    from twinrig.report import Progress

    with Progress(f"drawing the figures of {folder}") as prog:
        src = open_source(folder, args.plan)
        rep = write_report(src, out, progress=prog)
        prog.done()
    for note in src.notes:
        print(f"twinrig: note: {note}", file=sys.stderr)
    print(f"{src.rig} {src.kind} report: {len(rep.pngs)} figures "
          f"({', '.join(p.name for p in rep.pngs)}) and {rep.html.name} -> {rep.folder} "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0
