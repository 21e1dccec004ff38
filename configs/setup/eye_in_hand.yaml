# @package _global_
# A wrist camera: the camera rides on the flange, the board stands still in front of the
# robot; the DH table is written in the board frame (row b board -> base, row n flange ->
# camera) and every measurement enters as the inverse of the PnP pose (rmc.setup,
# docs/method.md §5.1). rmc-calibrate setup=eye_in_hand
setup: eye_in_hand
camera:
  fovy_deg: 45.0            # a wrist camera's wider view (the board is 0.5 to 1.4 m away)
  # Row n, flange -> camera (OpenCV axes: z along the view), [theta deg, d m, a m, alpha deg]
  # as robot.mount_row_deg_m: looking along the flange axis, 5 cm out and 7 cm off it; the
  # quarter turn keeps 7.a and n.a on different lines.
  mount: [90.0, 0.05, 0.07, 0.0]
board:
  placement:                # the fixed board in the robot's base frame
    position_base_m: [0.9, -0.2, 0.2]   # its origin (first inner corner), m
    facing_base: [-1.0, 0.0, 1.0]       # where the printed face looks: towards the robot and
                                        # up (tilted 45 deg; a board lying flat has its
                                        # z-axis along joint 1 and no base row)
    x_axis_base: null       # rough direction of the board's x-axis; null: horizontal
    position_sigma_m: 0.0   # the true board may stand elsewhere (moves rows b and 1)
    angle_sigma_rad: 0.0
