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
seed: 0
progress: true

hydra:
  callbacks:
    # a sweep ends with how many jobs failed (exit status) and which gates failed
    sweep_outcome:
      _target_: rmc.apps.outcome.SweepOutcome
  run:
    dir: outputs/identify/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/identify/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
