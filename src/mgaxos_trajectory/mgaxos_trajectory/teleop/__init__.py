"""Teleoperation, rclpy-free: hand controllers -> task targets (the node is ``teleop_node``).

The paper's Fig. 8 and Section VII: "Input task commands are issued by hand controllers or a
graphical interface on the Command Computer". This package turns velocity inputs into the
absolute targets of a ``TaskCommand``, which the TPIK node already tracks:

* handle velocity (``geometry_msgs/TwistStamped`` or ``Twist``): linear [m/s] and angular
  [rad/s] velocity of the handle, in the base frame ``mgaxos_base`` (frame 0) or in the handle
  frame ``mgaxos_handle`` (frame 8, axes of R_h); any other frame is refused;
* SEW angle rate and scapula rate (``std_msgs/Float64`` ``data``) [rad/s];
* a gamepad (``sensor_msgs/Joy``) through a :class:`~.settings.JoyMapping`: axis indices and
  per-axis scales, and a dead-man button that must be held for the gamepad to command
  anything.

Each input is a *channel* with the time it was last received; a channel older than
``input_timeout`` contributes nothing. At every tick (``rate_hz``) the fresh channels are
summed, clamped to the speed limits (``max_linear_speed`` ... ``max_scapula_rate``, direction
kept) and integrated into the targets handle_position p_d [m], handle_rotation R_d
(R_d <- exp(w dt) R_d, w in the base frame), sew_angle phi_d [rad] and scapula xi_d [rad]; the
rates themselves are sent as feed-forward. By default (``scapula_mode = "rhythm"``) the scapula
target is not integrated from an input but follows the scapulohumeral rhythm of
:mod:`mgaxos_trajectory.rhythm` evaluated on the measured arm, approached at most at
``max_scapula_rate``.

**No input, no motion.** Before the first input, after the last fresh channel times out, and
when a malformed input arrives (it also drops its channel at once), every target is *frozen*
at the measured pose with zero rates: the arm holds where it is, and the rhythm does not move
the scapula either. Joint states older than ``joint_state_timeout`` freeze the targets too (the
pose cannot be measured); they are re-anchored at the measured pose when joint states return.

* :mod:`.settings` — :class:`~.settings.TeleopConfig`, the gamepad mapping and the node's
  parameters, validated as a whole;
* :mod:`.inputs` — the input channels: validation, refusals, speed limits, freshness;
* :mod:`.logic` — :class:`~.logic.TeleopLogic`: the integration with anti-windup (re-anchoring
  and the lead clamp), the frozen states and the messages to the TPIK node.

Units: SI (m, rad, s); vectors and rotations in the base frame 0 (``mgaxos_base``) unless a
name says otherwise. Times passed in are from one monotonic clock [s].
"""
