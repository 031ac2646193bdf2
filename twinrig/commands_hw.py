"""The hardware sub-commands of ``twinrig``: ``run``, ``emulate``, ``reset``, ``keygen`` and
``export``.

``twinrig/cli.py`` calls :func:`add_commands`; each sub-command sets ``func(args) -> int``.
Standalone: ``python -m twinrig.commands_hw run belt --plan DIR --backend sim --out DIR``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path


from hw.actuators import Actuators
from hw.adapter import AdapterOptions, UdpActuators, parse_udp_url
from hw.approach import describe_approach, plan_approach
from hw.emulator import add_emulate_arguments, emulate_from_args
from hw.guard import TIMING_UNITS
from hw.limits import command_matrix
from hw.protocol import load_key, write_key
from hw.runlog import check_log_file
from hw.rigs import rig_names, rig_spec
from hw.runner import AttemptLog, RunOptions, RunStopped, preflight, run_plan
from hw.sim_backend import SimActuators
from hw.taught import sidecar_path, to_taught, write_taught
from models.entry_point import run_program
from models.errors import ParameterError, TwinrigError
from models.output_paths import (JSON_FILE, RUN_FOLDER, TAUGHT_FILE, check_output_file,
                                 check_output_folder)
from models.signal import ChebyshevLowPass
from models.validate import in_range, non_negative, positive
from planners.plan import Plan
from sim.run import METRICS_JSON, RUN_CSV, RUN_RRD, Run
from twinrig.pipeline import measure, play
from twinrig.report import Progress, print_metrics, print_notes

RUN_LOG = "run.log.jsonl"
#: where an earlier run's files go when ``--out`` names its folder again
PREVIOUS = "previous"


def set_aside_previous_run(out: Path) -> list[str]:
    """Move an earlier run's files in ``out`` (run.csv, metrics.json, run.rrd, its log) into
    ``out/previous/`` (replacing an older one), so that an attempt that fails leaves its own
    log beside nothing that looks like its result, and loses no good earlier run. Returns the
    names moved."""
    names = [n for n in (RUN_CSV, METRICS_JSON, RUN_RRD, RUN_LOG) if (out / n).is_file()]
    if not names:
        return []
    prev = out / PREVIOUS
    try:
        if prev.is_dir():
            for old in prev.iterdir():
                if old.is_file():
                    old.unlink()
        prev.mkdir(exist_ok=True)
        for n in names:
            (out / n).replace(prev / n)
    except OSError as e:
        raise ParameterError(f"--out {str(out)!r}: cannot move the earlier run into "
                             f"{PREVIOUS}/: {e.strerror}") from None
    return names


def _rig_module(name: str):
    """The rig's CLI glue (import errors reported, never turned into None)."""
    from twinrig import rigs

    return rigs.load(name)


def run_options_from_args(args: argparse.Namespace, plan: Plan, mod) -> RunOptions:
    """The :class:`RunOptions` of ``twinrig run``, every value checked (ParameterError naming
    the option, the value, the unit and the rule), whatever the backend."""
    settle = args.settle
    if settle is None:
        settle = float(mod.settle_time(plan))
    else:
        settle = non_negative("--settle", settle, "s")
    lowpass = None
    if args.lowpass is not None:
        lowpass = ChebyshevLowPass(positive("--lowpass", args.lowpass, "Hz"))
    return RunOptions(settle=settle, lowpass=lowpass,
                      filter_velocity=not getattr(args, "no_filter_velocity", False))


def _udp_actuators(args: argparse.Namespace, spec, udp: tuple[str, int],
                   feedback_timeout: float = 1.0) -> UdpActuators:
    """The network adapter from ``--key``/``--insecure-loopback``/``--bind`` (checked)."""
    key = load_key(args.key) if args.key is not None else None
    bind = args.bind
    return UdpActuators(spec, *udp, AdapterOptions(feedback_timeout=feedback_timeout,
                                                   bind_host=bind),
                        key=key, insecure_loopback=args.insecure_loopback)


def _confirm(question: str, assume_yes: bool) -> bool:
    """Ask on a terminal; without one (scripts, CI) the answer is ``assume_yes``."""
    if assume_yes or not sys.stdin.isatty():
        return assume_yes
    try:
        return input(f"{question} [y/N] ").strip().lower() in ("y", "yes")
    except EOFError:
        return False


