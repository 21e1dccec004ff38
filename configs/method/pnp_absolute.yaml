# @package _global_
# The study's method (docs/study.md): PnP poses, absolute pose errors, unweighted.
mode: absolute
identify:
  residual: pose
  weighting: none
  intrinsics: fixed
