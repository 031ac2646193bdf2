"""``from_dict`` of every parameter set in ``models`` is the inverse of its ``as_dict``.

Round trips for the defaults and for random valid sets (also through JSON, as plan.json holds
them), and the refusals: unknown and missing keys, wrong types, derived figures that disagree
with the fields, and a fuzz that any junk value gives a ParameterError and nothing else.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from models.arm import ArmParams, DualArmParams, performer_mk2, performer_mk3
from models.belt import BeltDriveParams
from models.errors import InfeasibleError, ParameterError
from models.gantry import DualGantryParams, GantryParams, gantry_a, gantry_b
from models.signal import ChebyshevLowPass

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])

DEFAULTS = [BeltDriveParams(), ChebyshevLowPass(cutoff_hz=100.0),
            ChebyshevLowPass(cutoff_hz=20.0, order=3, ripple_db=1.0, zero_phase=False),
            performer_mk2(), performer_mk3(), GantryParams(), gantry_b(), DualArmParams(),
            DualGantryParams()]


def through_json(d: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(d))


def assert_round_trip(x: Any) -> None:
    cls = type(x)
    d = x.as_dict()
    assert cls.from_dict(d) == x
    back = cls.from_dict(through_json(d))
    assert back == x
    assert through_json(back.as_dict()) == through_json(d)   # and the dict is reproduced


@pytest.mark.parametrize("x", DEFAULTS, ids=lambda x: type(x).__name__)
def test_defaults_round_trip(x):
    assert_round_trip(x)


def test_belt_as_dict_is_what_the_belt_planner_already_writes():
    # plan.json of a belt plan holds dataclasses.asdict(params) under "belt"
    p = BeltDriveParams(K_L=40.0)
    assert p.as_dict() == dataclasses.asdict(p)
    assert set(p.as_dict()) == {"K_p", "K_vg", "K_L", "D_L", "J_M", "J_L", "gear"}


# ----------------------------------------------------------------- random valid sets
pos = st.floats(1e-3, 1e3, allow_nan=False)


@st.composite
def belts(draw):
    return BeltDriveParams(K_p=draw(st.floats(0.1, 100)), K_vg=draw(st.floats(1e-4, 0.1)),
                           K_L=draw(st.floats(1.0, 1e3)), D_L=draw(st.floats(0.0, 1e-2)),
                           J_M=draw(st.floats(1e-7, 1e-3)), J_L=draw(st.floats(1e-7, 1e-3)))


@st.composite
def lowpasses(draw):
    return ChebyshevLowPass(cutoff_hz=draw(st.floats(0.1, 1e4)), order=draw(st.integers(1, 10)),
                            ripple_db=draw(st.floats(0.01, 3.0)), zero_phase=draw(st.booleans()))


def arm_fields(draw, name: str) -> dict[str, Any]:
    """Every ArmParams field but home/home_elbow, drawn at random within the rules."""
    a_lo, a_hi = draw(st.floats(-3.0, -0.6)), draw(st.floats(0.6, 3.0))
    b_lo, b_hi = draw(st.floats(-3.0, -0.6)), draw(st.floats(0.6, 3.0))
    return {"name": name, "model": draw(st.text(min_size=0, max_size=12)),
            "l2": draw(st.floats(0.05, 1.0)), "l3": draw(st.floats(0.05, 1.0)),
            "alpha_range": (a_lo, a_hi), "beta_range": (b_lo, b_hi),
            "a_max": draw(pos), "m2": draw(pos), "m3": draw(pos),
            "m_tip": draw(st.floats(0.0, 10.0)), "link_radius": draw(st.floats(1e-3, 0.1)),
            "rotor_inertia": draw(st.floats(0.0, 1e-3)),
            "gear_alpha": draw(st.floats(1.0, 500.0)), "gear_beta": draw(st.floats(1.0, 500.0)),
            "encoder_pulses": draw(st.integers(1, 1 << 20)), "k_p": draw(pos), "k_v": draw(pos),
            "force_margin": draw(st.floats(1.0, 100.0))}


def reachable_home(draw, kw: dict[str, Any]) -> tuple[tuple[float, float], int]:
    """A home point from joint angles well inside the limits and away from β = 0."""
    elbow = draw(st.sampled_from([1, -1]))
    a_lo, a_hi = kw["alpha_range"]
    b_lo, b_hi = kw["beta_range"]
    alpha = draw(st.floats(a_lo + 0.05, a_hi - 0.05))
    beta = elbow * draw(st.floats(0.3, (b_hi if elbow > 0 else -b_lo) - 0.05))
    ab = alpha + beta
    return ((kw["l2"] * math.sin(alpha) + kw["l3"] * math.sin(ab),
             kw["l2"] * math.cos(alpha) + kw["l3"] * math.cos(ab)), elbow)


@st.composite
def arms(draw, name: str = "A"):
    kw = arm_fields(draw, name)
    home, elbow = reachable_home(draw, kw)
    return ArmParams(home=home, home_elbow=elbow, **kw)


@st.composite
def dual_arms(draw):
    kw_a, kw_b = arm_fields(draw, "A"), arm_fields(draw, "B")
    home_a, elbow_a = reachable_home(draw, kw_a)          # A's frame is the global one
    home_b, elbow_b = reachable_home(draw, kw_b)
    start = home_a
    # B's tip must reach start: X = x_bo − x^B, Y = y^B (eq. 3.1); pick a radius B reaches
    # at start's height and put B's base there
    lo, hi = max(abs(kw_b["l2"] - kw_b["l3"]), abs(start[1])), kw_b["l2"] + kw_b["l3"]
    assume(hi - lo > 1e-3)
    r = lo + draw(st.floats(0.05, 0.95)) * (hi - lo)
    x_bo = start[0] + math.sqrt(r * r - start[1] ** 2)
    assume(x_bo > 1e-3)
    try:
        return DualArmParams(a=ArmParams(home=home_a, home_elbow=elbow_a, **kw_a),
                             b=ArmParams(home=home_b, home_elbow=elbow_b, **kw_b),
                             x_bo=x_bo, start=start, elbow_a=elbow_a,
                             elbow_b=draw(st.sampled_from([1, -1])))
    except InfeasibleError:             # B's joints outside its limits, or singular, there
        assume(False)


@st.composite
def gantries(draw, name: str = "A", x_sign: int | None = None):
    mass_x = draw(st.floats(0.1, 100.0))
    lo_x, lo_y = draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0))
    return GantryParams(name=name, mass_x=mass_x, mass_y=draw(st.floats(0.01, 0.99)) * mass_x,
                        a_max=draw(pos), k_p=draw(pos), k_v=draw(pos),
                        force_margin=draw(st.floats(1.0, 100.0)),
                        x_range=(lo_x, lo_x + draw(st.floats(0.01, 2.0))),
                        y_range=(lo_y, lo_y + draw(st.floats(0.01, 2.0))),
                        x_sign=x_sign if x_sign is not None else draw(st.sampled_from([1, -1])),
                        base=(draw(st.floats(-2.0, 2.0)), draw(st.floats(-2.0, 2.0))))


@st.composite
def dual_gantries(draw):
    a = draw(gantries("A", 1))
    b = draw(gantries("B", -1))
    # a start inside both travels: pick A's joints, then place B's base under the point
    u, v = draw(st.floats(0, 1)), draw(st.floats(0, 1))
    x = a.x_range[0] + u * (a.x_range[1] - a.x_range[0])
    y = a.y_range[0] + v * (a.y_range[1] - a.y_range[0])
    start = tuple(float(c) for c in a.to_global(x, y))
    xb = b.x_range[0] + draw(st.floats(0, 1)) * (b.x_range[1] - b.x_range[0])
    yb = b.y_range[0] + draw(st.floats(0, 1)) * (b.y_range[1] - b.y_range[0])
    b = dataclasses.replace(b, base=(start[0] + xb, start[1] - yb))
    try:
        return DualGantryParams(a=a, b=b, start=start, ts=draw(st.floats(1e-5, 0.1)))
    except ParameterError:         # a start on a travel end that rounding pushed out
        assume(False)


STRATEGIES = {"belt": belts(), "lowpass": lowpasses(), "arm": arms(), "gantry": gantries(),
              "dual_arm": dual_arms(), "dual_gantry": dual_gantries()}


@pytest.mark.parametrize("kind", STRATEGIES)
@SETTINGS
@given(data=st.data())
def test_random_sets_round_trip(kind, data):
    assert_round_trip(data.draw(STRATEGIES[kind]))


# ------------------------------------------------------------------------- refusals
def everything() -> list[tuple[type, dict[str, Any]]]:
    return [(type(x), x.as_dict()) for x in DEFAULTS]


def key_paths(d: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        out.append(prefix + k)
        if isinstance(v, dict):
            out += key_paths(v, prefix + k + ".")
    return out


def get(d: dict[str, Any], path: str) -> tuple[dict[str, Any], str]:
    *head, last = path.split(".")
    for h in head:
        d = d[h]
    return d, last


CASES = [(cls, d, p) for cls, d in everything() for p in key_paths(d)]


def _id(case):
    return f"{case[0].__name__}:{case[2]}"


@pytest.mark.parametrize("case", [(c, d, p) for c, d, p in CASES
                                  if p.count(".") == 0 or p.endswith("name")], ids=_id)
def test_unknown_key_is_refused_on_one_line_naming_key_and_set(case):
    cls, d, path = case
    d = copy.deepcopy(d)
    where, _ = get(d, path)
    where["bogus_key"] = 1.0
    at = path.rsplit(".", 1)[0] + ".bogus_key" if "." in path else "bogus_key"
    with pytest.raises(ParameterError) as e:
        cls.from_dict(d)
    msg = str(e.value)
    assert "\n" not in msg and cls.__name__ in msg and repr(at) in msg


def test_unknown_key_suggests_the_near_one():
    d = DualArmParams().as_dict()
    d["A"]["a_mx"] = d["A"].pop("a_max")
    with pytest.raises(ParameterError, match=r"DualArmParams: unknown key 'A.a_mx' \(did you "
                                             r"mean 'A.a_max'\?\)"):
        DualArmParams.from_dict(d)


DERIVED = {"armature", "effective_inertia", "servo_kp", "servo_kv", "force_limit",
           "servo_kp_x", "servo_kv_x", "force_limit_x", "servo_kp_y", "servo_kv_y",
           "force_limit_y", "axis_signs", "base_A", "base_B", "axis_signs_A", "axis_signs_B"}


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_missing_keys(case):
    """Derived figures and the belt's gear may be missing; every other key may not."""
    cls, d, path = case
    d = copy.deepcopy(d)
    where, last = get(d, path)
    del where[last]
    if last in DERIVED or (cls is BeltDriveParams and last == "gear"):
        assert cls.from_dict(d).as_dict() == cls.from_dict(cls.from_dict(d).as_dict()).as_dict()
        assert cls.from_dict(d) == cls.from_dict(copy.deepcopy(case[1]))
    else:
        with pytest.raises(ParameterError, match=rf"{cls.__name__}: missing key '{path}'"):
            cls.from_dict(d)


