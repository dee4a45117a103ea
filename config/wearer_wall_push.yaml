# Wearer scenario: a sustained push against a virtual wall (issue 23, section 3 and Done when:
# wall).
#
# A wall 10 cm medial of the ready pose's hand (the plane x0 = -0.2577 m, its normal -x0
# pointing back to the hand; the hand is at [-0.3577, -0.4814, -0.3324] m). The wearer reaches
# through it to 1 cm past the plane in 1.5 s and keeps pushing there for 3 s (the handle's 3 kN/m
# grip stretched about 1 cm: a push of the 30 N class), then pulls back to the start in 1.5 s.
# The handle must stay out of the wall and move away as soon as the push turns into a pull.
# The servo lags 10 ms (the solver is told so). The baseline renders no fixture: it is in the
# table for its forces only.
# Units: m, s; angles in degrees; frame 0: z0 up, -y0 forward, the arm at x < 0.
name: wearer_wall_push
description: >-
  Wall push: a wall 10 cm medial of the hand; the wearer pushes through it to 1 cm past the
  plane (1.5 s), holds the push 3 s, pulls back (1.5 s); 3 kN/m cuffs, 10 ms servo lag.
duration: 6.5
lengths: {scapula: 0.20, upper_arm: 0.30, forearm: 0.35, hand: 0.05, allow_out_of_range: true}
solver:
  dt: 0.01
  gain: 10.0
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.02, 0.02, 0.02, 0.02]
  transition_bounds: [0.02, 0.02, 0.02, 0.02]
  servo_time_constant: 0.01
servo: {rate_hz: 1000.0, time_constant: 0.01, seed: 0, command_timeout: 0.1}
reference_poses:
  ready: [-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]
start:
  scapula: {reference: ready}
  handle_position: {reference: ready}
  handle_rotation: {reference: ready}
  sew_angle: {reference: ready}
wearer:
  intention:
    case: wall_push
    point: &wall_point [-0.2577, -0.4814, -0.3324]   # the fixture's plane (YAML anchors)
    normal: &wall_normal [-1.0, 0.0, 0.0]
    depth: 0.01
    duration: 1.5
    hold: 3.0
    return_to_start: true
admittance:
  scapula_mode: admittance
fixtures:
  - {type: wall, name: medial_wall, point: *wall_point, normal: *wall_normal}
baseline: true
