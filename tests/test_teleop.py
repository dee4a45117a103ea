"""Teleoperation without rclpy: anti-windup at scenario A's workspace boundary, input timeout,
refusal of bad input on every topic, speed limits, frames, the gamepad mapping, the rhythm.

The closed-loop tests run the teleop logic against the in-process runner (TPIK solver and
simulated servo, mgaxos_trajectory.sim.teleop_runner) from scenario A's start pose.
"""

from __future__ import annotations

import importlib.util
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from conftest import COMFORT_DEG, paper_model

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    MAX_ANGULAR_RATE,
    MAX_LINEAR_RATE,
    command_to_targets,
)
from mgaxos_kinematics.node_params import ParameterError
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_trajectory import _entry, rhythm
from mgaxos_trajectory.scenario import load_scenario
from mgaxos_trajectory.sim.runner import BOUND_TOLERANCE
from mgaxos_trajectory.sim.teleop_runner import run_teleop
from mgaxos_trajectory.teleop.inputs import InputRejected
from mgaxos_trajectory.teleop.logic import (
    ACTIVE,
    FROZEN,
    STALE_JOINT_STATES,
    WAITING,
    TeleopLogic,
    as_twist,
    blank_command,
    checked_command,
)
from mgaxos_trajectory.teleop.settings import (
    HANDLE_FRAME_ID,
    JOY_CHANNELS,
    TeleopConfig,
    build_teleop_settings,
    teleop_param_specs,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
DT = 0.01
Q0 = np.radians(COMFORT_DEG)
POS = TASK_NAMES.index("position")


@pytest.fixture(scope="module")
def scenario_a():
    return load_scenario("A", CONFIG)


@pytest.fixture(scope="module")
def start_a(scenario_a):
    model = scenario_a.build_model()
    return model, scenario_a.resolve_start(model)


def _yaml(name):
    return yaml.safe_load((CONFIG / name).read_text())["/**"]["ros__parameters"]


def _logic(config=None, q=Q0, now=0.0):
    logic = TeleopLogic(paper_model(), config or TeleopConfig())
    logic.on_joint_state(q, now)
    return logic


def _float64(x):
    return SimpleNamespace(data=x)


def _joy(axes=(0.0,) * 8, buttons=(0,) * 11):
    return SimpleNamespace(axes=list(axes), buttons=list(buttons))


def _xbox_config(**over):
    values = {**_yaml("teleop.yaml"), **_yaml("joy_xbox.yaml"), **over}
    return build_teleop_settings(values).config


def _handle_vy(log):
    """Measured handle y velocity over each period [m/s] (from the measured joint states)."""
    return np.diff(log.p[:, 1]) / DT


# ============================================================================ anti-windup
#: 5 cm/s forward (-y0) from scenario A's start: m2 reaches its bound after ~7-9 s.
PUSH_SPEED = 0.05
#: Reversal at 19.5 s: at least 10 s after the contact (checked).
REVERSE_STEP = 1950
#: "Starts back": measured handle y velocity above 10 % of the reversed command (5 mm/s); a
#: threshold, so that the arm sliding along the boundary (~0.2 mm/s) does not count.
BACK_SPEED = 0.1 * PUSH_SPEED


def _boundary_run(scenario, start, anti_windup, after):
    twist_in, twist_out = as_twist((0.0, -PUSH_SPEED, 0.0)), as_twist((0.0, PUSH_SPEED, 0.0))

    def drive(k, t, logic):
        logic.on_twist(twist_in if k < REVERSE_STEP else twist_out, t)

    model, st = start
    return run_teleop(scenario, TeleopConfig(anti_windup=anti_windup), drive,
                      REVERSE_STEP + after, model=model, start_q=st.q)


def _reversal_delay(log):
    """Control periods from the first reversed command until the handle moves back (+y)."""
    back = np.flatnonzero(_handle_vy(log)[REVERSE_STEP:] > BACK_SPEED)
    return int(back[0]) + 1 if back.size else None


def test_anti_windup_reversal_at_the_workspace_boundary(scenario_a, start_a):
    """Push 10 s into scenario A's workspace boundary (m2 at its bound), reverse: with
    anti-windup the handle starts back within 2 control periods; without it (the same run,
    anti_windup false) only after the integrated target has come back, > 100x later."""
    bound = scenario_a.solver.manipulability_bounds[POS]
    delays = {}
    for aw, after in ((True, 30), (False, 1500)):
        log = _boundary_run(scenario_a, start_a, aw, after)
        contact = np.flatnonzero(log.m[:, POS] <= BOUND_TOLERANCE * bound)
        assert contact.size and contact[0] <= REVERSE_STEP - 1000, "not 10 s at the boundary"
        # at the boundary: the handle no longer advances, m2 stays at its bound
        assert abs(log.p[REVERSE_STEP, 1] - log.p[contact[0], 1]) < 0.005
        assert np.nanmin(log.m[:, POS]) >= 0.98 * bound
        assert np.all(np.isfinite(log.qd_cmd)) and np.abs(log.qd_cmd).max() <= 1.0 + 1e-9
        lead = log.p_cmd[REVERSE_STEP - 1, 1] - log.p[REVERSE_STEP - 1, 1]
        delays[aw] = _reversal_delay(log)
        print(f"anti_windup={aw}: contact at {contact[0] * DT:.2f} s, target lead at the "
              f"reversal {abs(lead) * 1e3:.1f} mm, handle back after {delays[aw]} periods")
        if aw:
            # the target never ran away: on the measured pose while held at the boundary
            assert abs(lead) <= 1e-9
            assert log.held[contact[0]:REVERSE_STEP, POS].all()
            assert np.nanmax(log.lead[:, POS]) <= TeleopConfig().max_lead[POS] + 1e-12
        else:
            assert abs(lead) > 0.4  # wound up: half a metre past the arm
    assert delays[True] is not None and delays[True] <= 2
    assert delays[False] is None or delays[False] > 100 * delays[True]


def test_lead_clamp_without_status(scenario_a, start_a):
    """No TPIK status at all (lost topic): the error bound and the lead clamp alone keep the
    target within max_lead of the arm at the boundary, and the handle still comes back."""
    twist_in, twist_out = as_twist((0.0, -0.1, 0.0)), as_twist((0.0, 0.1, 0.0))

    def drive(k, t, logic):
        logic._status = None  # as if no TpikStatus ever arrived
        logic.on_twist(twist_in if k < 700 else twist_out, t)

    model, st = start_a
    log = run_teleop(scenario_a, TeleopConfig(), drive, 730, model=model, start_q=st.q)
    bound = scenario_a.solver.manipulability_bounds[POS]
    assert np.flatnonzero(log.m[:, POS] <= BOUND_TOLERANCE * bound)[0] < 600  # at the boundary
    assert np.nanmax(log.lead[:700, POS]) <= TeleopConfig().max_lead[POS] + 1e-12
    back = np.flatnonzero(_handle_vy(log)[700:] > 0.01)
    assert back.size and back[0] < 20


# ============================================================================ timeouts
def test_input_timeout_freezes_targets_at_the_measured_pose(scenario_a, start_a):
    """Twist for 1 s, then silence: input_timeout later the targets are frozen where the arm
    is (rates zero) and the arm stops; nothing moves before the first input either."""
    cfg = TeleopConfig()
    twist = as_twist((0.0, 0.0, 0.05))

    def drive(k, t, logic):
        if 50 <= k < 150:
            logic.on_twist(twist, t)

    model, st = start_a
    log = run_teleop(scenario_a, cfg, drive, 260, model=model, start_q=st.q)
    assert log.state[0] == FROZEN and set(log.state[:50]) == {FROZEN}
    assert np.abs(log.p[:50] - log.p[0]).max() < 1e-9  # no input, no motion
    np.testing.assert_allclose(log.v_cmd[:50], 0.0)
    assert set(log.state[50:150]) == {ACTIVE}
    assert log.p[150, 2] - log.p[50, 2] > 0.04  # ~5 cm up in 1 s
    k_freeze = 150 + log.state[150:].index(FROZEN)
    assert abs((k_freeze - 149) * DT - cfg.input_timeout) <= DT + 1e-9  # after input_timeout
    frozen = log.p_cmd[k_freeze]
    np.testing.assert_allclose(frozen, log.p[k_freeze], atol=1e-12)  # at the measured pose
    assert np.abs(log.p_cmd[k_freeze:] - frozen).max() < 1e-12  # and stays there
    np.testing.assert_allclose(log.v_cmd[k_freeze:], 0.0)
    assert np.abs(log.qd_cmd[k_freeze + 1:]).max() < 1e-6  # the arm stops at once
    np.testing.assert_allclose(log.p[-1], frozen, atol=1e-5)


def test_timeout_and_stale_joint_states():
    cfg = TeleopConfig()
    logic = TeleopLogic(paper_model(), cfg)
    assert logic.tick(0.0).state == WAITING  # no joint state: publish nothing
    assert logic.tick(0.0).targets is None
    logic.on_joint_state(Q0, 0.0)
    out = logic.tick(0.01)
    assert out.state == FROZEN and out.targets is not None
    fk = paper_model().forward(Q0)
    np.testing.assert_allclose(out.targets.handle_position, fk.handle_position)
    logic.on_twist(as_twist((0.05, 0.0, 0.0)), 0.02)
    assert logic.tick(0.02).state == ACTIVE
    out = logic.tick(0.02 + cfg.joint_state_timeout + 0.01)
    assert out.state == STALE_JOINT_STATES
    assert not np.any(out.targets.handle_linear_velocity)  # frozen: rates 0
    logic.on_joint_state(Q0, 1.0)
    logic.on_twist(as_twist((0.05, 0.0, 0.0)), 1.0)
    out = logic.tick(1.0)  # re-anchored at the measured pose, then integrating again
    assert out.state == ACTIVE
    np.testing.assert_allclose(out.targets.handle_position, fk.handle_position
                               + np.array([0.05 * 2 * cfg.period, 0.0, 0.0]), atol=1e-12)


# ============================================================================ bad input
BAD_TWISTS = [
    (as_twist((math.nan, 0.0, 0.0)), "twist.linear.x"),
    (as_twist((0.0, math.inf, 0.0)), "twist.linear.y"),
    (as_twist((0.0, 0.0, 0.0), (0.0, 0.0, -math.inf)), "twist.angular.z"),
    (as_twist((0.0, 0.0, 1.5 * MAX_LINEAR_RATE)), "twist.linear"),
    (as_twist((0.0, 0.0, 0.0), (2.0 * MAX_ANGULAR_RATE, 0.0, 0.0)), "twist.angular"),
    (as_twist((0.0, 0.0, 0.01), frame_id="world"), "header.frame_id"),
    (as_twist((0.0, 0.0, 0.01), frame_id=""), "header.frame_id"),
    (as_twist((0.0, 0.0, 0.01), frame_id="/mgaxos_base"), "header.frame_id"),
    (SimpleNamespace(twist=as_twist(frame_id=None)), "header"),
    (SimpleNamespace(header=SimpleNamespace(frame_id=BASE_FRAME_ID),
                     twist=SimpleNamespace(linear=SimpleNamespace(x=0.0, y="1", z=0.0),
                                           angular=as_twist(frame_id=None).angular)),
     "twist.linear.y"),
]


@pytest.mark.parametrize(("msg", "field"), BAD_TWISTS)
def test_bad_twists_are_refused_and_stop_the_arm(msg, field):
    logic = _logic()
    logic.on_twist(as_twist((0.0, 0.0, 0.05)), 0.0)
    moving = logic.tick(0.0).targets.handle_position.copy()
    with pytest.raises(InputRejected) as err:
        logic.on_twist(msg, 0.01)
    assert err.value.field == field
    assert logic.rejected_inputs == 1 and field in logic.last_rejection
    out = logic.tick(0.01)  # the refused twist dropped its channel: frozen at once
    assert out.state == FROZEN
    np.testing.assert_allclose(out.targets.handle_position,
                               paper_model().forward(Q0).handle_position)
    assert not np.array_equal(out.targets.handle_position, moving)
    assert not np.any(out.targets.handle_linear_velocity)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e9, 2 * MAX_ANGULAR_RATE,
                                   "fast", None, True])
