"""Node logic without rclpy: command validation, freshness gate, stop latch, safety check,
parameter validation (all-or-nothing), message conversion and the generator state machine."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from conftest import COMFORT_DEG, paper_model

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    STATE_ERROR,
    STATE_HOLD_NO_COMMAND,
    STATE_HOLD_STALE_COMMAND,
    STATE_HOLD_STALE_JOINT_STATES,
    STATE_STOPPED,
    STATE_TRACKING,
    ClockSkew,
    CommandRejected,
    TpikCore,
    build_tpik_settings,
    command_to_targets,
    joint_state_to_configuration,
    safe_velocities,
    status_fields,
    tpik_param_specs,
)
from mgaxos_kinematics.dh import JOINT_NAMES, LENGTH_RANGES, LinkLengths
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.node_params import (
    LogThrottle,
    ParameterError,
    ParamSpec,
    merge_parameters,
    next_deadline,
)
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import TpikConfig, TpikResult

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
LIM = JointLimits()
Q0 = np.radians(COMFORT_DEG)


# ---------------------------------------------------------------------------- helpers
def vec(x=0.0, y=0.0, z=0.0):
    return SimpleNamespace(x=x, y=y, z=z)


def command(**over):
    """A TaskCommand-like object: every task active, targets near the comfort pose."""
    fk = paper_model().forward(Q0)
    qx, qy, qz, qw = so3.matrix_to_quaternion(fk.handle_rotation)
    p = fk.handle_position + np.array([0.0, -0.03, 0.02])
    msg = SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=100, nanosec=0), frame_id=BASE_FRAME_ID),
        scapula_elevation=math.radians(-30.0),
        handle_position=vec(*p),
        handle_orientation=SimpleNamespace(x=qx, y=qy, z=qz, w=qw),
        sew_angle=paper_model().sew_angle(Q0),
        scapula_rate=0.0,
        handle_linear_velocity=vec(),
        handle_angular_velocity=vec(),
        sew_rate=0.0,
        scapula_active=True,
        handle_position_active=True,
        handle_rotation_active=True,
        sew_active=True,
    )
    for path, value in over.items():
        obj = msg
        parts = path.split("__")
        for part in parts[:-1]:
            obj = getattr(obj, part)
        setattr(obj, parts[-1], value)
    return msg


def paper_values(**over):
    values = {"allow_out_of_range": True}
    values.update(over)
    return values


@pytest.fixture(scope="module")
def settings():
    return build_tpik_settings(paper_values())


@pytest.fixture
def core(settings):
    return TpikCore(settings)


# ---------------------------------------------------------------------------- commands
def test_valid_command_converts_to_targets():
    cmd = command_to_targets(command(), LIM)
    t = cmd.targets
    assert cmd.stamp == 100.0 and not cmd.is_hold
    assert t.scapula == pytest.approx(math.radians(-30.0))
    assert so3.is_rotation(t.handle_rotation)
    assert t.handle_position.shape == (3,)
    assert all(cmd.active.values())


@pytest.mark.parametrize(
    "path, field",
    [
        ("scapula_elevation", "scapula_elevation"),
        ("handle_position__x", "handle_position.x"),
        ("handle_position__z", "handle_position.z"),
        ("handle_orientation__w", "handle_orientation.w"),
        ("sew_angle", "sew_angle"),
        ("scapula_rate", "scapula_rate"),
        ("handle_linear_velocity__y", "handle_linear_velocity.y"),
        ("handle_angular_velocity__x", "handle_angular_velocity.x"),
        ("sew_rate", "sew_rate"),
    ],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_field_is_named(path, field, bad):
    with pytest.raises(CommandRejected) as info:
        command_to_targets(command(**{path: bad}), LIM)
    assert info.value.field == field
    assert field in str(info.value)


def test_nan_in_an_inactive_task_is_still_rejected():
    with pytest.raises(CommandRejected, match="sew_angle"):
        command_to_targets(command(sew_active=False, sew_angle=math.nan), LIM)


@pytest.mark.parametrize("scale", [0.5, 0.99, 1.01, 2.0, 0.0])
def test_non_unit_quaternion_beyond_tolerance_rejected(scale):
    msg = command()
    o = msg.handle_orientation
    o.x, o.y, o.z, o.w = o.x * scale, o.y * scale, o.z * scale, o.w * scale
    with pytest.raises(CommandRejected) as info:
        command_to_targets(msg, LIM)
    assert info.value.field == "handle_orientation"


def test_quaternion_within_tolerance_is_normalised():
    msg = command()
    o = msg.handle_orientation
    s = 1.0 + 0.5 * so3.QUATERNION_TOLERANCE
    o.x, o.y, o.z, o.w = o.x * s, o.y * s, o.z * s, o.w * s
    R = command_to_targets(msg, LIM).targets.handle_rotation
    assert so3.is_rotation(R)


def test_bad_quaternion_ignored_when_rotation_inactive():
    msg = command(handle_rotation_active=False)
    msg.handle_orientation.w = 0.0
    msg.handle_orientation.x = msg.handle_orientation.y = msg.handle_orientation.z = 0.0
    assert command_to_targets(msg, LIM).targets.handle_rotation is None


@pytest.mark.parametrize("xi", [LIM.lower[0] - 1e-3, LIM.upper[0] + 1e-3, 3.0, -3.0])
def test_scapula_out_of_joint1_range_rejected(xi):
    with pytest.raises(CommandRejected) as info:
        command_to_targets(command(scapula_elevation=xi), LIM)
    assert info.value.field == "scapula_elevation"
    assert "joint-1" in str(info.value)


def test_scapula_range_follows_the_limits_given():
    lim = JointLimits(lower=np.r_[-1.5, LIM.lower[1:]], upper=LIM.upper)
    command_to_targets(command(scapula_elevation=-1.4), lim)
    with pytest.raises(CommandRejected):
        command_to_targets(command(scapula_elevation=-1.4), LIM)


def test_out_of_range_scapula_ignored_when_inactive():
    cmd = command_to_targets(command(scapula_active=False, scapula_elevation=5.0), LIM)
    assert cmd.targets.scapula is None


@pytest.mark.parametrize("frame", ["", "world", "base_link", "MGAXOS_BASE"])
def test_wrong_frame_rejected(frame):
    with pytest.raises(CommandRejected) as info:
        command_to_targets(command(header__frame_id=frame), LIM)
    assert info.value.field == "header.frame_id"


def test_stamp_ordering():
    cmd = command(header__stamp=SimpleNamespace(sec=99, nanosec=999_999_999))
    with pytest.raises(CommandRejected) as info:
        command_to_targets(cmd, LIM, previous_stamp=100.0)
    assert info.value.field == "header.stamp"
    assert command_to_targets(command(), LIM, previous_stamp=100.0).stamp == 100.0  # equal ok
    zero = command(header__stamp=SimpleNamespace(sec=0, nanosec=0))
    assert command_to_targets(zero, LIM, previous_stamp=100.0).stamp == 0.0  # unstamped ok


def test_negative_stamp_rejected_and_keeps_the_ordering_reference():
    core = TpikCore(build_tpik_settings({"allow_out_of_range": True}))
    core.on_command(command(header__stamp=SimpleNamespace(sec=200, nanosec=0)), 0.0)
    for sec, nsec in ((-5, 0), (-1, 999_999_999)):
        with pytest.raises(CommandRejected, match="negative"):
            core.on_command(command(header__stamp=SimpleNamespace(sec=sec, nanosec=nsec)), 0.0)
    assert core.command.stamp == 200.0
    with pytest.raises(CommandRejected, match="older"):  # still out of order afterwards
        core.on_command(command(header__stamp=SimpleNamespace(sec=10, nanosec=0)), 0.0)


def test_stamp_from_the_future_rejected():
    future = command(header__stamp=SimpleNamespace(sec=100 + 3600, nanosec=0))
    with pytest.raises(CommandRejected, match="ahead of this node's clock"):
        command_to_targets(future, LIM, stamp_now=100.0)
    near = command(header__stamp=SimpleNamespace(sec=100, nanosec=900_000_000))
    assert command_to_targets(near, LIM, stamp_now=100.0).stamp == pytest.approx(100.9)
    assert command_to_targets(future, LIM).stamp == 3700.0  # no clock given: not checked
    core = TpikCore(build_tpik_settings({"allow_out_of_range": True}))
    with pytest.raises(CommandRejected):
        core.on_command(future, 0.0, stamp_now=100.0)
    assert core.command is None  # nothing locked out
    core.on_command(command(), 0.0, stamp_now=100.0)


def stamped(t: float):
    """command() stamped t [s] (the sender's clock)."""
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
    return command(header__stamp=SimpleNamespace(sec=sec, nanosec=nsec))


@pytest.mark.parametrize("offset, side", [(5.0, "ahead of"), (-5.0, "behind")])
def test_clock_skew_either_way_refused_and_named(offset, side):
    with pytest.raises(ClockSkew, match=rf"clock skew: command stamps 5\.000 s {side}") as info:
        command_to_targets(stamped(1000.0 + offset), LIM, stamp_now=1000.0)
    assert info.value.field == "header.stamp" and info.value.offset == pytest.approx(offset)
    # within the tolerance (default 1 s, configurable) it passes, either way
    for t in (999.05, 1000.95):
        command_to_targets(stamped(t), LIM, stamp_now=1000.0)
    command_to_targets(stamped(1000.0 + offset), LIM, stamp_now=1000.0,
                       stamp_skew_tolerance=6.0)
    # unstamped commands and calls without the receiver's clock are not checked
    command_to_targets(stamped(0.0), LIM, stamp_now=1000.0)
    command_to_targets(stamped(1000.0 + offset), LIM)


@pytest.mark.parametrize("offset, side", [(5.0, "ahead of"), (-5.0, "behind")])
def test_skewed_command_computer_holds_with_a_status_naming_it(offset, side):
    """A command computer whose clock is 5 s off: never a silent freeze, either way."""
    core = TpikCore(build_tpik_settings(paper_values()))
    clock = 1000.0  # this node's ROS clock; `now` is its monotonic clock
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(stamped(clock), 0.0, stamp_now=clock)  # a good command first
    assert core.tick(0.01).state == STATE_TRACKING
    for k in range(1, 51):  # then 0.5 s of skewed ones at 100 Hz
        t = 0.01 * k
        with pytest.raises(ClockSkew):
            core.on_command(stamped(clock + t + offset), t, stamp_now=clock + t)
        core.on_joint_state(JOINT_NAMES, Q0, t)
    out = core.tick(0.5)
    assert out.state == STATE_HOLD_STALE_COMMAND and out.holding
    assert out.message.startswith(f"clock skew: command stamps 5.000 s {side} this node's clock")
    assert "50 task commands refused since the last valid one" in out.message
    assert status_fields(out, core)["rejected_commands"] == 50
    # clocks synchronised again: tracked at once, the message is gone
    core.on_command(stamped(clock + 0.51), 0.51, stamp_now=clock + 0.51)
    out = core.tick(0.52)
    assert out.state == STATE_TRACKING and out.message == ""
    # a skewed computer from the start: HOLD_NO_COMMAND, same message
    fresh = TpikCore(build_tpik_settings(paper_values()))
    fresh.on_joint_state(JOINT_NAMES, Q0, 0.0)
    with pytest.raises(ClockSkew):
        fresh.on_command(stamped(clock + offset), 0.0, stamp_now=clock)
    out = fresh.tick(0.01)
    assert out.state == STATE_HOLD_NO_COMMAND and out.message.startswith("clock skew:")


@pytest.mark.parametrize("offset, side", [(0.6, "ahead of"), (-0.6, "behind")])
def test_skew_within_the_tolerance_is_tracked_with_a_warning(offset, side):
    core = TpikCore(build_tpik_settings(paper_values()))
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(stamped(1000.0 + offset), 0.0, stamp_now=1000.0)
    out = core.tick(0.01)
    assert out.state == STATE_TRACKING and np.any(out.velocities)
    assert out.message.startswith(f"clock skew: command stamps 0.600 s {side} this node's clock")
    core.on_command(stamped(1000.0 + offset + 0.01), 0.01, stamp_now=1000.01 + offset - 0.1)
    assert core.tick(0.02).message == ""  # under half the tolerance: no warning


def test_clock_stepped_back_is_rejected_as_out_of_order_and_named():
    """A sender clock 0.6 s ahead, then stepped back (chrony): its commands are older than the
    one in force for up to 0.6 s; the hold says so, then tracking resumes by itself."""
    core = TpikCore(build_tpik_settings(paper_values()))
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(stamped(1000.6), 0.0, stamp_now=1000.0)
    t = 0.01
    while t < 0.6:
        core.on_joint_state(JOINT_NAMES, Q0, t)
        with pytest.raises(CommandRejected, match="older than the previous command"):
            core.on_command(stamped(1000.0 + t), t, stamp_now=1000.0 + t)
        if t > core.settings.command_timeout + 0.01:
            out = core.tick(t)
            assert out.state == STATE_HOLD_STALE_COMMAND
            assert "refused since the last valid one, the last: header.stamp: older" in (
                out.message)
        t += 0.01
    core.on_command(stamped(1000.61), 0.61, stamp_now=1000.61)
    assert core.tick(0.62).state == STATE_TRACKING


def test_skew_tolerance_is_a_parameter():
    assert build_tpik_settings(paper_values()).stamp_skew_tolerance == 1.0
    s = build_tpik_settings(paper_values(stamp_skew_tolerance=10.0))
    assert s.stamp_skew_tolerance == 10.0
    core = TpikCore(s)
    core.on_command(stamped(1005.0), 0.0, stamp_now=1000.0)  # accepted with 10 s
    with pytest.raises(ParameterError, match="stamp_skew_tolerance"):
        build_tpik_settings(paper_values(stamp_skew_tolerance=0.0))


@pytest.mark.parametrize("stamp", [(1, 1_000_000_000), (1, -1), (1.5, 0), (True, 0)])
def test_malformed_stamp_rejected(stamp):
    with pytest.raises(CommandRejected, match=r"header\.stamp"):
        command_to_targets(command(header__stamp=SimpleNamespace(sec=stamp[0],
                                                                 nanosec=stamp[1])), LIM)


def test_huge_targets_and_rates_rejected():
    with pytest.raises(CommandRejected, match="handle_position"):
        command_to_targets(command(handle_position=vec(1e6, 0.0, 0.0)), LIM)
    with pytest.raises(CommandRejected, match="handle_linear_velocity"):
        command_to_targets(command(handle_linear_velocity=vec(0.0, 5.0, 0.0)), LIM)
    with pytest.raises(CommandRejected, match="sew_rate"):
        command_to_targets(command(sew_rate=100.0), LIM)


def test_missing_field_and_wrong_types():
    msg = command()
    del msg.sew_rate
    with pytest.raises(CommandRejected, match="sew_rate: missing"):
        command_to_targets(msg, LIM)
    with pytest.raises(CommandRejected, match="scapula_active"):
        command_to_targets(command(scapula_active=1), LIM)
    with pytest.raises(CommandRejected, match="sew_angle"):
        command_to_targets(command(sew_angle="0.1"), LIM)


def test_all_inactive_is_hold():
    cmd = command_to_targets(command(scapula_active=False, handle_position_active=False,
                                     handle_rotation_active=False, sew_active=False), LIM)
    assert cmd.is_hold
    assert cmd.targets.active() == dict.fromkeys(TASK_NAMES, False)


# ---------------------------------------------------------------------------- joint states
def test_joint_state_by_name():
    names = [*reversed(JOINT_NAMES), "other_robot_joint"]
    pos = [*reversed(range(8)), 99.0]
    q = joint_state_to_configuration(names, pos)
    np.testing.assert_array_equal(q, np.arange(8.0))


@pytest.mark.parametrize(
    "names, pos, match",
    [
        (JOINT_NAMES[:7], [0.0] * 7, "missing"),
        (JOINT_NAMES, [0.0] * 7 + [math.nan], "not finite"),
        (JOINT_NAMES, [0.0] * 7, "positions"),
        ((*JOINT_NAMES, JOINT_NAMES[0]), [0.0] * 9, "twice"),
    ],
)
def test_bad_joint_states(names, pos, match):
    with pytest.raises(ValueError, match=match):
        joint_state_to_configuration(names, pos)


# ---------------------------------------------------------------------------- safety
def test_safe_velocities():
    vmax = LIM.max_velocity
    ok = np.full(8, 0.5)
    v, why = safe_velocities(ok, vmax)
    assert why is None and np.array_equal(v, ok)
    v, why = safe_velocities(vmax, vmax)  # exactly at the limit is allowed
    assert why is None
    for bad in (np.r_[np.nan, np.zeros(7)], np.r_[2.0, np.zeros(7)], np.zeros(7), "x"):
        v, why = safe_velocities(bad, vmax)
        assert why is not None and np.array_equal(v, np.zeros(8))


# ---------------------------------------------------------------------------- the core
def test_gate_sequence(core):
    now = 10.0
    assert core.tick(now).state == STATE_HOLD_STALE_JOINT_STATES
    core.on_joint_state(JOINT_NAMES, Q0, now)
    out = core.tick(now)
    assert out.state == STATE_HOLD_NO_COMMAND and out.holding
    core.on_command(command(), now)
    out = core.tick(now + 0.01)
    assert out.state == STATE_TRACKING
    assert np.any(out.velocities) and np.all(np.abs(out.velocities) <= LIM.max_velocity)
    # command timeout -> hold
    core.on_joint_state(JOINT_NAMES, Q0, now + 0.5)
    out = core.tick(now + 0.5)
    assert out.state == STATE_HOLD_STALE_COMMAND and out.holding
    # fresh command but stale joint states -> hold
    core.on_command(command(header__stamp=SimpleNamespace(sec=101, nanosec=0)), now + 1.0)
    out = core.tick(now + 1.0)
    assert out.state == STATE_HOLD_STALE_JOINT_STATES and out.holding


def test_timeouts_are_the_settings(core):
    s = core.settings
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(), 0.0)
    assert core.tick(s.joint_state_timeout * 0.99).state == STATE_TRACKING
    assert core.tick(s.joint_state_timeout * 1.01).state == STATE_HOLD_STALE_JOINT_STATES
    core.on_joint_state(JOINT_NAMES, Q0, s.command_timeout)
    assert core.tick(s.command_timeout * 0.999).state == STATE_TRACKING
    core.on_joint_state(JOINT_NAMES, Q0, s.command_timeout * 1.01)
    assert core.tick(s.command_timeout * 1.01).state == STATE_HOLD_STALE_COMMAND


