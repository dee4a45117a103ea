# Gamepad mapping of the teleoperation node (node `teleop`) for an Xbox 360 / Xbox One / Series
# controller read by the standard `joy` package's joy_node (SDL joystick API, Linux xpad /
# xone driver):   ros2 run joy joy_node
# The node loads this file after config/teleop.yaml (launch argument joy_params:=).
#
# joy_node's layout for these controllers (sticks and D-pad: up and left are +1; check yours
# with `ros2 topic echo /joy`, joy_node's order depends on the device):
#   axes     0 left stick left(+)/right(-)    1 left stick up(+)/down(-)
#            2 LT (+1 released, -1 pressed)   3 right stick left(+)/right(-)
#            4 right stick up(+)/down(-)      5 RT (+1 released, -1 pressed)
#            6 D-pad left(+)/right(-)         7 D-pad up(+)/down(-)
#   buttons  0 A  1 B  2 X  3 Y  4 LB  5 RB  6 View/Back  7 Menu/Start  8 Xbox  9 LS  10 RS
# The triggers rest at +1 in joy_node: never map them (a released trigger would read as full
# deflection). For `ros2 run joy game_controller_node` (SDL's game-controller database, the
# same layout for most pads) the indices differ: axes 0 LX, 1 LY, 2 RX, 3 RY, 4 LT, 5 RT
# (no D-pad axes: D-pad = buttons 11-14), LB = button 9.
#
# Scales are the rate at full deflection: m/s for linear_*, rad/s for angular_*, sew, scapula
# (the speed limits of config/teleop.yaml still apply). Frame mgaxos_base: forward = -y0,
# the wearer's left = +x0, up = +z0.
/**:
  ros__parameters:
    joy.deadman_button: 4       # hold LB to move; released: the gamepad commands nothing
    joy.deadzone: 0.1           # |axis| below 0.1 reads as 0
    joy.frame_id: mgaxos_base
    joy.axis.linear_y: 1        # left stick up: forward (-y0)
    joy.scale.linear_y: -0.1
    joy.axis.linear_x: 0        # left stick left: to the wearer's left (+x0)
    joy.scale.linear_x: 0.1
    joy.axis.linear_z: 4        # right stick up: up (+z0)
    joy.scale.linear_z: 0.1
    joy.axis.angular_z: 3       # right stick left: handle yaw to the left (about +z0)
    joy.scale.angular_z: 0.5
    joy.axis.angular_x: 7       # D-pad up: handle pitch up (the handle pointing forward)
    joy.scale.angular_x: -0.5
    joy.axis.sew: 6             # D-pad left/right: SEW (swivel) angle
    joy.scale.sew: 0.3
