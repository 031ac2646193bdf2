"""The ``twinrig`` command: plan, simulate, record, regress, compare (and, with ``hw``, run
on a rig or its emulator).

Every user error is a :class:`models.errors.TwinrigError` and is printed as one line
``twinrig: error: ...`` with exit status 2; nothing prints a Python traceback to a user
(set ``TWINRIG_DEBUG=1`` to see one for an internal error).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
import traceback
from pathlib import Path

from models.errors import FileFormatError, TwinrigError
from models.output_paths import (JSON_FILE, JUNIT_FILE, PLAN_FOLDER, REGRESS_FOLDER, RUN_FOLDER,
                                 check_output_file, check_output_folder)
from twinrig import rigs
from twinrig.report import Progress, print_metrics

DESCRIPTION = """\
twinrig — a MuJoCo testbed for the trajectory planners of the thesis "Trajectory Planners
for Cooperative Control of Two Industrial Robots and Belt Drives": plan a motion, run it
headless in simulation, look at it in Rerun, and send the same references to the real rig.

typical use:
  twinrig regress                                  run the built-in scenarios vs golden values
  twinrig plan belt --to 6.2832 --out plans/2pi    plan a belt move (compensated)
  twinrig sim belt --plan plans/2pi --out runs/2pi simulate it; writes run.csv, metrics.json, run.rrd

exit status: 0 done; 1 a regression (regress); 2 bad input or an infeasible request (one line
"twinrig: error: ..."); 3 an internal error (TWINRIG_DEBUG=1 for the traceback).
The readings of the thesis and the file formats: docs/readings.md.
"""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


class _VersionAction(argparse.Action):
    """``--version``: twinrig's version, the git commit of the checkout (when run from one)
    and the versions of the packages results depend on (computed only when asked)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print twinrig's version, its git commit (in a checkout) and the "
                      "versions of mujoco, numpy, scipy, rerun-sdk, dm-control, toppra; exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from models.provenance import version_line

        print(version_line())
        parser.exit(0)


def _rig_module(name: str):
    return rigs.load(name)


# ---------------------------------------------------------------------------- commands
def cmd_plan(args: argparse.Namespace) -> int:
    check_output_folder(args.out, "--out", PLAN_FOLDER)       # before any planning
    mod = _rig_module(args.rig)
    plan = mod.plan_from_args(args)
    folder = plan.save(args.out)
    print(f"{plan.rig} plan by {plan.planner}: {plan.n} samples at ts = {plan.ts:g} s, "
          f"duration {plan.duration:.6g} s -> {folder}")
    for line in mod.summary(plan):
        print("  " + line)
    loc = plan.params.get("locus")
    if isinstance(loc, dict):
        for c in loc.get("clipped_corners") or []:
            print(f"twinrig: warning: corner {c['vertex']} of the polyline got radius "
                  f"{c['radius_m']:.3g} m instead of {loc.get('corner_radius_m', 0):.3g} m "
                  "(its neighbouring segments are too short for the full arc)", file=sys.stderr)
        from planners.locus_fit import fit_summary   # a user locus: how it was fitted

        for line in fit_summary(loc):
            print("  " + line)
    if args.rerun or args.spawn:    # --spawn implies the recording it opens
        mod.record(plan, None, Path(folder) / "plan.rrd", False)
        if (Path(folder) / "plan.rrd").is_file():
            print(f"  recording: {Path(folder) / 'plan.rrd'}")
    if args.spawn:
        from sim.viewer import show

        show(Path(folder) / "plan.rrd")
    return 0


def simulate_plan(rig: str, plan_dir: str, settle: float | None):
    """Load a plan folder, check it is for ``rig``, simulate it and measure it (the one
    pipeline, :mod:`twinrig.pipeline`); returns (rig module, plan, run, scene, settle s)."""
    from planners.plan import Plan
    from twinrig.pipeline import measure, play

    mod = _rig_module(rig)
    plan = Plan.load(plan_dir)
    if plan.rig != rig:
        raise FileFormatError(f"plan folder {plan_dir!r} is a {plan.rig!r} plan, not {rig!r}")
    scene = mod.scene_for(plan)
    for line in commands_beyond_joint_ranges(scene, plan):
        print(f"twinrig: warning: {line}", file=sys.stderr)
    s = mod.settle_time(plan) if settle is None else settle
    with Progress("simulating") as prog:
        run = play(mod, plan, settle=s, scene=scene, progress=prog)
        prog.done()
    return mod, plan, measure(mod, plan, run), scene, s