@pytest.mark.parametrize("topic", ["sew_rate", "scapula_rate"])
def test_bad_rates_are_refused(topic, value):
    logic = _logic(TeleopConfig(scapula_mode="rate"))
    handler = getattr(logic, f"on_{topic}")
    handler(_float64(0.1), 0.0)
    assert logic.tick(0.0).state == ACTIVE
    with pytest.raises(InputRejected) as err:
        handler(_float64(value), 0.01)
    assert err.value.field == "data"
    out = logic.tick(0.01)
    assert out.state == FROZEN and out.targets.sew_rate == 0.0
    assert out.targets.scapula_rate == 0.0
    with pytest.raises(InputRejected):
        handler(SimpleNamespace(), 0.02)  # no data field


def test_bad_unstamped_twist_is_refused():
    logic = _logic()
    with pytest.raises(InputRejected) as err:
        logic.on_twist(as_twist((0.0, math.nan, 0.0), frame_id=None), 0.0, stamped=False)
    assert err.value.field == "linear.y"
    assert logic.tick(0.0).state == FROZEN


BAD_JOYS = [
    (_joy(axes=(0.0,) * 7), "axes"),  # the mapping reads axis 7
    (_joy(buttons=(0,) * 4), "buttons"),  # the dead-man button is 4
    (_joy(axes=(0.0, math.nan, 0, 0, 0, 0, 0, 0), buttons=(0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0)),
     "axes[1]"),
    (_joy(axes=(0.0, 1.5, 0, 0, 0, 0, 0, 0), buttons=(0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0)),
     "axes[1]"),
    (_joy(buttons=(0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0)), "buttons[4]"),
    (SimpleNamespace(axes=[0.0] * 8), "axes"),
]