def test_nan_command_rejected_previous_stays(core):
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(), 0.0)
    before = core.tick(0.01).velocities
    with pytest.raises(CommandRejected):
        core.on_command(command(sew_angle=math.nan), 0.05)
    assert core.rejected_commands == 1 and "sew_angle" in core.last_rejection
    out = core.tick(0.01)
    assert out.state == STATE_TRACKING
    np.testing.assert_allclose(out.velocities, before)
    # the rejected command did not refresh the timeout
    core.on_joint_state(JOINT_NAMES, Q0, 0.25)
    assert core.tick(0.25).state == STATE_HOLD_STALE_COMMAND


def test_out_of_order_command_keeps_previous(core):
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(header__stamp=SimpleNamespace(sec=200, nanosec=0)), 0.0)
    with pytest.raises(CommandRejected, match=r"header\.stamp"):
        core.on_command(command(header__stamp=SimpleNamespace(sec=199, nanosec=0)), 0.01)
    assert core.command.stamp == 200.0
    # an unstamped command is accepted and keeps the ordering reference
    core.on_command(command(header__stamp=SimpleNamespace(sec=0, nanosec=0)), 0.02)
    assert core.command.stamp == 200.0


def test_stop_latch(core):
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(), 0.0)
    core.stop()
    out = core.tick(0.01)
    assert out.state == STATE_STOPPED and out.holding
    core.on_command(command(header__stamp=SimpleNamespace(sec=101, nanosec=0)), 0.02)
    assert core.tick(0.03).state == STATE_STOPPED  # commands do not release it
    core.resume()
    assert core.tick(0.04).state == STATE_HOLD_NO_COMMAND  # old command dropped
    core.on_command(command(header__stamp=SimpleNamespace(sec=102, nanosec=0)), 0.05)
    assert core.tick(0.06).state == STATE_TRACKING


