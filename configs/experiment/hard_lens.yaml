# @package _global_
# Issue 11, scenario (b): scenario (a)'s board and camera through a lens with k1 = -0.2,
# blur 0.6 px, 1.5 grey levels of noise, light varying +-20 % per view, the arm hiding 1-6
# corners in half of the views.
# Targets: calibrated vs truth <= 0.2 mm, <= 0.03 deg; no measured view > 0.5 mm off.
defaults:
  - hard_sharp
camera:
  dist: [-0.2, 0.0, 0.0, 0.0, 0.0]
noise:
  pixel_sigma: 1.5
  blur_sigma_px: 0.6
  light_jitter: 0.2
poses:
  max_hidden_corners: 6
  occluded_share: 0.5
title: rmc hard case (b) lens, blur, noise, light, up to 6 corners hidden
