# Scenario B of the paper (Section VII-B, Figs. 11-13): trajectory passing near an internal
# (Type 2) singularity.
#
# The handle moves vertically (+z0) from 20 cm below the handle position of the Fig. 4 (top)
# Type 2 near-singular pose q = [-17, 0, -15, -58.8, 90, 90, 90, 0] deg to 10 cm above it.
# The orientation is held at that pose's handle rotation, phi = -92.0 deg is held (the pose
# has phi = -92.07 deg with the reference v = -z0), and xi follows the upper-arm elevation by a
# linear scapulohumeral rhythm. The paper prints no map; the one used here is the line through
# the paper's own two poses: home (Table I: arm hanging, elevation 0, xi = -30 deg) and the
# Fig. 4 pose (elevation 106.2 deg, xi = -17 deg), i.e. gain 0.1224 (see rhythm.py for the
# literature values and the variants below for other readings).
#
# The paper gives no speed. 5 cm/s (30 cm in 6 s, then 1 s of hold) is chosen: with it the
# commanded path crosses m2 = 0.02 at 3.44 s (variant no-reconstruction), against the paper's
# "task 2 reaches its boundary at about 3.5 s".
#
# The paper's order (task 3 at its bound at ~1.7 s, then task 2 at ~3.5 s) is not reproduced
# through this pose in any reading tried (docs/scenario-b.md). In case the two panels of Fig. 4
# are the other way round, the variants type3-pose* run the same scenario through the bottom
# (Type 3) pose; the `paper` section at the end puts them beside the paper's numbers.
name: B
description: >-
  Section VII-B: the handle moves up (+z0) at 5 cm/s from 20 cm below to 10 cm above the
  handle position of the Fig. 4 Type 2 pose, rotation held, phi = -92.0 deg, xi from the
  scapulohumeral rhythm; bounds m2 = 0.02, m3 = 0.4, m4 = 0.02, transition bounds equal.
duration: 7.0
lengths:
  scapula: 0.20
  upper_arm: 0.30
  forearm: 0.35
  hand: 0.05
  allow_out_of_range: true
solver:
  dt: 0.01
  gain: 10.0
  priority: [scapula, position, rotation, sew]
  manipulability_bounds: [0.0, 0.02, 0.4, 0.02]     # task order: scapula, position, rotation, sew
  transition_bounds: [0.0, 0.02, 0.4, 0.02]
  manipulability_source: projected
  reconstruction: true
servo:
  rate_hz: 1000.0
  time_constant: 0.0
  noise_std: 0.0
  velocity_noise_std: 0.0
  seed: 0
  command_timeout: 0.1
reference_poses:
  fig4_type2: [-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0]   # Fig. 4 (top) [deg]
  fig4_type3: [-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0]  # Fig. 4 (bottom) [deg]
start:
  scapula: {rhythm: true}    # the rhythm's value at the start configuration (fixed point)
  handle_position: {reference: fig4_type2, offset: [0.0, 0.0, -0.2]}
  handle_rotation: {reference: fig4_type2}
  sew_angle: {deg: -92.0}
tasks:
  scapula: {type: rhythm, through: [home, fig4_type2]}
  position: {type: line, displacement: [0.0, 0.0, 0.3], speed: 0.05}
  rotation: {type: hold}
  sew: {type: hold}
variants:
  - name: task-m
    description: m_i of each task's own Jacobian J_i instead of the projected J_i N_(i-1).
    overrides:
      solver: {manipulability_source: task}
  - name: xi-held
    description: No rhythm; xi held at the Fig. 4 pose's -17 deg.
    overrides:
      start: {scapula: {reference: fig4_type2}}
      tasks: {scapula: {type: hold}}
  - name: inman-through-fig4
    description: Inman's 2:1 glenohumeral:scapulothoracic ratio (gain 1/3) through the Fig. 4 pose.
    overrides:
      tasks: {scapula: {type: rhythm, gain: 0.3333333333, reference_deg: 106.2093, offset_deg: -17.0}}
  - name: inman-default
    description: >-
      The library default rhythm (gain 1/3, 30 deg setting phase, xi = -30 deg at it): a
      different start pose (xi about -10 deg).
    overrides:
      tasks: {scapula: {type: rhythm}}
  - name: smooth
    description: Minimum-jerk start and stop (5 cm/s average speed) instead of constant speed.
    overrides:
      tasks: {position: {type: line, displacement: [0.0, 0.0, 0.3], speed: 0.05, smooth: true}}
  - name: no-reconstruction
    description: >-
      Reconstruction off (no bounds enforced): the m_i along the exactly tracked commanded
      path, i.e. where the path itself crosses the bounds.
    overrides:
      solver: {reconstruction: false}
  - name: type3-pose
    description: >-
      Through the Fig. 4 bottom (Type 3) pose instead of the top one, the phi handling of the
      chosen reading kept: 20 cm below to 10 cm above the Type 3 pose's handle position, its
      handle rotation held, phi = -92.0 deg held, rhythm through home and the Type 3 pose.
    overrides:
      start:
        handle_position: {reference: fig4_type3, offset: [0.0, 0.0, -0.2]}
        handle_rotation: {reference: fig4_type3}
        ik_seeds_deg: [[-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0]]
      tasks: {scapula: {type: rhythm, through: [home, fig4_type3]}}
  - name: type3-pose-own-phi
    description: >-
      As type3-pose, but phi held at the Type 3 pose's own value (-99.9 deg) instead of the
      paper's -92.0 deg (which is the Type 2 pose's phi).
    overrides:
      start:
        handle_position: {reference: fig4_type3, offset: [0.0, 0.0, -0.2]}
        handle_rotation: {reference: fig4_type3}
        sew_angle: {reference: fig4_type3}
        ik_seeds_deg: [[-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0]]
      tasks: {scapula: {type: rhythm, through: [home, fig4_type3]}}
  - name: type3-pose-no-reconstruction
    description: >-
      As type3-pose with reconstruction off: where the commanded path through the Type 3 pose
      itself crosses the bounds (cf. no-reconstruction for the Type 2 pose).
    overrides:
      start:
        handle_position: {reference: fig4_type3, offset: [0.0, 0.0, -0.2]}
        handle_rotation: {reference: fig4_type3}
        ik_seeds_deg: [[-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0]]
      tasks: {scapula: {type: rhythm, through: [home, fig4_type3]}}
      solver: {reconstruction: false}
# What the text of Section VII-B reports (the comparison table of mgaxos-sim and docs/scenario-b.md).
paper:
  section: VII-B
  bound_reached_time: [null, 3.5, 1.7, null]   # s, task order: "about 3.5 s", "about 1.7 s"
  remarks:                   # quantities the text gives no number for
    max_rotation_error: not given; grows from ~1.7 s
    max_y_deviation: not given; from just after 3 s
    task3_transition: from the start
  compare: [no-reconstruction, type3-pose, type3-pose-own-phi, type3-pose-no-reconstruction]
