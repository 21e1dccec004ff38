# rmc-identify dataset=DIR [mode=relative|absolute] [pairs=consecutive|star]
defaults:
  - identify: default
  - gate: default
  - _self_

dataset: ???               # folder with dataset.yaml, poses.csv[, measurements.csv, images/]
mode: relative             # relative | absolute
pairs: consecutive         # consecutive | star
holdout_every: 0           # >0: every k-th pose is held out for validation
intrinsics: dataset        # measuring images: dataset (dataset.yaml's camera) | estimate
                           # (cv2.calibrateCamera on the views themselves)
min_corners: 12            # measuring a ChArUco board: fewest corners a view must show
max_pose_sigma_mm: 0.6     # measuring images: reject a view ("pose too uncertain") whose
                           # position sigma along its least certain direction exceeds this,
                           # mm; null: no limit
seed: 0
progress: true
allow_warnings: false     # a doubtful result (fit not converged, held-out error up, little
                          # redundancy) exits 4 unless this is true

# Run folders carry the time to the microsecond and the process id (rmc.apps._common), so
# two runs started together never share one; a run also locks its folder (.rmc.lock)
# and refuses one that another live run holds before it writes anything there.
hydra:
  callbacks:
    # a sweep ends with how many jobs failed (exit status) and which gates failed
    sweep_outcome:
      _target_: rmc.apps.outcome.SweepOutcome
  run:
    dir: outputs/identify/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/identify/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null      # .hydra/ is written once the run holds its folder's lock
  job_logging:
    handlers:
      file:
        delay: true        # the log file is opened at the first line, after the lock
    loggers:
      rmc.run:             # what the command prints, into <run folder>/identify.log only
        level: INFO
        handlers: [file]
        propagate: false
