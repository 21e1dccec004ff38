# The poses of a calibration run: planned by rmc.plan to maximise an observability index
# (settings in configs/plan; an app that plans adds `plan: default` to its defaults list).
# Same keys as poses/random.yaml; the plan group reads its view limits from here.
kind: planned
count: 40                   # identification poses to plan
validation_count: 20        # held-out poses (rmc-calibrate): random visible ones, not planned
file: null                  # a poses.csv from rmc-plan: exactly its poses;
                            # null: plan with the settings of the plan group
fill: false                 # with file: true fills up to count with random poses
margin_px: 20.0             # the checkered area stays this far inside the image
max_angle_deg: 60.0         # board normal vs view ray
joint_margin_rad: 0.1       # stay this far inside the joint limits
floor_clearance_m: 0.05
occlusion: reject           # reject | keep: views where the arm hides part of the board are
                            # redrawn, or kept (rendered, measured; truth.yaml lists the hidden
                            # corners)
max_hidden_corners: null    # with keep: views hiding more corners are redrawn (null: any)
occluded_share: null        # with keep: this share of the random views hides 1 to
                            # max_hidden_corners corners, the rest none (null: as drawn)