def test_hold_command_gives_zero_velocity(core):
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(scapula_active=False, handle_position_active=False,
                            handle_rotation_active=False, sew_active=False), 0.0)
    out = core.tick(0.01)
    assert out.state == STATE_TRACKING and out.holding and "hold" in out.message


def test_unsafe_solver_output_never_leaves_the_core(core, monkeypatch):
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(), 0.0)
    for bad in (np.full(8, np.nan), np.full(8, 5.0)):
        res = TpikResult.refusal("x")
        res.ok, res.joint_velocities = True, bad
        monkeypatch.setattr(core.settings.solver, "step", lambda q, t, r=res: r)
        out = core.tick(0.01)
        assert out.state == STATE_ERROR and out.holding

    def boom(q, t):
        raise RuntimeError("kaboom")

    monkeypatch.setattr(core.settings.solver, "step", boom)
    out = core.tick(0.01)
    assert out.state == STATE_ERROR and out.holding and "kaboom" in out.message


def test_status_fields(core):
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    f = status_fields(core.tick(0.0), core)
    assert f["state"] == STATE_HOLD_NO_COMMAND
    assert f["task_names"] == ["scapula", "handle_position", "handle_rotation", "sew"]
    assert all(math.isnan(m) for m in f["manipulability"])
    core.on_command(command(), 0.0)
    f = status_fields(core.tick(0.01), core)
    assert f["state"] == STATE_TRACKING
    assert all(m > 0.0 for m in f["manipulability"])
    assert f["manipulability_bound"] == [0.02] * 4
    assert f["task_active"] == [True] * 4
    assert len(f["task_error"]) == 4 and f["solve_time"] > 0.0
    assert 0.0 < f["velocity_scale"] <= 1.0
    for key in ("manipulability", "manipulability_bound", "transition_bound", "reconstructing",
                "task_active", "task_error"):
        assert len(f[key]) == len(f["task_names"])


