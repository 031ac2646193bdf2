"""The fastest speed factor the two-stage planner decomposes, for any locus (``--fastest``).

The same bisection ``twinrig compare arms`` runs for Table 3.2
(:func:`twinrig.tables.table_3_2.fastest_cooperative`), on the user's spec: one factor c
scales v_max^c and a_max^c together, and c is "feasible" when :func:`plan_two_stage`
decomposes the trajectory (a search that gives up counts as "not feasible", so the factor
found is a lower bound of the true one). The bracket: c = 1 first; if it plans, c = ``hi``;
if not, c is halved until it plans (at most ``halvings`` times), then bisected
``iterations`` times. Every attempt reports progress; the plan at the factor found is
returned with the attempts in its metrics.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from models.errors import InfeasibleError
from models.validate import positive, positive_int
from planners.api import Progress, ProgressReport
from planners.two_stage import TwoStageResult, TwoStageSpec, plan_two_stage


@dataclass(frozen=True)
class FastestResult:
    """The largest factor found, the plan there, and every attempt ``(factor, planned)``."""

    factor: float
    result: TwoStageResult
    attempts: tuple[tuple[float, bool], ...]


def scaled(spec: TwoStageSpec, c: float) -> TwoStageSpec:
    """``spec`` with v_max^c and a_max^c multiplied by ``c``."""
    return dataclasses.replace(spec, v_max=spec.v_max * c, a_max=spec.a_max * c)


def fastest_factor(spec: TwoStageSpec, hi: float = 2.0, iterations: int = 6, halvings: int = 5,
                   progress: Progress | None = None) -> FastestResult:
    """Bisect the speed factor (module docstring).

    Args:
        spec: the request at factor 1. hi: the largest factor tried, > 1.
        iterations: bisection steps after the bracket. halvings: most halvings below 1.
        progress: reports ``"two-stage --fastest: factor 0.875 plans (4/9)"``.
    Raises:
        InfeasibleError: not even ``2**-halvings`` plans; the message is the last attempt's.
    """
    hi = positive("hi", hi)
    iterations = positive_int("iterations", iterations)
    attempts: list[tuple[float, bool]] = []
    best: dict[str, Any] = {}
    total = 2 + iterations + halvings
    last_error: list[str] = []

    def ok(c: float) -> bool:
        try:
            best_res = plan_two_stage(scaled(spec, c))
        except InfeasibleError as e:
            attempts.append((c, False))
            last_error[:] = [str(e)]
            planned = False
        else:
            attempts.append((c, True))
            if c >= best.get("c", -1.0):
                best.update(c=c, res=best_res)
            planned = True
        if progress is not None:
            progress(ProgressReport(min(1.0, len(attempts) / total),
                                    f"two-stage --fastest: factor {c:.4g} "
                                    f"{'plans' if planned else 'does not plan'} "
                                    f"({len(attempts)}/{total} at most)", "fastest"))
        return planned

    lo, up = 0.0, hi
    if ok(1.0):
        lo = 1.0
        if ok(hi):
            lo = hi
    else:
        up, c = 1.0, 1.0
        for _ in range(halvings):
            c *= 0.5
            if ok(c):
                lo = c
                break
            up = c
        if lo == 0.0:
            raise InfeasibleError(f"two-stage --fastest: no speed factor down to {c:g} plans; "
                                  f"at {c:g}: {last_error[0]}")
    if lo < up:
        for _ in range(iterations):
            mid = 0.5 * (lo + up)
            if ok(mid):
                lo = mid
            else:
                up = mid
    res: TwoStageResult = best["res"]
    metrics = dict(res.plan.metrics)
    metrics["fastest_factor"] = best["c"]
    metrics["fastest_attempts"] = [[c, p] for c, p in attempts]
    params = dict(res.plan.params)
    params["fastest"] = {"factor": best["c"], "hi": hi, "iterations": iterations,
                         "halvings": halvings,
                         "reading": "bisection on a common factor of v_max^c and a_max^c; a "
                                    "search that gives up counts as not planning"}
    plan = dataclasses.replace(res.plan, metrics=metrics, params=params)
    return FastestResult(best["c"], dataclasses.replace(res, plan=plan), tuple(attempts))
