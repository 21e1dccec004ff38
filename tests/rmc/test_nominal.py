"""rmc.nominal: the camera-frame table of a real rig from a rough placement."""

import numpy as np
import pytest

from conftest import random_q
from rmc.dh import dh_link, forward_kinematics
from rmc.geometry import invert, transform
from rmc.nominal import RigPlacement, nominal_model

# A camera 2 m in front of the base at 1.2 m height, looking back along -x: by hand, its
# x-axis (image right) is +y of the base, its y-axis (image down) -z, its z-axis -x.
PLACEMENT = RigPlacement((2.0, 0.5, 1.2), (0.0, 0.5, 1.2))
T_BASE_CAM = transform(np.array([[0.0, 0, -1], [1, 0, 0], [0, -1, 0]]), [2.0, 0.5, 1.2])


def test_placement_is_the_hand_computed_camera_pose():
    np.testing.assert_allclose(invert(PLACEMENT.T_cam_base()), T_BASE_CAM, atol=1e-15)


def test_nominal_chain_equals_the_base_chain_seen_from_the_camera(wam):
    q = random_q(wam, 50, np.random.default_rng(0))
    table = nominal_model(wam, PLACEMENT)
    np.testing.assert_allclose(forward_kinematics(table, q),
                               invert(T_BASE_CAM) @ wam.base_fk(q), rtol=0, atol=1e-12)
    # rows 2..7 and n are the manual's; only b and row 1's theta, d carry the placement
    np.testing.assert_array_equal(table.values[2:8], wam.joint_rows[1:])
    np.testing.assert_array_equal(table.values[8], wam.mount_row)
    np.testing.assert_array_equal(table.values[1, [2, 3]], wam.joint_rows[0, [2, 3]])


def test_a_mount_override_replaces_row_n(wam):
    mount = np.array([np.pi / 2, 0.05, -0.12, np.pi])
    q = random_q(wam, 20, np.random.default_rng(1))
    table = nominal_model(wam, PLACEMENT, mount)
    np.testing.assert_array_equal(table.values[8], mount)
    expect = invert(T_BASE_CAM) @ wam.base_fk(q) @ invert(dh_link(*wam.mount_row)) \
        @ dh_link(*mount)
    np.testing.assert_allclose(forward_kinematics(table, q), expect, rtol=0, atol=1e-12)


def test_placements_without_a_defined_base_row_are_refused(wam):
    with pytest.raises(ValueError, match="look_at must differ"):
        RigPlacement((1.0, 0, 1), (1.0, 0, 1))
    # looking straight down the joint-1 axis: no common normal
    with pytest.raises(ValueError, match="parallel"):
        nominal_model(wam, RigPlacement((0.0, 0, 2), (0.0, 0, 0), up_base=(1.0, 0, 0)))