JUNK = ["0.27", None, [1.0, 2.0, 3.0], {"x": 1}, True]


@pytest.mark.parametrize("junk", JUNK, ids=repr)
@pytest.mark.parametrize("case", [c for c in CASES if not isinstance(get(c[1], c[2])[0]
                                                                     [get(c[1], c[2])[1]], dict)],
                         ids=_id)
def test_wrong_type_names_the_key(case, junk):
    cls, d, path = case
    d = copy.deepcopy(d)
    where, last = get(d, path)
    if isinstance(where[last], bool) and isinstance(junk, bool):
        junk = "true"
    if isinstance(where[last], str) and isinstance(junk, str):
        junk = 0.27
    where[last] = junk
    with pytest.raises(ParameterError) as e:
        cls.from_dict(d)
    assert path in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("cls,d", everything(), ids=lambda v: getattr(v, "__name__", ""))
def test_not_a_mapping(cls, d):
    for bad in ([1, 2], "K_p", None, 3.0):
        with pytest.raises(ParameterError, match=rf"{cls.__name__}: the dict must be a mapping"):
            cls.from_dict(bad)
    if "A" in d:
        d = dict(d, A=[1, 2])
        with pytest.raises(ParameterError, match=r"key 'A' must be a mapping"):
            cls.from_dict(d)


