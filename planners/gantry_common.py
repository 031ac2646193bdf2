"""What every gantry planner shares: the fairness band, the plan's columns and its metrics.

A gantry planner decides, sample by sample, the global displacement of each end effector
from the common start point, ``dP_A`` and ``dP_B`` (m, shape (N, 2)), with
``dP_A − dP_B = rel`` on the locus (eq. 4.11). :func:`build_plan` turns that into the plan
folder's columns (docs/readings.md §3):

- ``A.x, A.y, B.x, B.y``: joint positions, m (B's x mirrored, eq. 4.6) — the commanded joints;
- ``A.ee_x, A.ee_y, B.ee_x, B.ee_y``: end effectors in the global frame, m;
- ``rel_x, rel_y``: the objective relative position P_A − P_B, m, zero at the start;
- ``locus_s``: arc length along the locus of each sample, m (information);
- any planner-specific information columns (the thesis planner adds ``mode``).

Rest at both ends: a plan starts at its first sample (the robots hold it before t = 0) and its
last two samples are equal (zero velocity at the end, eq. 4.14).

:class:`GantryTask` is what every gantry planner is asked (the rig and the locus); each
planner's spec extends it (:mod:`planners.gantry_optimal`, :mod:`planners.specs`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from models.errors import InfeasibleError, ParameterError
from models.gantry import DualGantryParams
from models.validate import as_float, instance_of
from planners.locus import Locus, s_locus
from planners.plan import Plan

JOINTS = ("A.x", "A.y", "B.x", "B.y")
DEFAULT_FAIRNESS = (0.35, 0.65)  # eq. 4.15


@dataclass(frozen=True)
class FairnessBand:
    """Eq. 4.15: each robot's displacement in a step is within ``[lo, hi]`` of the relative one.

    ``FairnessBand(0.35, 0.65)`` is the thesis's band; ``lo + hi`` must be 1 so the band is the
    same for both robots (A's share w in [lo, hi] ⇔ B's share 1 − w in [lo, hi]).
    """

    lo: float = DEFAULT_FAIRNESS[0]
    hi: float = DEFAULT_FAIRNESS[1]

    def __post_init__(self) -> None:
        lo = as_float("fairness lo", self.lo)
        hi = as_float("fairness hi", self.hi)
        if not 0.0 <= lo < hi <= 1.0:
            raise ParameterError(f"fairness band must satisfy 0 <= lo < hi <= 1, got "
                                 f"[{lo:g}, {hi:g}]")
        if abs(lo + hi - 1.0) > 1e-9:
            raise ParameterError(f"fairness band must be symmetric (lo + hi = 1) so it bounds "
                                 f"both robots alike, got [{lo:g}, {hi:g}]")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def parse(cls, text: str) -> "FairnessBand | None":
        """``"LO:HI"`` → band, ``"off"`` → None."""
        t = str(text).strip().lower()
        if t == "off":
            return None
        try:
            lo, hi = (float(v) for v in t.split(":"))
        except ValueError:
            raise ParameterError(f"fairness must be 'LO:HI' (e.g. 0.35:0.65) or 'off', "
                                 f"got {text!r}") from None
        return cls(lo, hi)

    def as_list(self) -> list[float]:
        return [self.lo, self.hi]


@dataclass(frozen=True)
class GantryTask:
    """What every gantry planner is asked: the two gantries and the relative locus.

    Attributes:
        rig: the two gantries (``models.gantry.DualGantryParams``): each robot's ``a_max`` is
            its per-axis acceleration limit, m/s² (eq. 4.13), ``rig.ts`` the sampling
            (= segmentation) time T_s, s. Default: the default rig (1 m/s² per axis, 2 ms).
        locus: the objective relative locus P_A − P_B, relative to its start, m (default the
            S with r = 0.01 m).
    """

    rig: DualGantryParams = field(default_factory=DualGantryParams)
    locus: Locus = field(default_factory=s_locus)

    def __post_init__(self) -> None:
        instance_of("rig", self.rig, DualGantryParams, "models.gantry.DualGantryParams")
        instance_of("locus", self.locus, Locus, "planners.locus.Locus")


def check_fairness(fairness: object) -> FairnessBand | None:
    """``fairness`` if it is a :class:`FairnessBand` or None (the band off); ParameterError
    otherwise."""
    if fairness is not None and not isinstance(fairness, FairnessBand):
        raise ParameterError(f"fairness must be a planners.gantry_common.FairnessBand or None "
                             f"(off), got {fairness!r}")
    return fairness


def build_plan(rig: DualGantryParams, locus: Locus, planner: str, s: np.ndarray,
               d_a: np.ndarray, d_b: np.ndarray, params: Mapping[str, Any],
               metrics: Mapping[str, Any], info: Mapping[str, np.ndarray] | None = None,
               hold_end: bool = True) -> Plan:
    """Assemble a gantry :class:`Plan` from the two robots' global displacements.

    Args:
        rig: the two gantries (bases, axis signs, start point, ``ts``).
        locus: the objective locus; ``rel = d_a − d_b`` must lie on it.
        planner: plan.json ``planner``.
        s: arc length of each sample, shape (N,), m.
        d_a, d_b: displacement of A's and B's end effector from the start, global, (N, 2), m.
        params, metrics: plan.json content (the rig's ``as_dict()`` is put under ``"rig"``
            and the locus added here).
        info: extra information columns, each shape (N,).
        hold_end: append one sample equal to the last one (zero end velocity).
    """
    s = np.asarray(s, dtype=float)
    d_a = np.asarray(d_a, dtype=float)
    d_b = np.asarray(d_b, dtype=float)
    info = {k: np.asarray(v, dtype=float) for k, v in (info or {}).items()}
    if hold_end:
        s = np.append(s, s[-1])
        d_a = np.vstack([d_a, d_a[-1:]])
        d_b = np.vstack([d_b, d_b[-1:]])
        info = {k: np.append(v, v[-1]) for k, v in info.items()}
    n = s.size
    X0, Y0 = rig.start
    cols: dict[str, np.ndarray] = {}
    ee = {}
    for g, d in (("A", d_a), ("B", d_b)):
        gp = rig.robot(g)
        ex, ey = X0 + d[:, 0], Y0 + d[:, 1]
        jx, jy = gp.to_local(ex, ey)
        for ax, q in (("x", jx), ("y", jy)):
            lo, hi = gp.joint_range(ax)
            bad = np.flatnonzero((q < lo - 1e-12) | (q > hi + 1e-12))
            if bad.size:
                k = int(bad[0])
                raise InfeasibleError(
                    f"robot {g}'s {ax} axis would leave its travel [{lo:g}, {hi:g}] m: "
                    f"{q[k]:.6g} m at t = {k * rig.ts:.6g} s (s = {s[k]:.6g} m along the "
                    f"{locus.length:.6g} m locus); the locus does not fit the two gantries")
        cols[f"{g}.x"], cols[f"{g}.y"] = jx, jy
        ee[g] = (ex, ey)
    for g in ("A", "B"):
        cols[f"{g}.ee_x"], cols[f"{g}.ee_y"] = ee[g]
    rel = d_a - d_b
    cols["rel_x"], cols["rel_y"] = rel[:, 0], rel[:, 1]
    cols["locus_s"] = s
    cols.update(info)
    t = np.arange(n) * rig.ts
    p = dict(params)
    p["rig"] = rig.as_dict()          # the one key every rig's plans use (planners.plan.rig_params)
    p.setdefault("locus", locus.describe())
    p.setdefault("T_s", rig.ts)
    m = dict(metrics)
    m.update(axis_metrics(cols, rig))
    m.update(fairness_metrics(d_a, d_b))
    return Plan(rig="gantry", planner=planner, t=t, columns=cols, joints=JOINTS, ts=rig.ts,
                params=p, metrics=m,     # every column but info is a position, m; info: inferred
                units={k: "m" for k in cols if k not in info})


def second_differences(x: np.ndarray, ts: float) -> np.ndarray:
    """Accelerations as second differences with the robot at rest before the first sample.

    ``a[k] = (x[k+1] − 2 x[k] + x[k−1]) / ts²`` for k = 0 … N−2 with ``x[−1] = x[0]``;
    shape (N−1,), unit/s².
    """
    xp = np.concatenate([[x[0]], x])
    return (xp[2:] - 2 * xp[1:-1] + xp[:-2]) / ts ** 2


def axis_metrics(cols: Mapping[str, np.ndarray], rig: DualGantryParams) -> dict[str, float]:
    """Peak |velocity| (first difference) and |acceleration| (second difference) per joint,
    and their ratio to the joint's acceleration limit."""
    out: dict[str, float] = {}
    for j in JOINTS:
        x = np.asarray(cols[j])
        v = np.diff(x) / rig.ts
        a = second_differences(x, rig.ts)
        lim = rig.robot(j[0]).a_max
        out[f"{j}.peak_velocity"] = float(np.max(np.abs(v)))
        out[f"{j}.peak_acceleration"] = float(np.max(np.abs(a)))
        out[f"{j}.acceleration_ratio"] = float(np.max(np.abs(a)) / lim)
    out["peak_acceleration_ratio"] = max(out[f"{j}.acceleration_ratio"] for j in JOINTS)
    return out


