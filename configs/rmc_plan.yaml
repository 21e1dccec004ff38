# rmc-plan poses.count=N plan.candidates=M plan.index=O1|O2|O3|O4|O5 [mode=...] [pairs=...]
# Writes poses.csv, candidates.csv, plan.yaml and kappa_vs_poses.png into the run folder.
defaults:
  - robot: wam
  - camera: default
  - board: default
  - plan: default
  - poses: planned
  - setup: eye_to_hand     # eye_to_hand | eye_in_hand (a camera on the flange)
  - _self_

mode: relative             # relative | absolute
pairs: consecutive         # consecutive | star (star: pose 0 is the reference)
seed: 0

# Run folders carry the time to the microsecond and the process id (rmc.apps._common), so
# two runs started together never share one; a run also locks its folder (.rmc.lock)
# and refuses one that another live run holds before it writes anything there.
hydra:
  run:
    dir: outputs/plan/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/plan/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null      # .hydra/ is written once the run holds its folder's lock
  job_logging:
    handlers:
      file:
        delay: true        # the log file is opened at the first line, after the lock
    loggers:
      rmc.run:             # what the command prints, into <run folder>/plan.log only
        level: INFO
        handlers: [file]
        propagate: false
