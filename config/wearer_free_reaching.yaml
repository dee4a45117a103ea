# Wearer scenario: free reaching (issue 23, sections 4-5: transparency, measured).
#
# The person inside the arm reaches from the ready pose to three targets and back (the
# simulated wearer's free_reaching case: up and in, forward and out, in and down, 1.5 s each,
# minimum jerk, 0.5 s holds). Nothing in the scene pushes back: whatever force the cuffs read
# is the price of wearing the arm. The same wearer, in the same runs, moves the baseline (one
# handle sensor, a 6-D admittance, one damped pseudo-inverse of the 8-joint Jacobian).
#
# Values (assumptions stated): soft tissue 3 kN/m at every cuff (about 1-10 kN/m), a perfect
# fit (the person's segments as long as the arm's), ideal sensors and servo: the transparency
# of the two methods themselves, the run the issue's free-reaching acceptance figures are read
# from. The same reaches with a fitting error and sensor noise:
# wearer_free_reaching_fitted.yaml. 1.5 s reaches keep the person's joint speeds (at most
# about 0.9 rad/s) below the exoskeleton's 1 rad/s limit: a faster person would be held back
# by the arm's own limits, which is not what this run measures.
# Units: m, s; angles in degrees (keys *_deg / deg); frame 0: z0 up, -y0 forward, the arm at
# x < 0.
name: wearer_free_reaching
description: >-
  Free reaching: the wearer reaches from the ready pose to three targets and back (1.5 s
  minimum-jerk reaches, 0.5 s holds); 3 kN/m cuffs, a perfect fit, ideal sensors and servo.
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
  length_error: {upper_arm: 0.0, forearm: 0.0}   # m: a perfect fit
  couplings: {}              # the defaults: 3 kN/m, 30 N s/m, at most 60 N (mgaxos_servo_sim.wearer)
  effects: {}                # ideal sensors
admittance:
  scapula_mode: admittance
fixtures: []
baseline: true