@pytest.mark.parametrize(("msg", "field"), BAD_JOYS)
def test_bad_joy_messages_are_refused(msg, field):
    logic = _logic(_xbox_config())
    pressed = _joy(axes=(0.0, 1.0, 0, 0, 0, 0, 0, 0), buttons=(0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0))
    logic.on_joy(pressed, 0.0)
    assert logic.tick(0.0).state == ACTIVE
    with pytest.raises(InputRejected) as err:
        logic.on_joy(msg, 0.01)
    assert err.value.field == field
    assert logic.tick(0.01).state == FROZEN


def test_bad_status_is_refused():
    logic = _logic()
    with pytest.raises(InputRejected, match="reconstructing"):
        logic.on_status(SimpleNamespace(task_names=["handle_position"], reconstructing=[],
                                        joint_limit_active=False), 0.0)
    with pytest.raises(InputRejected, match="task_names"):
        logic.on_status(SimpleNamespace(task_names=["elbow"], reconstructing=[True],
                                        joint_limit_active=False), 0.0)
    logic.on_status(SimpleNamespace(task_names=["scapula", "handle_position"],
                                    reconstructing=[False, True], joint_limit_active=False), 0.0)
    assert logic._status_flags(0.0)[0]["position"] is True
    assert logic._status_flags(0.0 + 2 * logic.config.status_timeout)[0]["position"] is False