def test_status_follows_priority_order():
    s = build_tpik_settings(paper_values(priority=["scapula", "handle_rotation", "position"],
                                         **{"manipulability_bound.rotation": 0.4}))
    c = TpikCore(s)
    c.on_joint_state(JOINT_NAMES, Q0, 0.0)
    c.on_command(command(), 0.0)
    f = status_fields(c.tick(0.0), c)
    assert f["task_names"] == ["scapula", "handle_rotation", "handle_position"]
    assert f["manipulability_bound"] == [0.02, 0.4, 0.02]


def test_log_throttle():
    t = LogThrottle(1.0)
    assert t.check("a", 0.0) == 0
    assert t.check("a", 0.5) is None
    assert t.check("a", 0.9) is None
    assert t.check("b", 0.9) == 0  # keys are independent
    assert t.check("a", 1.0) == 2  # two suppressed since the last one
    with pytest.raises(ValueError):
        LogThrottle(-1.0)


# ---------------------------------------------------------------------------- parameters
def test_spec_defaults_come_from_the_library():
    specs = {s.name: s for s in tpik_param_specs()}
    lengths, cfg = LinkLengths(), TpikConfig()
    for n in LENGTH_RANGES:
        assert specs[f"link_lengths.{n}"].default == getattr(lengths, n)
    for i, j in enumerate(JOINT_NAMES):
        assert specs[f"joints.{j}.lower"].default == LIM.lower[i]
        assert specs[f"joints.{j}.upper"].default == LIM.upper[i]
        assert specs[f"joints.{j}.max_velocity"].default == LIM.max_velocity[i]
    assert specs["gain"].default == cfg.gain
    assert specs["rate_hz"].default == pytest.approx(1.0 / cfg.dt)
    assert specs["priority"].default == list(cfg.priority)
    for s in specs.values():
        assert s.description
        if s.type_name in ("double", "integer"):
            assert s.low is not None and s.high is not None, s.name
            assert s.low <= s.default <= s.high, s.name


