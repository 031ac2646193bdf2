"""Validation helpers that produce messages naming the value, the unit and the rule.

Every public constructor and planner entry point funnels its numeric input through these,
so that ``a_max must be > 0 rad/s², got -1`` is what a user reads instead of a numpy traceback.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from models.errors import ParameterError


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value) if isinstance(value, str) else str(value)


def as_float(name: str, value: Any, unit: str = "") -> float:
    """Return ``value`` as a finite float or raise :class:`ParameterError`."""
    u = f" {unit}" if unit else ""
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a number{u}, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number{u}, got {value!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{name} must be finite ({unit or 'no unit'}), got {_fmt(x)}")
    return x


def positive(name: str, value: Any, unit: str = "") -> float:
    """``value > 0``, finite."""
    x = as_float(name, value, unit)
    if not x > 0.0:
        raise ParameterError(f"{name} must be > 0{_sp(unit)}, got {_fmt(x)}")
    return x


def non_negative(name: str, value: Any, unit: str = "") -> float:
    """``value >= 0``, finite."""
    x = as_float(name, value, unit)
    if x < 0.0:
        raise ParameterError(f"{name} must be >= 0{_sp(unit)}, got {_fmt(x)}")
    return x


def negative(name: str, value: Any, unit: str = "") -> float:
    """``value < 0``, finite."""
    x = as_float(name, value, unit)
    if not x < 0.0:
        raise ParameterError(f"{name} must be < 0{_sp(unit)}, got {_fmt(x)}")
    return x


def in_range(name: str, value: Any, lo: float, hi: float, unit: str = "",
             lo_open: bool = False, hi_open: bool = False) -> float:
    """``lo <= value <= hi`` (either end optionally open), finite."""
    x = as_float(name, value, unit)
    ok_lo = x > lo if lo_open else x >= lo
    ok_hi = x < hi if hi_open else x <= hi
    if not (ok_lo and ok_hi):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ParameterError(
            f"{name} must lie in {lb}{_fmt(lo)}, {_fmt(hi)}{rb}{_sp(unit)}, got {_fmt(x)}")
    return x


def instance_of(name: str, value: Any, cls: type, qualname: str) -> Any:
    """``value`` if it is a ``cls``, else a ParameterError naming ``qualname`` (the class as a
    user imports it, e.g. ``"planners.locus.Locus"``) and the type given."""
    if not isinstance(value, cls):
        raise ParameterError(f"{name} must be a {qualname}, got {type(value).__name__}")
    return value


def positive_int(name: str, value: Any) -> int:
    """A whole number ``>= 1``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a whole number >= 1, got {value!r}") from None
        if not (math.isfinite(f) and f == int(f)):
            raise ParameterError(f"{name} must be a whole number >= 1, got {value!r}")
        value = int(f)
    if value < 1:
        raise ParameterError(f"{name} must be a whole number >= 1, got {value}")
    return int(value)


def finite_array(name: str, values: Any, unit: str = "", ndim: int | None = None) -> np.ndarray:
    """``values`` as a float array with every element finite (and ``ndim`` dims if given)."""
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of numbers{_sp(unit)}") from None
    if ndim is not None and a.ndim != ndim:
        raise ParameterError(f"{name} must be a {ndim}-D array, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = idx[0] if len(idx) == 1 else idx
        raise ParameterError(
            f"{name} must be finite{_sp(unit)} everywhere, got {a[tuple(idx)]} at index {where}")
    return a


def _sp(unit: str) -> str:
    return f" {unit}" if unit else ""
