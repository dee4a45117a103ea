"""Wearer scenario files (config/wearer_*.yaml, mgaxos_trajectory.wearer_scenario): the
shipped files and what they model, and refusals that name the file and the field."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from mgaxos_kinematics.dh import READY_POSE, SENSOR_NAMES
from mgaxos_trajectory.rhythm import upper_arm_elevation
from mgaxos_trajectory.scenario import ScenarioError
from mgaxos_trajectory.sim.wearer_runner import run_wearer
from mgaxos_trajectory.wearer_scenario import (
    available_wearer_scenarios,
    is_wearer_file,
    load_wearer_scenario,
    parse_wearer_scenario,
)

CONFIG = Path(__file__).resolve().parents[1] / "config"
SHIPPED = available_wearer_scenarios(CONFIG)
ISSUE_CASES = {"free_reaching", "hand_to_mouth", "overhead_reach", "boundary_reach",
               "wall_push", "stiff_coupling"}


def raw(name: str) -> dict:
    return yaml.safe_load((CONFIG / f"{name}.yaml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def shipped():
    return {n: load_wearer_scenario(n, CONFIG) for n in SHIPPED}


def test_the_issue_s_scenarios_are_shipped_and_load(shipped):
    assert {f"wearer_{c}" for c in ISSUE_CASES} <= set(SHIPPED)
    for name, sc in shipped.items():
        assert sc.name == name  # the results folder is the file's name
        assert sc.baseline, name
        assert np.allclose(sc.start.q, READY_POSE, atol=1e-9), name
        assert sc.steps == round(sc.duration / sc.dt)


def test_the_runs_model_what_the_issue_asks(shipped):
    """Soft tissue of 1-10 kN/m everywhere, 3 kN/m by default; a fitting error of a few mm,
    sensor noise and bias, servo lag (told to the solver) each in some run; the passivity
    case: 10 kN/m and 20 ms."""
    fitted = noisy = biased = lagging = 0
    for name, sc in shipped.items():
        w = sc.build_wearer(sc.build_model())
        k = [w.couplings[s].stiffness for s in SENSOR_NAMES]
        assert all(1e3 <= x <= 1e4 for x in k), name
        err = np.abs(w.length_error)
        assert err.max() <= 0.006, name
        fitted += bool(err.max() >= 0.002)
        noisy += w.effects.force_noise_std > 0
        biased += w.effects.bias is not None and bool(np.abs(w.effects.bias).max() > 0)
        servo, solver = sc.base.servo.time_constant, sc.base.solver.servo_time_constant
        assert servo == solver, name  # the solver is told the lag it meets
        lagging += servo >= 0.01
    assert fitted >= 2 and noisy >= 1 and biased >= 1 and lagging >= 2
    stiff = shipped["wearer_stiff_coupling"]
    w = stiff.build_wearer(stiff.build_model())
    assert [w.couplings[s].stiffness for s in SENSOR_NAMES] == [1e4] * 3
    assert stiff.base.servo.time_constant == 0.02
    free = shipped["wearer_free_reaching"].build_wearer(stiff.build_model())
    assert [free.couplings[s].stiffness for s in SENSOR_NAMES] == [3e3] * 3


def test_the_wall_scene_pushes_through_its_own_wall(shipped):
    sc = shipped["wearer_wall_push"]
    (wall,) = sc.fixtures.walls
    w = sc.build_wearer(sc.build_model())
    target = w.plan.hand_position(w.intention.segments[0].duration)
    assert wall.distance(target) == pytest.approx(-0.01)  # 1 cm past the plane


def test_load_by_short_name_by_path_and_is_wearer_file():
    a = load_wearer_scenario("free_reaching", CONFIG)
    b = load_wearer_scenario(CONFIG / "wearer_free_reaching.yaml")
    assert a.name == b.name == "wearer_free_reaching"
    assert is_wearer_file(CONFIG / "wearer_free_reaching.yaml")
    assert not is_wearer_file(CONFIG / "scenario_A.yaml")
    with pytest.raises(ScenarioError, match=r"wearer_nope.yaml not found \(available: "):
        load_wearer_scenario("nope", CONFIG)


def _set(data: dict, path: str, value) -> None:
    """data[path] = value for a dotted path with [i] indices; value DELETE removes it."""
    keys = []
    for part in path.split("."):
        name, *idx = part.replace("]", "").split("[")
        keys.append(name)
        keys += [int(i) for i in idx]
    node = data
    for k in keys[:-1]:
        node = node.setdefault(k, {}) if isinstance(node, dict) else node[k]
    if value is DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


DELETE = object()

REFUSALS = [
    ("wearer_wall_push", "fixtures[0].normal", [0, 0, 0],
     r"wearer_wall_push.yaml: fixtures\[0\].normal must be 3 finite numbers"),
    ("wearer_wall_push", "fixtures[0].approach_time", -1.0,
     r"wearer_wall_push.yaml: fixtures\[0\].approach_time must be > 0"),
    ("wearer_wall_push", "fixtures[0].point", [-0.40, -0.4814, -0.3324],
     r"wearer_wall_push.yaml: fixtures\[0\]: the start handle position .* inside the wall"),
    ("wearer_wall_push", "wearer.intention.depth", 0.5,
     r"wearer_wall_push.yaml: wearer.intention.depth must be a number in \(0, 0.2\]"),
    ("wearer_free_reaching", "wearer.couplings", {"handle": {"stiffness": -1.0}},
     r"wearer_free_reaching.yaml: wearer.couplings.handle.stiffness: must be >= 0"),
    ("wearer_free_reaching", "wearer.couplings", {"forearm": {"stiffness": 1e6}},
     r"wearer.couplings.forearm.stiffness: must be <= 100000"),
    ("wearer_free_reaching", "wearer.couplings", {"forearm": {"max_force": 0.0}},
     r"wearer.couplings.forearm.max_force must be > 0"),
    ("wearer_free_reaching", "wearer.couplings", {"elbow": {}},
     r"wearer.couplings: unknown sensors \['elbow'\]"),
    ("wearer_free_reaching", "wearer.length_error.forearm", 0.05,
     r"wearer.length_error\[2\] \(forearm\) must be within \+/-0.02 m"),
    ("wearer_free_reaching", "wearer.effects", {"bias": [[0.0] * 6] * 2},
     r"wearer.effects.bias: expected 3 rows"),
    ("wearer_free_reaching", "wearer.effects", {"bias": [[0.0] * 6, [0, 0, "x", 0, 0, 0],
                                                         [0.0] * 6]},
     r"wearer.effects.bias\[1\]\[2\]: expected a number"),
    ("wearer_free_reaching", "wearer.effects", {"time_constant": -0.01},
     r"wearer.effects.time_constant must be >= 0"),
    ("wearer_free_reaching", "wearer.effects", {"noise": 1.0},
     r"wearer.effects: unknown keys \['noise'\]"),
    ("wearer_free_reaching", "wearer.intention", DELETE,
     r"wearer_free_reaching.yaml: wearer.intention: required field missing"),
    ("wearer_free_reaching", "wearer.intention", {"case": "juggling"},
     r"wearer.intention.case must be one of free_reaching"),
    ("wearer_free_reaching", "wearer.intention", {"case": "free_reaching", "speed": 2},
     r"wearer.intention.case free_reaching: .*speed"),
    ("wearer_free_reaching", "wearer.intention",
     {"segments": [{"type": "reach", "to": [1, 2], "duration": 1.0}]},
     r"wearer.intention.segments\[0\].to must be 3 numbers"),
    ("wearer_free_reaching", "wearer.intention",
     {"segments": [{"type": "reach", "by": [0, -2.0, 0], "duration": 1.0}]},
     r"wearer.intention.segments\[0\].by: .*beyond the arm's reach"),
    ("wearer_free_reaching", "wearer.gain", 500.0, r"wearer.gain x dt must be <= 1"),
    ("wearer_free_reaching", "wearer.max_velocity", "fast",
     r"wearer.max_velocity: expected a number"),
    ("wearer_free_reaching", "wearer.posture", 1, r"wearer.posture: unknown field"),
    ("wearer_free_reaching", "admittance.tasks", {"position": {"mass": -1.0}},
     r"admittance.tasks.position.mass must be finite and > 0"),
    ("wearer_free_reaching", "admittance.tasks", {"position": {"inertia": 1.0}},
     r"admittance.tasks.position.inertia: unknown field"),
    ("wearer_free_reaching", "admittance.tasks", {"elbow": {}},
     r"admittance.tasks.elbow: unknown field"),
    ("wearer_free_reaching", "admittance.tasks", {"sew": {"damping": True}},
     r"admittance.tasks.sew.damping: expected a number"),
    ("wearer_free_reaching", "admittance.scapula_mode", "free",
     r"admittance.scapula_mode: expected one of admittance, rhythm, hold"),
    ("wearer_free_reaching", "admittance.scapula_mode", "rhythm", r"admittance.rhythm: give"),
    ("wearer_free_reaching", "admittance",
     {"scapula_mode": "rhythm", "rhythm": {"gain": 99.0}},
     r"wearer_free_reaching.yaml: admittance.rhythm.gain: must be within"),
    ("wearer_free_reaching", "admittance",
     {"scapula_mode": "rhythm", "rhythm": {"through": ["home", "nowhere"]}},
     r"admittance.rhythm.through\[1\]: unknown reference pose 'nowhere'"),
    ("wearer_free_reaching", "admittance.passivity", "yes",
     r"admittance.passivity: expected true or false"),
    ("wearer_free_reaching", "admittance.passivity_rise", 0.0,
     r"admittance.passivity_rise must be finite and > 0"),
    ("wearer_free_reaching", "baseline", "yes", r"baseline: expected true or false"),
    ("wearer_free_reaching", "solver.dt", "fast", r"wearer_free_reaching.yaml: solver.dt"),
    ("wearer_free_reaching", "start.handle_position", {"reference": "nowhere"},
     r"start.handle_position.reference: unknown reference pose 'nowhere'"),
    ("wearer_free_reaching", "tasks", {"position": {"type": "hold"}}, r"tasks: unknown field"),
    ("wearer_free_reaching", "wearer", DELETE, r"wearer: required field missing"),
]


@pytest.mark.parametrize("name, path, value, message", REFUSALS,
                         ids=[f"{n[7:]}:{p}" for n, p, *_ in REFUSALS])
def test_bad_wearer_scenarios_are_refused_naming_file_and_field(name, path, value, message):
    data = copy.deepcopy(raw(name))
    _set(data, path, value)
    with pytest.raises(ScenarioError, match=message):
        parse_wearer_scenario(data, source=f"{name}.yaml")


def test_a_bad_file_is_refused_naming_it(tmp_path):
    p = tmp_path / "wearer_bad.yaml"
    p.write_text("name: [unclosed\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"wearer_bad.yaml: invalid YAML"):
        load_wearer_scenario(p)
    p.write_text("- a list\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"wearer_bad.yaml: expected a mapping"):
        load_wearer_scenario(p)


def test_scapula_rhythm_mode_follows_the_rhythm(model):
    """scapula_mode rhythm with a scenario file's rhythm: the scapula is driven to the
    rhythm's value of the upper-arm elevation while the wearer reaches."""
    data = copy.deepcopy(raw("wearer_free_reaching"))
    elev = np.degrees(upper_arm_elevation(model, READY_POSE))
    data["admittance"] = {"scapula_mode": "rhythm",
                          "rhythm": {"gain": 0.2, "reference_deg": float(elev),
                                     "offset_deg": -30.0}}
    sc = parse_wearer_scenario(data, "rhythm.yaml")
    log = run_wearer(sc, steps=150)
    assert log.ok.all()
    rule = sc.scapula_rule(log.model)
    xi, _ = rule(log.q[-1], np.zeros(8))
    assert abs(log.q[-1, 0] - xi) < 2e-3
    assert abs(log.q[-1, 0] - log.q[0, 0]) > 5e-3  # the reach did raise the upper arm
