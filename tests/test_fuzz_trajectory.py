"""Hypothesis fuzzing of the trajectory generator, the scenario loader and the servo simulator.

Properties (issue 6, library level):

* a primitive, rhythm or scenario built from random or degenerate parameters (NaN, inf, huge
  values whose products overflow, subnormals, wrong shapes and types, non-orthonormal
  rotations, zero-length quaternions, durations and speeds <= 0) either raises a
  :class:`TrajectoryError` / :class:`ScenarioError` whose message names the field, or is
  accepted;
* whatever is accepted samples, at any finite t (before the start, after the end, far
  away, up to +-1.8e308 s), to finite values, and a composite trajectory to a valid
  ``TaskTargets``;
* any scenario file text or bytes loads or gives a ScenarioError naming the file;
* the servo simulator stays safe for any advance duration, command stamp, reset position and
  configuration value (the cases tests/test_servo_sim.py does not fuzz).

The findings G1-G7 of the first campaign (overflowing parameters, non-number durations,
unhashable task types, non-UTF-8 files, SEW reference poses where phi is undefined, rhythm
parameters checked only when building, durations overflowing the step count) are fixed; their
reproducers are plain regression tests at the bottom and the strategies cover those inputs.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import paper_model
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mgaxos_campaigns.circle import CircularMove
from mgaxos_kinematics import so3
from mgaxos_kinematics.tasks import TaskTargets
from mgaxos_servo_sim.servo import MAX_DURATION, ServoConfig, ServoSimulator
from mgaxos_trajectory import primitives as prim
from mgaxos_trajectory.primitives import TrajectoryError
from mgaxos_trajectory.rhythm import ScapulohumeralRhythm
from mgaxos_trajectory.scenario import ScenarioError, load_scenario, parse_scenario

MODEL = paper_model()
LIM = MODEL.limits
CONFIG = Path(__file__).resolve().parents[1] / "config"
RAW = {n: yaml.safe_load((CONFIG / f"scenario_{n}.yaml").read_text()) for n in ("A", "B")}
FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
Q_HOME = np.radians([-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0])

# ------------------------------------------------------------------------------ strategies
moderate = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
#: Within the bounds of the primitives (angles, positions, rates: see primitives.py).
small = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)
#: Finite but huge or subnormal: products and quotients of these overflow (finding G1).
overflowing = st.sampled_from([1e308, -1e308, 1.7976931348623157e308, 1e300, -1e300, 5e-324,
                               -5e-324, 1e-300, 1e10, -1e10])
#: Durations and speeds in the valid range.
positive = st.floats(1e-6, 1e6, allow_nan=False, allow_infinity=False)
non_positive = st.sampled_from([0.0, -0.0, -1e-9, -1.0, -1e300])
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
junk = st.one_of(st.none(), st.sampled_from(["", "x", "fast", [], {}, (), object(), 1j,
                                             np.array([1.0, 2.0]), np.array([1.0])]),
                 st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=5))
scalar_or_garbage = st.one_of(small, moderate, overflowing, non_finite, junk)
duration_or_garbage = st.one_of(positive, positive, overflowing, non_positive, non_finite, junk)
vector = st.lists(small, min_size=3, max_size=3)
vector_or_garbage = st.one_of(
    vector, vector, st.lists(moderate, min_size=3, max_size=3),
    st.lists(st.one_of(small, overflowing), min_size=3, max_size=3),
    st.lists(st.one_of(moderate, non_finite), min_size=3, max_size=3),
    st.lists(moderate, min_size=0, max_size=6), junk,
    st.just(np.zeros((3, 3))), st.just([0.0, None, 0.0]), st.just("xyz"),
)
#: Any finite time [s], for bounded and unbounded motions alike.
any_time = st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                     st.sampled_from([-1.7976931348623157e308, -1e300, -1e12, -1.0, 0.0, 1e-12,
                                      0.5, 1.0, 10.0, 1e5, 1e12, 1e300,
                                      1.7976931348623157e308]))


@st.composite
def rotations(draw):
    w = np.array(draw(st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3)))
    return so3.exp(w)


@st.composite
def rotation_or_garbage(draw):
    R = draw(rotations())
    kind = draw(st.sampled_from(["ok", "ok", "scale", "shear", "reflect", "zero", "nan",
                                 "shape", "perturbed", "junk", "huge"]))
    return {
        "ok": R, "scale": 1.01 * R, "shear": R + np.triu(np.ones((3, 3)), 1) * 0.1,
        "reflect": -R, "zero": np.zeros((3, 3)), "nan": np.where(np.eye(3) > 0, np.nan, R),
        "shape": R[:2], "perturbed": R + 1e-4, "junk": "R", "huge": R * 1e300,
    }[kind]


def names_a_field(exc: Exception, fields) -> bool:
    return any(f in str(exc) for f in fields)


def build(ctor, fields, **kwargs):
    """The object, or None when construction raised a TrajectoryError naming a field."""
    kwargs = {k: v for k, v in kwargs.items() if v is not _OMIT}
    try:
        return ctor(**kwargs)
    except TrajectoryError as exc:
        assert names_a_field(exc, fields), (kwargs, exc)
        return None


_OMIT = object()


def maybe(strategy):
    """The parameter is left out (default) or drawn from ``strategy``."""
    return st.one_of(st.just(_OMIT), strategy)


def assert_finite_samples(obj, times, rotation=False):
    for t in times:
        value, rate = obj.sample(t)
        value, rate = np.asarray(value, dtype=float), np.asarray(rate, dtype=float)
        assert np.all(np.isfinite(value)) and np.all(np.isfinite(rate)), (t, value, rate)
        if rotation:
            assert so3.is_rotation(value), (t, value)


def _ends(obj):
    sc = getattr(obj, "scaling", None)
    if sc is None:
        return []
    out = [sc.start_time]
    if math.isfinite(sc.end_time):
        out += [sc.end_time, 0.5 * (sc.start_time + sc.end_time)]
    return out


# ------------------------------------------------------------------------------ primitives
@FUZZ
@given(start_time=scalar_or_garbage,
       duration=st.one_of(duration_or_garbage, st.sampled_from([math.inf])),
       smooth=st.booleans(), t=st.lists(any_time, min_size=1, max_size=5))
def test_time_scaling(start_time, duration, smooth, t):
    ts = build(prim.TimeScaling, ["start_time", "duration"], start_time=start_time,
               duration=duration, smooth=smooth)
    if ts is None:
        return
    for tk in [*t, ts.start_time, ts.end_time if math.isfinite(ts.end_time) else 0.0]:
        s, ds = ts(tk)
        assert 0.0 <= s <= 1.0 and math.isfinite(ds) and ds >= 0.0, (tk, s, ds)


@FUZZ
@given(value=scalar_or_garbage, t=st.lists(any_time, min_size=1, max_size=4))
def test_scalar_hold(value, t):
    h = build(prim.ScalarHold, ["value"], value=value)
    if h is not None:
        assert_finite_samples(h, t)


@FUZZ
@given(start=scalar_or_garbage, end=maybe(scalar_or_garbage), rate=maybe(scalar_or_garbage),
       duration=maybe(duration_or_garbage), start_time=maybe(scalar_or_garbage),
       smooth=st.booleans(), t=st.lists(any_time, min_size=1, max_size=5))
def test_scalar_ramp(start, end, rate, duration, start_time, smooth, t):
    r = build(prim.ScalarRamp, ["start", "end", "rate", "duration"], start=start, end=end,
              rate=rate, duration=duration, start_time=start_time, smooth=smooth)
    if r is not None:
        assert_finite_samples(r, [*t, *_ends(r)])


@FUZZ
@given(position=vector_or_garbage, t=st.lists(any_time, min_size=1, max_size=4))
def test_position_hold(position, t):
    h = build(prim.PositionHold, ["position"], position=position)
    if h is not None:
        assert_finite_samples(h, t)


@FUZZ
@given(start=vector_or_garbage, displacement=maybe(vector_or_garbage),
       duration=maybe(duration_or_garbage), speed=maybe(duration_or_garbage),
       velocity=maybe(vector_or_garbage), start_time=maybe(scalar_or_garbage),
       smooth=st.booleans(), t=st.lists(any_time, min_size=1, max_size=5))
def test_linear_move(start, displacement, duration, speed, velocity, start_time, smooth, t):
    m = build(prim.LinearMove, ["start", "displacement", "duration", "speed", "velocity"],
              start=start, displacement=displacement, duration=duration, speed=speed,
              velocity=velocity, start_time=start_time, smooth=smooth)
    if m is not None:
        assert_finite_samples(m, [*t, *_ends(m)])


@FUZZ
@given(rotation=rotation_or_garbage(), t=st.lists(any_time, min_size=1, max_size=4))
def test_rotation_hold(rotation, t):
    h = build(prim.RotationHold, ["rotation"], rotation=rotation)
    if h is not None:
        assert_finite_samples(h, t, rotation=True)


@FUZZ
@given(start=rotation_or_garbage(), end=rotation_or_garbage(), duration=duration_or_garbage,
       start_time=maybe(scalar_or_garbage), smooth=st.booleans(),
       t=st.lists(any_time, min_size=1, max_size=5))
def test_slerp(start, end, duration, start_time, smooth, t):
    s = build(prim.Slerp, ["start", "end", "duration"], start=start, end=end,
              duration=duration, start_time=start_time, smooth=smooth)
    if s is not None:
        assert_finite_samples(s, [*t, *_ends(s)], rotation=True)


extreme = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([1e308, -1e308, 5e-324, 1e-300, 1e300]))


@FUZZ
@given(start=st.one_of(vector_or_garbage, st.lists(extreme, min_size=3, max_size=3)),
       center=st.one_of(vector_or_garbage, st.lists(extreme, min_size=3, max_size=3)),
       normal=st.one_of(vector_or_garbage, st.lists(extreme, min_size=3, max_size=3)),
       angular_rate=st.one_of(scalar_or_garbage, extreme),
       duration=maybe(st.one_of(duration_or_garbage, extreme)),
       start_time=maybe(st.one_of(scalar_or_garbage, extreme)),
       t=st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=6))
def test_circular_move_even_with_extreme_values(start, center, normal, angular_rate, duration,
                                                start_time, t):
    kw = {"start": start, "center": center, "normal": normal, "angular_rate": angular_rate}
    if duration is not _OMIT:
        kw["duration"] = duration
    c = build(CircularMove, ["start", "center", "normal", "angular_rate", "duration",
                             "start_time", "radius", "speed", "turn angle"],
              start_time=start_time, **kw)
    if c is not None:
        assert_finite_samples(c, [*t, c.start_time, c.end_time if math.isfinite(c.end_time)
                                  else 0.0])


@FUZZ
@given(kw=st.fixed_dictionaries({}, optional={
           "gain": scalar_or_garbage, "reference": scalar_or_garbage,
           "offset": scalar_or_garbage, "lower": scalar_or_garbage,
           "upper": scalar_or_garbage}),
       q=st.lists(st.floats(-1e3, 1e3), min_size=8, max_size=8),
       qd=st.one_of(st.none(), st.lists(st.floats(-1e3, 1e3), min_size=8, max_size=8)),
       t=any_time)
def test_rhythm_any_parameters_and_configuration(kw, q, qd, t):
    r = build(lambda **k: ScapulohumeralRhythm(MODEL, **k),
              ["gain", "reference", "offset", "lower", "upper"], **kw)
    if r is None:
        return
    xi, rate = r.sample(t, np.array(q), None if qd is None else np.array(qd))
    assert math.isfinite(xi) and math.isfinite(rate)
    assert r.lower <= xi <= r.upper
    with pytest.raises(TrajectoryError, match="configuration"):
        r.sample(t)


@FUZZ
@given(data=st.data(), t=st.lists(any_time, min_size=1, max_size=4))
def test_composite_trajectory_samples_valid_targets(data, t):
    """Any accepted combination of primitives (or junk in a slot) gives valid TaskTargets."""
    slots = {}
    for name, kinds in (("scapula", ["hold", "ramp", "rhythm"]),
                        ("position", ["hold", "line", "circle"]),
                        ("rotation", ["hold", "slerp"]), ("sew", ["hold", "ramp"])):
        kind = data.draw(st.sampled_from([*kinds, "none", "junk"]))
        try:
            slots[name] = {
                "none": lambda: None,
                "junk": lambda: data.draw(st.sampled_from([object(), 3.0, "hold"])),
                "hold": lambda n=name: (prim.ScalarHold(data.draw(moderate))
                                        if n in ("scapula", "sew") else
                                        prim.PositionHold(data.draw(vector)) if n == "position"
                                        else prim.RotationHold(data.draw(rotations()))),
                "ramp": lambda: prim.ScalarRamp(data.draw(st.one_of(small, moderate)),
                                                data.draw(st.one_of(small, moderate)),
                                                duration=data.draw(positive)),
                "rhythm": lambda: ScapulohumeralRhythm(MODEL),
                "line": lambda: (prim.LinearMove(data.draw(vector), data.draw(vector),
                                                 speed=data.draw(positive))
                                 if data.draw(st.booleans()) else
                                 prim.LinearMove(data.draw(vector), velocity=data.draw(vector))),
                "circle": lambda: CircularMove(data.draw(vector), data.draw(vector),
                                               data.draw(vector), data.draw(moderate)),
                "slerp": lambda: prim.Slerp(data.draw(rotations()), data.draw(rotations()),
                                            data.draw(positive)),
            }[kind]()
        except TrajectoryError:
            slots[name] = None
    try:
        traj = prim.Trajectory(**slots)
    except TrajectoryError as exc:
        assert "primitive" in str(exc)
        return
    for tk in t:
        targets = traj.sample(tk, Q_HOME, np.zeros(8))
        assert isinstance(targets, TaskTargets)
        targets.validated()  # raises InvalidTargets for anything non-finite or malformed


# ------------------------------------------------------------------------------ scenarios
def _paths(obj, prefix=()):
    out = []
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(
        obj, list) else []
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_paths(v, (*prefix, k)))
    return out


PATHS = {n: _paths(r) for n, r in RAW.items()}
HASHABLE_GARBAGE = [math.nan, math.inf, -math.inf, None, "", "x", 0, -1, 1e6, -1e6, 1e-9,
                    True, "home", 1e308, -1e308, 5e-324, 10**400]
UNHASHABLE_GARBAGE = [[], {}, [1.0], [math.nan] * 3, {"type": "bogus"}, {"deg": math.nan},
                      {"quaternion": [0.0, 0.0, 0.0, 0.0]},
                      {"quaternion": [math.nan, 0.0, 0.0, 1.0]},
                      {"matrix": [[2.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]},
                      {"value": [1e6, 0, 0]}, [0.0] * 8]


def _source_and_field(msg: str, source: str) -> bool:
    """'<source>: <field>: ...' or, for a variant, '<source> (variant X): <field>: ...'."""
    return msg.startswith(source) and ": " in msg[len(source):].lstrip(": ")


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
# absurd link lengths (e.g. 1e308 m, accepted with allow_out_of_range) overflow in the
# kinematics; the outputs are still checked below
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@given(data=st.data(), name=st.sampled_from(["A", "B"]),
       action=st.sampled_from(["set", "set", "delete", "add"]))
def test_mutated_scenario_is_refused_naming_the_field_or_samples_valid_targets(
        data, name, action):
    raw = copy.deepcopy(RAW[name])
    path = data.draw(st.sampled_from(PATHS[name]))
    parent = raw
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    if action == "set":
        pool = HASHABLE_GARBAGE + UNHASHABLE_GARBAGE + (
            ["home", "fig4_type2"] if len(path) > 1 and path[-2] == "through" else [])
        parent[key] = copy.deepcopy(data.draw(st.sampled_from(pool)))
    elif action == "delete":
        del parent[key]
    else:
        (parent if isinstance(parent, dict) else raw)["bogus_field"] = 1
    try:
        sc = parse_scenario(raw, source="fuzz.yaml")
    except ScenarioError as exc:
        assert _source_and_field(str(exc), "fuzz.yaml"), str(exc)
        return
    model = sc.build_model()
    try:
        targets = sc.start_targets(model)
        traj = sc.build_trajectory(model, targets)
    except ScenarioError as exc:
        assert _source_and_field(str(exc), "fuzz.yaml"), str(exc)
        return
    assert isinstance(sc.steps, int) and sc.steps >= 1
    for t in (-1.0, 0.0, 0.5 * sc.duration, sc.duration, 1e9):
        traj.sample(t, Q_HOME, np.zeros(8)).validated()


def _with_rotation(spec):
    raw = copy.deepcopy(RAW["A"])
    raw["start"]["handle_rotation"] = spec
    return raw


@FUZZ
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@given(q=st.lists(st.one_of(st.floats(-2.0, 2.0), extreme), min_size=4, max_size=4))
def test_quaternion_specs_accepted_only_when_unit(q):
    arr = np.array(q, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        unit = bool(np.all(np.isfinite(arr))) and abs(float(np.linalg.norm(arr)) - 1.0) <= 1e-3
    try:
        sc = parse_scenario(_with_rotation({"quaternion": q}), source="q.yaml")
    except ScenarioError as exc:
        assert not unit
        assert "start.handle_rotation.quaternion" in str(exc)
        return
    assert unit
    assert so3.is_rotation(sc.start_targets(sc.build_model()).handle_rotation)


@given(q=st.sampled_from([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1e-300], [1.0, 1.0, 1.0, 1.0],
                          [0.0, 0.0, 1.0], [math.nan, 0.0, 0.0, 1.0], "wxyz"]))
def test_zero_length_and_malformed_quaternions_are_refused(q):
    with pytest.raises(ScenarioError, match=r"start\.handle_rotation\.quaternion"):
        parse_scenario(_with_rotation({"quaternion": q}), source="q.yaml")


@FUZZ
@given(R=rotation_or_garbage())
def test_rotation_matrix_specs_accepted_only_when_orthonormal(R):
    R = np.asarray(R) if not isinstance(R, str) else R
    spec = {"matrix": R.tolist() if isinstance(R, np.ndarray) else R}
    proper = isinstance(R, np.ndarray) and R.shape == (3, 3) and so3.is_rotation(R, tol=1e-6)
    try:
        parse_scenario(_with_rotation(spec), source="m.yaml")
    except ScenarioError as exc:
        assert not proper
        assert "start.handle_rotation.matrix" in str(exc)
        return
    assert proper


_SHIPPED_TEXTS = [(CONFIG / f"scenario_{n}.yaml").read_text() for n in ("A", "B")]


@FUZZ
@given(data=st.one_of(
    st.text(max_size=300).map(lambda s: s.encode("utf-8")),
    st.builds(lambda s, i: s[:i].encode("utf-8"), st.sampled_from(_SHIPPED_TEXTS),
              st.integers(0, 4000)),
    st.binary(max_size=300),
    st.builds(lambda s, i, enc: s[:i].encode(enc, errors="replace") + "\u00e9".encode(enc),
              st.sampled_from(_SHIPPED_TEXTS), st.integers(0, 4000),
              st.sampled_from(["latin-1", "utf-16", "cp1252"])),
    st.sampled_from([b"a: 2001-13-01\n", b"duration: 1e999\n", b"\xff\xfe\x00",
                     b"name: A\nduration: 99999999999999999999999999\n"])))
def test_any_yaml_bytes_are_a_scenario_or_a_scenario_error(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("yaml") / "scenario_fuzz.yaml"
    path.write_bytes(data)
    try:
        load_scenario(path)
    except ScenarioError as exc:
        assert "scenario_fuzz" in str(exc)


# ------------------------------------------------------------------------------ servo sim
servo_configs = st.builds(
    ServoConfig,
    rate_hz=st.sampled_from([100.0, 1000.0, 1e6]),
    time_constant=st.sampled_from([0.0, 0.005, 0.3]),
    command_timeout=st.sampled_from([1e-6, 0.1, 1e3]),
    max_acceleration=st.sampled_from([None, 0.1, 50.0]),
    noise_std=st.sampled_from([0.0, 1e-4]),
    seed=st.sampled_from([None, 0, 7]),
)
stamps = st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([-1e300, -1.0, 0.0, 1e300]))
advance_durations = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                              st.floats(0.0, 2.0), st.sampled_from(
                                  [0.0, 5e-324, 1e-12, MAX_DURATION, MAX_DURATION * 1.000001,
                                   -5e-324, 1e7]))


def _safe(s):
    for arr in (s.position, s.velocity, s.true_position, s.true_velocity, s.target_velocity):
        assert arr.shape == (8,) and np.all(np.isfinite(arr))
    assert np.all(s.true_position >= LIM.lower) and np.all(s.true_position <= LIM.upper)
    assert np.all(np.abs(s.true_velocity) <= LIM.max_velocity)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=servo_configs,
       ops=st.lists(st.one_of(
           st.tuples(st.just("cmd"), st.lists(st.floats(-1e6, 1e6), min_size=8, max_size=8),
                     stamps),
           st.tuples(st.just("adv"), advance_durations, st.none())), max_size=12))
def test_servo_any_duration_and_stamp_stays_safe(cfg, ops):
    sim = ServoSimulator(LIM, cfg, Q_HOME)
    for kind, arg, stamp in ops:
        before = sim.state()
        if kind == "cmd":
            accepted = sim.command(arg, stamp)
            if stamp is not None and not math.isfinite(stamp):
                assert not accepted
        else:
            ok = math.isfinite(arg) and 0.0 <= arg <= MAX_DURATION
            if not ok:
                with pytest.raises(ValueError):
                    sim.advance(arg)
                after = sim.state()
                assert after.time == before.time
                np.testing.assert_array_equal(after.true_position, before.true_position)
            else:
                s = sim.advance(arg)
                assert s.time == before.time + arg
        _safe(sim.state())


@FUZZ
@given(q=st.one_of(
    st.lists(st.one_of(st.floats(-4.0, 4.0), non_finite), min_size=8, max_size=8),
    st.lists(st.floats(-1.0, 1.0), max_size=10), junk.filter(lambda x: x is not None),
    st.just(np.zeros((8, 1))), st.just(["0"] * 8)))
def test_servo_reset_with_any_position_is_refused_or_rests_there(q):
    """(None is the documented "back to the initial position".)"""
    sim = ServoSimulator(LIM, ServoConfig(), Q_HOME)
    sim.command(np.full(8, 0.1))
    sim.advance(0.05)
    before = sim.state()
    arr = None
    try:
        arr = np.array(q, dtype=float)
    except (TypeError, ValueError):
        pass
    valid = (arr is not None and arr.shape == (8,) and bool(np.all(np.isfinite(arr)))
             and bool(np.all(arr >= LIM.lower - 1e-9)) and bool(np.all(arr <= LIM.upper + 1e-9)))
    if not valid:
        with pytest.raises(ValueError):
            sim.reset(q)
        after = sim.state()
        assert after.time == before.time
        np.testing.assert_array_equal(after.true_position, before.true_position)
        return
    s = sim.reset(q)
    assert s.time == 0.0 and s.watchdog_tripped and not np.any(s.true_velocity)
    np.testing.assert_allclose(s.true_position, np.clip(arr, LIM.lower, LIM.upper))


@FUZZ
@given(field=st.sampled_from(["rate_hz", "time_constant", "noise_std", "velocity_noise_std",
                              "seed", "command_timeout", "max_acceleration"]),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 10**7),
                       junk, st.booleans(), st.lists(st.floats(-1.0, 100.0), min_size=8,
                                                     max_size=8)))
def test_servo_config_any_value_is_refused_or_gives_a_safe_simulator(field, value):
    try:
        cfg = ServoConfig(**{field: value})
    except ValueError:
        return
    sim = ServoSimulator(LIM, cfg, Q_HOME)
    sim.command(np.full(8, 2.0))
    for _ in range(3):
        _safe(sim.advance(0.01))


# ------------------------------------------------------------------------------ regressions
# The findings G1-G7 of the first fuzzing campaign (formerly strict xfails).
@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: prim.ScalarRamp(0.0, rate=1e308, duration=1e308), "rate"),
        (lambda: prim.ScalarRamp(0.0, rate=1.0, duration=1e308), "duration"),
        (lambda: prim.ScalarRamp(0.0, rate=10.0, duration=1e4), "end"),
        (lambda: prim.ScalarRamp(1e308, -1e308, duration=1.0), "start"),
        (lambda: prim.ScalarRamp(0.0, 50.0, duration=1.0), "rate"),
        (lambda: prim.ScalarRamp(0.0, 1.0, duration=5e-324), "duration"),
        (lambda: prim.ScalarRamp(0.0, 1.0, rate=5e-324), "duration"),
        (lambda: prim.ScalarRamp(0.0, rate=1.0, start_time=-1e308), "start_time"),
        (lambda: prim.TimeScaling(0.0, 5e-324), "duration"),
        (lambda: prim.TimeScaling(0.0, 1e308), "duration"),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], velocity=[1e300, 0.0, 0.0]), "velocity"),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], velocity=[1e300, 1e300, 1e300]), "velocity"),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], velocity=[1.0, 0, 0], duration=1e4), "end"),
        (lambda: prim.LinearMove([1e308, 0.0, 0.0], [-1e308, 0.0, 0.0], speed=1.0), "start"),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], [1e300, 0.0, 0.0], speed=1.0), "end"),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], speed=5e-324), "duration"),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], duration=1e-3), "speed"),
        (lambda: prim.Slerp(np.eye(3), so3.exp([0.0, 0.0, 3.0]), 1e-6), "duration"),
    ],
)
def test_overflowing_parameters_are_rejected_naming_the_field(make, field):
    """G1: finite parameters whose products or quotients overflow (or leave the physical
    bounds of primitives.py) are refused at construction."""
    with pytest.raises(TrajectoryError, match=re.escape(field)):
        make()


@pytest.mark.parametrize(
    ("make", "t", "value"),
    [
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], velocity=[10.0, 0.0, 0.0]), 1e308,
         [prim.MAX_POSITION, 0.0, 0.0]),
        (lambda: prim.LinearMove([0.0, 0.0, 0.0], velocity=[0.0, 0.0, -1e-300]), 1e308,
         [0.0, 0.0, -1e-300 * prim.MAX_DURATION]),
        (lambda: prim.ScalarRamp(0.0, rate=1.0, start_time=-1e10), 1.7976931348623157e308,
         prim.MAX_ANGLE),
        (lambda: prim.ScalarRamp(0.0, rate=-1e-4), 1e308, -1e-4 * prim.MAX_DURATION),
        (lambda: prim.ScalarRamp(0.0, 1.0, duration=prim.MAX_DURATION,
                                 start_time=-prim.MAX_START_TIME), 1e308, 1.0),
    ],
    ids=["velocity-stops-at-the-box", "slow-velocity-stops-after-a-day",
         "ramp-stops-at-max-angle", "slow-ramp-stops-after-a-day", "bounded-ramp"],
)
def test_unbounded_motions_saturate_at_any_finite_time(make, t, value):
    """G1: an accepted (unbounded) motion samples finite values at any finite t; it stops
    where its target would leave the bounds, or after a day, and holds there."""
    obj = make()
    v, rate = obj.sample(t)
    np.testing.assert_allclose(v, value, rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(rate, 0.0)
    for tk in (-1.7976931348623157e308, -1e300, 0.0, 1e300, 1.7976931348623157e308):
        v, rate = obj.sample(tk)
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(rate)), (tk, v, rate)


def test_time_scaling_rate_is_finite_at_the_shortest_duration():
    ts = prim.TimeScaling(0.0, prim.MIN_DURATION)
    assert ts(0.0) == (0.0, pytest.approx(1.0 / prim.MIN_DURATION))


def test_overflow_through_the_scenario_loader_is_a_load_time_error():
    raw = copy.deepcopy(RAW["A"])
    raw["tasks"]["sew"] = {"type": "ramp", "rate_deg_s": 1e308, "duration": 1e10}
    with pytest.raises(ScenarioError, match=r"^x\.yaml: tasks\.sew\.(duration|rate_deg_s): "):
        parse_scenario(raw, source="x.yaml")
    # derived quantities too: 500 deg/s for a day ends far beyond 10 turns
    raw["tasks"]["sew"] = {"type": "ramp", "rate_deg_s": 500.0, "duration": 86400.0}
    with pytest.raises(ScenarioError, match=r"^x\.yaml: tasks\.sew: end"):
        parse_scenario(raw, source="x.yaml")


@pytest.mark.parametrize("duration", [[1.0], {}, np.array([1.0, 2.0]), np.array([1.0]), None,
                                      "x", 1j, object()])
def test_time_scaling_non_number_duration_is_a_trajectory_error(duration):
    """G2."""
    with pytest.raises(TrajectoryError, match="duration"):
        prim.TimeScaling(0.0, duration)


@pytest.mark.parametrize(("path", "value"), [
    (("tasks", "position", "type"), {"kind": "line"}),
    (("tasks", "rotation", "type"), ["hold"]),
    (("tasks", "scapula", "through", 0), ["home"]),
    (("tasks", "scapula", "through", 1), {"pose": "home"}),
])
def test_unhashable_values_in_the_loader_name_the_field(path, value):
    """G3."""
    raw = copy.deepcopy(RAW["B"])
    parent = raw
    for p in path[:-1]:
        parent = parent[p]
    parent[path[-1]] = value
    with pytest.raises(ScenarioError, match=re.escape(".".join(str(p) for p in path[:3]))):
        parse_scenario(raw, source="x.yaml")


@pytest.mark.parametrize("data", ["name: \u00e9\nduration: 1\n".encode("latin-1"),
                                  "name: A\n".encode("utf-16"), b"\x80\x81"])
def test_non_utf8_file_is_a_scenario_error_naming_the_file(tmp_path, data):
    """G4."""
    path = tmp_path / "scenario_latin.yaml"
    path.write_bytes(data)
    with pytest.raises(ScenarioError, match=r"^scenario_latin\.yaml: not UTF-8"):
        load_scenario(path)


def test_sew_reference_to_a_pose_where_phi_is_undefined_is_a_load_time_error():
    """G5: home (arm straight down) has no SEW angle."""
    raw = copy.deepcopy(RAW["A"])
    raw["start"]["sew_angle"] = {"reference": "home"}
    with pytest.raises(ScenarioError, match=r"^x\.yaml: start\.sew_angle\.reference: .*home"):
        parse_scenario(raw, source="x.yaml")


@pytest.mark.parametrize(("spec", "field"), [
    ({"type": "rhythm", "lower_deg": 10.0, "upper_deg": -10.0}, "tasks.scapula.lower_deg"),
    ({"type": "rhythm", "lower_deg": 5.0, "upper_deg": 5.0}, "tasks.scapula.lower_deg"),
    ({"type": "rhythm", "lower_deg": 10.0}, "tasks.scapula.lower_deg"),  # above the default
    ({"type": "rhythm", "upper_deg": -80.0}, "tasks.scapula.upper_deg"),  # below the default
    ({"type": "rhythm", "through": ["home", "home"]}, "tasks.scapula.through"),
    ({"type": "rhythm", "through": ["fig4_type2", "fig4_type2"]}, "tasks.scapula.through"),
    ({"type": "rhythm", "gain": 1e6}, "tasks.scapula.gain"),
])
def test_rhythm_parameters_are_checked_at_load_time(spec, field):
    """G6."""
    raw = copy.deepcopy(RAW["B"])
    raw["tasks"]["scapula"] = spec
    with pytest.raises(ScenarioError, match="^x\\.yaml: " + re.escape(field) + ": "):
        parse_scenario(raw, source="x.yaml")


@pytest.mark.parametrize(("mutate", "field"), [
    (lambda r: r.update(duration=1e308), "duration"),
    (lambda r: r.update(duration=86400.5), "duration"),
    (lambda r: r["solver"].update(dt=1e-300), "duration"),  # 45 s / 1e-300 s steps
    (lambda r: r["solver"].update(dt=5e-324), "duration"),  # the ratio overflows
])
def test_huge_step_counts_are_a_load_time_error(mutate, field):
    """G7."""
    raw = copy.deepcopy(RAW["A"])
    mutate(raw)
    with pytest.raises(ScenarioError, match=f"^x\\.yaml: {field}: "):
        parse_scenario(raw, source="x.yaml")


def test_a_day_long_scenario_is_accepted():
    raw = copy.deepcopy(RAW["A"])
    raw["duration"] = prim.MAX_DURATION
    assert parse_scenario(raw, source="x.yaml").steps == round(prim.MAX_DURATION / 0.01)


def test_unbounded_moves_stay_finite_at_any_time():
    """An unbounded 1 m/s line or 1 rad/s ramp is finite at any finite time, and unchanged
    (value = start + rate * t) while it is within the bounds."""
    line = prim.LinearMove([0.0, 0.0, 0.0], velocity=[1.0, 0.0, 0.0])
    ramp = prim.ScalarRamp(0.0, rate=1.0)
    for obj in (line, ramp):
        assert_finite_samples(obj, [-1.7976931348623157e308, -1e12, 0.0, 1e12, 1e308])
    np.testing.assert_array_equal(line.sample(2.5), ([2.5, 0.0, 0.0], [1.0, 0.0, 0.0]))
    assert ramp.sample(2.5) == (2.5, 1.0)
    assert line.horizon == prim.MAX_POSITION and ramp.horizon == prim.MAX_ANGLE
