# rmc-import bag=PATH out=DIR camera.position=[x,y,z] camera.look_at=[x,y,z]
# A dataset folder from a ROS bag (ROS 1 .bag, or a ROS 2 folder with .db3 or .mcap).
defaults:
  - robot: wam
  - board: default
  - setup: eye_to_hand     # eye_to_hand | eye_in_hand (a camera on the flange)
  - _self_

bag: ???                   # a .bag file or a ROS 2 bag folder
out: ???                   # the dataset folder to write (must not exist or be empty)
topics:
  joints: /joint_states    # sensor_msgs/JointState (Barrett's wam_node: /wam/joint_states)
  image: /camera/image_raw # sensor_msgs/Image (mono8, bgr8, rgb8, ...) or CompressedImage
  camera_info: /camera/camera_info
# The camera of the images, from camera_info (its roi and binning applied): raw images take
# K and D (plumb_bob, rational_polynomial, and an equidistant fisheye's, measured through the
# lens itself), rectified ones (image_proc's image_rect*) take P without distortion.
image_rectified: auto      # auto (rectified when topics.image is named image_rect*) | true | false
# 16-bit images (mono16, 16UC1, rgb16, bayer_*16, 16-bit PNG) are written as 8 bits scaled by
# the bits their samples hold, which the message does not say:
image_bits: auto           # auto (each image's own: the smallest of 10, 12, 14, 16 that holds
                           # its brightest pixel) | 10 | 12 | 14 | 16
# Joint-state names of joints 1..7 in the robot's order; these are the names Barrett's
# ROS driver (wam_node) publishes.
joints: [wam_j1, wam_j2, wam_j3, wam_j4, wam_j5, wam_j6, wam_j7]
settle_s: 0.5              # a still period lasts at least this long, s
# The camera's clock against the joints': t_joints = t_image + time_offset_s. The import also
# estimates it from when the images change (docs/camera.md) and refuses an offset that would
# put a chosen image outside its still period; auto applies the estimate.
time_offset_s: 0.0         # s, or auto
max_time_offset_s: 2.0     # the estimate searches +- this, s
still:
  method: auto             # auto (velocity when the joint states carry it) | velocity | position
  velocity_tol_rad_s: 0.01 # every joint slower than this
  position_tol_rad: 0.002  # every joint within this range over settle_s
camera:                    # the rough placement (as rmc-nominal): base frame, m
  position: null           # eye_to_hand
  look_at: null            # eye_to_hand
  up: [0.0, 0.0, 1.0]
board:
  mount: null              # row n [theta deg, d m, a m, alpha deg]; null: robot.mount_row_deg_m
  placement:
    position_base_m: null  # eye_in_hand (see below; the group's sim values do not apply)
    facing_base: null
    x_axis_base: null
# setup=eye_in_hand: the board stands still and the camera rides on the flange. Give where
# the board is (base frame; the values of configs/setup/eye_in_hand.yaml are the simulator's):
#   board.placement.position_base_m=[x,y,z]   its origin (first inner corner), m
#   board.placement.facing_base=[x,y,z]       where its printed face looks (not straight up:
#                                             a board lying flat has no base row; tilt it)
#   board.placement.x_axis_base=[x,y,z]       rough direction of its x-axis (default
#                                             horizontal)
#   camera.mount=[theta deg, d m, a m, alpha deg]  row n, flange -> camera (default a wrist
#                                             camera looking along the flange axis)

hydra:
  run:
    dir: outputs/import/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/import/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null      # .hydra/ is written once the run holds its folder's lock
  job_logging:
    handlers:
      file:
        delay: true        # the log file is opened at the first line, after the lock
    loggers:
      rmc.run:             # what the command prints, into <run folder>/import.log only
        level: INFO
        handlers: [file]
        propagate: false
