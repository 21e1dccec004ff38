# SVD identification (docs/method.md §4).
max_iterations: 50
step_tol: 1.0e-10          # stop when the largest parameter step is below this (m, rad)
sv_floor: 1.0e-10          # floor of the Eq. 13 threshold sigma_i/sigma_max < max(n eps, floor)
allow_rank_deficient: false
structural_poses: 60       # generic poses for the model's own rank
joint_model: geometric     # geometric | compliance | compliance_ratio (docs/method.md §8)
joint_model_p: 0.01        # a joint-model term the data do not support at this level (Wald
                           # test |x|/sigma < z_(1-p/2)) is fixed at 0, least significant
                           # first (docs/nongeometric.md); 0 keeps every identifiable term
weighting: auto            # none | per_view (whitened: the measured pose covariances at a scale
                           # plus joint noise, both estimated) | auto (per_view when the
                           # measurements carry covariances, in either setup; docs/method.md
                           # §5.1, §11)
outlier_p: 1.0e-3          # view-level outlier test (chi^2, 6 dof) false-alarm rate; 0 = off
residual: pose             # pose (measured board poses) | pixels (bundle adjustment of corners)
intrinsics: fixed          # with residual=pixels: fixed | free (fx, fy, cx, cy, k1, k2, p1, p2, k3)
