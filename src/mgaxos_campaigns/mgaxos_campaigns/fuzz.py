"""Generator fuzzing of the library campaign: random and degenerate parameters for every
trajectory primitive (and :class:`CircularMove`), random compositions, mutated scenario files
and damaged YAML; a rejection must be a TrajectoryError / ScenarioError naming the field, an
accepted object must sample finite, valid targets at every finite time [s]."""

from __future__ import annotations

import copy
import math
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.tasks import TaskTargets
from mgaxos_trajectory import primitives as prim
from mgaxos_trajectory.primitives import TrajectoryError
from mgaxos_trajectory.rhythm import ScapulohumeralRhythm
from mgaxos_trajectory.scenario import ScenarioError, load_scenario, parse_scenario
from mgaxos_trajectory.sim.simulate import find_config_dir

from .circle import CircularMove
from .common import _MAX_RECORDS, FUZZ_KINDS, _loguniform, _model, _random_configuration, _unit

_BAD_SCALARS = (
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 0.0, -0.0, -1.0, 5e-324, "1", None,
    True, [1.0], np.array([1.0, 2.0]), 1j, (), {},
)


def _bad_rotation(rng):
    R = so3.exp(_unit(rng) * float(rng.uniform(0.0, 3.0)))
    c = [1.01 * R, R + 1e-4, -R, np.zeros((3, 3)), np.eye(2), np.full((3, 3), np.nan),
         R * 1e300, "R", [[1, 0, 0], [0, 1, 0]], R + 1e-8, R[:, [1, 0, 2]],
         np.eye(3)[:, :, None]]
    return c[int(rng.integers(len(c)))]


def _bad_vector(rng):
    c = [[math.nan, 0, 0], [0, math.inf, 0], [1e308, 1e308, 1e308], [1.0, 2.0], [], "xyz",
         np.zeros((3, 3)), [0.0, None, 0.0], np.zeros(3), [1e-320] * 3, [-1e300, 0, 1e300],
         {"x": 1}]
    return c[int(rng.integers(len(c)))]


def _fuzz_value(rng, kind: str):
    """(value, garbled) for a parameter of the given kind."""
    if rng.random() < 0.3:
        if kind == "rotation":
            return _bad_rotation(rng), True
        if kind == "vector":
            return _bad_vector(rng), True
        if kind == "bool":
            return [None, "yes", 2, math.nan][int(rng.integers(4))], True
        return _BAD_SCALARS[int(rng.integers(len(_BAD_SCALARS)))], True
    if kind == "rotation":
        return so3.exp(_unit(rng) * float(rng.uniform(0.0, math.pi))), False
    if kind == "vector":
        return (rng.normal(scale=0.3, size=3)).tolist(), False
    if kind == "bool":
        return bool(rng.random() < 0.5), False
    if kind == "positive":
        return _loguniform(rng, 1e-3, 1e3), False
    if kind == "time":
        return float(rng.uniform(-5.0, 5.0)), False
    return float(rng.normal(scale=3.0)), False


# primitive -> (constructor, [(name, kind, required)])
def _primitive_table(model):
    return {
        "TimeScaling": (prim.TimeScaling, [("start_time", "time", False),
                                           ("duration", "positive", False),
                                           ("smooth", "bool", False)]),
        "ScalarHold": (prim.ScalarHold, [("value", "scalar", True)]),
        "ScalarRamp": (prim.ScalarRamp, [("start", "scalar", True), ("end", "scalar", False),
                                         ("rate", "scalar", False),
                                         ("duration", "positive", False),
                                         ("start_time", "time", False),
                                         ("smooth", "bool", False)]),
        "PositionHold": (prim.PositionHold, [("position", "vector", True)]),
        "LinearMove": (prim.LinearMove, [("start", "vector", True),
                                         ("displacement", "vector", False),
                                         ("duration", "positive", False),
                                         ("speed", "positive", False),
                                         ("velocity", "vector", False),
                                         ("start_time", "time", False),
                                         ("smooth", "bool", False)]),
        "RotationHold": (prim.RotationHold, [("rotation", "rotation", True)]),
        "Slerp": (prim.Slerp, [("start", "rotation", True), ("end", "rotation", True),
                               ("duration", "positive", True), ("start_time", "time", False),
                               ("smooth", "bool", False)]),
        "CircularMove": (CircularMove, [("start", "vector", True), ("center", "vector", True),
                                        ("normal", "vector", True),
                                        ("angular_rate", "scalar", True),
                                        ("duration", "positive", False),
                                        ("start_time", "time", False)]),
        "ScapulohumeralRhythm": (
            lambda **kw: ScapulohumeralRhythm(model, **kw),
            [("gain", "scalar", False), ("reference", "scalar", False),
             ("offset", "scalar", False), ("lower", "scalar", False),
             ("upper", "scalar", False)]),
    }


