# @package _global_
# Scenario (b) through a fisheye: scenario (a)'s board and placement, seen through an
# equidistant lens (OpenCV's cv::fisheye, k = 0.05, -0.01, 0.003, -0.0005) 40 deg across the
# height, with (b)'s blur 0.6 px, 1.5 grey levels of noise, light varying +-20 % per view and
# the arm hiding 1-6 corners in half of the views. The views are measured through the lens.
# Targets (those of (b), set before the first run): calibrated vs truth <= 0.2 mm,
# <= 0.03 deg; no measured view > 0.5 mm off.
defaults:
  - hard_lens
camera:
  distortion_model: equidistant
  dist: [0.05, -0.01, 0.003, -0.0005]
  fovy_deg: 40.0
title: rmc hard case (b) through a fisheye, blur, noise, light, up to 6 corners hidden
