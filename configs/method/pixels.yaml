# @package _global_
# The study's method (docs/study.md): bundle adjustment of the raw corners, weighted by pixel
# noise plus joint noise (both estimated), the camera's intrinsics fixed.
mode: absolute
identify:
  residual: pixels
  weighting: per_view
  intrinsics: fixed
