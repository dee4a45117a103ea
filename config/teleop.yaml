# Parameters of the teleoperation node (node `teleop`, package mgaxos_trajectory): deployment
# choices only. Every default lives in the code (mgaxos_trajectory/teleop/settings.py:
# TeleopConfig, JoyMapping; link lengths from mgaxos_kinematics/dh.py); set a parameter here
# only to deviate from it. The gamepad mapping is a separate file (config/joy_xbox.yaml).
# List every parameter with its description and range:  ros2 param describe /teleop <name>.
# Units: SI (m, rad, s); floats need a decimal point. docs/teleop.md explains them.
/**:
  ros__parameters:
    rate_hz: 100.0              # task command rate [Hz], the TPIK node's rate
    input_timeout: 0.3          # [s] no input this long: targets frozen at the measured pose
    max_linear_speed: 0.1       # [m/s] handle speed limit (each input and their sum)
    max_angular_speed: 0.5      # [rad/s] handle angular speed limit
    anti_windup: true           # never false on a person (false only for comparison runs)
    scapula_mode: rhythm        # the scapulohumeral rhythm drives the scapula target
    # The TPIK node's lengths (config/tpik.yaml): the paper's simulation set, outside the
    # adjustment ranges, so it must be allowed here as well. For a person, set
    # link_lengths.{scapula,upper_arm,forearm,hand} to the measured values, as for tpik.
    allow_out_of_range: true