@pytest.mark.parametrize("cls,key,value,match", [
    (BeltDriveParams, "K_p", -1, r"K_p must be > 0 1/s, got -1"),
    (BeltDriveParams, "gear", 2.0, r"gear must be 1"),
    (BeltDriveParams, "D_L", math.nan, r"D_L must be finite"),
    (ChebyshevLowPass, "order", 0, r"order must be a whole number >= 1"),
    (GantryParams, "mass_y", 9.0, r"mass_y must be < A.mass_x"),
    (GantryParams, "x_range", [0.4, 0.0], r"low < high"),
    (GantryParams, "x_sign", 2, r"x_sign must be \+1 or -1"),
    (ArmParams, "force_margin", 0.5, r"force_margin must lie in \[1, 100\]"),
    (ArmParams, "home", [3.0, 3.0], r"home, home_elbow: robot A .* cannot reach"),
    (ArmParams, "encoder_pulses", 8192.5, r"encoder_pulses must be a whole number"),
])
def test_validated_like_the_constructor(cls, key, value, match):
    x = {BeltDriveParams: BeltDriveParams(), ChebyshevLowPass: ChebyshevLowPass(100.0),
         GantryParams: gantry_a(), ArmParams: performer_mk2()}[cls]
    d = {k: v for k, v in x.as_dict().items() if k not in DERIVED}   # derived figures would disagree
    d[key] = value
    with pytest.raises(ParameterError, match=match) as e:
        cls.from_dict(d)
    assert str(e.value).startswith(f"{cls.__name__}: ")