def _approach(args: argparse.Namespace, spec, plan: Plan, act, out: Path,
              log: AttemptLog) -> bool:
    """``--approach``: move the rig from the set-point it holds to the plan's first, at
    ``--approach-speed`` × its limits, shown before it runs. Returns whether it moved. The
    run's ``log`` gets the connection and the approach as events (the move's own samples go
    to ``approach/run.log.jsonl``)."""
    log.configure(act)
    pos = act.rig_position()
    if pos is None:
        return False
    held = pos[0]
    u0 = command_matrix(spec, plan.joints, plan.commands()[:1])[0]
    ap = plan_approach(spec, held, u0, fraction=args.approach_speed)
    if ap is None:
        print("approach: the rig already holds the plan's first set-point", file=sys.stderr)
        return False
    print("approach:", describe_approach(ap, spec), sep="\n", file=sys.stderr)
    if not _confirm("run the approach move now?", args.yes or not sys.stdin.isatty()):
        raise ParameterError("approach not confirmed: nothing moved")
    sub = out / "approach"
    sub.mkdir(parents=True, exist_ok=True)
    ap.save(sub)
    mod = _rig_module(spec.name)
    settle = max(APPROACH_SETTLE, float(mod.settle_time(ap)))
    log.event("approach", log=str(sub / RUN_LOG), duration=float(ap.t[-1]),
              held=[float(x) for x in held], to=[float(x) for x in u0])
    with Progress("approach") as prog:
        try:
            run_plan(ap, act, RunOptions(settle=settle), log=sub / RUN_LOG, progress=prog)
        except BaseException as e:
            log.abort(e, during="approach", log=str(sub / RUN_LOG))
            raise
        prog.done()
    log.event("approach done")
    return True


#: Least hold at the plan's start after an approach, s (the servos settle there before the
#: run; the rig's own settle time when longer).
APPROACH_SETTLE = 1.5


def _cmd_run(args: argparse.Namespace) -> int:
    check_output_folder(args.out, "--out", RUN_FOLDER)        # before anything is built or moves
    plan = Plan.load(args.plan)
    if plan.rig != args.rig:
        raise ParameterError(f"plan in {str(args.plan)!r} is for rig {plan.rig!r}, not {args.rig!r}")
    spec = rig_spec(args.rig)
    mod = _rig_module(args.rig)
    # pre-flight: every option and the plan are checked before anything is built or moves
    feedback_timeout = in_range("--feedback-timeout", args.feedback_timeout, 0.01, 60.0, "s")
    in_range("--approach-speed", args.approach_speed, 0.0, 1.0, lo_open=True)
    can = args.backend.startswith("canopen://")
    udp = None if args.backend == "sim" or can else parse_udp_url(args.backend)
    if udp is None and (args.key is not None or args.insecure_loopback or args.bind):
        raise ParameterError("--key, --insecure-loopback and --bind apply to udp:// backends, "
                             f"not to --backend {args.backend}")
    if args.node_ids is not None and not can:
        raise ParameterError("--node-ids applies to canopen:// backends only")
    opts = run_options_from_args(args, plan, mod)
    pf = preflight(plan, spec, opts, exact_derivatives=udp is None and not can)
    if pf.lowpass_ignored and opts.lowpass is not None:
        print(f"note: --lowpass {opts.lowpass.cutoff_hz:g} is not applied on --backend sim: the "
              f"simulator gives exact velocities and accelerations", file=sys.stderr)
    if can:
        from hw.canopen_cli import canopen_actuators
        act: Actuators = canopen_actuators(args, spec, feedback_timeout)   # budget checked
    elif udp is None:
        if args.approach:
            print("note: --approach does nothing on --backend sim: the simulated rig starts at "
                  "rest on the plan's first set-point", file=sys.stderr)
        act = SimActuators(spec, mod.scene_for(plan))
    else:
        udp_act = _udp_actuators(args, spec, udp, feedback_timeout)   # key checked; nothing sent
        act = udp_act
        if not udp_act.authenticated:
            print("warning: unauthenticated session (--insecure-loopback): anyone on this "
                  "machine can send this rig datagrams", file=sys.stderr)
    out = Path(args.out)
    try:   # the folder is made here, after every check: bad arguments leave none behind
        moved = set_aside_previous_run(out)
        if moved:
            print(f"note: {out} held an earlier run: its {', '.join(moved)} moved to "
                  f"{out / PREVIOUS}", file=sys.stderr)
        log_path = check_log_file(out / RUN_LOG, "--out's run log")
    except TwinrigError:
        act.close()
        raise
    # the log is opened before anything is sent: a rig that cannot be reached, a refusal or
    # a crash leaves it saying what was attempted and why it ended (hw.runner.AttemptLog)
    with act, AttemptLog(log_path, plan, act, pf.commands.shape[0]) as log:
        try:
            if (udp is not None or can) and args.approach and \
                    _approach(args, spec, plan, act, out, log):
                log.configure(act)   # a new session from where the approach left the rig
            with Progress(f"running on {act.backend}") as prog:
                run = play(mod, plan, act, options=opts, log=log, progress=prog)
                prog.done()
        except RunStopped:
            raise                    # its message names the log
        except BaseException:
            print(f"note: the run log {str(log_path)!r} says what was "
                  f"attempted and why it ended", file=sys.stderr)
            raise
    timing = timing_metrics(run)
    run = measure(mod, plan, run, timing, {k: TIMING_UNITS.get(k, "") for k in timing})
    notes = measurement_notes(run)
    if notes:
        run = replace(run, meta={**run.meta, "notes": notes})
    from twinrig.figures.source import with_plan_folder
    run = with_plan_folder(run, args.plan)      # twinrig report finds the plan from it
    run.save(out)
    if not args.no_record:
        mod.record(plan, run, out / RUN_RRD, False)
    print(f"{args.rig} run on {act.backend}: {run.n} samples, {run.t[-1]:.6g} s -> {out} "
          f"(log {out / RUN_LOG})")
    print_metrics(run.metrics, units=run.metric_units)
    print_notes(notes)
    return 0




