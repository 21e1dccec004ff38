# @package _global_
# The study's method (docs/study.md): bundle adjustment of the raw corners, the camera's intrinsics fixed.
mode: absolute
identify:
  residual: pixels
  weighting: none
  intrinsics: fixed
