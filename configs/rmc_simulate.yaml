# rmc-simulate [poses.count=N] [seed=S]: writes dataset/ into the run folder.
defaults:
  - robot: wam
  - camera: default
  - board: default
  - noise: default
  - errors: random
  - poses: random
  - _self_

seed: 0
progress: true

# Run folders carry the time to the microsecond and the process id (rmc.apps._common), so
# two runs started together never share one; a run also locks its folder (.rmc.lock).
hydra:
  run:
    dir: outputs/simulate/${now:%Y-%m-%d}/${rmc_unique:}
  sweep:
    dir: multirun/simulate/${now:%Y-%m-%d}/${rmc_unique:}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  job_logging:
    loggers:
      rmc.run:             # what the command prints, into <run folder>/simulate.log only
        level: INFO
        handlers: [file]
        propagate: false
