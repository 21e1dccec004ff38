"""The closed forms of rmc.geometry against independent routes to the same numbers."""

import numpy as np
import pytest

from rmc.geometry import skew, so3_exp, so3_left_jacobian_inv, so3_log


def left_jacobian_series(phi: np.ndarray, terms: int = 40) -> np.ndarray:
    """``Jl(phi) = sum_k [phi]x^k / (k+1)!``: the series, an independent route to Jl."""
    K = skew(phi)
    J, term = np.zeros((3, 3)), np.eye(3)
    fact = 1.0
    for k in range(terms):
        fact *= k + 1
        J += term / fact
        term = term @ K
    return J


def random_axis(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-6, 1e-5 * 0.999, 1e-5 * 1.001, 1e-3, 0.5, 2.0,
                                   np.pi - 1e-3, np.pi - 1e-5])
def test_inverse_left_jacobian_is_the_inverse_of_the_series(angle):
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    phi = angle * random_axis(rng)
    Jl = left_jacobian_series(phi)
    np.testing.assert_allclose(so3_left_jacobian_inv(phi) @ Jl, np.eye(3), atol=1e-9)


@pytest.mark.parametrize("angle", [1e-7, 1e-4, 0.3, 1.5, 2.8, np.pi - 2e-3])
def test_inverse_left_jacobian_equals_finite_differences_of_log(angle):
    # log(exp(eps) exp(phi)) = phi + Jl^-1(phi) eps + O(eps^2): central differences in eps
    rng = np.random.default_rng(7)
    phi = angle * random_axis(rng)
    R = so3_exp(phi)
    h = 1e-6
    J = np.zeros((3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        J[:, k] = (so3_log(so3_exp(e) @ R) - so3_log(so3_exp(-e) @ R)) / (2 * h)
    np.testing.assert_allclose(so3_left_jacobian_inv(phi), J, atol=2e-6)


def test_log_inverts_exp_near_zero_and_pi():
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-10, 1e-6, 1.0, np.pi - 1e-6, np.pi - 1e-3):
        phi = angle * random_axis(rng)
        back = so3_log(so3_exp(phi))
        np.testing.assert_allclose(so3_exp(back), so3_exp(phi), atol=1e-9)
        assert np.linalg.norm(back) == pytest.approx(angle, abs=1e-9)


def test_chi2_constants_of_the_outlier_test():
    from scipy.stats import chi2

    from rmc.robust import CHI2_6_MEDIAN, _chi2_6_isf

    assert CHI2_6_MEDIAN == pytest.approx(chi2.median(6), rel=1e-14)
    for p in (1e-3, 1e-6, 0.05):
        assert _chi2_6_isf(p) == pytest.approx(chi2.isf(p, 6), rel=1e-12)