def test_default_settings_need_allow_out_of_range():
    with pytest.raises(ParameterError, match="link_lengths"):
        build_tpik_settings({})
    s = build_tpik_settings(paper_values())
    assert len(s.warnings) == 2  # Lu and Lf outside their ranges
    mid = LinkLengths.mid_range()
    s = build_tpik_settings({f"link_lengths.{n}": getattr(mid, n) for n in LENGTH_RANGES})
    assert s.warnings == ()


def test_settings_are_consistent(settings):
    assert settings.config.dt == pytest.approx(1.0 / settings.rate_hz)
    assert settings.model.limits is settings.limits
    assert settings.solver.config is settings.config and settings.solver.model is settings.model
    assert settings.config.joint_limits and settings.config.velocity_limits


@pytest.mark.parametrize(
    "change, match",
    [
        ({"priority": ["scapula", "scapula"]}, "priority"),
        ({"priority": ["elbow"]}, "priority"),
        ({"manipulability_source": "both"}, "manipulability_source"),
        ({"sew_fade_low": 0.5, "sew_fade_high": 0.4}, "sew_fade"),
        ({"joints.elbow_flexion.lower": 2.5}, "elbow_flexion"),
        ({"joint_limit_margin": 0.5, "joints.wrist_deviation.lower": -0.4}, "margin"),
        ({"sew_reference": [0.0, 0.0, 0.0]}, "sew_reference"),
        ({"sew_reference": [0.0, 1.0]}, "sew_reference"),
        ({"allow_out_of_range": False}, "link_lengths"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"gain": -1.0}, "gain"),
        ({"manipulability_bound.position": -0.1}, "manipulability_bound.position"),
        ({"manipulability_bound.position": math.nan}, "manipulability_bound.position"),
        ({"joints.wrist_flexion.max_velocity": 10.0}, "max_velocity"),
        ({"gain": "fast"}, "gain"),
        ({"reconstruction": 1}, "reconstruction"),
        ({"no_such_parameter": 1.0}, "no_such_parameter"),
        ({"servo_time_constant": -0.01}, "servo_time_constant"),
        ({"servo_time_constant": math.nan}, "servo_time_constant"),
        ({"servo_max_acceleration": -5.0}, "servo_max_acceleration"),
        ({"servo_max_acceleration": math.inf}, "servo_max_acceleration"),
    ],
)
def test_bad_parameter_sets_are_rejected_whole(settings, change, match):
    before = dict(settings.values)
    with pytest.raises(ParameterError, match=match):
        build_tpik_settings(merge_parameters(tpik_param_specs(), settings.values, change))
    assert settings.values == before  # nothing half-applied


