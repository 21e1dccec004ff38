# rmc-nominal robot=wam camera.position=[x,y,z] camera.look_at=[x,y,z] [board.mount=[...]] out=DIR
# The nominal dataset.yaml of a real rig from a rough (tape-measure) camera placement.
defaults:
  - robot: wam
  - board: default
  - setup: eye_to_hand     # eye_to_hand | eye_in_hand (a camera on the flange)
  - _self_

out: ???                   # folder to write dataset.yaml into (created when missing)
camera:
  position: null           # eye_to_hand: the camera's optical centre in the base frame, m
  look_at: null            # eye_to_hand: a point on the camera's optical axis, base frame, m
  up: [0.0, 0.0, 1.0]      # the direction that is "up" in the image, base frame
  # Intrinsics (optional): written to dataset.yaml when K is given.
  width: null              # px
  height: null             # px
  K: null                  # 3x3, px
  dist: []                 # OpenCV k1, k2, p1, p2[, k3[, k4..k6]]; a fisheye's k1..k4
  distortion_model: plumb_bob  # plumb_bob (OpenCV's standard model) | equidistant (a fisheye)
board:
  mount: null              # eye_to_hand: row n [theta deg, d m, a m, alpha deg]; null:
                           # robot.mount_row_deg_m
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
    dir: outputs/nominal/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/nominal/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null      # .hydra/ is written once the run holds its folder's lock
  job_logging:
    handlers:
      file:
        delay: true        # the log file is opened at the first line, after the lock
    loggers:
      rmc.run:             # what the command prints, into <run folder>/nominal.log only
        level: INFO
        handlers: [file]
        propagate: false
