"""The ``twinrig sweep`` and ``twinrig identify`` sub-commands (their parsers and their code).

:func:`add_commands` is the one hook the CLI calls; the commands import the study machinery,
MuJoCo and Dask only when they run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from models.errors import FileFormatError

#: where the built-in study files live (package data)
BUILTIN = Path(__file__).resolve().parent.parent / "studies"


def builtin_studies() -> dict[str, Path]:
    """The built-in study files by name (``twinrig/studies/<name>.toml``)."""
    return {p.stem: p for p in sorted(BUILTIN.glob("*.toml"))}


def study_path(arg: str) -> Path:
    """A study file named on the command line: a path, or a built-in study's name."""
    p = Path(arg)
    if p.is_file():
        return p
    b = builtin_studies()
    if arg in b:
        return b[arg]
    raise FileFormatError(f"study file {arg!r} does not exist and is no built-in study "
                          f"(built-in: {', '.join(b) or 'none'})")


def add_commands(sub: Any) -> None:
    """Add ``sweep`` and ``identify`` to the CLI's sub-parsers."""
    sp = sub.add_parser(
        "sweep", help="run a study: many plan + simulate + metrics points (in process or on Dask)",
        description="Run the study in STUDY.toml (or a built-in study by name): every point "
                    "is plan + simulate + metrics; the results folder gets study.json, "
                    "points.parquet and points.csv, one PNG per metric and study.rrd. "
                    "Started again on the same folder, it computes only the missing points.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="built-in studies: " + (", ".join(builtin_studies()) or "none"))
    sp.add_argument("study", metavar="STUDY", help="study file (TOML) or a built-in study's name")
    sp.add_argument("--out", metavar="DIR", default=None,
                    help="results folder (default studies/<study name>)")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run on a local Dask cluster of N worker processes (extra [cluster])")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on the Dask cluster of this scheduler (extra [cluster])")
    sp.add_argument("--fresh", action="store_true",
                    help="forget the rows already in the folder and compute every point")
    sp.add_argument("--no-batch", dest="batch", action="store_false",
                    help="simulate every point alone through the pipeline instead of rolling "
                         "out the points that share a plan together (MuJoCo's threaded rollout)")
    sp.add_argument("--no-figures", dest="figures", action="store_false",
                    help="do not write the PNG figures")
    sp.add_argument("--no-rerun", dest="rerun", action="store_false",
                    help="do not write study.rrd")
    sp.set_defaults(func=cmd_sweep)

    ip = sub.add_parser(
        "identify", help="fit a rig's model parameters to a measured run",
        description="Fit the belt model's J_M, J_L, K_L, D_L (and optionally K_p, K_vg) to a "
                    "run folder by least squares on the exact ZOH response; print the values "
                    "with 95 %% intervals, what the run identifies and what it leaves open, "
                    "and write a parameter file for `twinrig plan belt --params FILE`.")
    isub = ip.add_subparsers(dest="rig", metavar="RIG", required=True)
    bp = isub.add_parser("belt", help="the belt drive's 4th-order model (ch. 2)")
    bp.add_argument("--run", required=True, metavar="DIR", help="run folder (run.csv, metrics.json)")
    bp.add_argument("--out", metavar="FILE", default=None,
                    help="parameter file to write (default DIR/identified.json)")
    bp.add_argument("--fit", default="J_M,J_L,K_L,D_L", metavar="NAMES",
                    help="comma-separated parameters to fit (of J_M, J_L, K_L, D_L, K_p, K_vg; "
                         "default J_M,J_L,K_L,D_L)")
    bp.add_argument("--start", metavar="FILE", default=None,
                    help="parameter file to start from (default: the run's plan parameters, "
                         "else Table 2.1 and docs/readings.md)")
    bp.add_argument("--encoder-resolution", type=float, default=None, metavar="RAD",
                    help="motor encoder quantum, rad (default: the belt rig's, 2π/8192)")
    bp.add_argument("--load-resolution", type=float, default=None, metavar="RAD",
                    help="load sensor quantum, rad (default: the belt rig's laser, 1e-5)")
    bp.set_defaults(func=cmd_identify)


def cmd_sweep(args: argparse.Namespace) -> int:
    from twinrig.study.figures import write_figures, write_recording
    from twinrig.study.run import run_study
    from twinrig.study.spec import load_study

    study = load_study(study_path(args.study))
    out = Path(args.out) if args.out else Path("studies") / study.name
    print(f"study {study.name!r}: {study.n_points} points of {study.rig.name}/{study.planner} "
          f"({study.sampling}; varies {', '.join(a.name for a in study.axes)}) -> {out}")
    res = run_study(study, out, workers=args.workers, scheduler=args.scheduler, fresh=args.fresh,
                    batch=args.batch)
    n_bad = sum(1 for r in res.rows.values() if r.get("status") != "ok")
    print(f"  {res.computed} points computed ({res.executor}), {res.reused} read back, "
          f"{res.wall_time:.1f} s wall"
          + (f" ({res.computed / res.wall_time:.3g} points/s)" if res.computed and res.wall_time > 0
             else ""))
    if n_bad:
        first = next(r for r in res.rows.values() if r.get("status") != "ok")
        print(f"  {n_bad} points not ok, e.g. point {first['point']}: {first['status']}")
    print(f"  table: {res.folder / 'points.parquet'}, {res.folder / 'points.csv'}")
    if args.figures and res.rows:
        figs = write_figures(study, res.rows, res.folder)
        print(f"  figures: {', '.join(p.name for p in figs)}")
    if args.rerun and res.rows:
        print(f"  recording: {write_recording(study, res.rows, res.folder)}")
    if not res.complete:
        print(f"  incomplete: {study.n_points - len(res.rows)} points left (run again to resume)")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from twinrig.study.identify_cmd import identify_belt_command

    return identify_belt_command(args, sys.stdout)
