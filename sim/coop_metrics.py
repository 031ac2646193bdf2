"""What the two cooperative rigs' runs (arms, ch. 3; gantries, ch. 4) are both judged by.

Both rigs are judged on the achieved relative position P_A − P_B (relative to the start)
against the plan's objective ``rel_x, rel_y`` at the same instants:

- :func:`relative_signals`: the signals of a run (achieved, objective, errors, contour error);
- :class:`ContourErrors`: the figures of those signals — max |error| in X and in Y (Table
  3.2's "maximum error in X / in Y"), max and rms contour error (the distance to the locus)
  and the final error, m;
- :class:`ForceUse`: how much of the actuators' force range the run used (peak ratio and the
  fraction of samples with any actuator at its limit).

The rigs' own results, :class:`sim.arm_metrics.ArmRunMetrics` and
:class:`sim.gantry_metrics.GantryRunMetrics`, are made of these.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from planners.locus import Locus
from planners.plan import Plan
from sim.run import Run


def extend(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` cut or extended (holding its last value) to ``n`` samples."""
    x = np.asarray(x, float)
    return x[:n] if x.size >= n else np.concatenate([x, np.full(n - x.size, x[-1])])


def relative_signals(plan: Plan, rx: np.ndarray, ry: np.ndarray, locus: Locus
                     ) -> dict[str, np.ndarray]:
    """The achieved relative position ``(rx, ry)`` (N,) against the plan's objective:
    ``rel_x, rel_y``, ``rel_x.ref, rel_y.ref`` (held after the plan's end), ``err_x, err_y``
    (achieved − objective, m) and ``contour_error`` (distance to the locus, m)."""
    n = np.asarray(rx).size
    ox, oy = extend(plan["rel_x"], n), extend(plan["rel_y"], n)
    return {"rel_x": rx, "rel_y": ry, "rel_x.ref": ox, "rel_y.ref": oy, "err_x": rx - ox,
            "err_y": ry - oy, "contour_error": locus.distance(np.stack([rx, ry], axis=1))}


@dataclass(frozen=True)
class ContourErrors:
    """How far a relative motion was from the plan's objective, all in m.

    Attributes:
        max_err_x, max_err_y: max |achieved − objective| in X and in Y at the same instants.
        max_contour_error: max distance of the achieved point from the locus.
        rms_contour_error: rms of that distance (over the samples :meth:`of` is told).
        final_error: |achieved − objective| at the last sample.
    """

    max_err_x: float
    max_err_y: float
    max_contour_error: float
    rms_contour_error: float
    final_error: float

    @classmethod
    def of(cls, sig: dict[str, np.ndarray], rms_mask: np.ndarray | None = None
           ) -> ContourErrors:
        """The figures of :func:`relative_signals`' ``err_x``, ``err_y``, ``contour_error``;
        the rms over the samples where ``rms_mask`` (N,) is true (all when None)."""
        c = sig["contour_error"] if rms_mask is None else sig["contour_error"][rms_mask]
        return cls(max_err_x=float(np.max(np.abs(sig["err_x"]))),
                   max_err_y=float(np.max(np.abs(sig["err_y"]))),
                   max_contour_error=float(np.max(sig["contour_error"])),
                   rms_contour_error=float(np.sqrt(np.mean(c ** 2))),
                   final_error=float(math.hypot(sig["err_x"][-1], sig["err_y"][-1])))

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        """``{prefix + field: value}`` in field order (``model2.max_err_x``, …)."""
        return {f"{prefix}{k}": v for k, v in asdict(self).items()}

    @classmethod
    def units(cls, prefix: str = "") -> dict[str, str]:
        """The unit of each :meth:`as_dict` name: every figure is a distance, m."""
        return {f"{prefix}{f.name}": "m" for f in fields(cls)}


def error_figures(sig: dict[str, np.ndarray], prefix: str = "",
                  rms_mask: np.ndarray | None = None) -> dict[str, float]:
    """:class:`ContourErrors` of ``sig`` as a dict with ``prefix`` on every name."""
    return ContourErrors.of(sig, rms_mask).as_dict(prefix)


@dataclass(frozen=True)
class ForceUse:
    """How much of its actuators' force range a run used.

    Attributes:
        peak_force_ratio: max over the joints and samples of |force| / force limit,
            dimensionless (0 when the run recorded no force).
        saturated_fraction: fraction of the run's samples at which any actuator is at its
            limit (ratio ≥ 1 − 1e-9), dimensionless.
    """

    peak_force_ratio: float
    saturated_fraction: float

    @classmethod
    def of(cls, run: Run, joints: Sequence[str], limit: Callable[[str], float]) -> ForceUse:
        """From the run's ``<joint>.force`` signals (N or N·m; joints without one are skipped)
        against ``limit(joint)``, the half-width of the joint's force range in the same unit."""
        peak, any_sat = 0.0, np.zeros(run.n, bool)
        for j in joints:
            f = run.extra.get(f"{j}.force")
            if f is None:
                continue
            ratio = np.abs(np.asarray(f)) / limit(j)
            peak = max(peak, float(ratio.max()))
            any_sat |= ratio >= 1 - 1e-9
        return cls(peak_force_ratio=peak, saturated_fraction=float(any_sat.mean()))

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def units(cls) -> dict[str, str]:
        """The unit of each :meth:`as_dict` name: both are ratios (``"-"``)."""
        return {f.name: "-" for f in fields(cls)}