def commands_beyond_joint_ranges(scene, plan) -> list[str]:
    """One line per commanded joint whose plan leaves the scene's joint range (the joint will
    stop at its limit in MuJoCo: the run is then not the plan's)."""
    import numpy as np

    m = scene.model
    out = []
    for j in plan.joints:
        jid = m.joint(j).id
        if not m.jnt_limited[jid]:
            continue
        lo, hi = m.jnt_range[jid]
        q = plan[j]
        bad = np.flatnonzero((q < lo) | (q > hi))
        if bad.size:
            k = int(bad[0])
            out.append(f"plan command {j} = {q[k]:.6g} at sample {k} (t = {plan.t[k]:.6g} s) is "
                       f"outside the joint's range [{lo:g}, {hi:g}] in scene {scene.name!r} "
                       f"({bad.size} samples): the joint will stop at its limit")
    return out


def cmd_sim(args: argparse.Namespace) -> int:
    if args.spawn and not args.rerun:
        raise TwinrigError("--spawn opens run.rrd in the viewer: it needs the recording "
                           "(drop --no-rerun)")
    if args.video and not args.rerun:
        raise TwinrigError("--video adds camera frames to run.rrd: it needs the recording "
                           "(drop --no-rerun)")
    check_output_folder(args.out, "--out", RUN_FOLDER)        # before any simulation
    mod, plan, run, scene, settle = simulate_plan(args.rig, args.plan, args.settle)
    out = Path(args.out)
    from twinrig.figures.source import with_plan_folder
    run = with_plan_folder(run, args.plan)      # twinrig report finds the plan from it
    run.save(out)
    print(f"{args.rig} run: {run.n} samples, {run.t[-1]:.6g} s simulated "
          f"({run.meta['substeps']} × {run.meta['physics_dt']:g} s physics steps per command, "
          f"{run.meta['wall_time']:.2f} s wall) -> {out}")
    print_metrics(run.metrics, units=run.metric_units)
    if args.rerun:
        # camera only when asked: a rig's own record() may predate the keyword
        mod.record(plan, run, out / "run.rrd", False, **({"camera": True} if args.video else {}))
        if (out / "run.rrd").is_file():
            print(f"  recording: {out / 'run.rrd'}")
    if args.video:
        from sim.video import RenderingError, add_video

        try:
            with Progress("rendering camera frames offscreen") as prog:
                nframes = add_video(plan, out / "run.rrd", scene, settle=settle, progress=prog)
                prog.done()
        except RenderingError as e:
            raise TwinrigError(f"--video: {e}") from None
        print(f"  video: {nframes} camera frames added to {out / 'run.rrd'} (entity /camera)")
    if args.spawn:   # last, so that the viewer opens the finished file
        from sim.viewer import show

        show(out / "run.rrd")
    return 0


def cmd_regress(args: argparse.Namespace) -> int:
    from twinrig.regress import regress

    out = Path(args.out) if args.out else None
    json_path = Path(args.json) if args.json is not None else None     # '' is refused below
    junit_path = Path(args.junit) if args.junit is not None else None
    # every output is checked before any scenario runs
    if out is not None:
        check_output_folder(out, "--out", REGRESS_FOLDER)
    if json_path is not None:
        check_output_file(args.json, "--json", JSON_FILE)
    if junit_path is not None:
        check_output_file(args.junit, "--junit", JUNIT_FILE)
    with Progress("regress", plain_updates=False) as prog:
        return regress(args.only or None,
                       update_golden=args.update_golden, out_dir=out, progress=prog,
                       json_path=json_path, junit_path=junit_path,
                       report_dir=Path(args.report) if args.report else None)


def cmd_compare(args: argparse.Namespace) -> int:
    for option in ("json", "cache"):          # the comparison's outputs, checked before work
        path = getattr(args, option, None)
        if path is not None:
            check_output_file(path, f"--{option}", JSON_FILE)
    mod = _rig_module(args.rig)
    return int(mod.compare(args))