SAMPLE_TIMES = (-1e300, -1e12, -1e3, -1.0, -1e-9, 0.0, 1e-9, 0.005, 0.5, 1.0, 2.0, 10.0, 1e3,
                1e6, 1e12, 1e300)


def _finite_output(value) -> bool:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return bool(np.all(np.isfinite(arr)))


def check_primitive(obj, times=SAMPLE_TIMES, q=None, qd=None) -> tuple[str, str] | None:
    """Sample ``obj`` at every time [s] in ``times`` (plus its start and end when it has
    them); return (violation kind, detail) for the first non-finite or failing sample, else
    None. Rotations must come back as proper rotation matrices."""
    extra = []
    for attr in ("scaling",):
        sc = getattr(obj, attr, None)
        if sc is not None:
            extra += [sc.start_time, sc.start_time + 0.5 * min(sc.duration, 1e9),
                      sc.end_time if math.isfinite(sc.end_time) else sc.start_time + 1e9]
    if isinstance(obj, CircularMove):
        extra += [obj.start_time, obj.start_time + 0.3, obj.end_time
                  if math.isfinite(obj.end_time) else obj.start_time + 1e9]
    if isinstance(obj, prim.TimeScaling):
        extra += [obj.start_time, obj.end_time if math.isfinite(obj.end_time) else 1e9]
    for t in (*times, *[x for x in extra if math.isfinite(x)]):
        try:
            if isinstance(obj, prim.TimeScaling):
                out = obj(t)
            else:
                out = obj.sample(t, q, qd)
        except Exception as exc:
            return "sample_exception", f"t={t!r}: {type(exc).__name__}: {exc}"
        if isinstance(out, TaskTargets):
            try:
                out.validated()
            except ValueError as exc:
                return "invalid_sample", f"t={t!r}: {exc}"
            continue
        value, rate = out
        if not (_finite_output(value) and _finite_output(rate)):
            return "non_finite_sample", f"t={t!r}: value={value!r}, rate={rate!r}"
        if isinstance(obj, (prim.Slerp, prim.RotationHold)) and not so3.is_rotation(value):
            return "invalid_sample", f"t={t!r}: not a rotation: {value!r}"
    return None


def _short(x, n=160) -> str:
    s = repr(x)
    return s if len(s) <= n else s[: n - 3] + "..."


