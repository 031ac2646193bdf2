"""The decoupled 2nd-order servo model of the arms' joints (eq. 3.9), simulated exactly.

Each joint follows G(s) = K_p K_v / (s² + K_v s + K_p K_v) from its position command,
independently of the others (the thesis's "second order kinematic model", sec. 3.4.2 and
Appendix D.2). The command is a zero-order hold at the plan's sampling time, as the MuJoCo
simulator plays it; the response is the exact ZOH solution (``models.lti.simulate_zoh``),
started at rest at the first command. Feeding the joint outputs through the kinematics gives
the achieved relative locus P_A − P_B for the thesis's comparison (Table 3.2, Fig. 3.12).

This is a kinematic model: it knows no torque limit, no inertia and no coupling, so under it
two identical servos track the relative motion with about the same lag as one (docs/readings.md §1.2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from models.arm import DualArmParams
from models.errors import ParameterError
from models.lti import simulate_zoh
from models.servo import second_order
from models.validate import finite_array, non_negative, positive

JOINTS = ("A.alpha", "A.beta", "B.alpha", "B.beta")


@dataclass(frozen=True)
class ServoResponse:
    """Joint outputs of the 2nd-order model.

    Attributes:
        t: sample times, shape (M,), s (the plan's samples, plus ``settle`` at the end).
        command: per joint, the held command, shape (M,), rad.
        position: per joint, the output at the sample instants, shape (M,), rad.
        velocity: per joint, the output velocity at the sample instants, shape (M,), rad/s.
    """

    t: np.ndarray
    command: Mapping[str, np.ndarray]
    position: Mapping[str, np.ndarray]
    velocity: Mapping[str, np.ndarray]


def simulate_second_order(commands: Mapping[str, np.ndarray], ts: float, k_p: float | Mapping[str, float],
                          k_v: float | Mapping[str, float], settle: float = 0.0) -> ServoResponse:
    """Exact ZOH response of eq. 3.9 per joint.

    Args:
        commands: joint name → commanded positions, each shape (N,), rad, sampled at ``ts``.
        ts: sampling time, s.
        k_p, k_v: loop gains, 1/s — one value for all joints or a mapping per joint.
        settle: extra time after the last command, held, s (rounded up to whole samples).

    Returns:
        :class:`ServoResponse` at t = k·ts, k = 0 .. N − 1 + ceil(settle/ts).
    """
    ts = positive("ts", ts, "s")
    settle = non_negative("settle", settle, "s")
    if not commands:
        raise ParameterError("commands must name at least one joint")
    extra = int(np.ceil(settle / ts - 1e-9))
    out_c: dict[str, np.ndarray] = {}
    out_p: dict[str, np.ndarray] = {}
    out_v: dict[str, np.ndarray] = {}
    n = None
    for name, u in commands.items():
        u = finite_array(f"command {name!r}", u, "rad", ndim=1)
        if n is None:
            n = u.size
        elif u.size != n:
            raise ParameterError(f"command {name!r} has {u.size} samples, expected {n}")
        kp = k_p[name] if isinstance(k_p, Mapping) else k_p
        kv = k_v[name] if isinstance(k_v, Mapping) else k_v
        g = second_order(kp, kv)
        uu = np.concatenate([u, np.full(extra, u[-1])])
        # Start at rest at the first command: simulate the deviation from u[0].
        resp = simulate_zoh(g, uu - uu[0], ts)
        ss = g.to_state_space()
        pos = resp.outputs[0][:-1] + uu[0]
        # velocity of the output: C A x (G is strictly proper, so y' = C A x + C B u = C A x).
        vel = (ss.C @ ss.A @ resp.states)[0][:-1]
        out_c[name], out_p[name], out_v[name] = uu, pos, vel
    assert n is not None
    t = np.arange(n + extra) * ts
    return ServoResponse(t=t, command=out_c, position=out_p, velocity=out_v)


def relative_position(rig: DualArmParams, joints: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """P_A − P_B in the global frame (eq. 3.2) minus its value at the start, m.

    ``joints`` maps ``A.alpha, A.beta, B.alpha, B.beta`` to arrays of the same shape.
    """
    missing = [j for j in JOINTS if j not in joints]
    if missing:
        raise ParameterError(f"joint positions missing for {missing}")
    rx, ry = rig.relative((joints["A.alpha"], joints["A.beta"]),
                          (joints["B.alpha"], joints["B.beta"]))
    q0 = rig.start_configuration()
    r0x, r0y = rig.relative((q0["A.alpha"], q0["A.beta"]), (q0["B.alpha"], q0["B.beta"]))
    return rx - r0x, ry - r0y


def tracking_errors(achieved: tuple[np.ndarray, np.ndarray],
                    objective: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Error in X and in Y between the achieved and the objective relative position at the same
    instants, m (the reading of Table 3.2's "maximum error in X / in Y"). Shapes (N,)."""
    ax, ay = (np.asarray(a, float) for a in achieved)
    ox, oy = (np.asarray(a, float) for a in objective)
    if ax.shape != ox.shape or ay.shape != oy.shape:
        raise ParameterError(f"achieved {ax.shape} and objective {ox.shape} must have equal shapes")
    return ax - ox, ay - oy


def contour_distance(achieved: tuple[np.ndarray, np.ndarray],
                     locus_xy: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Distance from each achieved point to the nearest point of a polyline locus, m, shape (N,).

    ``locus_xy``: densely sampled objective locus (x, y), shape (K,) each. This is the contour
    error proper (independent of timing), reported beside the X/Y errors.
    """
    px, py = (np.asarray(a, float).ravel() for a in achieved)
    lx, ly = (np.asarray(a, float).ravel() for a in locus_xy)
    if lx.size < 2:
        raise ParameterError("locus needs at least 2 points")
    ax, ay = lx[:-1], ly[:-1]
    dx, dy = np.diff(lx), np.diff(ly)
    seg2 = np.maximum(dx * dx + dy * dy, 1e-300)
    out = np.empty(px.size)
    step = max(1, 2_000_000 // max(1, ax.size))
    for s in range(0, px.size, step):
        qx = px[s:s + step, None]
        qy = py[s:s + step, None]
        u = np.clip(((qx - ax) * dx + (qy - ay) * dy) / seg2, 0.0, 1.0)
        d2 = (qx - ax - u * dx) ** 2 + (qy - ay - u * dy) ** 2
        out[s:s + step] = np.sqrt(d2.min(axis=1))
    return out
