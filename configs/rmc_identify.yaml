# rmc-identify dataset=DIR [mode=relative|absolute] [pairs=consecutive|star]
defaults:
  - identify: default
  - _self_

dataset: ???               # folder with dataset.yaml, poses.csv[, measurements.csv, images/]
mode: relative             # relative | absolute
pairs: consecutive         # consecutive | star
holdout_every: 0           # >0: every k-th pose is held out for validation
intrinsics: dataset        # measuring images: dataset (dataset.yaml's camera) | estimate
                           # (cv2.calibrateCamera on the views themselves)
seed: 0
progress: true
allow_warnings: false     # a doubtful result (fit not converged, held-out error up, little
                          # redundancy) exits 4 unless this is true

hydra:
  run:
    dir: outputs/identify/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/identify/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
