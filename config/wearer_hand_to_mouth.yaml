# Wearer scenario: hand to mouth (issue 23, section 4).
#
# The wearer brings the hand to the mouth (the simulated wearer's hand_to_mouth case: 15 cm
# medial, 22 cm forward and 20 cm up of the shoulder), turning the hand and swinging the elbow
# to a posture that reaches it, holds 1 s and goes back. Reaches of 3.5 s keep the person's
# joint speeds (about 0.7 rad/s at most) below the exoskeleton's 1 rad/s limit.
#
# The sensors here are imperfect: white noise 0.3 N / 0.02 N m per component, a constant bias
# of up to 0.5 N / 0.02 N m per sensor (an offset left after taring) and a 5 ms first-order
# lag (the sensors' filter). The hand strap sits 5 mm off (fitting error of the hand length).
# Units: m, s; angles in degrees; frame 0: z0 up, -y0 forward, the arm at x < 0.
name: wearer_hand_to_mouth
description: >-
  Hand to mouth: 3.5 s reach turning the hand and swinging the elbow, 1 s hold, back; 3 kN/m
  cuffs, 5 mm hand fitting error, sensor noise 0.3 N, bias up to 0.5 N, 5 ms sensor lag.
duration: 8.0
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
  intention: {case: hand_to_mouth, duration: 3.5, hold: 1.0}
  length_error: {hand: 0.005}
  effects:
    force_noise_std: 0.3     # N
    torque_noise_std: 0.02   # N m
    time_constant: 0.005     # s
    bias:                    # sensor frames: fx, fy, fz [N], mx, my, mz [N m]
      - [0.3, -0.2, 0.4, 0.01, 0.0, -0.01]    # upper arm
      - [-0.4, 0.2, 0.3, 0.0, 0.02, 0.0]      # forearm
      - [0.2, 0.5, -0.3, 0.01, -0.01, 0.02]   # handle
    seed: 2
admittance:
  scapula_mode: admittance
fixtures: []
baseline: true
