# Wearer scenario: a stiff coupling through a lagging servo (issue 23, section 2: passivity).
#
# Every cuff 10 kN/m (the stiff end of soft tissue, a tightly strapped arm), a 20 ms servo lag
# (the solver is told so), 100 Hz: with its default damping the handle admittance is too
# lively for that loop, and only the passivity controller keeps it from oscillating against
# the person. The wearer reaches 8 cm up and 5 cm in (1.5 s), then holds still for 3 s: the
# last second shows whether anything still oscillates, and each port's observed energy must
# stay above -0.15 J (tests/test_wearer.py ENERGY_TOLERANCE).
# Units: m, s; angles in degrees; frame 0: z0 up, -y0 forward, the arm at x < 0.
name: wearer_stiff_coupling
description: >-
  Stiff coupling (passivity): 10 kN/m cuffs, 20 ms servo lag; the wearer reaches 8 cm up and
  5 cm in (1.5 s) and holds still for 3 s.
duration: 4.5
lengths: {scapula: 0.20, upper_arm: 0.30, forearm: 0.35, hand: 0.05, allow_out_of_range: true}
solver:
  dt: 0.01
  gain: 10.0
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.02, 0.02, 0.02, 0.02]
  transition_bounds: [0.02, 0.02, 0.02, 0.02]
  servo_time_constant: 0.02
servo: {rate_hz: 1000.0, time_constant: 0.02, seed: 0, command_timeout: 0.1}
reference_poses:
  ready: [-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]
start:
  scapula: {reference: ready}
  handle_position: {reference: ready}
  handle_rotation: {reference: ready}
  sew_angle: {reference: ready}
wearer:
  intention:
    segments:
      - {type: reach, by: [0.05, 0.0, 0.08], duration: 1.5}
      - {type: hold, duration: 3.0}
  couplings:                 # 10 kN/m; the damping keeps the 10 ms ratio d/k of the default
    upper_arm: {stiffness: 10000.0, damping: 100.0}
    forearm: {stiffness: 10000.0, damping: 100.0}
    handle: {stiffness: 10000.0, damping: 100.0, torsional_stiffness: 10.0,
             torsional_damping: 0.1, bending_stiffness: 10.0, bending_damping: 0.1}
admittance:
  scapula_mode: admittance
  passivity: true
fixtures: []
baseline: true
