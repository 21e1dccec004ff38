# @package _global_
# The paper's rig: a fixed camera (configs/camera: its placement) watches the board on the
# flange; the DH table is written in the camera frame (rmc.setup, docs/method.md §1).
setup: eye_to_hand
