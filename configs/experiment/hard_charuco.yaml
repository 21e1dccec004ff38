# @package _global_
# Issue 11, scenario (c): a ChArUco board through scenario (b)'s camera, lens (k1 = -0.2),
# blur, noise and light, up to 60 % of its 54 corners hidden in two thirds of the views; a view
# hiding corners is measured from the corners that are seen. The board is the one a user
# would print for 2 m: scenario (a)'s outline (10 x 7 squares of 40 mm) with 28 mm markers,
# so that 6 mm of clean paper around each corner is ~7 px at 2 m (configs/board/charuco.yaml's
# 4 mm, made for the default camera's 1.5 m, leave 4 px: OpenCV's corners err by 0.22 px p95).
# Targets: calibrated vs truth <= 0.15 mm, <= 0.02 deg; >= 90 % of the views that show >= 12
# corners measured; no measured view > 0.5 mm off.
defaults:
  - override /board: charuco
camera:
  fovy_deg: 24.0
  position_base_m: [-1.9, 0.6, 0.3]
  dist: [-0.2, 0.0, 0.0, 0.0, 0.0]
  msaa: false
  light_dir_base: [0.4, -1.0, -1.2]
  light_scale: 0.85
board:
  squares: [10, 7]
  square_m: 0.040
  marker_m: 0.028
  texels_per_square: 40
noise:
  joint_sigma_rad: 1.0e-4
  pixel_sigma: 1.5
  blur_sigma_px: 0.6
  light_jitter: 0.2
poses:
  count: 40
  occlusion: keep
  max_hidden_corners: 32
  occluded_share: 0.667
title: rmc hard case (c) ChArUco through the lens, up to 60 % hidden