# ---------------------------------------------------------------------------- parser
#: The lab commands of ``twinrig.commands_hw``, for the top-level help without importing it.
HW_COMMANDS = {
    "run": "run a plan on a backend (simulator, a rig over UDP, CiA 402 drives over CANopen) "
           "through the actuator interface",
    "emulate": "a rig emulator speaking the twinrig protocol (for rehearsing lab runs)",
    "export": "write a plan as taught data (SI units or encoder pulses)",
    "reset": "clear a rig's latched fault (after an e-stop or a fault while moving)",
    "keygen": "write a new pre-shared key file for the rig link",
}


def _selection(argv: list[str]) -> tuple[str | None, str | None]:
    """The sub-command and the rig named on the command line (None where absent)."""
    words = [a for a in argv if not a.startswith("-")]
    return (words[0] if words else None), (words[1] if len(words) > 1 else None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The full parser for the command in ``argv``.

    Rig modules import the planners, MuJoCo and Rerun, so only the rig (and the lab commands)
    named on the command line are imported; the others get a one-line entry for the help.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    cmd, rig_sel = _selection(argv)
    ap = argparse.ArgumentParser(prog="twinrig", description=DESCRIPTION, formatter_class=_Formatter)
    ap.add_argument("--version", action=_VersionAction)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    names = rigs.available()

    def wanted(command: str, name: str) -> bool:
        return cmd == command and rig_sel == name

    p_plan = sub.add_parser("plan", help="plan a motion for a rig and write a plan folder",
                            description="Plan a motion and write a plan folder (plan.csv, "
                                        "plan.json; docs/readings.md §3).",
                            formatter_class=_Formatter)
    psub = p_plan.add_subparsers(dest="rig", metavar="RIG", required=True)
    for name in names:
        if not wanted("plan", name):
            psub.add_parser(name, help=rigs.help_of(name))
            continue
        mod = _safe(name)
        if mod is None:
            continue
        pp = psub.add_parser(name, help=mod.help, description=f"Plan for the {mod.help}.",
                             formatter_class=_Formatter)
        mod.add_plan_arguments(pp)
        pp.add_argument("--out", required=True, metavar="DIR",
                        help="plan folder to write: new, empty, or an earlier plan folder to "
                             "replace (checked before planning)")
        pp.add_argument("--rerun", action="store_true", help="also write plan.rrd (Rerun) into the folder")
        pp.add_argument("--spawn", action="store_true",
                        help="write plan.rrd and open it in the Rerun viewer (detached; without "
                             "a display it says how to open it instead)")
        pp.set_defaults(func=cmd_plan)

    p_sim = sub.add_parser("sim", help="run a plan folder through the rig's MuJoCo scene",
                           description="Simulate a plan in MuJoCo (ZOH at the plan's sampling "
                                       "time, whole physics substeps) and write a run folder "
                                       "(run.csv, metrics.json, run.rrd).",
                           formatter_class=_Formatter)
    ssub = p_sim.add_subparsers(dest="rig", metavar="RIG", required=True)
    for name in names:
        if not wanted("sim", name):
            ssub.add_parser(name, help=f"simulate a plan for the {name} rig")
            continue
        mod = _safe(name)
        if mod is None:
            continue
        sp = ssub.add_parser(name, help=f"simulate a plan for the {name} rig", formatter_class=_Formatter,
                             description=f"Simulate a plan for the {mod.help}.")
        sp.add_argument("--plan", required=True, metavar="DIR", help="plan folder (from twinrig plan)")
        sp.add_argument("--out", required=True, metavar="DIR",
                        help="run folder to write: new, empty, or an earlier run folder to "
                             "replace (checked before simulating)")
        sp.add_argument("--settle", type=float, default=None, metavar="S",
                        help="simulated time after the plan ends, s (default: the rig's own)")
        sp.add_argument("--no-rerun", dest="rerun", action="store_false",
                        help="do not write run.rrd")
        sp.add_argument("--spawn", action="store_true",
                        help="open run.rrd in the Rerun viewer (detached; without a display it "
                             "says how to open it instead)")
        sp.add_argument("--video", action="store_true",
                        help="render the run offscreen (dm_control; MUJOCO_GL=egl when headless) "
                             "and add camera frames to run.rrd at 25 frames per simulated second")
        sp.set_defaults(func=cmd_sim)

    p_reg = sub.add_parser("regress", help="run the built-in scenarios and compare with golden values",
                           description="Plan and simulate every built-in scenario, compare its "
                                       "metrics with the golden values kept in "
                                       "twinrig/golden/<rig>.json (tolerances in the table), "
                                       "print the table. Exit status: 0 all passed, 1 a "
                                       "regression (a metric outside its tolerance, no golden "
                                       "value, a planner or simulation that failed), 2 bad "
                                       "input (e.g. --only matching no scenario), 3 an "
                                       "internal error.",
                           formatter_class=_Formatter)
    p_reg.add_argument("--update-golden", action="store_true",
                       help="store this run's metrics as the new golden values")
    p_reg.add_argument("--out", metavar="DIR", default=None,
                       help="also write each scenario's plan, run and recording under DIR (new, "
                            "empty, or an earlier regress --out; checked before any scenario)")
    p_reg.add_argument("--only", nargs="*", metavar="PATTERN", default=None,
                       help="only scenarios matching these names or globs (e.g. 'belt.*'); "
                            "matching none is an error (exit 2)")
    p_reg.add_argument("--json", metavar="FILE", default=None,
                       help="also write the results as JSON: every scenario and metric with "
                            "value, golden value, unit, tolerance and status, and the software "
                            "versions")
    p_reg.add_argument("--junit", metavar="FILE", default=None,
                       help="also write the results as JUnit XML for CI: one testcase per "
                            "scenario, a failure naming each metric, value, golden value and "
                            "tolerance")
    p_reg.add_argument("--report", metavar="DIR", default=None,
                       help="also write each scenario's figures and report.html under "
                            "DIR/<scenario>/ and DIR/index.html with every pass/fail")
    p_reg.set_defaults(func=cmd_regress)

    from twinrig.figures.command import add_report_command
    add_report_command(sub, _Formatter)

    cmp_rigs = [n for n in names if rigs.compare_of(n)]
    if cmp_rigs:
        p_cmp = sub.add_parser("compare", help="reproduce a thesis comparison table",
                               description="Reproduce a thesis comparison (Table 3.2 for the "
                                           "arms, Table 4.3 for the gantries) and print ours "
                                           "beside the thesis's.", formatter_class=_Formatter)
        csub = p_cmp.add_subparsers(dest="rig", metavar="RIG", required=True)
        for name in cmp_rigs:
            if not wanted("compare", name):
                csub.add_parser(name, help=rigs.compare_of(name))
                continue
            mod = _safe(name)
            if mod is None or not mod.has_compare:
                continue
            cp = csub.add_parser(name, help=rigs.compare_of(name), formatter_class=_Formatter,
                                 description=(mod.compare.__doc__ or "").strip() or None)
            mod.add_compare_arguments(cp)
            cp.set_defaults(func=cmd_compare)

    from twinrig.study.command import add_commands as add_study_commands

    add_study_commands(sub)  # sweep, identify (twinrig/study/; heavy imports when they run)

    if importlib.util.find_spec("twinrig.commands_hw") is not None:
        if cmd in HW_COMMANDS:
            hwmod = importlib.import_module("twinrig.commands_hw")
            hwmod.add_commands(sub)
        else:
            for name, text in HW_COMMANDS.items():
                sub.add_parser(name, help=text)
    return ap


_MODS: dict[str, object] = {}


def _safe(name: str):
    """The rig module, or None if it fails to import (reported by ``twinrig regress``)."""
    if name not in _MODS:
        try:
            _MODS[name] = rigs.load(name)
        except Exception as e:  # a rig under construction must not break the others' commands
            if os.environ.get("TWINRIG_DEBUG"):
                traceback.print_exc()
            print(f"twinrig: warning: rig {name!r} unavailable: {type(e).__name__}: {e}",
                  file=sys.stderr)
            _MODS[name] = None
    return _MODS[name]


def _fresh_line() -> str:
    """A newline if a progress bar is still drawn on stderr (the error starts a line)."""
    from twinrig import report

    return "\n" if report.line_open() else ""


def main(argv: list[str] | None = None) -> int:
    """``twinrig``: every error one line ``twinrig: error: ...`` (the rule of every entry
    point of the project, :func:`models.entry_point.run_program`)."""
    from models.entry_point import run_program

    def body() -> int:
        ap = build_parser(argv)
        args = ap.parse_args(argv)
        return int(args.func(args) or 0)

    return run_program("twinrig", body, fresh_line=_fresh_line)

if __name__ == "__main__":
    sys.exit(main())