def test_nothing_invalid_ever_leaves(rng):
    """Random input streams with garbage mixed in: every tick's targets pass the TPIK node's
    validation (finite, scapula within joint 1, |p| <= 2 m, unit quaternion, rates bounded)."""
    model = paper_model()
    logic = TeleopLogic(model, _xbox_config(scapula_mode="rate", max_linear_speed=1.0))
    q = Q0.copy()
    junk = [math.nan, math.inf, 1e12, -1e12]
    for k in range(1200):
        t = k * 0.01
        q = q + rng.normal(0.0, 0.01, 8)
        q = model.limits.clip(q)
        logic.on_joint_state(q, t)
        r = rng.random()
        vals = rng.normal(0.0, 0.5, 6)
        if rng.random() < 0.1:
            vals[rng.integers(6)] = junk[rng.integers(4)]
        try:
            if r < 0.3:
                logic.on_twist(as_twist(vals[:3], vals[3:],
                                        rng.choice([BASE_FRAME_ID, HANDLE_FRAME_ID])), t)
            elif r < 0.4:
                logic.on_sew_rate(_float64(vals[0]), t)
            elif r < 0.5:
                logic.on_scapula_rate(_float64(vals[1] * 10), t)
            elif r < 0.7:
                axes = np.clip(rng.normal(0.0, 0.7, 8), -1.0, 1.0)
                axes[rng.integers(8)] = vals[0]
                logic.on_joy(_joy(axes, (0, 0, 0, 0, int(rng.random() < 0.8), 0, 0, 0, 0,
                                         0, 0)), t)
        except InputRejected:
            pass
        out = logic.tick(t + rng.uniform(0.0, 0.02))
        if out.targets is not None:
            checked_command(out.targets, blank_command(), model.limits)  # raises if invalid
    assert logic.rejected_inputs > 20


