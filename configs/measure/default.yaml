# OpenCV measurement: chessboard or ChArUco corners, then IPPE PnP + LM refinement (robust).
max_reproj_px: 1.0          # reject a view whose reprojection RMS exceeds this
workers: null               # processes; null = all cores
intrinsics: dataset         # dataset: the camera's known K | estimate: cv2.calibrateCamera
                            # on the views themselves (rmc-identify: the key `intrinsics`)
min_corners: 12             # ChArUco: fewest corners a view must show (not all on one line)
max_pose_sigma_mm: 0.6      # reject a view ("pose too uncertain") whose position sigma along
                            # its least certain direction (the pose covariance's) exceeds
                            # this, mm; null: no limit
