# @package _global_
# Issue 11, glare: scenario (c)'s ChArUco board, lens, blur, noise, light and occlusion, with a
# saturating highlight (a lamp's mirror image, 30-80 mm across on the board; sim.glare) in half
# of the views, drawn per view from the seed. The corners it washes out are left out of their
# view (foreign pixels); a view with fewer than 12 left is rejected as 'too few corners'.
# Targets: every view measured within its own sigma or rejected with a reason; no measured
# view > 0.5 mm off.
defaults:
  - hard_charuco
camera:
  glare_share: 0.5
  glare_radius_m: [0.03, 0.08]
title: rmc hard case (c) with glare in half of the views
