# rmc-simulate [experiment=NAME] [poses.count=N] [seed=S]: writes dataset/ into the run folder.
defaults:
  - robot: wam
  - camera: default
  - board: default
  - noise: default
  - errors: random
  - poses: random
  - setup: eye_to_hand     # eye_to_hand | eye_in_hand (a camera on the flange; after
                            # camera and board, whose keys it sets)
  - _self_
  - experiment: null       # as rmc-calibrate's: experiment=smoke, hard_lens, ...

seed: 0
progress: true

# Run folders carry the time to the microsecond and the process id (rmc.apps._common), so
# two runs started together never share one; a run also locks its folder (.rmc.lock)
# and refuses one that another live run holds before it writes anything there.
hydra:
  run:
    dir: outputs/simulate/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/simulate/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null      # .hydra/ is written once the run holds its folder's lock
  job_logging:
    handlers:
      file:
        delay: true        # the log file is opened at the first line, after the lock
    loggers:
      rmc.run:             # what the command prints, into <run folder>/simulate.log only
        level: INFO
        handlers: [file]
        propagate: false
