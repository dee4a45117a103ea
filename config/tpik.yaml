# Parameters of the TPIK node (node `tpik`, package mgaxos_kinematics): deployment choices only.
#
# Everything else has its default in the code, the one source of truth: link lengths, the D-H
# geometry and the joint names in mgaxos_kinematics/dh.py, joint position and velocity limits in
# limits.py, solver settings (gain 10, priority, manipulability and transition bounds 0.02) in
# tpik.py (TpikConfig). Do not restate them here; set a parameter here only to deviate from it.
# List all parameters with their descriptions and ranges:  ros2 param describe /tpik <name>
# or  ros2 param list /tpik.  Units: SI (m, rad, s); floats need a decimal point.
/**:
  ros__parameters:
    rate_hz: 100.0              # control rate [Hz] (the paper's 100 Hz loop)
    command_timeout: 0.2        # hold (zero velocity) 0.2 s after the last valid task command
    joint_state_timeout: 0.1    # hold when /joint_states is older than 0.1 s
    # The default lengths are the paper's simulation set (Section VII); its Lu = 0.30 m and
    # Lf = 0.35 m lie outside the adjustment ranges, so they must be allowed explicitly. For a
    # person, set link_lengths.{scapula,upper_arm,forearm,hand} to the measured values and
    # turn this off.
    allow_out_of_range: true
    # The servo's lag, for the reconstruction guard: servo_time_constant [s] and
    # servo_max_acceleration [rad/s^2, 0 = unlimited] from the servo's datasheet. The defaults
    # (0, 0) are those of servo_sim's ideal servo; set both for a real arm.
