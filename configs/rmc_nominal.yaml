# rmc-nominal robot=wam camera.position=[x,y,z] camera.look_at=[x,y,z] [board.mount=[...]] out=DIR
# The nominal dataset.yaml of a real rig from a rough (tape-measure) camera placement.
defaults:
  - robot: wam
  - board: default
  - _self_

out: ???                   # folder to write dataset.yaml into (created when missing)
camera:
  position: ???            # the camera's optical centre in the robot's base frame, m
  look_at: ???             # a point on the camera's optical axis, base frame, m
  up: [0.0, 0.0, 1.0]      # the direction that is "up" in the image, base frame
  # Intrinsics (optional): written to dataset.yaml when K is given.
  width: null              # px
  height: null             # px
  K: null                  # 3x3, px
  dist: []                 # OpenCV k1, k2, p1, p2[, k3]
board:
  mount: null              # row n [theta deg, d m, a m, alpha deg]; null: robot.mount_row_deg_m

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
