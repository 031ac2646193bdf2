"""Reading a parameter set back from its ``as_dict()``: the rules every ``from_dict`` shares.

``X.from_dict(x.as_dict()) == x`` for every parameter set ``X`` in :mod:`models`, also after a
JSON round trip (plan.json). ``from_dict`` accepts exactly what ``as_dict`` writes:

- **Keys.** Each key must be a field of the set or one of the figures ``as_dict`` derives from
  the fields (``servo_kp``, ``base_B``, …). Any other key is refused with one line naming it,
  the parameter set and the nearest known key: a misspelt ``a_mx`` must not silently fall
  back to the default ``a_max``.
- **Missing keys.** A missing *field* is refused unless the set names it in ``may_default``
  with the reason (e.g. the belt's ``gear``: 1 is the only value the model accepts). Defaults
  are not safe in general: a plan replayed with a default mass or gain is a different
  experiment that looks the same. A missing *derived* figure is fine: it is recomputed.
- **Derived figures** that are present must agree with the ones the fields give (relative
  tolerance 1e-9): they cannot be set, so a disagreement means the dict describes another set
  (edited by hand, or written by a model that computed them differently), and is refused
  naming the key rather than ignored.
- **Types** are checked per field before the constructor applies its range rules: a float
  field takes an int or float (not a bool, not a numeric string), an int field a whole number,
  a str field a string, a bool field a bool, a pair a list or tuple of two numbers. Every
  error is a :class:`ParameterError` whose message names the key (``A.l2``); the constructor's
  own rules then give their usual messages (``A.l2 must be > 0 m, got -1``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

import numpy as np

from models.errors import InfeasibleError, ParameterError

T = TypeVar("T")

#: relative tolerance for a derived figure read back against its recomputation.
DERIVED_RTOL = 1e-9


def mapping(owner: str, path: str, d: Any, what: str) -> Mapping[str, Any]:
    """``d`` as a mapping, or a ParameterError naming ``path`` (the whole set when empty)."""
    if not isinstance(d, Mapping):
        at = f"key {path!r}" if path else "the dict"
        raise ParameterError(f"{owner}: {at} must be a mapping of {what} parameters, "
                             f"got {type(d).__name__}")
    return d


def check_keys(owner: str, prefix: str, d: Mapping[str, Any], required: Iterable[str],
               optional: Iterable[str] = ()) -> None:
    """Refuse a key outside ``required`` ∪ ``optional`` and a missing ``required`` key."""
    required = list(required)
    known = required + [k for k in optional if k not in required]
    for k in d:
        if k not in known:
            near = difflib.get_close_matches(str(k), known, n=1)
            hint = f" (did you mean {_path(prefix, near[0])!r}?)" if near else ""
            raise ParameterError(f"{owner}: unknown key {_path(prefix, k)!r}{hint}")
    for k in required:
        if k not in d:
            raise ParameterError(f"{owner}: missing key {_path(prefix, k)!r} (no safe default)")


def field_kwargs(cls: type, owner: str, prefix: str, d: Mapping[str, Any],
                 names: Iterable[str]) -> dict[str, Any]:
    """The type-checked values of ``cls``'s fields ``names`` that ``d`` holds, as kwargs."""
    hints = typing.get_type_hints(cls)
    return {n: typed(owner, _path(prefix, n), hints[n], d[n]) for n in names if n in d}


def field_names(cls: type) -> list[str]:
    """``cls``'s dataclass fields in declaration order."""
    return [f.name for f in dataclasses.fields(cls)]


def typed(owner: str, path: str, hint: Any, v: Any) -> Any:
    """``v`` checked against a field type (float, int, str, bool, tuple[float, float])."""
    if hint is float:
        if not _numeric(v):
            raise ParameterError(f"{owner}: {path} must be a number, got {_show(v)}")
        return v
    if hint is int:
        if _numeric(v) and isinstance(v, (int, np.integer)):
            return int(v)
        x = _as_float(v) if _is_number(v) else None
        if x is None or not math.isfinite(x) or x != int(x):
            raise ParameterError(f"{owner}: {path} must be a whole number, got {_show(v)}")
        return int(x)
    if hint is str:
        if not isinstance(v, str):
            raise ParameterError(f"{owner}: {path} must be a string, got {_show(v)}")
        return v
    if hint is bool:
        if not isinstance(v, (bool, np.bool_)):
            raise ParameterError(f"{owner}: {path} must be true or false, got {_show(v)}")
        return bool(v)
    if typing.get_origin(hint) is tuple and typing.get_args(hint) == (float, float):
        if not isinstance(v, (list, tuple)) or len(v) != 2 or not all(map(_numeric, v)):
            raise ParameterError(f"{owner}: {path} must be a pair of numbers, got {_show(v)}")
        return (v[0], v[1])
    raise TypeError(f"no from_dict rule for a field of type {hint!r} ({path})")  # a bug here


def check_derived(owner: str, prefix: str, d: Mapping[str, Any], expected: Mapping[str, Any],
                  source: str = "the other parameters") -> None:
    """Each derived figure ``d`` holds must equal the recomputed one in ``expected``."""
    for k, want in expected.items():
        if k in d and not _agrees(d[k], want):
            raise ParameterError(
                f"{owner}: {_path(prefix, k)} is derived from {source} and cannot be set: "
                f"got {_show(d[k])}, they give {want!r}")


def build(owner: str, cls: type[T], kwargs: Mapping[str, Any], infeasible: str = "") -> T:
    """``cls(**kwargs)``, with any refusal reported as a ParameterError for ``owner``.

    The constructors' own ParameterError messages get the ``owner`` prefix. An arm whose
    home point is out of reach raises InfeasibleError; for a dict read back that is bad
    input, so it is reported as a ParameterError naming the key ``infeasible``.
    """
    try:
        return cls(**kwargs)
    except ParameterError as e:
        raise ParameterError(f"{owner}: {e}") from None
    except InfeasibleError as e:
        at = f"{infeasible}: " if infeasible else ""
        raise ParameterError(f"{owner}: {at}{e}") from None
    except (TypeError, ValueError, ArithmeticError) as e:
        # the types are checked before, but a constructor can still fail on extreme values
        # (an arm 1e300 m long overflows its inverse kinematics)
        raise ParameterError(f"{owner}: the parameters were refused ({type(e).__name__}: {e})") from e


def _path(prefix: str, key: Any) -> str:
    return f"{prefix}{key}"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _numeric(v: Any) -> bool:
    """A number that converts to a float (NaN and ±inf included: the constructors refuse those)."""
    return _is_number(v) and _as_float(v) is not None


def _as_float(v: Any) -> float | None:
    try:
        return float(v)
    except OverflowError:            # an int too large for a float
        return None


def _show(v: Any) -> str:
    r = repr(v)
    r = r if len(r) <= 60 else r[:57] + "..."
    return f"{r} ({type(v).__name__})"


def _agrees(got: Any, want: Any) -> bool:
    if isinstance(want, (list, tuple)):
        return (isinstance(got, (list, tuple)) and len(got) == len(want)
                and all(_agrees(g, w) for g, w in zip(got, want)))
    if _is_number(want):
        return _numeric(got) and math.isclose(float(got), float(want), rel_tol=DERIVED_RTOL,
                                                abs_tol=1e-300)
    return bool(got == want)
