# The default random DH errors (configs/errors/random.yaml) plus non-geometric joint errors:
# the true link angle at rest is (1 + rho_k) q_k - c_k g_k(q_link), g the joint torques that
# hold the arm against gravity (sim/gravity.py). Each key takes 7 values or a magnitude drawn
# per seed: c_k = m |N(0, 1)|, rho_k = N(0, m).
kind: random
length_sigma_m: 0.002
angle_sigma_rad: 0.0035     # 0.2 deg
joint_compliance_rad_per_Nm: 1.0e-4
transmission_ratio: 1.0e-3
