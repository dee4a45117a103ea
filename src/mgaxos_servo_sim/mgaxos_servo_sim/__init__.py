"""Simulated joint velocity servo and simulated wearer of the MGA Exoskeleton (library part:
numpy only, no rclpy).

See :mod:`mgaxos_servo_sim.servo` for the servo model and :mod:`mgaxos_servo_sim.wearer` for
the person inside the exoskeleton (its intentions: :mod:`.wearer_intention`, named ones:
:mod:`.wearer_cases`). The ROS 2 node lives in its own module and is the only part of this
package that imports rclpy.
"""

from .servo import MAX_DURATION, MAX_RATE_HZ, JointState, ServoConfig, ServoSimulator

#: Public names of the simulated wearer, by module. They are imported on first use (PEP 562),
#: so that the servo node, which needs only .servo, does not pay for the solver and numba
#: kernels the wearer imports (about 0.9 s at start-up).
_WEARER_NAMES = {
    "wearer": ("CUFF_COUPLING", "DEFAULT_COUPLINGS", "HANDLE_COUPLING", "CuffCoupling",
               "SensorEffects", "SimulatedWearer", "WearerError", "human_arm_model"),
    "wearer_cases": ("INTENTIONS", "boundary_reach", "free_reaching", "hand_to_mouth",
                     "intention_from_dict", "overhead_reach", "wall_push"),
    "wearer_intention": ("Intention", "IntentionError", "MotorPlan", "Segment", "min_jerk"),
}
_WEARER = {name: module for module, names in _WEARER_NAMES.items() for name in names}


def __getattr__(name: str):
    if name in _WEARER:
        import importlib

        value = getattr(importlib.import_module(f".{_WEARER[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WEARER))


__all__ = [
    "CUFF_COUPLING",
    "DEFAULT_COUPLINGS",
    "HANDLE_COUPLING",
    "INTENTIONS",
    "MAX_DURATION",
    "MAX_RATE_HZ",
    "CuffCoupling",
    "Intention",
    "IntentionError",
    "JointState",
    "MotorPlan",
    "Segment",
    "SensorEffects",
    "ServoConfig",
    "ServoSimulator",
    "SimulatedWearer",
    "WearerError",
    "boundary_reach",
    "free_reaching",
    "hand_to_mouth",
    "human_arm_model",
    "intention_from_dict",
    "min_jerk",
    "overhead_reach",
    "wall_push",
]
