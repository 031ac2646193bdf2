"""What the two cooperative rigs (arms, gantries) share in the CLI: loci and error signals."""

from __future__ import annotations

import math

import numpy as np

from models.errors import FileFormatError
from planners.locus import Locus, csv_locus, locus_from_description, s_locus, v_locus
from planners.plan import Plan


def make_locus(name: str, radius: float = 0.01, corner_radius: float = 0.005) -> Locus:
    """``"s"``, ``"v"`` or a CSV file path (header ``x,y``) → the locus."""
    if name == "s":
        return s_locus(radius)
    if name == "v":
        return v_locus()
    return csv_locus(name, corner_radius)


def locus_of(plan: Plan) -> Locus:
    """Rebuild the plan's locus from ``params["locus"]`` (its primitives)."""
    try:
        return locus_from_description(plan.params.get("locus"))
    except FileFormatError as e:
        raise FileFormatError(f"plan ({plan.planner}): {e}") from None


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


def error_figures(sig: dict[str, np.ndarray], prefix: str = "",
                  rms_mask: np.ndarray | None = None) -> dict[str, float]:
    """Max |error| in X and Y, max and rms contour error, final error (m)."""
    c = sig["contour_error"] if rms_mask is None else sig["contour_error"][rms_mask]
    return {f"{prefix}max_err_x": float(np.max(np.abs(sig["err_x"]))),
            f"{prefix}max_err_y": float(np.max(np.abs(sig["err_y"]))),
            f"{prefix}max_contour_error": float(np.max(sig["contour_error"])),
            f"{prefix}rms_contour_error": float(np.sqrt(np.mean(c ** 2))),
            f"{prefix}final_error": float(math.hypot(sig["err_x"][-1], sig["err_y"][-1]))}
