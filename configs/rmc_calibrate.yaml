# rmc-calibrate: simulate -> measure -> identify -> validate -> report (the main job).
# The default is the paper's setting: the WAM, a camera 1.5 m from the base, 40 calibration
# poses, random errors of the paper's magnitude, joint noise at the WAM's repeatability, and
# 20 held-out validation poses. experiment=paper injects Table II; experiment=smoke is CI-sized.
defaults:
  - robot: wam
  - camera: default
  - board: default
  - noise: default
  - errors: random
  - poses: random          # random | planned (configs/plan; or poses.file=poses.csv)
  - plan: default
  - identify: default
  - measure: default
  - gate: default
  - setup: eye_to_hand     # eye_to_hand | eye_in_hand (a camera on the flange; after
                            # camera and board, whose keys it sets)
  - _self_
  - experiment: null
  - override hydra/launcher: local

mode: relative             # relative | absolute
pairs: consecutive         # consecutive | star
seed: 0
progress: true
allow_warnings: false     # a doubtful result (fit not converged, held-out error up, little
                          # redundancy) exits 4 unless this is true
title: rmc calibration report
# Renders and measurements are reused across runs and sweep points that share everything
# that determines them; a job whose run folder already holds metrics.json is skipped.
cache:
  enabled: true
  dir: ${oc.env:RMC_CACHE_DIR,.cache/rmc}
resume: true

# Run folders carry the time to the microsecond and the process id (rmc.apps._common), so
# two runs started together never share one; a run also locks its folder (.rmc.lock)
# and refuses one that another live run holds before it writes anything there.
hydra:
  callbacks:
    # a sweep ends with how many jobs failed (exit status) and which gates failed
    sweep_outcome:
      _target_: rmc.apps.outcome.SweepOutcome
  run:
    dir: outputs/calibrate/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/calibrate/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null      # .hydra/ is written once the run holds its folder's lock
  job_logging:
    handlers:
      file:
        delay: true        # the log file is opened at the first line, after the lock
    loggers:
      rmc.run:             # what the command prints, into <run folder>/calibrate.log only
        level: INFO
        handlers: [file]
        propagate: false
