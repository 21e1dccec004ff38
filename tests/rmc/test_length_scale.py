"""The arm's length scale: what a board printed at another scale does, and the figure that
says so (rmc.length_scale, docs/method.md §5.2), against ground truth from the core's own
forward kinematics."""

import numpy as np
import pytest

from conftest import random_q
from rmc.calibration import length_scale
from rmc.dh import IS_ANGLE, PARAMETER_NAMES, forward_kinematics
from rmc.geometry import so3_exp, transform
from rmc.identify import IdentifyOptions, identify, structural_identifiability
from rmc.length_scale import LengthScale

IS_LENGTH = np.array([n.endswith((".d", ".a")) for n in PARAMETER_NAMES])


def _scaled_positions(T: np.ndarray, s: float) -> np.ndarray:
    """Board poses as PnP measures them with a board printed ``s`` times its stated size."""
    out = np.array(T, dtype=float)
    out[:, :3, 3] /= s
    return out


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_a_board_printed_larger_shrinks_every_identified_length_and_no_residual_shows_it(
        nominal, wam, mode):
    rng = np.random.default_rng(3)
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, mode, "consecutive")
    delta = np.where(IS_ANGLE, rng.normal(0, 0.004, 36), rng.normal(0, 0.002, 36)) * keep
    true = nominal + delta
    q = random_q(wam, 40, rng)
    T = forward_kinematics(true, q)
    s = 1.005
    right = identify(nominal, q, T, IdentifyOptions(mode=mode), wam.joint_limits_rad)
    scaled = identify(nominal, q, _scaled_positions(T, s), IdentifyOptions(mode=mode),
                      wam.joint_limits_rad)
    # the same fit to the last digit: every residual zero, the same rank and identified set
    assert scaled.rms_after[0] < 1e-6 and right.rms_after[0] < 1e-6      # mm
    assert scaled.rank == right.rank and (scaled.identified == right.identified).all()
    # n.d stays at its nominal value (a duplicate of 7.d), so 7.d takes its share: compare
    # their sum, which is what the chain sees (to 1e-6 m: with 7.alpha's error the two axes
    # differ by milliradians, and n.a takes the rest of n.d's share, 2e-7 m)
    def seen(values):
        v = values.ravel().copy()
        v[PARAMETER_NAMES.index("7.d")] += v[PARAMETER_NAMES.index("n.d")]
        return v
    cal_right, cal_scaled = seen(right.calibrated.values), seen(scaled.calibrated.values)
    lengths = IS_LENGTH & right.identified[:36]
    np.testing.assert_allclose(cal_right[~IS_LENGTH], seen(true.values)[~IS_LENGTH], atol=1e-9)
    np.testing.assert_allclose(cal_scaled[~IS_LENGTH], cal_right[~IS_LENGTH], atol=1e-9)
    np.testing.assert_allclose(cal_scaled[lengths], seen(true.values)[lengths] / s, atol=1e-6)
    # the figure moves by the print error (over its weights: 1/s - 1 of the true lengths)
    a, b = length_scale(right), length_scale(scaled)
    assert a.names == b.names == ("3.d", "3.a", "4.a", "5.d", "7.d")
    cols = [PARAMETER_NAMES.index(n) for n in a.names]
    L = nominal.values.ravel()[cols]
    expected = (1 / s - 1) * (L @ seen(true.values)[cols]) / (L @ L) * 1e6
    assert b.ppm - a.ppm == pytest.approx(expected, abs=1e-3)
    assert expected == pytest.approx((1 / s - 1) * 1e6, rel=0.01)   # about -0.5 %
    assert a.ppm == pytest.approx(length_scale(right, delta).true_ppm, abs=1e-3)


def test_a_uniformly_longer_arm_reads_as_its_scale(nominal, wam):
    rng = np.random.default_rng(5)
    true = nominal.values.copy()
    true[2:8, 1:3] *= 1.002                     # rows 2..7, d and a: 0.2 % longer
    from rmc.dh import DHTable

    q = random_q(wam, 40, rng)
    res = identify(nominal, q, forward_kinematics(DHTable(true), q), IdentifyOptions(),
                   wam.joint_limits_rad)
    ls = length_scale(res)
    assert ls.ppm == pytest.approx(2000.0, abs=1e-3)
    assert "+0.200 %" in ls.sentence() and "board.square_m" in ls.sentence()
    assert LengthScale.from_dict(ls.as_dict()) == ls


def test_the_length_scale_sigma_is_honest(nominal, wam):
    """Over seeds with pose noise, (figure - true figure) / sigma has unit RMS."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "relative",
                                         "consecutive")
    z = []
    for seed in range(40):
        rng = np.random.default_rng(500 + seed)
        delta = np.where(IS_ANGLE, rng.normal(0, 0.004, 36), rng.normal(0, 0.002, 36)) * keep
        q = random_q(wam, 40, rng)
        noise = transform(so3_exp(rng.normal(0, 5e-5, (40, 3))), rng.normal(0, 2e-4, (40, 3)))
        res = identify(nominal, q, forward_kinematics(nominal + delta, q) @ noise,
                       IdentifyOptions(), wam.joint_limits_rad)
        ls = length_scale(res, delta)
        z.append((ls.ppm - ls.true_ppm) / ls.std_ppm)
    z = np.array(z)
    print(f"length scale (figure - truth) / sigma over 40 seeds: RMS "
          f"{np.sqrt(np.mean(z ** 2)):.3f}, mean {np.mean(z):+.3f}")
    assert 0.75 < np.sqrt(np.mean(z ** 2)) < 1.3 and abs(np.mean(z)) < 0.5


@pytest.mark.parametrize("s, warned", [(1.0, False), (1.03, False), (35 / 30, True),
                                      (3.0, "no print")])
def test_a_gross_board_size_error_is_warned_of_a_printers_is_only_reported(nominal, wam, s,
                                                                          warned):
    """Beyond 5 % (squares of 35 mm stated as 30 mm: -14 %) the run warns (exit 4); a 3 %
    print scale stays within what real arms' length errors reach (the paper's Table II:
    -3.6 %) and is reported, not warned of."""
    from types import SimpleNamespace

    from rmc.pipeline import verdicts

    rng = np.random.default_rng(9)
    q = random_q(wam, 40, rng)
    T = _scaled_positions(forward_kinematics(nominal, q), s)
    res = identify(nominal, q, T, IdentifyOptions(), wam.joint_limits_rad)
    out = verdicts(res, SimpleNamespace(validation_before=None, validation_after=None))
    # within 1 %: 7.d also takes the share of n.d, which stays at nominal (above)
    assert length_scale(res).ppm == pytest.approx((1 / s - 1) * 1e6, rel=0.01, abs=1e-3)
    size = (f"the calibrated arm is {-length_scale(res).ppm / 1e4:.1f} % shorter than nominal "
            "as a whole (3.d, 3.a, 4.a, 5.d, 7.d)")
    assert [w for w in out if w.startswith("the calibrated arm")] == (
        [] if not warned else
        [size + ": no print of the board explains that, the fit itself is wrong"]
        if warned == "no print" else
        [size + ": is board.square_m the printed squares' size? Every identified length scales "
         "with it and no residual shows it; measure the print with a rule (docs/method.md "
         "§5.2)"])
