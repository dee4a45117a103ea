"""The operator console's parameters (no rclpy): validated settings and the page's URL.

Units: SI (m, rad, s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .access import new_token, token_required
from .logic import ConsoleConfig

__all__ = [
    "DEFAULT_BIND",
    "DEFAULT_PORT",
    "ConsoleSettings",
    "build_console_settings",
    "console_param_specs",
    "console_url",
]

DEFAULT_PORT = 8080
DEFAULT_BIND = "127.0.0.1"


@dataclass(frozen=True)
class ConsoleSettings:
    """A validated console parameter set."""

    values: dict[str, Any]
    config: ConsoleConfig
    model: Any  # ExoskeletonModel of the TPIK node's lengths (forward kinematics of the view)
    bind: str
    port: int
    token: str | None  # None: control actions need no token (loopback, none given)
    warnings: tuple[str, ...] = ()


def console_param_specs() -> list:
    """Parameters of the console node (defaults from ConsoleConfig and dh.LinkLengths)."""
    from mgaxos_kinematics.dh import LENGTH_RANGES, LinkLengths
    from mgaxos_kinematics.node_params import ParamSpec

    c = ConsoleConfig()
    lengths = LinkLengths()
    specs = [
        ParamSpec("bind", DEFAULT_BIND,
                  "address the web server listens on (127.0.0.1: this computer only; any "
                  "other address makes every control action need the token)", read_only=True),
        ParamSpec("port", DEFAULT_PORT, "TCP port of the web server (0: any free port)",
                  0, 65535, read_only=True),
        ParamSpec("token", "",
                  "token for control actions ('' = a random one when bound to a network, none "
                  "on loopback); printed at start-up", read_only=True),
        ParamSpec("url_file", "", "write the page's URL to this file once serving ('' = no)",
                  read_only=True),
        ParamSpec("web_dir", "", "the page's files ('' = installed share/.../web)",
                  read_only=True),
        ParamSpec("three_dir", "",
                  "three.js npm package directory ('' = web/node_modules/three)", read_only=True),
        ParamSpec("state_rate_hz", 30.0, "rate of the state sent to the pages [Hz]", 1.0, 100.0,
                  read_only=True),
        ParamSpec("jog_linear_speed", c.jog_linear_speed, "handle speed of a full jog [m/s]",
                  1e-3, 0.5),
        ParamSpec("jog_angular_speed", c.jog_angular_speed,
                  "handle angular speed of a full jog [rad/s]", 1e-3, 2.0),
        ParamSpec("jog_sew_rate", c.jog_sew_rate, "SEW angle rate of a full jog [rad/s]",
                  1e-3, 2.0),
        ParamSpec("jog_scapula_rate", c.jog_scapula_rate,
                  "scapula rate of a full jog [rad/s]", 1e-3, 1.0),
        ParamSpec("jog_timeout", c.jog_timeout,
                  "a jogging page silent this long: zero rates sent for it [s]", 0.05, 1.0),
        ParamSpec("teleop_input_timeout", c.teleop_input_timeout,
                  "the teleop node's input_timeout [s] (config/teleop.yaml)", 0.01, 5.0),
        ParamSpec("allow_out_of_range", False,
                  "model: accept link lengths outside their adjustment ranges"),
    ]
    for name in LENGTH_RANGES:
        specs.append(ParamSpec(f"link_lengths.{name}", float(getattr(lengths, name)),
                               f"model: passive {name} length [m] (the TPIK node's)", 0.01, 1.0,
                               read_only=True))
    return specs


def build_console_settings(values: Mapping[str, Any]) -> ConsoleSettings:
    """Validate a whole console parameter set (missing names take their defaults).

    A network bind without a token gets a fresh random one (:func:`new_token`).

    Raises:
        ParameterError: naming the parameter at fault.
    """
    from mgaxos_kinematics.node_params import ParameterError, merge_parameters

    # the teleop node's reading of the same link_lengths.* parameters (one source)
    from ..teleop.settings import model_from_parameters

    v = merge_parameters(console_param_specs(), {}, values)
    bind = v["bind"].strip()
    if not bind:
        raise ParameterError("bind: must not be empty (127.0.0.1 for this computer only)")
    token = v["token"].strip() or None
    if token is not None and len(token) < 8:
        raise ParameterError("token: at least 8 characters")
    if token is None and token_required(bind, None):
        token = new_token()
    try:
        config = ConsoleConfig(
            jog_linear_speed=v["jog_linear_speed"], jog_angular_speed=v["jog_angular_speed"],
            jog_sew_rate=v["jog_sew_rate"], jog_scapula_rate=v["jog_scapula_rate"],
            jog_timeout=v["jog_timeout"], teleop_input_timeout=v["teleop_input_timeout"])
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    model, warned = model_from_parameters(v)
    return ConsoleSettings(v, config, model, bind, int(v["port"]), token, warned)


def console_url(bind: str, port: int, token: str | None = None) -> str:
    """The URL to open (the token, if any, in the fragment: it never reaches a server log)."""
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    if ":" in host and not host.startswith("["):
        host = f"[{host}]"
    return f"http://{host}:{port}/" + (f"#token={token}" if token else "")