def step_fairness(d_a: np.ndarray, d_b: np.ndarray, rel_tol: float = 1e-12,
                  abs_tol: float = 1e-9) -> np.ndarray:
    """Robot A's share |dP_A| / |dP_A − dP_B| of each step (eq. 4.15).

    NaN for steps whose relative displacement is below ``abs_tol`` m (or ``rel_tol`` of the
    largest): differences of positions of ~0.1 m carry ~1e-17 m of rounding, so the share of a
    step of a few 1e-14 m (a stop at a tight corner) is not defined to better than 1e-3.
    """
    sa = np.diff(d_a, axis=0)
    sr = np.diff(d_a - d_b, axis=0)
    na = np.hypot(sa[:, 0], sa[:, 1])
    nr = np.hypot(sr[:, 0], sr[:, 1])
    big = nr > max(rel_tol * float(nr.max(initial=0.0)), abs_tol)
    out = np.full(nr.shape, np.nan)
    out[big] = na[big] / nr[big]
    return out


def fairness_metrics(d_a: np.ndarray, d_b: np.ndarray) -> dict[str, float]:
    """Min and max of A's share per step and its overall share (A's path / relative path)."""
    f = step_fairness(d_a, d_b)
    ok = np.isfinite(f)
    sa = np.diff(d_a, axis=0)
    sb = np.diff(d_b, axis=0)
    la = float(np.hypot(sa[:, 0], sa[:, 1]).sum())
    lb = float(np.hypot(sb[:, 0], sb[:, 1]).sum())
    return {"fairness_min": float(np.min(f[ok])) if ok.any() else float("nan"),
            "fairness_max": float(np.max(f[ok])) if ok.any() else float("nan"),
            "fairness_overall": la / (la + lb) if la + lb > 0 else float("nan")}
