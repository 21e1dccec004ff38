# Barrett WAM 7-DOF. Rows 1..7 are Lu & Hayes' Table I (from the WAM user manual);
# d1 = 0.346 m is measured from the base plate. Units are in the key names.
name: wam
joint_rows_deg_m:          # [theta0 deg, d m, a m, alpha deg] for joints 1..7
  - [0.0, 0.346, 0.0, -90.0]
  - [0.0, 0.0, 0.0, 90.0]
  - [0.0, 0.550, 0.045, -90.0]
  - [0.0, 0.0, -0.045, 90.0]
  - [0.0, 0.300, 0.0, -90.0]
  - [0.0, 0.0, 0.0, 90.0]
  - [0.0, 0.060, 0.0, 0.0]
# Row n, flange -> board frame (origin at the first inner corner). A quarter turn about the
# flange z-axis keeps 7.a and n.a on different lines; alpha = 180 deg turns the printed face
# away from the arm (the board's z-axis points into the flange, as OpenCV expects).
mount_row_deg_m: [90.0, 0.035, -0.14, 180.0]
joint_limits_rad:          # Barrett manual
  - [-2.6, 2.6]
  - [-2.0, 2.0]
  - [-2.8, 2.8]
  - [-0.9, 3.1]
  - [-4.76, 1.24]
  - [-1.6, 1.6]
  - [-3.0, 3.0]
# Visual/collision radius of each link's capsule (m); used by the simulator and occlusion tests.
link_radius_m: [0.09, 0.08, 0.06, 0.055, 0.045, 0.04, 0.035]
# Link inertials, Barrett's "inertial specifications Sept 2008" as libbarrett ships them
# (config/wam7w.conf, see assets/wam/README.md). Link k is the body that joint k turns; its
# centre of mass (m) and inertia about the centre of mass (kg m^2) are in DH frame k, the frame
# after row k (origin on joint k+1's axis, z along it; frame 7 = the flange). The board (plate
# and mount) adds its own mass from its geometry in the simulator.
link_mass_kg: [10.7677, 3.8749, 1.8023, 2.17266212, 0.35655692, 0.40915886, 0.07548270]
link_com_m:
  - [-4.43e-3, 121.89e-3, -0.66e-3]
  - [-2.37e-3, 31.06e-3, 15.42e-3]
  - [-38.26e-3, 207.51e-3, 0.03e-3]
  - [0.00553408, 0.00006822, 0.11927695]
  - [0.00005483, 0.02886286, 0.00148493]
  - [-0.00005923, -0.01686123, 0.02419052]
  - [0.00014836, 0.00007252, -0.00335185]
link_inertia_kgm2:
  - [[134880.33e-6, -2130.41e-6, -124.85e-6],
     [-2130.41e-6, 113283.69e-6, 685.55e-6],
     [-124.85e-6, 685.55e-6, 90463.30e-6]]
  - [[21409.58e-6, 271.72e-6, 24.61e-6],
     [271.72e-6, 13778.75e-6, -1819.20e-6],
     [24.61e-6, -1819.20e-6, 15589.06e-6]]
  - [[59110.77e-6, -2496.12e-6, 7.38e-6],
     [-2496.12e-6, 3245.50e-6, -17.67e-6],
     [7.38e-6, -17.67e-6, 59270.43e-6]]
  - [[0.01067491, 0.00004503, -0.00135557],
     [0.00004503, 0.01058659, -0.00011002],
     [-0.00135557, -0.00011002, 0.00282036]]
  - [[0.00037112, -0.00000008, -0.00000003],
     [-0.00000008, 0.00019434, -0.00001613],
     [-0.00000003, -0.00001613, 0.00038209]]
  - [[0.00054889, 0.00000019, -0.00000010],
     [0.00000019, 0.00023846, -0.00004430],
     [-0.00000010, -0.00004430, 0.00045133]]
  - [[0.00003911, 0.00000019, 0.00000000],
     [0.00000019, 0.00003877, 0.00000000],
     [0.00000000, 0.00000000, 0.00007614]]
