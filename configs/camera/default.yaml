# The fixed metrology camera; its frame is the world frame of the DH table.
# Placement as in the paper (camera 1.5 m from the base), looking at the workspace.
width: 1280                 # px
height: 960                 # px
fovy_deg: 30.0              # vertical field of view of the (MuJoCo) camera
distortion_model: plumb_bob  # the lens: plumb_bob (OpenCV's standard model) or equidistant
                             # (a fisheye, OpenCV's cv::fisheye; dist then k1..k4)
dist: [0.0, 0.0, 0.0, 0.0, 0.0]  # lens distortion, OpenCV k1, k2, p1, p2, k3, or 8 of the
                                 # rational model (rendered exactly)
position_base_m: [-1.5, 0.5, 0.3]
target_base_m: [0.2, -0.1, 0.7]
up_base: [0.0, 0.0, 1.0]
# The true camera may sit elsewhere than the nominal one (it moves rows b and 1 of the truth).
placement_error:
  position_sigma_m: 0.0
  angle_sigma_rad: 0.0
# How the simulator renders (not part of a dataset).
msaa: false                 # multisample anti-aliasing (8 samples): smooths only geometry edges
                            # (the squares are filtered texture either way); on Mesa's CPU
                            # renderer it doubles the render (+40 ms a view) and leaves the
                            # default run's corners as they are (docs/simulation.md)
supersample: 2              # a lens with distortion: render this much finer, then resample
light_dir_base: null        # key light direction [x, y, z] in the base frame; null: from above
                            # the camera towards the base
light_scale: 1.0            # intensity of every light (noise.light_jitter varies it per view)
glare_share: 0.0            # share of views with a saturating highlight on the board (seeded per
                            # view; 0: none, the scene has no veil)
glare_radius_m: [0.03, 0.08]  # range of the highlight's radius on the board, m
