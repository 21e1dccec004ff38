"""rmc.metrics.sigma_check: the identified errors against the injected ones in their own sigma."""

import numpy as np
import pytest

from rmc.dh import PARAMETER_NAMES
from rmc.metrics import sigma_check


def test_duplicates_summed_joint_terms_by_name_and_the_rest_left_out():
    names = PARAMETER_NAMES + ("2.compliance", "1.ratio", "fx")
    n = len(names)
    identified = np.ones(n, bool)
    identified[[PARAMETER_NAMES.index("n.theta"), PARAMETER_NAMES.index("b.d")]] = False
    injected = np.zeros(36)
    injected[PARAMETER_NAMES.index("n.theta")] = 0.01
    injected[PARAMETER_NAMES.index("7.theta")] = 0.02
    error = np.zeros(n)
    std = np.full(n, 1e-3)
    k7 = PARAMETER_NAMES.index("7.theta")
    error[k7] = 0.03 + 2e-3                       # n.theta's error lands on 7.theta: z = +2
    error[36] = 5e-5 - 3.5e-5                     # 2.compliance: truth 5e-5, sigma 1e-5: z = -3.5
    std[36] = 1e-5
    error[37] = error[38] = 1.0                   # no truth: not compared
    std[~identified] = np.nan
    c = sigma_check(names, error, std, identified, injected, {"2.compliance": 5e-5})
    z = np.zeros(35)                              # 34 identified DH terms and 2.compliance
    z[0], z[1] = 2.0, -3.5
    assert c.n == 35
    assert c.normalised_rms == pytest.approx(np.sqrt(np.mean(z**2)))
    assert c.within_3sigma == pytest.approx(34 / 35)
    assert (c.worst_name, c.worst_z) == ("2.compliance", pytest.approx(-3.5))


def test_nothing_to_compare_is_none():
    names = PARAMETER_NAMES
    assert sigma_check(names, np.zeros(36), np.full(36, np.nan), np.zeros(36, bool),
                       np.zeros(36)) is None
