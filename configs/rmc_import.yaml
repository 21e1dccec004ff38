# rmc-import bag=PATH out=DIR camera.position=[x,y,z] camera.look_at=[x,y,z]
# A dataset folder from a ROS bag (ROS 1 .bag, or a ROS 2 folder with .db3 or .mcap).
defaults:
  - robot: wam
  - board: default
  - _self_

bag: ???                   # a .bag file or a ROS 2 bag folder
out: ???                   # the dataset folder to write (must not exist or be empty)
topics:
  joints: /joint_states    # sensor_msgs/JointState (Barrett's wam_node: /wam/joint_states)
  image: /camera/image_raw # sensor_msgs/Image (mono8, bgr8, rgb8) or CompressedImage
  camera_info: /camera/camera_info
# Joint-state names of joints 1..7 in the robot's order; these are the names Barrett's
# ROS driver (wam_node) publishes.
joints: [wam_j1, wam_j2, wam_j3, wam_j4, wam_j5, wam_j6, wam_j7]
settle_s: 0.5              # a still period lasts at least this long, s
still:
  method: auto             # auto (velocity when the joint states carry it) | velocity | position
  velocity_tol_rad_s: 0.01 # every joint slower than this
  position_tol_rad: 0.002  # every joint within this range over settle_s
camera:                    # the rough placement (as rmc-nominal): base frame, m
  position: ???
  look_at: ???
  up: [0.0, 0.0, 1.0]
board:
  mount: null              # row n [theta deg, d m, a m, alpha deg]; null: robot.mount_row_deg_m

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