# ============================================================================ limits, frames
def test_speed_limits_clamp_each_input_and_their_sum():
    cfg = TeleopConfig()
    logic = _logic(cfg)
    logic.on_twist(as_twist((0.0, 0.0, 0.5), (0.0, 0.0, 1.5)), 0.0)  # 5x, 3x the limits
    out = logic.tick(0.0)
    assert np.linalg.norm(out.targets.handle_linear_velocity) == pytest.approx(
        cfg.max_linear_speed)
    assert np.linalg.norm(out.targets.handle_angular_velocity) == pytest.approx(
        cfg.max_angular_speed)
    assert logic.clamped_inputs == 2
    logic.on_twist(as_twist((0.0, 0.0, 0.09)), 0.01)
    logic.on_twist(as_twist((0.0, 0.0, 0.09), frame_id=None), 0.01, stamped=False)
    out = logic.tick(0.01)  # two channels, each within the limit, summed and clamped
    assert np.linalg.norm(out.targets.handle_linear_velocity) == pytest.approx(
        cfg.max_linear_speed)
    logic = _logic(TeleopConfig(scapula_mode="rate"))
    logic.on_sew_rate(_float64(3.0), 0.0)
    logic.on_scapula_rate(_float64(-3.0), 0.0)
    out = logic.tick(0.0)
    assert out.targets.sew_rate == pytest.approx(cfg.max_sew_rate)
    assert out.targets.scapula_rate == pytest.approx(-cfg.max_scapula_rate)


def test_handle_frame_twist_is_rotated_into_the_base_frame():
    model = paper_model()
    R = model.forward(Q0).handle_rotation
    logic = _logic()
    logic.on_twist(as_twist((0.05, 0.0, 0.0), (0.0, 0.0, 0.2), HANDLE_FRAME_ID), 0.0)
    out = logic.tick(0.0)
    np.testing.assert_allclose(out.targets.handle_linear_velocity, R @ [0.05, 0.0, 0.0])
    np.testing.assert_allclose(out.targets.handle_angular_velocity, R @ [0.0, 0.0, 0.2])
    # the rotation target turned about the handle's own z axis by w dt
    np.testing.assert_allclose(so3.rotation_error(out.targets.handle_rotation, R),
                               R @ [0.0, 0.0, 0.2 * logic.config.period], atol=1e-12)


