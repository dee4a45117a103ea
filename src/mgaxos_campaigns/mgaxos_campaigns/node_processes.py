"""The node processes the node campaign starts (installed executables, output to a log file) and
the loopback-only DDS environment they run in; no rclpy."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path


def _loopback_environment(domain_id: int) -> dict[str, str]:
    """The scripts/env.sh environment for ``domain_id``; RuntimeError without the profile."""
    from mgaxos_trajectory import goal_logic

    for d in goal_logic.default_config_dirs():
        try:
            env = goal_logic.loopback_dds_environment(d)
        except FileNotFoundError:
            continue
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
        return env
    raise RuntimeError("no cyclonedds-localhost.xml found: refusing to run DDS off loopback")


def _config_dir() -> Path:
    from mgaxos_trajectory import goal_logic

    for d in goal_logic.default_config_dirs():
        if (Path(d) / "tpik.yaml").is_file():
            return Path(d)
    raise RuntimeError("config directory with tpik.yaml not found")


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process [s] (Linux /proc), None where unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


class _Proc:
    """A node process started by the campaign (stdout and stderr to a log file)."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], log: Path) -> None:
        self.name = name
        self.log_path = log
        self._log = open(log, "w")  # closed in stop()
        self.popen = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL)
        self.started = time.monotonic()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.popen.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout``; returns the exit code."""
        if self.alive():
            self.popen.send_signal(signal.SIGTERM)
            if self.wait(timeout) is None:
                self.popen.kill()
                self.wait(timeout)
        self._log.close()
        return self.popen.returncode

