"""The wrench inputs' node parameters and the settings built from a whole set, without rclpy.

* :func:`wrench_param_specs`: every parameter of the chain (``tare.*``, ``gravity.<sensor>.*``,
  ``lowpass.cutoff_hz``, ``deadband.*``, ``saturation.*``) and of its safety decisions
  (``protective_stop.<sensor>.*``, ``sensors.*``) as a
  :class:`~mgaxos_kinematics.node_params.ParamSpec`, the defaults taken from the settings'
  dataclasses (:mod:`.wrench_chain_config`; never restated here).
* :func:`build_wrench_settings` validates a WHOLE parameter set and builds its
  :class:`WrenchSettings` or raises :class:`~mgaxos_kinematics.node_params.ParameterError`
  naming the parameter, so that a node applies a change all-or-nothing
  (``WrenchChain.reconfigure`` and ``WrenchInputs.reconfigure`` with the new settings).

Units: SI (N, N m, kg, m, s, Hz, rad/s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .dh import MAX_SENSOR_FORCE, MAX_SENSOR_TORQUE, SENSOR_NAMES
from .node_params import ParamSpec, merge_parameters
from .wrench_chain_config import (
    MAX_CUFF_MASS,
    MAX_TARE_SAMPLES,
    ChainConfig,
    CuffMass,
    DeadbandConfig,
    GravityConfig,
    LowPassConfig,
    MessageLimits,
    ProtectiveStopConfig,
    SafetyConfig,
    SaturationConfig,
    TareConfig,
)

__all__ = ["WrenchSettings", "build_wrench_settings", "wrench_param_specs"]

_FORCE, _TORQUE = (0.0, MAX_SENSOR_FORCE), (0.0, MAX_SENSOR_TORQUE)


def wrench_param_specs() -> list[ParamSpec]:
    """The wrench inputs' parameters; the descriptions give units and meaning."""
    tare, low, dead, sat = TareConfig(), LowPassConfig(), DeadbandConfig(), SaturationConfig()
    stop, msg, safety = ProtectiveStopConfig(), MessageLimits(), SafetyConfig()
    specs = [
        ParamSpec("tare.samples", tare.samples, "samples a tare (~/tare) averages", 1,
                  MAX_TARE_SAMPLES),
        ParamSpec("tare.max_joint_speed", tare.max_joint_speed,
                  "a tare refuses when a joint moves faster than this [rad/s]", 0.0, 1.0),
        ParamSpec("tare.max_spread_force", tare.max_spread_force,
                  "a tare refuses when a sample's force is further than this from the mean "
                  "(the wearer pushes) [N]; above the sensor's noise peak", *_FORCE),
        ParamSpec("tare.max_spread_torque", tare.max_spread_torque,
                  "the same for the torque [N m]", *_TORQUE),
        ParamSpec("tare.max_bias_force", tare.max_bias_force,
                  "a tare refuses a mean force above this (a steady push, not an offset) [N]",
                  *_FORCE),
        ParamSpec("tare.max_bias_torque", tare.max_bias_torque,
                  "the same for the torque [N m]", *_TORQUE),
        ParamSpec("lowpass.cutoff_hz", low.cutoff_hz,
                  "first-order low-pass cutoff [Hz] (0: none), below rate_hz / 2", 0.0, 500.0),
        ParamSpec("deadband.force", dead.force,
                  "force magnitudes up to this give 0, above it they shrink by it [N]", 0.0,
                  50.0),
        ParamSpec("deadband.torque", dead.torque, "the same for the torque [N m]", 0.0, 5.0),
        ParamSpec("saturation.force", sat.force,
                  "largest processed force magnitude, above the deadband [N]", *_FORCE),
        ParamSpec("saturation.torque", sat.torque,
                  "largest processed torque magnitude, above the deadband [N m]", *_TORQUE),
        ParamSpec("sensors.timeout", safety.timeout,
                  "hold (zero velocity) when a sensor's last accepted wrench is older [s]",
                  0.001, 1.0),
        ParamSpec("sensors.max_force", msg.max_force,
                  "a wrench message with a larger force is absurd: refused, and it latches "
                  "the protective stop [N]", *_FORCE),
        ParamSpec("sensors.max_torque", msg.max_torque,
                  "the same for the torque [N m]", *_TORQUE),
        ParamSpec("sensors.max_stamp_lead", msg.max_stamp_lead,
                  "refuse a wrench stamped further ahead of this node's clock [s]", 0.0, 10.0),
        ParamSpec("sensors.max_stamp_age", msg.max_stamp_age,
                  "refuse a wrench whose stamp is older than this on arrival [s] (0: not "
                  "checked)", 0.0, 10.0),
    ]
    cuff = CuffMass()
    for name in SENSOR_NAMES:
        specs += [
            ParamSpec(f"gravity.{name}.mass", cuff.mass,
                      f"mass of the {name} cuff beyond its sensor [kg] (0: not compensated)",
                      0.0, MAX_CUFF_MASS),
            ParamSpec(f"gravity.{name}.com", list(cuff.com),
                      f"centre of mass of the {name} cuff, its sensor's frame [m] (x, y, z)"),
            ParamSpec(f"protective_stop.{name}.force", stop.force[name],
                      f"protective stop when the {name} force (bias and cuff weight removed) "
                      "exceeds this [N]; ~/resume releases it", *_FORCE),
            ParamSpec(f"protective_stop.{name}.torque", stop.torque[name],
                      f"the same for the {name} torque [N m]", *_TORQUE),
        ]
    return specs


@dataclass(frozen=True)
class WrenchSettings:
    """A validated parameter set: its ``values`` (name -> value), the ``chain`` settings and
    the ``safety`` settings."""

    values: dict[str, Any]
    chain: ChainConfig
    safety: SafetyConfig


def build_wrench_settings(values: Mapping[str, Any], sample_period: float) -> WrenchSettings:
    """Validate a whole parameter set and build its settings (nothing is applied here).

    Args:
        values: parameter name -> value (missing names take their default).
        sample_period: the control period [s] the chain runs at (1 / rate_hz of the node),
            for the low-pass cutoff's Nyquist check.

    Raises:
        ParameterError: naming the parameter at fault (a WrenchConfigError for the checks of
            the settings themselves).
    """
    v = merge_parameters(wrench_param_specs(), {}, values)

    def group(prefix: str) -> dict[str, Any]:
        return {k[len(prefix):]: x for k, x in v.items() if k.startswith(prefix)}

    cuffs = {n: CuffMass(v[f"gravity.{n}.mass"], tuple(v[f"gravity.{n}.com"]))
             for n in SENSOR_NAMES}
    chain = ChainConfig(
        tare=TareConfig(**group("tare.")),
        gravity=GravityConfig(cuffs),
        lowpass=LowPassConfig(v["lowpass.cutoff_hz"], sample_period),
        deadband=DeadbandConfig(**group("deadband.")),
        saturation=SaturationConfig(**group("saturation.")),
    )
    sensors = group("sensors.")
    timeout = sensors.pop("timeout")
    safety = SafetyConfig(
        messages=MessageLimits(**sensors),
        timeout=timeout,
        protective_stop=ProtectiveStopConfig(
            force={n: v[f"protective_stop.{n}.force"] for n in SENSOR_NAMES},
            torque={n: v[f"protective_stop.{n}.torque"] for n in SENSOR_NAMES}),
    )
    return WrenchSettings(v, chain, safety)
