# SVD identification (docs/method.md §4).
max_iterations: 50
step_tol: 1.0e-10          # stop when the largest parameter step is below this (m, rad)
sv_floor: 1.0e-10          # floor of the Eq. 13 threshold sigma_i/sigma_max < max(n eps, floor)
allow_rank_deficient: false
structural_poses: 60       # generic poses for the model's own rank
joint_model: geometric     # geometric | compliance | compliance_ratio (docs/method.md §8)
