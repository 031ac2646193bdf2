"""A jerk-limited S-curve move (ruckig): what a user would pick instead of the compensator.

Not from the thesis. ruckig (a test dependency, ``pip install ruckig``) is imported only when
an S-curve is planned, so the base install plans everything else without it.
"""

from __future__ import annotations

import math

import numpy as np

from models.errors import InfeasibleError, TwinrigError
from planners.plan import check_sample_count


def scurve(q0: float, q1: float, v_max: float, a_max: float, jerk: float, ts: float
           ) -> tuple[np.ndarray, float]:
    """The time-optimal jerk-limited move q0 → q1 (rad) at rest at both ends within v_max
    (rad/s), a_max (rad/s²) and jerk (rad/s³), sampled at k·ts up to and including its end.

    Returns (r (N,), duration s)."""
    try:
        from ruckig import InputParameter, Result, Ruckig, Trajectory
    except ImportError:
        raise TwinrigError("profile 'scurve' needs ruckig, which is not installed: "
                           "pip install ruckig") from None
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [float(q0)], [float(q1)]
    inp.current_velocity = inp.target_velocity = [0.0]
    inp.current_acceleration = inp.target_acceleration = [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [jerk]
    traj = Trajectory(1)
    res = Ruckig(1).calculate(inp, traj)
    if res not in (Result.Working, Result.Finished):
        raise InfeasibleError(f"ruckig found no S-curve from {q0:g} to {q1:g} rad within "
                              f"v_max = {v_max:g} rad/s, a_max = {a_max:g} rad/s², "
                              f"jerk = {jerk:g} rad/s³ ({res})")
    T = float(traj.duration)
    check_sample_count("the S-curve", T, ts)
    n = int(math.ceil(T / ts - 1e-9)) + 1
    t = np.minimum(np.arange(n) * ts, T)
    r = np.array([traj.at_time(float(x))[0][0] for x in t])
    r[-1] = q1
    return r, T
