# Wearer scenario: a reach into the workspace boundary (issue 23, Done when: boundary).
#
# The wearer straightens the arm forward at shoulder height until the elbow is flexed only
# 8 deg (the simulated wearer's boundary_reach case), past the exoskeleton's manipulability
# bound (m2 = 0.02 m^3 at about 12.5 deg) but within the person's own reach, and keeps pushing
# there for 3 s. The exoskeleton must stop on its bound (no step below 0.98 of it) while the
# person pushes on: the cuffs stretch. The baseline guards no bound.
# Units: m, s; angles in degrees; frame 0: z0 up, -y0 forward, the arm at x < 0.
name: wearer_boundary_reach
description: >-
  Boundary reach: 2.5 s reach forward until the elbow is flexed 8 deg (past the arm's m2
  bound, within the wearer's reach), pushing there for 3 s; 3 kN/m cuffs; ideal servo.
duration: 5.5
lengths: {scapula: 0.20, upper_arm: 0.30, forearm: 0.35, hand: 0.05, allow_out_of_range: true}
solver:
  dt: 0.01
  gain: 10.0
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.02, 0.02, 0.02, 0.02]
  transition_bounds: [0.02, 0.02, 0.02, 0.02]
  servo_time_constant: 0.0
servo: {rate_hz: 1000.0, time_constant: 0.0, seed: 0, command_timeout: 0.1}
reference_poses:
  ready: [-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]
start:
  scapula: {reference: ready}
  handle_position: {reference: ready}
  handle_rotation: {reference: ready}
  sew_angle: {reference: ready}
wearer:
  intention: {case: boundary_reach, elbow_deg: 8.0, duration: 2.5, hold: 3.0}
admittance:
  scapula_mode: admittance
fixtures: []
baseline: true
