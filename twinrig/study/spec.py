"""A study file (TOML) read into a :class:`Study`: what to plan, on which plant, what to vary,
what to measure — checked against the rig's dataclasses, with one-line errors naming the key.

::

    [study]
    name = "robustness"
    rig = "belt"                   # a rig of twinrig.study.rigs
    planner = "trapezoid"          # a planner of that rig (planners.api), default the rig's
    sampling = "grid"              # or "random" (then: points = 1000, seed = 1)
    metrics = ["residual_vibration", "settling_time"]   # the rig's typed metrics; default all
    settle = 1.0                   # simulated s after each plan (default: the rig's own)

    [plan]                         # the planner spec's fields (BeltMoveSpec), SI units
    q_to = 6.283185307179586

    [model]                        # the compensator's model (BeltDriveParams); default the rig's
    [plant]                        # the simulated plant; every field defaults to the model's

    [[vary]]
    name = "plant.J_L"             # plan.<f>, model.<f>, plant.<f>, or rig.<f> (model and plant)
    unit = "kg·m²"                 # must be the field's unit (a range in other units is refused)
    range = [1.5e-5, 1e-2]
    points = 12                    # grid points along this axis
    scale = "log"                  # or "linear" (default)

    [[vary]]
    name = "plant.K_L"
    relative = [-0.5, 0.5]         # fractions of the nominal value: K_L·(1 + f); no unit
    points = 11

    [[vary]]
    name = "plan.compensate"
    values = [true, false]         # an explicit list (numbers with a unit, flags, choices)
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import FileFormatError, ParameterError, TwinrigError
from twinrig.study.rigs import Field, StudyRig, study_rig

SECTIONS = ("plan", "model", "plant", "rig")
SAMPLINGS = ("grid", "random")
SCALES = ("linear", "log")
#: the most points one study may ask for (a typo of a few zeros must not start a week's run)
MAX_POINTS = 200_000

_TOP_KEYS = {"study", "plan", "model", "plant", "vary"}
_STUDY_KEYS = {"name", "rig", "planner", "sampling", "points", "seed", "metrics", "description",
               "settle"}
_AXIS_KEYS = {"name", "unit", "range", "relative", "values", "points", "scale"}


def _norm_unit(u: str) -> str:
    """A unit in one spelling: ``kg*m^2`` and ``kg·m²`` compare equal."""
    return (u.replace(" ", "").replace("*", "·").replace("^2", "²").replace("^3", "³")
            .replace("**2", "²"))


@dataclass(frozen=True)
class Axis:
    """One varied quantity.

    Attributes:
        name: ``<section>.<field>`` as written in the file.
        section: ``plan``, ``model``, ``plant`` or ``rig`` (model and plant together).
        field: the dataclass field.
        unit: the field's unit ("" for relative axes' fractions and flags).
        values: explicit values (grid points, or the choices of random sampling), or ().
        lo, hi: the range (absolute in the field's unit, or fractions when ``relative``).
        points: grid points along the range.
        scale: ``linear`` or ``log``.
        relative: the range is of fractions f of the nominal value: value·(1 + f).
    """

    name: str
    section: str
    field: str
    unit: str
    values: tuple[Any, ...] = ()
    lo: float = math.nan
    hi: float = math.nan
    points: int = 0
    scale: str = "linear"
    relative: bool = False

    @property
    def numeric(self) -> bool:
        """Whether the axis holds numbers (a heat map or line axis) rather than choices."""
        return not self.values or all(isinstance(v, float) for v in self.values)

    @property
    def label(self) -> str:
        if self.relative:
            return f"{self.name} (fraction off nominal)"
        return f"{self.name}, {self.unit}" if self.unit and self.unit not in ("bool", "str") \
            else self.name

    def grid(self) -> tuple[Any, ...]:
        """The values of this axis on a grid (the file's order)."""
        if self.values:
            return self.values
        if self.points == 1:
            return (self.lo,)
        if self.scale == "log":
            v = np.geomspace(self.lo, self.hi, self.points)
        else:
            v = np.linspace(self.lo, self.hi, self.points)
        return tuple(float(x) for x in v)

    def draw(self, rng: np.random.Generator) -> Any:
        """One random value: uniform (log-uniform on a log scale) in the range, or a choice."""
        if self.values:
            return self.values[int(rng.integers(len(self.values)))]
        if self.scale == "log":
            return float(math.exp(rng.uniform(math.log(self.lo), math.log(self.hi))))
        return float(rng.uniform(self.lo, self.hi))


@dataclass(frozen=True)
class Study:
    """A parsed, checked study file.

    Attributes:
        name: the study's name. rig: its :class:`StudyRig`. planner: the planner's name.
        sampling: ``grid`` or ``random``. n_random: points of a random study. seed: its seed.
        metrics: the metrics collected (the rig's typed metric names).
        plan: the planner spec's fixed fields. model, plant: fixed parameter-set fields.
        axes: the varied quantities.
        settle: simulated time after each plan, s (None: the rig's own settle time).
        source: the file's content as a dict (what study.json keeps and the digest hashes).
        path: the file it came from ("" when built from a dict).
    """

    name: str
    rig: StudyRig
    planner: str
    sampling: str
    n_random: int
    seed: int
    metrics: tuple[str, ...]
    plan: Mapping[str, Any]
    model: Mapping[str, Any]
    plant: Mapping[str, Any]
    axes: tuple[Axis, ...]
    settle: float | None
    source: Mapping[str, Any]
    path: str = ""

    @property
    def digest(self) -> str:
        """SHA-256 of the study's content: a results folder belongs to exactly one study."""
        return hashlib.sha256(json.dumps(self.source, sort_keys=True).encode()).hexdigest()

    @property
    def n_points(self) -> int:
        if self.sampling == "random":
            return self.n_random
        return math.prod(len(a.grid()) for a in self.axes)

    def points(self) -> list[dict[str, Any]]:
        """Every point as ``{axis name: value}``, in a fixed order (the point index).

        Grid: the product of the axes' values, the first axis slowest. Random: ``n_random``
        draws from ``numpy.random.default_rng(seed)``, axis by axis for each point."""
        if self.sampling == "grid":
            return [dict(zip((a.name for a in self.axes), combo))
                    for combo in itertools.product(*(a.grid() for a in self.axes))]
        rng = np.random.default_rng(self.seed)
        return [{a.name: a.draw(rng) for a in self.axes} for _ in range(self.n_random)]

    # ------------------------------------------------------------ one point's inputs
    def nominal(self, section: str) -> dict[str, Any]:
        """The fixed fields of ``model`` or ``plant`` with the rig's defaults filled in
        (the plant starts from the model's)."""
        base = {k: getattr(self.rig.param_type(), k) for k in self.rig.param_fields}
        base.update(self.model)
        if section == "plant":
            base.update(self.plant)
        return base

    def resolve(self, point: Mapping[str, Any]) -> tuple[dict[str, Any], Any, Any]:
        """(plan kwargs, model parameter set, plant parameter set) of one point.

        A relative axis scales the nominal value of its section (``rig.*``: the model's, which
        the plant shares unless ``[plant]`` sets the field)."""
        plan = dict(self.plan)
        model, plant = self.nominal("model"), self.nominal("plant")
        nominal = {"plan": dict(plan), "model": dict(model), "plant": dict(plant)}
        for a in self.axes:
            v = point[a.name]
            for sec, tgt in (("plan", plan), ("model", model), ("plant", plant)):
                if a.section == sec or (a.section == "rig" and sec != "plan"):
                    tgt[a.field] = nominal[sec][a.field] * (1.0 + v) if a.relative else v
        pt = self.rig.param_type
        return plan, pt(**model), pt(**plant)


# ------------------------------------------------------------------------------ parsing
def _err(where: str, key: str, rule: str) -> ParameterError:
    return ParameterError(f"{where}: key {key!r} {rule}")


def load_study(path: str | Path) -> Study:
    """Read and check the study file at ``path``."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"study file {str(p)!r} does not exist")
    try:
        doc = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as e:
        raise FileFormatError(f"study file {str(p)!r}: not valid TOML ({e})") from None
    except UnicodeDecodeError:
        raise FileFormatError(f"study file {str(p)!r}: not UTF-8 text") from None
    return parse_study(doc, where=f"study file {p.name!r}", path=str(p))


def _number(where: str, key: str, v: Any, unit: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(where, key, f"must be a finite number{f' in {unit}' if unit else ''}, got {v!r}")
    return float(v)


def _value(where: str, key: str, f: Field, v: Any) -> Any:
    if f.kind is bool:
        if not isinstance(v, bool):
            raise _err(where, key, f"must be true or false, got {v!r}")
        return v
    if f.kind is str:
        if not isinstance(v, str):
            raise _err(where, key, f"must be a string, got {v!r}")
        return v
    return _number(where, key, v, f.unit)


def _fixed(where: str, section: str, d: Any, fields: Mapping[str, Field]) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise _err(where, section, f"must be a table of fields, got {type(d).__name__}")
    out = {}
    for k, v in d.items():
        if k not in fields:
            raise _err(where, f"{section}.{k}", f"is not a settable field (known: "
                                                f"{', '.join(fields) or 'none'})")
        out[k] = _value(where, f"{section}.{k}", fields[k], v)
    return out


def _axis(where: str, i: int, d: Any, rig: StudyRig, sampling: str) -> Axis:
    at = f"vary[{i}]"
    if not isinstance(d, Mapping):
        raise _err(where, at, f"must be a table ([[vary]]), got {type(d).__name__}")
    for k in d:
        if k not in _AXIS_KEYS:
            raise _err(where, f"{at}.{k}", f"is unknown (known: {', '.join(sorted(_AXIS_KEYS))})")
    name = d.get("name")
    if not isinstance(name, str) or "." not in name:
        raise _err(where, f"{at}.name", f"must be '<section>.<field>' with section one of "
                                        f"{', '.join(SECTIONS)}, got {name!r}")
    section, _, fname = name.partition(".")
    if section not in SECTIONS:
        raise _err(where, f"{at}.name", f"must start with one of {', '.join(SECTIONS)}, got {name!r}")
    fields = rig.plan_fields if section == "plan" else rig.param_fields
    if fname not in fields:
        raise _err(where, f"{at}.name", f"names no settable field {fname!r} of {section} "
                                        f"(known: {', '.join(fields) or 'none'})")
    f = fields[fname]
    kinds = [k for k in ("range", "relative", "values") if k in d]
    if len(kinds) != 1:
        raise _err(where, at, f"must give exactly one of range, relative, values (got "
                              f"{', '.join(kinds) or 'none'})")
    kind = kinds[0]
    scale = d.get("scale", "linear")
    if scale not in SCALES:
        raise _err(where, f"{at}.scale", f"must be one of {', '.join(SCALES)}, got {scale!r}")
    unit = d.get("unit")
    if kind == "values":
        vals = d["values"]
        if not isinstance(vals, list) or not vals:
            raise _err(where, f"{at}.values", f"must be a non-empty list, got {vals!r}")
        if f.kind is float and unit is None:
            raise _err(where, f"{at}.unit", f"is required for values of {name} ({f.unit!r})")
        if f.kind is float and _norm_unit(str(unit)) != _norm_unit(f.unit):
            raise _err(where, f"{at}.unit", f"must be {f.unit!r} (the unit of {name}), got {unit!r}")
        if "points" in d:
            raise _err(where, f"{at}.points", "does not go with values (the list is the points)")
        vs = tuple(_value(where, f"{at}.values[{j}]", f, v) for j, v in enumerate(vals))
        return Axis(name, section, fname, f.unit if f.kind is float else "", values=vs)
    if f.kind is not float:
        raise _err(where, f"{at}.{kind}", f"is for numbers; {name} is a {f.unit}: give values")
    pair = d[kind]
    if not isinstance(pair, list) or len(pair) != 2:
        raise _err(where, f"{at}.{kind}", f"must be a list [low, high], got {pair!r}")
    lo, hi = (_number(where, f"{at}.{kind}", v, "") for v in pair)
    if not lo < hi:
        raise _err(where, f"{at}.{kind}", f"must have low < high, got [{lo:g}, {hi:g}]")
    if kind == "range":
        if unit is None:
            raise _err(where, f"{at}.unit", f"is required with a range ({name} is in {f.unit!r})")
        if _norm_unit(str(unit)) != _norm_unit(f.unit):
            raise _err(where, f"{at}.unit", f"must be {f.unit!r} (the unit of {name}), got {unit!r}")
    else:
        if unit not in (None, "", "1"):
            raise _err(where, f"{at}.unit", f"must be left out with relative (fractions of the "
                                            f"nominal {name}), got {unit!r}")
        if lo <= -1.0:
            raise _err(where, f"{at}.relative", f"must stay above -1 (the value·(1 + f) would not be "
                                                f"positive), got {lo:g}")
    if scale == "log" and (lo <= 0 or kind == "relative"):
        raise _err(where, f"{at}.scale", "log needs an absolute range with low > 0")
    points = d.get("points")
    if sampling == "grid":
        if isinstance(points, bool) or not isinstance(points, int) or points < 1:
            raise _err(where, f"{at}.points", f"must be a whole number >= 1 on a grid, got {points!r}")
    elif points is not None:
        raise _err(where, f"{at}.points", "belongs to grid sampling (random: study.points)")
    return Axis(name, section, fname, "" if kind == "relative" else f.unit, lo=lo, hi=hi,
                points=int(points or 0), scale=scale, relative=kind == "relative")


def parse_study(doc: Mapping[str, Any], where: str = "study", path: str = "") -> Study:
    """Check a study's dict (a parsed TOML file) and build the :class:`Study`."""
    for k in doc:
        if k not in _TOP_KEYS:
            raise _err(where, k, f"is unknown (known: {', '.join(sorted(_TOP_KEYS))})")
    st = doc.get("study")
    if not isinstance(st, Mapping):
        raise _err(where, "study", "is required: a [study] table with at least rig")
    for k in st:
        if k not in _STUDY_KEYS:
            raise _err(where, f"study.{k}", f"is unknown (known: {', '.join(sorted(_STUDY_KEYS))})")
    rig_name: Any = st.get("rig")
    try:
        rig = study_rig(rig_name)
    except ParameterError as e:
        raise _err(where, "study.rig", str(e).partition(", got")[0].replace("study.rig ", "")
                   + f", got {rig_name!r}") from None
    name = st.get("name", Path(path).stem if path else "study")
    if not isinstance(name, str) or not name:
        raise _err(where, "study.name", f"must be a non-empty string, got {name!r}")
    from planners.api import planner_names

    pl = st.get("planner", rig.planner)
    known = list(planner_names(rig.name))
    if pl not in known:
        raise _err(where, "study.planner", f"must be one of {', '.join(known)} for rig "
                                           f"{rig.name!r}, got {pl!r}")
    sampling = st.get("sampling", "grid")
    if sampling not in SAMPLINGS:
        raise _err(where, "study.sampling", f"must be one of {', '.join(SAMPLINGS)}, got {sampling!r}")
    n_random: Any = 0
    seed: Any = 0
    if sampling == "random":
        n_random = st.get("points")
        if isinstance(n_random, bool) or not isinstance(n_random, int) or n_random < 1:
            raise _err(where, "study.points", f"must be a whole number >= 1 with random "
                                              f"sampling, got {n_random!r}")
        seed = st.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _err(where, "study.seed", f"must be a whole number >= 0, got {seed!r}")
    elif "points" in st or "seed" in st:
        raise _err(where, "study.points" if "points" in st else "study.seed",
                   "belongs to random sampling (a grid's points are per [[vary]])")
    metrics = st.get("metrics", list(rig.metrics))
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise _err(where, "study.metrics", f"must be a non-empty list of metric names, got {metrics!r}")
    for m in metrics:
        if m not in rig.metrics:
            raise _err(where, "study.metrics", f"names {m!r}, not a {rig.name} metric (known: "
                                               f"{', '.join(rig.metrics)})")
    plan = _fixed(where, "plan", doc.get("plan", {}), rig.plan_fields)
    model = _fixed(where, "model", doc.get("model", {}), rig.param_fields)
    plant = _fixed(where, "plant", doc.get("plant", {}), rig.param_fields)
    vary = doc.get("vary", [])
    if not isinstance(vary, list) or not vary:
        raise _err(where, "vary", "must give at least one [[vary]] table (what the study varies)")
    axes = tuple(_axis(where, i, d, rig, sampling) for i, d in enumerate(vary))
    names = [a.name for a in axes]
    for i, a in enumerate(axes):
        if a.relative and a.section == "plan" and a.field not in plan:
            raise _err(where, f"vary[{i}].relative", f"needs plan.{a.field} set in [plan] "
                                                     "(the nominal the fractions apply to)")
    for a in axes:
        if names.count(a.name) > 1:
            raise _err(where, "vary", f"varies {a.name!r} twice")
        twin = {"rig": ("model", "plant")}.get(a.section, ())
        for s in twin:
            if f"{s}.{a.field}" in names:
                raise _err(where, "vary", f"varies both {a.name!r} and {s}.{a.field!r} "
                                          f"(rig.{a.field} already sets model and plant)")
    settle = st.get("settle")
    if settle is not None:
        settle = _number(where, "study.settle", settle, "s")
        if settle < 0:
            raise _err(where, "study.settle", f"must be >= 0 s, got {settle:g}")
    study = Study(name, rig, pl, sampling, n_random, seed, tuple(metrics), plan, model, plant,
                  axes, settle, json.loads(json.dumps(doc)), path)
    n = study.n_points
    if n > MAX_POINTS:
        raise _err(where, "vary", f"asks for {n} points, more than {MAX_POINTS} (split the study)")
    _check_ends(study, where)
    return study


def _check_ends(study: Study, where: str) -> None:
    """Build the parameter sets (and the planner spec) at every axis's ends, the other axes at
    their first value: a range that leaves a field's valid domain is a bad file, named by its
    axis. A spec the compensator cannot sample at ``ts`` is left to its point (reported there
    as infeasible)."""
    spec_type = _spec_type(study)
    first = {a.name: (a.values[0] if a.values else a.lo) for a in study.axes}
    for i, a in enumerate(study.axes):
        ends: Sequence[Any] = a.values if a.values else (a.lo, a.hi)
        for v in ends:
            pt = {**first, a.name: v}
            try:
                plan, model, _ = study.resolve(pt)
                spec_type(params=model, **plan)
            except TwinrigError as e:
                if isinstance(e, ParameterError) and "too coarse for the belt model" in str(e):
                    continue
                raise _err(where, f"vary[{i}]", f"({a.name} = {v!r}) gives an invalid point: {e}") \
                    from None
            except TypeError as e:
                raise _err(where, f"vary[{i}]", f"({a.name} = {v!r}): {e}") from None


def _spec_type(study: Study) -> type:
    from planners.api import planner

    if study.rig.spec_type is not None:
        return study.rig.spec_type
    return planner(study.rig.name, study.planner).spec_type
