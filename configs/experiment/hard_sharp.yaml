# @package _global_
# Issue 11, scenario (a): images the default pipeline was not tuned on. A 9x6-corner board of
# 40 mm squares printed in the other phase (black square outside corner 0; board.origin_square
# =white renders the first phase), 1.5-2.4 m from a camera moved back with a narrower field
# (24 deg), coarser texture, no MSAA, a light from the side, the arm hiding 1-4 corners in a
# quarter of the views (kept, rendered and measured). Sharp, undistorted lens.
# Targets: calibrated vs truth <= 0.12 mm, <= 0.015 deg; no measured view > 0.5 mm off.
camera:
  fovy_deg: 24.0
  position_base_m: [-1.9, 0.6, 0.3]
  msaa: false
  light_dir_base: [0.4, -1.0, -1.2]
  light_scale: 0.85
board:
  cols: 9
  rows: 6
  square_m: 0.040
  origin_square: black
  texels_per_square: 40
noise:
  joint_sigma_rad: 1.0e-4
  pixel_sigma: 1.0
poses:
  count: 40
  occlusion: keep
  max_hidden_corners: 4
  occluded_share: 0.25
title: rmc hard case (a) sharp, either phase, a few corners hidden