def test_unstamped_twist_uses_its_frame_parameter():
    model = paper_model()
    R = model.forward(Q0).handle_rotation
    for frame, expect in ((BASE_FRAME_ID, [0.0, 0.05, 0.0]), (HANDLE_FRAME_ID, R[:, 1] * 0.05)):
        logic = _logic(TeleopConfig(unstamped_frame_id=frame))
        logic.on_twist(as_twist((0.0, 0.05, 0.0), frame_id=None), 0.0, stamped=False)
        np.testing.assert_allclose(logic.tick(0.0).targets.handle_linear_velocity, expect,
                                   atol=1e-15)


#: 1 s of this base-frame handle velocity [m/s] and SEW rate [rad/s] in the closed-loop tests.
MOVE_V = np.array([0.03, 0.0, 0.04])
MOVE_SEW = 0.2


def _move_for_1s(scenario, model, start_q):
    twist, sew = as_twist(MOVE_V), _float64(MOVE_SEW)

    def drive(k, t, logic):
        logic.on_twist(twist, t)
        logic.on_sew_rate(sew, t)

    return run_teleop(scenario, TeleopConfig(), drive, 101, model=model, start_q=start_q)


def test_motion_follows_the_commanded_direction(scenario_a, start_a):
    """Closed loop from the ready pose: 1 s of a base-frame twist moves the handle that way,
    the SEW rate turns phi at its rate, the rotation is held."""
    model, _ = start_a
    log = _move_for_1s(scenario_a, model, Q0)
    assert not log.joint_limited.any() and not log.held.any()
    np.testing.assert_allclose(log.p[-1] - log.p[0], MOVE_V * 1.0, atol=2e-3)
    kin = model.evaluate(log.q_meas[[0, -1]])
    dphi = so3.wrap_angle(kin.sew_angle[1] - kin.sew_angle[0])
    assert dphi == pytest.approx(MOVE_SEW * 1.0, abs=0.01)
    rot = so3.rotation_error(kin.handle_rotation[1], kin.handle_rotation[0])
    assert np.linalg.norm(rot) < 1e-3


def test_held_back_tasks_keep_the_commanded_speed(scenario_a, start_a):
    """From scenario A's start the same input drives theta_6 onto its stop: with a joint limit
    active every moving task is re-anchored, and the handle still moves at the commanded
    velocity (re-anchoring and then integrating would add K v dt^2 per period: 10 % too
    fast, 3 mm here)."""
    model, st = start_a
    log = _move_for_1s(scenario_a, model, st.q)
    assert log.joint_limited[50:].all() and log.held[50:, POS].all()
    np.testing.assert_allclose(log.p[-1] - log.p[0], MOVE_V * 1.0, atol=1e-3)


# ============================================================================ gamepad
def test_xbox_mapping_gives_base_frame_rates():
    cfg = _xbox_config()
    assert cfg.joy.enabled and cfg.joy.deadman_button == 4
    logic = _logic(cfg)
    # left stick full up, right stick half up, D-pad left, LB held
    axes = [0.0, 1.0, 1.0, 0.0, 0.55, 1.0, 1.0, 0.0]  # LT, RT released (+1), unmapped
    logic.on_joy(_joy(axes, (0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0)), 0.0)
    out = logic.tick(0.0)
    half = (0.55 - cfg.joy.deadzone) / (1.0 - cfg.joy.deadzone)  # 0.5 past the dead zone
    v = np.array([0.0, -0.1, 0.1 * half])  # forward at full scale, up at half
    v *= cfg.max_linear_speed / np.linalg.norm(v)  # the sum is over the speed limit
    np.testing.assert_allclose(out.targets.handle_linear_velocity, v, atol=1e-12)
    assert out.targets.sew_rate == pytest.approx(0.3)
    # dead-man released: the gamepad commands nothing (frozen)
    logic.on_joy(_joy(axes, (0,) * 11), 0.01)
    assert logic.tick(0.01).state == FROZEN
    # inside the dead zone: zero rates, but the dead-man held: active, holding
    logic.on_joy(_joy([0.05] * 8, (0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0)), 0.02)
    out = logic.tick(0.02)
    assert out.state == ACTIVE and not np.any(out.targets.handle_linear_velocity)