def test_servo_lag_parameters_reach_the_solver(settings):
    assert settings.config.servo_time_constant == 0.0  # default: the ideal servo_sim
    assert settings.config.servo_max_acceleration is None
    new = build_tpik_settings(merge_parameters(
        tpik_param_specs(), settings.values,
        {"servo_time_constant": 0.02, "servo_max_acceleration": 50.0}))
    assert new.solver.config is new.config
    assert new.config.servo_time_constant == 0.02
    assert new.config.servo_max_acceleration == 50.0


def test_a_hold_tells_the_solver_that_zero_went_to_the_servo(settings):
    """The solver's model of a lagging servo decays while the node holds (it sent zero)."""
    lagging = build_tpik_settings(merge_parameters(
        tpik_param_specs(), settings.values, {"servo_time_constant": 0.02}))
    core = TpikCore(lagging)
    core.on_joint_state(JOINT_NAMES, Q0, 0.0)
    core.on_command(command(), 0.0)
    out = core.tick(0.001)
    assert out.state == STATE_TRACKING and np.any(out.velocities)
    moving = np.abs(lagging.solver.predicted_servo_velocity).max()
    assert moving > 0.0
    core.stop()
    for k in range(20):
        assert core.tick(0.002 + 0.001 * k).holding
    assert np.abs(lagging.solver.predicted_servo_velocity).max() < 1e-3 * moving


def test_good_change_builds_new_settings(settings):
    merged = merge_parameters(tpik_param_specs(), settings.values,
                              {"manipulability_bound.rotation": 0.4, "rate_hz": 200.0})
    new = build_tpik_settings(merged)
    assert new.config.manipulability_bounds[2] == 0.4 and new.config.dt == 0.005
    assert settings.config.manipulability_bounds[2] == 0.02  # the old set is untouched
    core = TpikCore(settings)
    core.apply(new)
    assert core.settings is new


def test_priority_aliases():
    s = build_tpik_settings(paper_values(priority=["handle_position", "rotation", "sew"]))
    assert s.config.priority == ("position", "rotation", "sew")


def test_param_spec_coercion():
    assert ParamSpec("a", 1.0, "d", 0.0, 2.0).check(1) == 1.0
    assert ParamSpec("a", 1, "d", 0, 5).check(3.0) == 3
    with pytest.raises(ParameterError):
        ParamSpec("a", 1, "d", 0, 5).check(3.5)
    assert ParamSpec("a", [1.0], "d").check((1, 2)) == [1.0, 2.0]
    assert ParamSpec("a", ["x"], "d").check(("y",)) == ["y"]
    assert ParamSpec("a", None, "d", type_name="double").check(None) is None
    with pytest.raises(ParameterError):
        ParamSpec("a", 1.0, "d").check(None)
    with pytest.raises(TypeError):
        ParamSpec("a", [], "d")


# ---------------------------------------------------------------------------- config files
def _yaml_params(name: str) -> dict:
    data = yaml.safe_load((CONFIG / name).read_text())
    assert list(data) == ["/**"], f"{name}: one block for the node (key /**)"
    params = data["/**"]["ros__parameters"]
    flat = {}

    def walk(prefix, value):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else k, v)
        else:
            flat[prefix] = value

    walk("", params)
    return flat


