# @package _global_
# The study's method (docs/study.md): bundle adjustment of the raw corners (weighted) with
# fx, fy, cx, cy and the distortion free.
mode: absolute
identify:
  residual: pixels
  weighting: per_view
  intrinsics: free
