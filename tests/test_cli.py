"""Command-line entry points: one-line errors naming the problem, no tracebacks, honest help.

mgaxos-sim's own errors are in test_outputs.py.
"""

from __future__ import annotations

import configparser
import importlib
import importlib.util
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mgaxos_campaigns import library as campaign
from mgaxos_kinematics import _entry
from mgaxos_kinematics import urdf as urdf_cli

ROOT = Path(__file__).resolve().parents[1]
NODE_SCRIPTS = {  # console script -> (package, launcher module, node module)
    "tpik_node": ("mgaxos_kinematics", "mgaxos_kinematics._entry",
                  "mgaxos_kinematics.ros.tpik_node"),
    "servo_sim_node": ("mgaxos_servo_sim", "mgaxos_servo_sim._entry",
                       "mgaxos_servo_sim.ros.servo_node"),
    "trajectory_generator_node": ("mgaxos_trajectory", "mgaxos_trajectory._entry",
                                  "mgaxos_trajectory.ros.trajectory_node"),
}


# ------------------------------------------------------------------------ mgaxos-campaign
@pytest.mark.parametrize("args, option", [
    (["--jobs", "0"], "--jobs"),
    (["--trajectories", "-5"], "--trajectories"),
    (["--fuzz-cases", "-1"], "--fuzz-cases"),
    (["--long-run-seconds", "nan"], "--long-run-seconds"),
    (["--jobs", "two"], "--jobs"),
    (["--replay", "-1"], "--replay"),
    (["--wearer-trajectories", "-1"], "--wearer-trajectories"),
    (["--wearer-replay", "x"], "--wearer-replay"),
])
def test_campaign_bad_option_is_named(args, option, capsys):
    with pytest.raises(SystemExit) as exc:
        campaign.main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"mgaxos-campaign: error: argument {option}: "), err


def test_campaign_help_has_no_internal_issue_number(capsys):
    with pytest.raises(SystemExit):
        campaign.main(["--help"])
    text = capsys.readouterr().out
    assert not re.search(r"issue\s*#?\d", text, re.IGNORECASE), text
    assert "~30 s" not in text


# ------------------------------------------------------------------------ mgaxos-urdf
def test_urdf_without_arguments_uses_the_paper_lengths_with_a_warning(capsys):
    assert urdf_cli.main([]) == 0
    cap = capsys.readouterr()
    ET.fromstring(cap.out.split("\n", 1)[1])
    assert "Lu=0.3" in cap.out and "Lf=0.35" in cap.out
    warnings = cap.err.strip().splitlines()
    assert len(warnings) == 2 and all(w.startswith("mgaxos-urdf: warning: ") for w in warnings)
    assert "upper_arm" in warnings[0] and "forearm" in warnings[1]


def test_urdf_usage_names_the_console_script(capsys):
    with pytest.raises(SystemExit):
        urdf_cli.main(["--help"])
    assert capsys.readouterr().out.startswith("usage: mgaxos-urdf ")


def test_urdf_unwritable_output_is_one_line(tmp_path, capsys):
    assert urdf_cli.main(["-o", str(tmp_path / "missing" / "x.urdf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("mgaxos-urdf: error: -o ") and "Traceback" not in "".join(err)


# ------------------------------------------------------------------------ node launchers
def _console_scripts(package: str) -> dict[str, str]:
    text = (ROOT / "src" / package / "setup.py").read_text()
    return dict(re.findall(r"'([\w-]+) = ([\w.]+:\w+)'", text))


@pytest.mark.parametrize("script", list(NODE_SCRIPTS))
def test_node_scripts_go_through_a_launcher(script):
    package, launcher, _ = NODE_SCRIPTS[script]
    assert _console_scripts(package)[script] == f"{launcher}:main"


@pytest.mark.parametrize("script", list(NODE_SCRIPTS))
def test_node_launcher_without_ros_says_so_and_exits_2(script, monkeypatch, capsys):
    _, launcher, _ = NODE_SCRIPTS[script]
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "rclpy" else real(name, *a))
    module = importlib.import_module(launcher)
    assert module.main() == 2
    err = capsys.readouterr().err
    assert err == f"{script}: ROS 2 Jazzy is not sourced: source /opt/ros/jazzy/setup.bash\n"


def test_node_launcher_names_a_missing_module(monkeypatch, capsys):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object())
    assert _entry.run_ros_node("mgaxos_no_such_module.node", "x_node") == 2
    err = capsys.readouterr().err
    assert err.startswith("x_node: cannot start: No module named 'mgaxos_no_such_module'")
    assert err.count("\n") == 1


def test_node_launcher_runs_the_node_main(monkeypatch):
    import types

    node = types.ModuleType("mgaxos_fake_node")
    node.main = lambda: "ran"
    monkeypatch.setitem(sys.modules, "mgaxos_fake_node", node)
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object())
    assert _entry.run_ros_node("mgaxos_fake_node", "fake_node") == "ran"


@pytest.mark.skipif(importlib.util.find_spec("rclpy") is not None,
                    reason="rclpy importable here: ROS 2 is sourced")
@pytest.mark.parametrize("script", list(NODE_SCRIPTS))
def test_installed_node_script_in_a_venv_without_ros(script):
    """The console script itself, where the editable install has generated it."""
    exe = Path(sys.executable).with_name(script)
    if not exe.is_file():
        pytest.skip(f"{exe} not installed (pip install -e src/...)")
    entry = configparser.ConfigParser()
    dist = NODE_SCRIPTS[script][0]
    found = list(Path(sys.prefix).glob(f"lib/python*/site-packages/{dist}*.dist-info/"
                                       "entry_points.txt"))
    if found:
        entry.read(found[0])
        if entry["console_scripts"].get(script) != f"{NODE_SCRIPTS[script][1]}:main":
            pytest.skip("the installed entry point predates the launcher: reinstall")
    res = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60,
                         check=False)
    assert res.returncode == 2
    assert res.stderr == f"{script}: ROS 2 Jazzy is not sourced: source /opt/ros/jazzy/setup.bash\n"
    assert "Traceback" not in res.stderr