def _fuzz_primitive(rng, table, model):
    name = list(table)[int(rng.integers(len(table)))]
    ctor, params = table[name]
    kwargs = {}
    garbled = []
    for pname, kind, required in params:
        if not required and rng.random() < 0.5:
            continue
        v, bad = _fuzz_value(rng, kind)
        kwargs[pname] = v
        if bad:
            garbled.append(pname)
    desc = f"{name}({', '.join(f'{k}={_short(v, 60)}' for k, v in kwargs.items())})"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = ctor(**kwargs)
    except TrajectoryError as exc:
        msg = str(exc)
        names = [p[0] for p in params] + ["matrix", "rotation", "radius", "speed"]
        if not any(p in msg for p in names):
            return "rejected", ("error_without_field", f"{desc}: {msg}")
        return "rejected", None
    except TypeError as exc:
        # a required positional argument left out or given twice is a Python usage error
        if "argument" in str(exc) and not garbled:
            return "rejected", None
        return "rejected", ("unexpected_exception", f"{desc}: {type(exc).__name__}: {exc}")
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{desc}: {type(exc).__name__}: {exc}")
    q = _random_configuration(rng, model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = check_primitive(obj, q=q, qd=rng.normal(size=8))
    if v is not None:
        return "accepted", (v[0], f"{desc}: {v[1]}")
    return "accepted", None


def _fuzz_trajectory_object(rng, table, model):
    """A random composite Trajectory (valid primitives or junk) sampled at extreme times."""
    slots = {"scapula": ["ScalarHold", "ScalarRamp", "ScapulohumeralRhythm"],
             "position": ["PositionHold", "LinearMove", "CircularMove"],
             "rotation": ["RotationHold", "Slerp"], "sew": ["ScalarHold", "ScalarRamp"]}
    kw = {}
    for slot, names in slots.items():
        r = rng.random()
        if r < 0.2:
            continue
        if r < 0.25:
            kw[slot] = [object(), 3.0, "hold"][int(rng.integers(3))]
            continue
        for _ in range(20):
            name = names[int(rng.integers(len(names)))]
            ctor, params = table[name]
            args = {}
            for pname, kind, required in params:
                if required or rng.random() < 0.5:
                    args[pname] = _fuzz_value(rng, kind)[0]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    kw[slot] = ctor(**args)
                break
            except (TrajectoryError, TypeError):
                continue
    desc = f"Trajectory({', '.join(f'{k}={type(v).__name__}' for k, v in kw.items())})"
    try:
        traj = prim.Trajectory(**kw)
    except TrajectoryError:
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{desc}: {type(exc).__name__}: {exc}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = check_primitive(traj, q=_random_configuration(rng, model), qd=np.zeros(8))
    return "accepted", None if v is None else (v[0], f"{desc}: {v[1]}")


def _paths(obj, prefix=()):
    """Every path (tuple of keys / indices) into a nested mapping/list structure."""
    out = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.append((*prefix, k))
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.append((*prefix, i))
            out.extend(_paths(v, (*prefix, i)))
    return out


def _get_parent(obj, path):
    for p in path[:-1]:
        obj = obj[p]
    return obj


_BAD_SPEC_VALUES = (
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 0, 0.0, -1, -1e-9, "", "x", None,
    True, False, [], {}, [1.0], [[1.0]], {"type": "bogus"}, [math.nan] * 3, [0.0] * 8,
    {"quaternion": [0.0, 0.0, 0.0, 0.0]}, {"quaternion": [math.nan, 0.0, 0.0, 1.0]},
    {"quaternion": [1.0, 1.0, 1.0, 1.0]}, {"quaternion": [0.0, 0.0, 1.0]},
    {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, {"reference": "nowhere"},
    {"reference": "home"}, {"deg": math.nan}, {"value": [1e308, 0, 0]},
)


def _mutate(rng, raw: dict) -> tuple[dict, str]:
    raw = copy.deepcopy(raw)
    paths = _paths(raw)
    r = rng.random()
    path = paths[int(rng.integers(len(paths)))]
    parent = _get_parent(raw, path)
    key = path[-1]
    label = ".".join(str(p) for p in path)
    if r < 0.6:
        v = _BAD_SPEC_VALUES[int(rng.integers(len(_BAD_SPEC_VALUES)))]
        parent[key] = copy.deepcopy(v)
        return raw, f"set {label} = {_short(v, 60)}"
    if r < 0.75:
        old = parent[key]
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            f = [-1.0, 0.0, 1e300, 1e-300, -1e300][int(rng.integers(5))]
            parent[key] = old * f
            return raw, f"scale {label} by {f:g}"
        parent[key] = _BAD_SPEC_VALUES[int(rng.integers(len(_BAD_SPEC_VALUES)))]
        return raw, f"set {label}"
    if r < 0.9:
        if isinstance(parent, dict):
            del parent[key]
            return raw, f"delete {label}"
        parent.pop(key)
        return raw, f"drop {label}"
    target = parent if isinstance(parent, dict) else raw
    target["bogus_field"] = 1
    return raw, f"add unknown field next to {label}"


def _fuzz_scenario(rng, bases: list[dict], model):
    base = bases[int(rng.integers(len(bases)))]
    raw, what = _mutate(rng, base)
    for _ in range(int(rng.integers(0, 2))):
        raw, more = _mutate(rng, raw)
        what += "; " + more
    source = "fuzz.yaml"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = parse_scenario(raw, source=source)
    except ScenarioError as exc:
        msg = str(exc)
        # "<source>: <field>: ..." or, for a variant, "<source> (variant X): <field>: ..."
        if not msg.startswith(source) or ": " not in msg[len(source):].lstrip(": "):
            return "rejected", ("error_without_field", f"{what}: {msg}")
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{what}: {type(exc).__name__}: {exc}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = sc.build_model()
            targets = sc.start_targets(m)
            traj = sc.build_trajectory(m, targets)
            steps = sc.steps
    except ScenarioError:
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception",
                            f"{what}: building: {type(exc).__name__}: {exc}")
    if not isinstance(steps, int) or steps < 1:
        return "accepted", ("invalid_sample", f"{what}: steps = {steps!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = check_primitive(traj, q=_random_configuration(rng, model), qd=np.zeros(8))
    return "accepted", None if v is None else (v[0], f"{what}: {v[1]}")


def _fuzz_yaml(rng, texts: list[str], tmpdir: Path):
    kind = int(rng.integers(5))
    if kind == 0 and texts:
        text = texts[int(rng.integers(len(texts)))]
        data = text[: int(rng.integers(0, len(text) + 1))].encode()
        what = "truncated scenario file"
    elif kind == 1:
        data = bytes(rng.integers(0, 256, size=int(rng.integers(0, 200)), dtype=np.uint8))
        what = "random bytes"
    elif kind == 2:
        data = rng.choice(["", "null", "[]", "- 1\n- 2", "name: A", "duration: .nan",
                           "a: &x [*x]", "{name: A, duration: 1e999}", "\t- x:",
                           "name: A\nname: B\n", "!!python/object:os.system []"]).encode()
        what = "odd YAML"
    elif kind == 3 and texts:
        text = texts[int(rng.integers(len(texts)))]
        lines = text.splitlines()
        i = int(rng.integers(len(lines)))
        lines[i] = lines[i].replace(":", "", 1) if rng.random() < 0.5 else "  " + lines[i]
        data = "\n".join(lines).encode()
        what = f"line {i + 1} damaged"
    else:
        data = "name: \u00e9\u00e8\nduration: 1\n".encode("latin-1")
        what = "latin-1 text"
    path = tmpdir / f"scenario_fuzz{int(rng.integers(1 << 30))}.yaml"
    path.write_bytes(data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_scenario(path)
    except ScenarioError:
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{what}: {type(exc).__name__}: {exc}")
    finally:
        path.unlink(missing_ok=True)
    return "accepted", None


def _base_scenarios() -> tuple[list[dict], list[str]]:
    """Raw mappings and texts of the shipped scenarios (empty if no config directory is found)."""
    import yaml

    # Only a missing config directory is tolerated: an import error must not silently turn
    # the fuzzing into a run without scenario files (the report's figures would change).
    try:
        d = find_config_dir()
    except ScenarioError:
        return [], []
    texts = [p.read_text(encoding="utf-8") for p in sorted(d.glob("scenario_*.yaml"))]
    return [yaml.safe_load(t) for t in texts], texts


def fuzz_generator(cases: int = 5000, seed: int = 0, progress=None) -> dict:
    """Fuzz the trajectory generator and the scenario loader (see the module docstring)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng([int(seed), 3])
    model = _model()
    table = _primitive_table(model)
    bases, texts = _base_scenarios()
    groups = ("primitive", "trajectory", "scenario", "yaml")
    stats = {g: {"tried": 0, "rejected": 0, "accepted": 0} for g in groups}
    counts = dict.fromkeys(FUZZ_KINDS, 0)
    records = []
    with tempfile.TemporaryDirectory(prefix="mgaxos_fuzz_") as tmp:
        for i in range(cases):
            r = i % 20
            if r < 11:
                g, (outcome, v) = "primitive", _fuzz_primitive(rng, table, model)
            elif r < 13:
                g, (outcome, v) = "trajectory", _fuzz_trajectory_object(rng, table, model)
            elif r < 19 and bases:
                g, (outcome, v) = "scenario", _fuzz_scenario(rng, bases, model)
            else:
                g, (outcome, v) = "yaml", _fuzz_yaml(rng, texts, Path(tmp))
            stats[g]["tried"] += 1
            stats[g][outcome] += 1
            if v is not None:
                counts[v[0]] += 1
                if len(records) < _MAX_RECORDS:
                    records.append({"case": i, "group": g, "kind": v[0], "detail": v[1]})
    return {"cases": cases, "seed": seed, "groups": stats, "violations": counts,
            "violation_records": records, "scenario_files": len(bases),
            "wall_time_s": time.perf_counter() - t0}

