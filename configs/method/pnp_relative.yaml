# @package _global_
# The study's method (docs/study.md): PnP poses, relative pose errors (the paper's), unweighted.
mode: relative
identify:
  residual: pose
  weighting: none
  intrinsics: fixed
