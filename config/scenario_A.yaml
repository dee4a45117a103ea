# Scenario A of the paper (Section VII-A, Figs. 9-10): trajectory into the workspace boundary.
#
# The handle moves forward (-y0) at 1 cm/s from 40 cm in front of the shoulder line at
# shoulder height. The paper prints p_h = [-0.2, 0.4, 0] m; with its own frame (forward = -y0)
# that point is behind the back, so the start is [-0.2, -0.4, 0] m (docs/paper-reading.md).
# "Handle axes aligned with the base frame axes" is read as the handle pointing forward with
# its axes parallel to the base axes: R_A = [x8 y8 z8] with x8 = -y0 (forward), y8 = +x0,
# z8 = +z0 (an identity R_h would need a ~95 deg wrist bend). phi = 0 and xi = -30 deg held.
# The reach limit is met at ~31 s (|p_h - S| ~ 0.7 m); the run continues 14 s past it.
# Units: m, s; angles in degrees (keys *_deg / deg); frame 0: z0 up, -y0 forward, x0 right arm
# side outward (the arm is at x < 0).
name: A
description: >-
  Section VII-A: the handle moves forward (-y0) at 1 cm/s from [-0.2, -0.4, 0] m into the
  workspace boundary; rotation held with the handle pointing forward, phi = 0, xi = -30 deg;
  all manipulability and transition bounds 0.02.
duration: 45.0
lengths:
  scapula: 0.20
  upper_arm: 0.30
  forearm: 0.35
  hand: 0.05
  allow_out_of_range: true   # the paper's Lu and Lf lie outside the adjustment ranges
solver:
  dt: 0.01                   # 100 Hz (Section VII)
  gain: 10.0                 # task error loop gain (Section VII)
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.02, 0.02, 0.02, 0.02]   # task order: scapula, position, rotation, sew
  transition_bounds: [0.02, 0.02, 0.02, 0.02]
  manipulability_source: projected
  reconstruction: true
servo:
  rate_hz: 1000.0            # servo integration rate, independent of the 100 Hz TPIK
  time_constant: 0.0         # ideal velocity tracking, as in the paper's kinematic simulation
  noise_std: 0.0
  velocity_noise_std: 0.0
  seed: 0
  command_timeout: 0.1
start:
  scapula: {deg: -30.0}
  handle_position: {value: [-0.2, -0.4, 0.0]}
  handle_rotation:
    matrix:                  # columns x8, y8, z8 in frame 0
      - [0.0, 1.0, 0.0]
      - [-1.0, 0.0, 0.0]
      - [0.0, 0.0, 1.0]
  sew_angle: {deg: 0.0}
tasks:
  scapula: {type: hold}
  position: {type: line, velocity: [0.0, -0.01, 0.0]}   # 1 cm/s forward, not stopped
  rotation: {type: hold}
  sew: {type: hold}