def test_tpik_yaml_is_valid_and_restates_nothing():
    params = _yaml_params("tpik.yaml")
    names = {s.name for s in tpik_param_specs()}
    assert set(params) <= names
    restated = [k for k in params if k.startswith(("link_lengths.", "joints.",
                                                   "manipulability_bound.", "transition_bound."))]
    assert restated == [], "geometry, limits and bounds come from dh.py / limits.py / tpik.py"
    s = build_tpik_settings(params)
    assert s.rate_hz == 100.0
    for value in params.values():
        assert not isinstance(value, int) or isinstance(value, bool), "floats need a '.0'"


def test_servo_and_generator_yaml_restate_no_geometry():
    for name in ("servo_sim.yaml", "trajectory_generator.yaml"):
        params = _yaml_params(name)
        assert not any(k.startswith(("link_lengths.", "joints.")) for k in params), name
        for key, value in params.items():
            assert not isinstance(value, int) or isinstance(value, bool), f"{name}: {key}"


# ---------------------------------------------------------------------------- generator logic
goal_logic = pytest.importorskip("mgaxos_trajectory.goal_logic")


def test_plan_goal_reaches_the_goal_within_speed_limits():
    model = paper_model()
    fk = model.forward(Q0)
    goal = TaskTargets(
        scapula=math.radians(-25.0),
        handle_position=fk.handle_position + np.array([0.05, -0.1, 0.08]),
        handle_rotation=so3.exp([0.0, 0.0, 0.3]) @ fk.handle_rotation,
        sew_angle=model.sew_angle(Q0) + 0.2,
    )
    traj, T = goal_logic.plan_goal(model, Q0, goal, max_linear_speed=0.05,
                                   max_angular_speed=0.5, min_duration=1.0)
    assert T >= 1.0
    ts = np.linspace(0.0, T, 401)
    speeds = [np.linalg.norm(traj.sample(t).handle_linear_velocity) for t in ts]
    assert max(speeds) <= 0.05 * (1 + 1e-6)
    assert max(np.linalg.norm(traj.sample(t).handle_angular_velocity) for t in ts) <= 0.5 + 1e-6
    start, end = traj.sample(0.0), traj.sample(T + 1.0)
    np.testing.assert_allclose(start.handle_position, fk.handle_position, atol=1e-12)
    np.testing.assert_allclose(end.handle_position, goal.handle_position, atol=1e-12)
    np.testing.assert_allclose(end.handle_rotation, goal.handle_rotation, atol=1e-9)
    assert end.scapula == pytest.approx(goal.scapula)
    assert end.sew_angle == pytest.approx(goal.sew_angle)
    assert start.scapula == pytest.approx(Q0[0])


def test_plan_goal_partial_goal_and_bad_goal():
    model = paper_model()
    p = model.forward(Q0).handle_position
    traj, T = goal_logic.plan_goal(model, Q0, TaskTargets(handle_position=p))
    assert T == 1.0
    t = traj.sample(0.5)
    assert t.scapula is None and t.handle_rotation is None and t.sew_angle is None
    with pytest.raises(ValueError):
        goal_logic.plan_goal(model, Q0, TaskTargets(handle_position=[np.nan, 0, 0]))


def test_generator_state_machine():
    from mgaxos_trajectory import primitives as prim

    traj = prim.Trajectory(scapula=prim.ScalarRamp(-0.5, -0.4, duration=1.0))
    start = TaskTargets(scapula=-0.5)
    reached = {"ok": False}
    g = goal_logic.GeneratorLogic(lambda q, t: reached["ok"], approach_timeout=5.0)
    assert g.start()[0] is False  # nothing loaded
    g.load(traj, 1.0, start)
    assert g.step(0.01, Q0).kind == "none"  # idle publishes nothing
    assert g.start()[0] and g.state == "approach"
    out = g.step(0.01, Q0)
    assert out.kind == "targets" and out.targets.scapula == -0.5 and g.state == "approach"
    reached["ok"] = True
    out = g.step(0.01, Q0)
    assert g.state == "running" and out.time == 0.0
    g.step(0.5, Q0)
    g.stop()
    out = g.step(0.5, Q0)
    assert out.kind == "hold" and out.time == pytest.approx(0.5)
    g.start()
    assert g.state == "running"
    out = g.step(0.6, Q0)
    assert g.state == "done" and out.targets.scapula == pytest.approx(-0.4)
    assert out.targets.scapula_rate == 0.0
    assert g.start()[0] is False
    g.reset()
    assert g.state == "idle" and g.time == 0.0
    # approach timeout
    reached["ok"] = False
    g.start()
    g.step(4.0, Q0)
    g.step(1.5, Q0)
    assert g.state == "running" and g.approach_timed_out


