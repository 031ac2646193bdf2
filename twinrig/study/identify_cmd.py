"""``twinrig identify belt --run DIR``: the belt model fitted to a run folder, printed with its
intervals and what the run leaves open, and written as a parameter file that
``twinrig plan belt --params FILE`` reads (:func:`read_params_file`)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from models.belt import BeltDriveParams, belt_mode
from models.errors import FileFormatError, ParameterError

UNITS = {"J_M": "kg·m²", "J_L": "kg·m²", "K_L": "N·m/rad", "D_L": "N·m·s/rad", "K_p": "1/s",
         "K_vg": "N·m·s/rad"}
#: a residual below this fraction of quantum/√12 means readings without noise (undithered)
UNDITHERED = 0.7
#: the ``kind`` of a parameter file
KIND = "twinrig belt parameters"


def read_params_file(path: str | Path) -> BeltDriveParams:
    """The belt parameter set in a parameter file (``twinrig identify`` writes one; a bare
    ``BeltDriveParams.as_dict()`` JSON object is read too). Bad files: FileFormatError, bad
    values: ParameterError naming the key."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"parameter file {str(p)!r} does not exist")
    try:
        doc = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FileFormatError(f"parameter file {str(p)!r}: not valid JSON ({e})") from None
    if isinstance(doc, dict) and "params" in doc:
        if doc.get("rig", "belt") != "belt":
            raise FileFormatError(f"parameter file {str(p)!r} is for rig {doc.get('rig')!r}, "
                                  "not 'belt'")
        doc = doc["params"]
    try:
        return BeltDriveParams.from_dict(doc)
    except ParameterError as e:
        raise ParameterError(f"parameter file {str(p)!r}: {e}") from None


def _measurement(run_dir: str, enc: float | None, laser: float | None) -> Any:
    from hw.rigs import belt_rig
    from models.belt_identify import BeltMeasurement
    from sim.run import Run

    run = Run.load(run_dir)
    if run.rig != "belt":
        raise FileFormatError(f"run folder {run_dir!r} is a {run.rig!r} run, not 'belt'")
    for j in ("belt.motor", "belt.load"):
        if j not in run.joints:
            raise FileFormatError(f"run folder {run_dir!r} has no {j!r} column")
    measured = bool(run.meta.get("measured"))
    spec = belt_rig()
    enc_q = enc if enc is not None else (spec.channels[0].resolution if measured else 0.0)
    las_q = laser if laser is not None else (spec.channels[1].resolution if measured else 0.0)
    load = run.position("belt.load").astype(float).copy()
    valid = run.extra.get("belt.load.valid")
    if valid is not None:
        load[np.asarray(valid) < 0.5] = np.nan
    ts = float(run.meta.get("control_period") or (run.t[1] - run.t[0]))
    return BeltMeasurement(ts, run.command("belt.motor"), run.position("belt.motor"), load,
                           enc_q, las_q), measured


def identify_belt_command(args: argparse.Namespace, out: TextIO) -> int:
    from models.belt_identify import fit_belt

    free = tuple(s.strip() for s in args.fit.split(",") if s.strip())
    start = read_params_file(args.start) if args.start else BeltDriveParams()
    meas, measured = _measurement(args.run, args.encoder_resolution, args.load_resolution)
    fit = fit_belt(meas, start, free)
    seen = int(np.isfinite(meas.load).sum())
    print(f"belt fit to {args.run}: {meas.n} samples ({'measured' if measured else 'simulated'}"
          f"; load seen at {seen}), {fit.nfev} model evaluations", file=out)
    print(f"  encoder quantum {meas.motor_resolution:.3g} rad, load sensor quantum "
          f"{meas.load_resolution:.3g} rad", file=out)
    for n in fit.free:
        lo, hi = fit.ci95[n]
        tag = "identified" if n in fit.identified else "OPEN (not pinned down by this run)"
        print(f"  {n:<5} = {fit.values[n]:.6g} {UNITS[n]:<10} 95 % [{lo:.4g}, {hi:.4g}]  "
              f"±{100 * fit.rel_halfwidth[n]:.3g} %  {tag}", file=out)
    s, lo, hi = fit.inertia_sum
    print(f"  J_M + J_L = {s:.6g} kg·m²  95 % [{lo:.4g}, {hi:.4g}]", file=out)
    if meas.motor_resolution > 0 or meas.load_resolution > 0:
        # statistical interval plus the worst-case shift any rounding within ±q/2 can cause
        for n in fit.free:
            wl, wh = fit.ci_worst[n]
            print(f"  {n:<5} with the worst-case quantisation bound ±{100 * fit.quant_bound[n]:.3g} %"
                  f" (log): [{wl:.4g}, {wh:.4g}]", file=out)
        s, wl, wh = fit.inertia_sum_worst
        print(f"  J_M + J_L with it: [{wl:.4g}, {wh:.4g}]", file=out)
    print(f"  residual RMS: motor {fit.rms_motor:.3g} rad, load {fit.rms_load:.3g} rad", file=out)
    try:
        f_hz, zeta = belt_mode(fit.params)
        print(f"  belt mode of the fit: {f_hz:.4g} Hz, damping ratio {zeta:.3g}", file=out)
    except ParameterError:
        pass
    for w in fit.weakest:
        print(f"  left open: the direction {w} (in log-parameters) barely changes the response",
              file=out)
    for name, rms, q in (("motor encoder", fit.rms_motor, meas.motor_resolution),
                         ("load sensor", fit.rms_load, meas.load_resolution)):
        if q > 0 and rms < UNDITHERED * q / math.sqrt(12.0):
            print(f"  warning: the {name}'s residual ({rms:.3g} rad RMS) is well below its "
                  f"quantum's {q / math.sqrt(12.0):.3g} rad (q/√12): its readings look free of "
                  "noise, so the rounding follows the signal and the intervals may be "
                  "optimistic", file=out)
    if fit.open:
        print("  to pin down the open parameters, excite the belt mode (more): "
              "twinrig plan belt --profile chirp --no-compensation, longer or with a larger "
              "--amax within the rig's limits", file=out)
    path = Path(args.out) if args.out else Path(args.run) / "identified.json"
    doc = {"kind": KIND, "rig": "belt", "params": fit.params.as_dict(),
           "fit": {k: v for k, v in fit.as_dict().items() if k != "params"},
           "run": str(args.run)}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    print(f"  parameter file: {path} (twinrig plan belt --params {path} ...)", file=out)
    return 0
