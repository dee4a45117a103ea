# Wearer scenario: an overhead reach (issue 23, section 4).
#
# The wearer lifts the hand above the head (the simulated wearer's overhead_reach case: 55 cm
# above, 15 cm in front of and 5 cm medial of the shoulder), turning the hand to a posture
# that reaches it, holds 1 s and comes back down. Reaches of 4.5 s keep the person's joint
# speeds (about 0.85 rad/s at most) below the exoskeleton's 1 rad/s limit. The servo lags
# (10 ms first order), and the solver is told so (solver.servo_time_constant). Fitting error:
# the upper-arm strap 5 mm short, the forearm strap 4 mm long.
# Units: m, s; angles in degrees; frame 0: z0 up, -y0 forward, the arm at x < 0.
name: wearer_overhead_reach
description: >-
  Overhead reach: 4.5 s reach above the head, 1 s hold, back down; 3 kN/m cuffs, -5 mm /
  +4 mm strap fitting error, 10 ms servo lag.
duration: 10.0
lengths: {scapula: 0.20, upper_arm: 0.30, forearm: 0.35, hand: 0.05, allow_out_of_range: true}
solver:
  dt: 0.01
  gain: 10.0
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.02, 0.02, 0.02, 0.02]
  transition_bounds: [0.02, 0.02, 0.02, 0.02]
  servo_time_constant: 0.01  # the servo's lag below, as the solver is told it
servo: {rate_hz: 1000.0, time_constant: 0.01, seed: 0, command_timeout: 0.1}
reference_poses:
  ready: [-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]
start:
  scapula: {reference: ready}
  handle_position: {reference: ready}
  handle_rotation: {reference: ready}
  sew_angle: {reference: ready}
wearer:
  intention: {case: overhead_reach, duration: 4.5, hold: 1.0}
  length_error: {upper_arm: -0.005, forearm: 0.004}
admittance:
  scapula_mode: admittance
fixtures: []
baseline: true
