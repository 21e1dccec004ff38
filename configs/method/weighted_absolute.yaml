# @package _global_
# The study's method (docs/study.md): PnP poses, absolute pose errors, weighted per view (measured covariance and joint noise, docs/method.md §11).
mode: absolute
identify:
  residual: pose
  weighting: per_view
  intrinsics: fixed