def test_joy_mapping_validation():
    base = _yaml("joy_xbox.yaml")
    with pytest.raises(ParameterError, match="dead-man"):
        build_teleop_settings({**base, "joy.deadman_button": -1})
    with pytest.raises(ParameterError, match="mapped twice"):
        build_teleop_settings({**base, "joy.axis.linear_z": 1})
    with pytest.raises(ParameterError, match=r"joy\.frame_id"):
        build_teleop_settings({**base, "joy.frame_id": "joy"})
    with pytest.raises(ParameterError, match=r"joy\.scale\.linear_x"):
        build_teleop_settings({**base, "joy.scale.linear_x": 5.0})
    logic = _logic()  # no mapping loaded: Joy messages are ignored
    logic.on_joy(_joy((1.0,) * 8, (1,) * 11), 0.0)
    assert logic.tick(0.0).state == FROZEN


# ============================================================================ scapula
def _sawtooth(xs, measured, step, bound):
    """Each target advanced by at most ``step``, or was re-anchored on ``measured``; the lead
    never exceeds ``bound`` plus one step (the arm here does not move: anti-windup)."""
    xs = np.asarray(xs)
    d = np.diff(xs)
    assert np.all((np.abs(d) <= step + 1e-12) | (np.abs(xs[1:] - measured) < 1e-12))
    assert np.abs(xs - measured).max() <= bound + step + 1e-12
    return int(np.count_nonzero(np.abs(xs[1:] - measured) < 1e-12))


def test_rhythm_drives_the_scapula_only_while_input_is_active():
    cfg = TeleopConfig()
    model = paper_model()
    logic = _logic(cfg)
    for k in range(20):  # no input: the scapula stays where it is
        logic.on_joint_state(Q0, k * 0.01)
        out = logic.tick(k * 0.01)
    assert out.targets.scapula == pytest.approx(Q0[0])
    goal = rhythm.ScapulohumeralRhythm(model).sample(0.0, Q0)[0]
    assert abs(goal - Q0[0]) > cfg.max_lead[0]  # the rhythm wants the scapula elsewhere
    xs = []
    for k in range(20, 100):
        logic.on_joint_state(Q0, k * 0.01)
        logic.on_twist(as_twist(), k * 0.01)  # zero twist: input active
        out = logic.tick(k * 0.01)
        assert out.state == ACTIVE
        xs.append(out.targets.scapula)
        assert abs(out.targets.scapula_rate) <= cfg.max_scapula_rate + 1e-12
        assert math.copysign(1.0, out.targets.scapula_rate) == math.copysign(1.0, goal - Q0[0])
    # approached at the rate limit; this arm does not follow (no servo): re-anchored
    assert _sawtooth(xs, Q0[0], cfg.max_scapula_rate * 0.01, cfg.error_bound[0]) > 5


def test_rhythm_is_reached_in_closed_loop(scenario_a, start_a):
    """From scenario A's start (xi = -30 deg) with a zero twist (input active, handle held),
    the scapula settles on the rhythm's value of the measured arm; the handle stays put."""
    hold = as_twist()

    def drive(k, t, logic):
        logic.on_twist(hold, t)

    model, st = start_a
    log = run_teleop(scenario_a, TeleopConfig(), drive, 250, model=model, start_q=st.q)
    goal = rhythm.ScapulohumeralRhythm(model).sample(0.0, log.q_meas[-1])[0]
    assert abs(goal - st.q[0]) > 0.02
    assert log.q_meas[-1, 0] == pytest.approx(goal, abs=1e-3)
    np.testing.assert_allclose(log.p[-1], log.p[0], atol=1e-3)