def measurement_notes(run: Run) -> list[str]:
    """What a reader of a measured run's metrics must know (printed and kept in metrics.json's
    ``meta.notes``): its velocities come from encoder positions, and a belt run's velocity
    spike then reads encoder quantisation, with the floor quantisation alone gives on this
    move (``velocity_quantisation_floor``, see :mod:`sim.belt_metrics`)."""
    if not run.meta.get("measured"):
        return []
    from models.rigs import rig as rig_description

    units = set(rig_description(run.rig).units)
    unit = f" {units.pop()}" if len(units) == 1 else ""
    res = run.meta.get("resolution") or {}
    out = ["measured run: velocities and accelerations are derived from the sensors' positions "
           "(differentiated, then low-pass filtered: meta.derivatives in metrics.json); one "
           "count = " + ", ".join(f"{k} {v:.3g}{unit}" for k, v in res.items())]
    floor = run.metrics.get("velocity_quantisation_floor")
    spike_floor = run.metrics.get("velocity_spike_floor")
    if isinstance(floor, float) and isinstance(spike_floor, float):
        out.append(f"velocity_spike_derived and velocity_spike read encoder quantisation here, "
                   f"not only the belt: quantisation alone reads {floor:.3g} rad/s and "
                   f"{spike_floor:.3g} rad/s on this move (a rigid belt through the same "
                   f"encoder and differentiation: velocity_quantisation_floor, "
                   f"velocity_spike_floor); a spike near its floor is encoder noise — the "
                   f"simulator's exact velocities show the belt's own spike (`twinrig sim`)")
    mode = run.metrics.get("belt_mode_floor")
    if isinstance(mode, float):
        out.append(f"residual_vibration and belt_mode_peak read the sensors as well: the exact "
                   f"linear response read through the same sensors and filter gives "
                   f"{mode:.3g} rad (belt_mode_floor)")
    if run.meta.get("force"):
        out.append(f"force and torque figures are {run.meta['force']}")
    return out


def timing_metrics(run: Run) -> dict[str, float]:
    """The rig's servo-loop timing of a realtime run, as metrics (``rig_late_ticks``: ticks
    played more than one period late; p99 and worst lateness in s)."""
    t = run.meta.get("rig_timing") or {}
    return {f"rig_{k}": v for k, v in t.items()}


def _cmd_reset(args: argparse.Namespace) -> int:
    spec = rig_spec(args.rig)
    if args.backend.startswith("canopen://"):
        from hw.canopen_cli import reset_drives
        return reset_drives(args, spec)
    udp = parse_udp_url(args.backend)
    act = _udp_actuators(args, spec, udp)
    with act:
        said = act.reset_latch(args.reason)
    print(f"{args.rig} at {act.backend}: {said}")
    return 0


def _cmd_keygen(args: argparse.Namespace) -> int:
    path = write_key(args.file)
    print(f"wrote a new 256-bit key to {path} (mode 0600); copy it to the rig's controller "
          f"over a trusted channel and give both sides --key {path}")
    return 0