def test_targets_to_command_round_trip():
    model = paper_model()
    fk = model.forward(Q0)
    t = TaskTargets(scapula=-0.5, handle_position=fk.handle_position,
                    handle_rotation=fk.handle_rotation, sew_angle=0.3, scapula_rate=0.01,
                    handle_linear_velocity=np.array([0.0, -0.01, 0.0]),
                    handle_angular_velocity=np.array([0.0, 0.0, 0.1]), sew_rate=-0.02)
    msg = command(scapula_active=False, handle_position_active=False,
                  handle_rotation_active=False, sew_active=False)
    goal_logic.targets_to_command(t, msg)
    back = command_to_targets(msg, LIM).targets
    assert back.scapula == -0.5 and back.sew_angle == pytest.approx(0.3)
    np.testing.assert_allclose(back.handle_position, t.handle_position)
    np.testing.assert_allclose(back.handle_rotation, t.handle_rotation, atol=1e-12)
    np.testing.assert_allclose(back.handle_linear_velocity, t.handle_linear_velocity)
    assert back.sew_rate == -0.02
    goal_logic.targets_to_command(None, msg)
    assert command_to_targets(msg, LIM).is_hold


@pytest.mark.parametrize("name", ["A", "B"])
def test_scenario_parameters_are_valid_node_parameters(name):
    from mgaxos_trajectory.scenario import load_scenario

    sc = load_scenario(name, CONFIG)
    params = goal_logic.scenario_tpik_parameters(sc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_tpik_settings(params)
    assert s.config.manipulability_bounds == sc.solver.manipulability_bounds
    assert s.config.transition_bounds == sc.solver.transition_bounds
    assert s.config.priority == sc.solver.priority
    assert s.config.dt == pytest.approx(sc.solver.dt)
    servo = goal_logic.scenario_servo_parameters(sc, Q0)
    assert servo["initial_position_deg"] == pytest.approx(list(COMFORT_DEG))


def test_launch_helpers(tmp_path):
    env = goal_logic.loopback_dds_environment(CONFIG)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_cyclonedds_cpp"
    assert env["CYCLONEDDS_URI"].endswith("cyclonedds-localhost.xml")
    with pytest.raises(FileNotFoundError):
        goal_logic.loopback_dds_environment(tmp_path)
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    a: 1.0\n    link_lengths: {hand: 0.06}\n"
                 "tpik:\n  ros__parameters:\n    b: true\n")
    assert goal_logic.read_parameter_file(f, "tpik") == {"a": 1.0, "link_lengths.hand": 0.06,
                                                         "b": True}


def test_callback_load_counts_and_shares():
    from mgaxos_kinematics.node_params import CallbackLoad

    t = [100.0]
    load = CallbackLoad(lambda: t[0])
    load.add("task_command", 10, 0.002)
    load.add("task_command", 30, 0.006)
    load.add("control_cycle", 1, 0.001)
    t[0] = 101.0
    assert load.totals() == {"task_command": (40, 0.008), "control_cycle": (1, 0.001)}
    line = load.summary()
    assert "over 1.0 s" in line
    assert "task_command 40 x, 200 us each, 0.8 %" in line
    assert "control_cycle 1 x, 1000 us each, 0.1 %" in line
    assert CallbackLoad(lambda: 0.0).summary().endswith("none")


# ---------------------------------------------------------------------------- control link
def test_control_link_reports_loss_once_and_the_return():
    link = goal_logic.ControlLink(0.5)
    assert link.check(100.0) is None  # nothing seen yet: nothing to report
    assert "up" in link.status(0.0)
    for k in range(1, 50):  # statuses at 100 Hz
        assert link.status(0.01 * k) is None and link.check(0.01 * k) is None
    assert link.check(0.49 + 0.5) is None  # exactly the timeout: not yet
    lost = link.check(1.0)
    assert lost.startswith("control computer lost: no TPIK status for 0.51 s (timeout 0.5 s)")
    assert link.check(5.0) is None and link.state == "lost" and link.losses == 1  # once
    back = link.status(6.0)
    assert back.startswith("control computer back: TPIK status again after 5.51 s")
    assert link.state == "up" and link.check(6.2) is None
    with pytest.raises(ValueError):
        goal_logic.ControlLink(0.0)


# ============================================================================ the cycle's schedule
def test_next_deadline_keeps_the_grid_and_skips_missed_deadlines():
    # on time (or early): one period on
    assert next_deadline(10.0, 10.0002, 0.001) == pytest.approx(10.001)
    # late by less than a period: still the next grid point, so the rate holds
    assert next_deadline(10.0, 10.0009, 0.001) == pytest.approx(10.001)
    # ran 2.5 periods late: the deadlines missed are skipped, the grid kept
    nxt = next_deadline(10.0, 10.0035, 0.001)
    assert nxt == pytest.approx(10.004) and nxt > 10.0035
    # exactly on a later grid point: the one after it, never a deadline already past
    for k in range(2, 200):
        now = 10.0 + k * 0.001
        assert now < next_deadline(10.0, now, 0.001) <= now + 0.001 + 1e-12
    for bad in (0.0, -0.001, math.inf, math.nan):
        with pytest.raises(ValueError):
            next_deadline(10.0, 10.0, bad)