def test_scapula_rate_mode_integrates_and_stays_in_range():
    model = paper_model()
    cfg = TeleopConfig(scapula_mode="rate")
    logic = _logic(cfg)
    xs = []
    for k in range(600):
        logic.on_joint_state(Q0, k * 0.01)
        logic.on_scapula_rate(_float64(0.2), k * 0.01)
        xs.append(logic.tick(k * 0.01).targets.scapula)
    assert np.diff(xs)[:4] == pytest.approx([0.2 * 0.01] * 4)  # integrating the rate
    assert _sawtooth(xs, Q0[0], 0.2 * 0.01, cfg.error_bound[0]) > 5
    logic = _logic(TeleopConfig(scapula_mode="rate", anti_windup=False))
    for k in range(1000):
        logic.on_joint_state(Q0, k * 0.01)
        logic.on_scapula_rate(_float64(0.2), k * 0.01)
        out = logic.tick(k * 0.01)
    assert out.targets.scapula == pytest.approx(float(model.limits.safe_upper[0]))
    assert out.targets.scapula_rate == 0.0  # clipped: no feed-forward into the stop


# ============================================================================ parameters
def test_parameters_and_config_files():
    names = {s.name for s in teleop_param_specs()}
    assert set(_yaml("teleop.yaml")) <= names
    assert set(_yaml("joy_xbox.yaml")) <= names
    assert {f"joy.axis.{c}" for c in JOY_CHANNELS} <= names
    settings = build_teleop_settings({**_yaml("teleop.yaml"), **_yaml("joy_xbox.yaml")})
    assert settings.config.anti_windup and settings.config.scapula_mode == "rhythm"
    for bad, match in (({"scapula_mode": "free"}, "scapula_mode"),
                       ({"unstamped_frame_id": "map"}, "unstamped_frame_id"),
                       ({"input_timeout": 0.0}, "input_timeout"),
                       ({"max_linear_speed": math.nan}, "max_linear_speed"),
                       ({"max_linear_speed": 2.0}, "max_linear_speed"),
                       ({"error_bound.handle_position": 0.05}, "error_bound.handle_position"),
                       ({"link_lengths.forearm": 0.35, "allow_out_of_range": False},
                        "link_lengths"),
                       ({"rate": 10.0}, "unknown")):
        with pytest.raises(ParameterError, match=match):
            build_teleop_settings(bad)


def test_frozen_targets_for_shutdown_and_command_check():
    model = paper_model()
    logic = TeleopLogic(model)
    assert logic.frozen_targets() is None
    logic.on_joint_state(Q0, 0.0)
    t = logic.frozen_targets()
    cmd = checked_command(t, blank_command(), model.limits)
    fk = model.forward(Q0)
    np.testing.assert_allclose(cmd.targets.handle_position, fk.handle_position)
    np.testing.assert_allclose(cmd.targets.handle_rotation, fk.handle_rotation, atol=1e-12)
    assert all(cmd.active.values())
    assert not np.any(cmd.targets.handle_linear_velocity) and cmd.targets.sew_rate == 0.0
    msg = blank_command()
    checked_command(t, msg, model.limits)
    assert msg.header.frame_id == BASE_FRAME_ID
    command_to_targets(msg, model.limits)


def test_teleop_node_script_without_ros_says_so(monkeypatch, capsys):
    """``teleop_node`` starts through the package's launcher: without rclpy one line, exit 2."""
    setup = (ROOT / "src" / "mgaxos_trajectory" / "setup.py").read_text()
    assert re.search(r"'teleop_node = mgaxos_trajectory\._entry:teleop_main'", setup)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "rclpy" else real(name, *a))
    assert _entry.teleop_main() == 2
    assert capsys.readouterr().err == ("teleop_node: ROS 2 Jazzy is not sourced: source "
                                       "/opt/ros/jazzy/setup.bash\n")
