# @package _global_
# The study's method (docs/study.md): bundle adjustment of the raw corners with fx, fy, cx, cy and the distortion free.
mode: absolute
identify:
  residual: pixels
  weighting: none
  intrinsics: free
