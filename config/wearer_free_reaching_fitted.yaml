# Wearer scenario: free reaching with a fitting error and sensor noise (issue 23, sections
# 4-5: transparency, measured).
#
# The reaches of wearer_free_reaching.yaml (the simulated wearer's free_reaching case: three
# targets and back, 1.5 s minimum-jerk reaches, 0.5 s holds), everything else equal but for
# the wearer: the straps 4 mm long on the upper arm and 3 mm short on the forearm (a fitting
# error of a few mm: the cuffs start pre-loaded) and sensor noise of 0.2 N / 0.01 N m per
# component (a filtered six-axis sensor), no bias. Soft tissue 3 kN/m, an ideal servo.
# Units: m, s; angles in degrees (keys *_deg / deg); frame 0: z0 up, -y0 forward, the arm at
# x < 0.
name: wearer_free_reaching_fitted
description: >-
  Free reaching, fitted: the reaches of wearer_free_reaching (1.5 s minimum-jerk reaches, 0.5 s
  holds) with a 4 mm / -3 mm strap fitting error and sensor noise 0.2 N; 3 kN/m cuffs, ideal
  servo.
duration: 7.5
lengths: {scapula: 0.20, upper_arm: 0.30, forearm: 0.35, hand: 0.05, allow_out_of_range: true}
solver:
  dt: 0.01                   # 100 Hz
  gain: 10.0
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.02, 0.02, 0.02, 0.02]   # task order: scapula, position, rotation, sew
  transition_bounds: [0.02, 0.02, 0.02, 0.02]
  servo_time_constant: 0.0   # the servo below is ideal
servo: {rate_hz: 1000.0, time_constant: 0.0, seed: 0, command_timeout: 0.1}
reference_poses:
  ready: [-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]   # dh.READY_POSE_DEG
start:
  scapula: {reference: ready}
  handle_position: {reference: ready}
  handle_rotation: {reference: ready}
  sew_angle: {reference: ready}
wearer:
  intention: {case: free_reaching, duration: 1.5, hold: 0.5}
  length_error: {upper_arm: 0.004, forearm: -0.003}
  couplings: {}              # the defaults: 3 kN/m, 30 N s/m, at most 60 N (mgaxos_servo_sim.wearer)
  effects: {force_noise_std: 0.2, torque_noise_std: 0.01, seed: 1}
admittance:
  scapula_mode: admittance
fixtures: []
baseline: true