def test_dual_rules_are_the_constructors():
    d = DualGantryParams().as_dict()
    d["A"]["name"] = "B"
    with pytest.raises(ParameterError, match="the gantries must be named 'A' and 'B'"):
        DualGantryParams.from_dict(d)
    d = DualGantryParams().as_dict()
    d["start"] = [0.5, 0.2]
    with pytest.raises(ParameterError, match="outside its travel"):
        DualGantryParams.from_dict(d)
    d = DualArmParams().as_dict()
    d["start"] = [2.0, 0.2]
    for k in ("A", "B"):
        del d[k]["home"]
    with pytest.raises(ParameterError, match="missing key 'A.home'"):
        DualArmParams.from_dict(d)


@pytest.mark.parametrize("cls,path,value", [
    (DualArmParams, "B.servo_kp", None),
    (DualArmParams, "A.force_limit", None),
    (DualArmParams, "base_B", [0.7, 0.0]),
    (DualArmParams, "axis_signs_B", [1, 1]),
    (DualArmParams, "B.home", [0.2, 0.2]),
    (DualGantryParams, "A.servo_kp_x", None),
    (DualGantryParams, "B.axis_signs", [1, 1]),
    (DualGantryParams, "base_B", [0.5, 0.0]),
    (DualGantryParams, "axis_signs_A", [-1, 1]),
    (ArmParams, "effective_inertia", None),
    (GantryParams, "force_limit_y", None),
])
def test_derived_figures_that_disagree_are_refused(cls, path, value):
    x = {DualArmParams: DualArmParams(), DualGantryParams: DualGantryParams(),
         ArmParams: performer_mk2(), GantryParams: gantry_a()}[cls]
    d = x.as_dict()
    where, last = get(d, path)
    if value is None:                      # scale the figure: no longer what the fields give
        v = where[last]
        value = [2.0 * c for c in v] if isinstance(v, list) else 2.0 * v
    where[last] = value
    with pytest.raises(ParameterError, match=rf"{cls.__name__}: {path} is derived from"):
        cls.from_dict(d)
    where[last] = get(x.as_dict(), path)[0][last]
    assert cls.from_dict(d) == x            # the figure as written is accepted


def test_derived_figures_tolerate_rounding():
    d = DualArmParams().as_dict()
    d["A"]["servo_kp"] = [v * (1 + 1e-12) for v in d["A"]["servo_kp"]]
    assert DualArmParams.from_dict(d) == DualArmParams()


def test_numeric_strings_are_refused_though_the_constructor_takes_them():
    assert BeltDriveParams(K_p="15") == BeltDriveParams()        # float("15")
    d = BeltDriveParams().as_dict()
    d["K_p"] = "15"
    with pytest.raises(ParameterError, match=r"BeltDriveParams: K_p must be a number, got '15'"):
        BeltDriveParams.from_dict(d)


def test_numbers_too_large_for_a_float_name_the_key():
    d = DualArmParams().as_dict()
    d["A"]["encoder_pulses"] = 10 ** 400
    with pytest.raises(ParameterError, match=r"A.encoder_pulses must be a whole number"):
        DualArmParams.from_dict(d)
    d = BeltDriveParams().as_dict()
    d["K_L"] = -(10 ** 400)
    with pytest.raises(ParameterError, match=r"K_L must be a number"):
        BeltDriveParams.from_dict(d)
    d = DualArmParams().as_dict()              # a float the constructor itself chokes on
    d["A"]["l2"] = 1e300
    with pytest.raises(ParameterError, match=r"^DualArmParams: "):
        DualArmParams.from_dict(d)


def test_whole_numbers_may_be_written_as_floats():
    d = DualArmParams().as_dict()
    d["A"]["encoder_pulses"] = 8192.0
    d["elbow_a"] = 1.0
    d["A"]["home_elbow"] = 1.0
    assert DualArmParams.from_dict(d) == DualArmParams()


# --------------------------------------------------------------------------- fuzz
json_junk = st.recursive(st.none() | st.booleans() | st.integers() | st.text(max_size=5)
                         | st.floats(allow_nan=True, allow_infinity=True),
                         lambda c: st.lists(c, max_size=3)
                         | st.dictionaries(st.text(max_size=3), c, max_size=3), max_leaves=6)


@settings(SETTINGS, max_examples=200)
@given(st.data())
def test_any_value_anywhere_gives_a_set_or_a_parameter_error(data):
    cls, d = data.draw(st.sampled_from(everything()), label="set")
    path = data.draw(st.sampled_from(key_paths(d)), label="key")
    d = copy.deepcopy(d)
    where, last = get(d, path)
    where[last] = data.draw(json_junk, label="value")
    try:
        x = cls.from_dict(d)
    except ParameterError as e:
        assert "\n" not in str(e)
    else:
        assert cls.from_dict(x.as_dict()) == x
