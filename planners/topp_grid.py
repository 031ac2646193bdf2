"""A small time-optimal path parameterisation on a grid, for inner loops (TOPP-RA, collocation).

The problem: a path q(s) with n coordinates on a grid s_0 < … < s_N, each coordinate's
acceleration bounded, ``|q_j'(s) s̈ + q_j''(s) ṡ²| ≤ a_j``, and the speed bounded,
``ṡ² ≤ x_max(s)`` (velocity limits of any kind folded into one curve by the caller), rest at
both ends. In the variables x = ṡ² and u = s̈ (constant on each grid interval, so
x_{i+1} = x_i + 2 Δ_i u_i) every constraint is linear at each grid point, and reachability
analysis (Pham & Pham, TOPP-RA, 2018) solves it exactly for the discretised problem with one
backward pass (the largest x at each point from which the end can still be reached at rest)
and one greedy forward pass (the largest u that stays inside those sets).

Why not toppra here: toppra solves exactly this (and is what :mod:`planners.arm_optimal` and
the final profile of :mod:`planners.arm_coop_optimal` use), but an optimiser of the path
itself calls it thousands of times, and toppra's generic constraint objects cost ~15 ms per
call against ~2 ms here; the two agree on the same grid (tested). Each 1-D step has a
closed form because a single interval's constraints bound u by linear functions of x:

- for a coordinate with q_j' ≠ 0, u ∈ [−a_j/|q_j'| − (q_j''/q_j') x, a_j/|q_j'| − (q_j''/q_j') x];
- the next point must stay in [0, K_{i+1}]: u ∈ [−x/(2Δ), (K_{i+1} − x)/(2Δ)].

The crossings of those lines give the maximum-velocity curve (independent of the pass) and
the backward step's bound; constraints are applied at the grid points (collocation).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from models.errors import InfeasibleError, ParameterError

#: |q_j'| below this (rad/m) counts as zero: the constraint is |q_j''| ṡ² ≤ a_j alone
_TINY = 1e-12


class GridProfile(NamedTuple):
    """A time-optimal speed profile on a grid (:func:`topp_on_grid`)."""

    x: np.ndarray        #: ṡ² at each grid point (N+1,), (m/s)²; 0 at both ends
    mvc: np.ndarray      #: the maximum-velocity curve, ṡ² bound at each point (N+1,), (m/s)²
    duration: float      #: time from rest to rest, s (constant s̈ on each interval)
    controllable: np.ndarray  #: K_i: the largest ṡ² at each point from which the end can
    #: still be reached at rest (N+1,), (m/s)²: no feasible motion is faster anywhere


def max_velocity_curve(dq: np.ndarray, ddq: np.ndarray, a_lim: np.ndarray,
                       x_cap: np.ndarray) -> np.ndarray:
    """The largest ṡ² at which the acceleration bounds still leave some s̈, at each point.

    Args:
        dq, ddq: q'(s), q''(s) at the grid points, shape (N+1, n).
        a_lim: acceleration bound of each coordinate, shape (n,), > 0.
        x_cap: a bound on ṡ² from velocity limits, shape (N+1,) (``inf`` for none).
    Returns:
        shape (N+1,), (m/s)².
    """
    absd = np.abs(dq)
    safe = np.where(absd > _TINY, dq, 1.0)
    r = np.where(absd > _TINY, ddq / safe, 0.0)          # slope of u bounds in x
    w = np.where(absd > _TINY, a_lim / np.where(absd > _TINY, absd, 1.0), np.inf)  # half width
    # lo_j(x) = −w_j − r_j x ≤ hi_k(x) = w_k − r_k x  ⇔  (r_k − r_j) x ≤ w_j + w_k
    x = np.array(x_cap, dtype=float, copy=True)
    n = dq.shape[1]
    for j in range(n):
        for k in range(n):
            if j == k:
                continue
            dr = r[:, k] - r[:, j]
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = np.where(dr > 0, (w[:, j] + w[:, k]) / np.where(dr > 0, dr, 1.0), np.inf)
            x = np.minimum(x, bound)
    # a coordinate that does not move along the path: |q''| x ≤ a
    still = absd <= _TINY
    with np.errstate(divide="ignore"):
        xs = np.where(still & (np.abs(ddq) > 0), a_lim / np.where(np.abs(ddq) > 0, np.abs(ddq), 1.0),
                      np.inf)
    x = np.minimum(x, xs.min(axis=1))
    return np.maximum(x, 0.0)


def topp_on_grid(grid: np.ndarray, dq: np.ndarray, ddq: np.ndarray, a_lim: np.ndarray,
                 x_cap: np.ndarray | None = None, interpolation: bool = True,
                 smooth: float = 0.0) -> GridProfile:
    """Time-optimal ṡ² on ``grid`` (m) for the path derivatives ``dq``, ``ddq`` (N+1, n).

    Rest at both ends. With ``interpolation`` (toppra's ``Interpolation`` scheme, the
    default) each interval's s̈ must also satisfy the bounds at the interval's *end*, with
    x_{i+1} = x_i + 2Δu, i.e. rows (q'_{i+1} + 2Δ q''_{i+1}) u + q''_{i+1} x; this keeps a
    coarse grid's time close to a fine grid's (second order in Δ instead of first).
    ``smooth`` > 0 replaces every minimum of the passes by a soft minimum with temperature
    ``smooth`` times the minimum (never above the minimum, so the profile stays slower than
    the exact one): the duration becomes a smooth function of q', q'' for an optimiser
    working on the path, at the price of being ≈ smooth·log(rows) too long.
    Raises :class:`InfeasibleError` if the profile stops inside the path (the
    maximum-velocity curve is zero somewhere inside) and :class:`ParameterError` for arrays
    of the wrong shape.
    """
    grid = np.asarray(grid, float)
    dq = np.asarray(dq, float)
    ddq = np.asarray(ddq, float)
    a_lim = np.asarray(a_lim, float)
    m = grid.size
    if grid.ndim != 1 or m < 2 or dq.shape != ddq.shape or dq.shape[0] != m or \
            a_lim.shape != (dq.shape[1],) or np.any(np.diff(grid) <= 0) or np.any(a_lim <= 0):
        raise ParameterError(f"topp_on_grid needs an increasing grid (N+1,), q', q'' of shape "
                             f"(N+1, n) and n bounds > 0; got grid {grid.shape}, q' {dq.shape}, "
                             f"q'' {ddq.shape}, bounds {a_lim.shape}")
    cap = np.full(m, np.inf) if x_cap is None else np.asarray(x_cap, float)
    mvc = max_velocity_curve(dq, ddq, a_lim, cap)
    sm = float(smooth)
    if interpolation:
        # rows of interval i: the bounds at point i, and at point i+1 reached with the same u
        h2 = 2.0 * np.diff(grid)[:, None]
        dq = np.vstack([np.hstack([dq[:-1], dq[1:] + h2 * ddq[1:]]), np.hstack([dq[-1:]] * 2)])
        ddq = np.vstack([np.hstack([ddq[:-1], ddq[1:]]), np.hstack([ddq[-1:]] * 2)])
        a_lim = np.concatenate([a_lim, a_lim])
    absd = np.abs(dq)
    moving = absd > _TINY
    r = np.where(moving, ddq / np.where(moving, dq, 1.0), 0.0)
    w = np.where(moving, a_lim / np.where(moving, absd, 1.0), np.inf)
    h = np.diff(grid)
    # backward pass: K_i = max x ≤ mvc_i with lo_j(x) ≤ (K_{i+1} − x)/(2Δ_i) for all j
    K = np.empty(m)
    K[-1] = 0.0
    rl, wl = r.tolist(), w.tolist()
    mv = mvc.tolist()
    for i in range(m - 2, -1, -1):
        inv = 1.0 / (2.0 * h[i])
        kk = K[i + 1] * inv
        best = mv[i]
        cands = [best]
        for rj, wj in zip(rl[i], wl[i]):
            c = inv - rj
            if wj == math.inf:
                continue
            if c > 0.0:
                b = (kk + wj) / c
            elif c < 0.0:          # the next point must stay ≥ 0: hi_j(x) ≥ −x/(2Δ)
                b = wj / -c
            else:
                continue
            cands.append(b)
            if b < best:
                best = b
        if sm > 0.0:
            best = _softmin(cands, best, sm)
        K[i] = best if best > 0.0 else 0.0
    # forward pass: x_0 = 0, the largest u within every hi_j(x_i) and K_{i+1}
    x = np.empty(m)
    x[0] = 0.0
    xi = 0.0
    Kl = K.tolist()
    for i in range(m - 1):
        u = math.inf
        for rj, wj in zip(rl[i], wl[i]):
            v = wj - rj * xi
            if v < u:
                u = v
        nxt = xi + 2.0 * h[i] * u
        if nxt > Kl[i + 1]:
            nxt = Kl[i + 1]
        if sm > 0.0 and nxt > 0.0:
            h2i = 2.0 * h[i]
            cands = [Kl[i + 1]] + [xi + h2i * (wj - rj * xi) for rj, wj in zip(rl[i], wl[i])
                                   if wj != math.inf]
            nxt = _softmin(cands, nxt, sm)
        if nxt < 0.0:
            nxt = 0.0
        x[i + 1] = nxt
        xi = nxt
    x[-1] = 0.0
    sd = np.sqrt(x)
    den = sd[1:] + sd[:-1]
    if np.any(den <= 0.0):
        k = int(np.argmax(den <= 0.0))
        raise InfeasibleError(f"the time-optimal profile stops inside the path at s = "
                              f"{grid[k]:.6g} m (no speed is feasible there)")
    return GridProfile(x, mvc, float(np.sum(2.0 * h / den)), K)


def _softmin(values: list[float], m: float, sigma: float) -> float:
    """m − τ log Σ exp(−(v − m)/τ) with τ = sigma·m: a smooth minimum ≤ m = min(values)."""
    if m <= 0.0:
        return m
    tau = sigma * m
    acc = 0.0
    for v in values:
        d = (v - m) / tau
        if d < 40.0:
            acc += math.exp(-d)
    return m - tau * math.log(acc)


__all__ = ["GridProfile", "max_velocity_curve", "topp_on_grid"]