def _add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--key", type=Path, default=None, metavar="FILE",
                   help="pre-shared key file (hex, mode 0600; `twinrig keygen FILE` makes one) "
                        "shared with the rig; required unless --insecure-loopback")
    p.add_argument("--insecure-loopback", action="store_true",
                   help="no authentication (integrity check only): allowed only when the rig "
                        "and this end are on a loopback address")
    p.add_argument("--bind", default=None, metavar="ADDR",
                   help="local address to send from (default: 127.0.0.1 for a loopback rig, "
                        "else any interface)")


def _cmd_emulate(args: argparse.Namespace) -> int:
    if getattr(args, "bus", None) is not None:
        from hw.canopen_emulator import emulate_drives_from_args
        return emulate_drives_from_args(args)
    return emulate_from_args(args)


def _parse_cf(items: list[str] | None) -> dict[str, float]:
    out = {}
    for it in items or []:
        name, sep, val = it.partition("=")
        try:
            out[name] = float(val)
        except ValueError:
            sep = ""
        if not sep:
            raise ParameterError(f"--cf must be JOINT=PULSES_PER_UNIT, got {it!r}")
    return out


def _cmd_export(args: argparse.Namespace) -> int:
    check_output_file(args.out, "--out", TAUGHT_FILE)
    if sidecar_path(args.out).exists():
        check_output_file(sidecar_path(args.out), "--out's sidecar", JSON_FILE)
    plan = Plan.load(args.plan)
    if args.format != "taught":
        raise ParameterError(f"--format must be 'taught', got {args.format!r}")
    if plan.rig not in rig_names():
        raise ParameterError(f"plan rig {plan.rig!r} is not one of {list(rig_names())}")
    spec = rig_spec(plan.rig)
    data = to_taught(plan, spec, args.units, _parse_cf(args.cf))
    write_taught(data, args.out, plan, spec, header_comments=not args.no_header_comments)
    print(f"taught data ({args.units}, {data.values.shape[0]} samples of "
          f"{', '.join(data.joints)}) written to {args.out}, its metadata to "
          f"{sidecar_path(args.out)}")
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add `run`, `emulate` and `export` sub-commands (each with useful --help)."""
    p = subparsers.add_parser(
        "run", help="run a plan through the actuator interface (simulator or a rig over UDP)",
        description="Run a plan folder on a backend and write the run folder (run.csv, "
                    "metrics.json, run.rrd, and the run log run.log.jsonl written as it goes). "
                    "The plan is checked against the rig's limits before anything moves.")
    p.add_argument("rig", choices=list(rig_names()), help="the rig the plan is for")
    p.add_argument("--plan", required=True, type=Path, help="plan folder (plan.csv + plan.json)")
    p.add_argument("--backend", default="sim",
                   help="'sim' (MuJoCo), 'udp://HOST:PORT' (a rig or `twinrig emulate`) or "
                        "'canopen://INTERFACE/CHANNEL?bitrate=BIT_PER_S' (CiA 402 drives, "
                        "hw/CANOPEN.md); default sim")
    p.add_argument("--out", required=True, type=Path,
                   help="run folder to write: new, empty, or an earlier run folder to replace "
                        "(checked before anything moves)")
    p.add_argument("--settle", type=float, default=None,
                   help="hold the last set-point this long after the plan, s (default: the "
                        "rig's settle time)")
    p.add_argument("--lowpass", type=float, default=None,
                   help="cut-off of the 4th-order Chebyshev low-pass applied to the velocity and "
                        "acceleration derived from measured positions, Hz; must be below the "
                        "Nyquist frequency 1/(2T) (default: 100 for the belt, 20 for the arms "
                        "and gantries; checked before anything moves; not applied on --backend "
                        "sim, whose derivatives are exact)")
    p.add_argument("--no-filter-velocity", action="store_true",
                   help="low-pass only the derived acceleration, keep the raw differentiated "
                        "velocity (default: filter both)")
    p.add_argument("--feedback-timeout", type=float, default=1.0,
                   help="stop when the rig sends no feedback this long, s, in [0.01, 60] "
                        "(default 1.0; checked on every backend, used by udp://)")
    _add_link_arguments(p)
    p.add_argument("--approach", action="store_true",
                   help="if the rig does not hold the plan's first set-point, first move it "
                        "there (a synchronised trapezoid per joint from where it holds, shown "
                        "before it runs; asks on a terminal unless --yes), then run the plan")
    p.add_argument("--approach-speed", type=float, default=0.2, metavar="FRACTION",
                   help="the approach's velocity and acceleration as a fraction of the rig's "
                        "limits, in (0, 1] (default 0.2: the servos lag a fast move by more "
                        "than the following-error limit)")
    p.add_argument("--yes", action="store_true", help="do not ask before the approach move")
    p.add_argument("--no-record", action="store_true", help="do not write run.rrd")
    _add_canopen_run_arguments(p)
    p.set_defaults(func=_cmd_run)

    p = subparsers.add_parser(
        "reset", help="clear a rig's latched fault (after an e-stop or a fault while moving)",
        description="A rig that e-stopped, or faulted while moving, refuses every run until it "
                    "is reset. This connects, prints what was latched and clears it. Make sure "
                    "the rig is safe first.")
    p.add_argument("rig", choices=list(rig_names()), help="the rig")
    p.add_argument("--backend", required=True,
                   help="the rig: udp://HOST:PORT or canopen://INTERFACE/CHANNEL?bitrate=...")
    p.add_argument("--node-ids", default=None, metavar="JOINT=ID,...",
                   help="(canopen://) node ids of the drives (default: the rig's map)")
    p.add_argument("--reason", default="reset by operator", help="logged by the rig")
    _add_link_arguments(p)
    p.set_defaults(func=_cmd_reset)

    p = subparsers.add_parser(
        "keygen", help="write a new pre-shared key file for the rig link",
        description="Write 32 random bytes as hex to FILE with mode 0600 (refuses to overwrite).")
    p.add_argument("file", type=Path, help="key file to create")
    p.set_defaults(func=_cmd_keygen)

    p = subparsers.add_parser(
        "emulate", help="emulate a rig on UDP (plays set-points into the MuJoCo scene)",
        description="A rig emulator speaking the twinrig protocol (hw/PROTOCOL.md): encoder "
                    "quantisation, the belt's laser near the target, its own watchdog.")
    add_emulate_arguments(p)
    _add_canopen_emulate_arguments(p)
    p.set_defaults(func=_cmd_emulate)

    p = subparsers.add_parser(
        "export", help="export a plan as taught data for controllers that take a file",
        description="Write the plan's commanded joints at the sampling time, in SI units or in "
                    "absolute encoder pulses (CF = N*N_i/2pi, Appendix C), each count rounded "
                    "from the exact value.")
    p.add_argument("--plan", required=True, type=Path, help="plan folder")
    p.add_argument("--format", default="taught", choices=["taught"],
                   help="output format (default taught)")
    p.add_argument("--units", default="si", choices=["si", "pulses"],
                   help="si (rad, m) or pulses (encoder counts); default si")
    p.add_argument("--cf", action="append", metavar="JOINT=PULSES_PER_UNIT",
                   help="override a joint's conversion factor (default: 8192 pulse/rev x gear "
                        "/ 2pi; gantry 8192 pulse/rev / 10 mm lead); repeatable")
    p.add_argument("--out", required=True, type=Path,
                   help="CSV file to write; its metadata also goes to FILE.json beside it")
    p.add_argument("--no-header-comments", action="store_true",
                   help="leave out the '#' metadata lines above the CSV header (many CSV readers "
                        "take them as data); the sidecar FILE.json has the same metadata")
    p.set_defaults(func=_cmd_export)


def _add_canopen_run_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend canopen://...`` and ``--node-ids`` (hw/CANOPEN.md)."""
    p.add_argument("--node-ids", default=None, metavar="JOINT=ID,...",
                   help="(--backend canopen://INTERFACE/CHANNEL?bitrate=BIT_PER_S) CANopen node "
                        "ids of the joints' CiA 402 drives, overriding the rig's map in "
                        "hw/rigs.py (see hw/CANOPEN.md)")


def _add_canopen_emulate_arguments(p: argparse.ArgumentParser) -> None:
    """``twinrig emulate <rig> --bus canopen://...``: emulated CiA 402 drives."""
    from hw.canopen_emulator import add_arguments
    add_arguments(p, with_rig=False)


#: How a user starts this module's own entry point (its errors' prefix, models.entry_point).
PROG = "python -m twinrig.commands_hw"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG)
    sub = parser.add_subparsers(dest="command", required=True)
    add_commands(sub)
    args = parser.parse_args(argv)
    return run_program(PROG, lambda: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
