"""Pose planning: observability indices, the pool's fast information, greedy + exchange."""

import numpy as np
import pytest

from conftest import load_config
from rmc.camera import BoardSpec, CameraIntrinsics
from rmc.dh import forward_kinematics
from rmc.exceptions import ConfigError
from rmc.plan import (
    INDICES,
    PlanOptions,
    candidate_pool,
    indices_from_singular_values,
    jacobian_indices,
    kappa_of_prefixes,
    kappa_of_prefixes_batch,
    observability_indices,
    plan_poses,
    plans_for_curve,
    plans_for_sizes,
    random_indices,
    random_sequences,
    refine,
    sample_candidates,
    sequence_indices,
    sequence_information,
)
from rmc.plan.indices import _index_gradient, _index_of_eigenvalues
from rmc.residuals import identification_jacobian
from rmc.visibility import ViewLimits, visible

MODES = [("relative", "consecutive"), ("relative", "star"), ("absolute", "consecutive")]


@pytest.fixture(scope="module")
def camera() -> CameraIntrinsics:
    c = load_config("camera/default.yaml")
    return CameraIntrinsics.from_fovy(c["width"], c["height"], c["fovy_deg"])


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    b = load_config("board/default.yaml")
    return BoardSpec(b["cols"], b["rows"], b["square_m"])


@pytest.fixture(scope="module")
def q_pool(nominal, wam, camera, board) -> np.ndarray:
    return sample_candidates(nominal, wam.joint_limits_rad, camera, board, 1000,
                             np.random.default_rng(7))


@pytest.fixture(scope="module")
def pools(nominal, wam, q_pool):
    return {mp: candidate_pool(nominal, q_pool, *mp, joint_limits_rad=wam.joint_limits_rad)
            for mp in MODES}


# ----------------------------------------------------------------------------- indices
def test_indices_against_hand_computation():
    # singular values 4, 2, 1 of a 5x3 matrix, hidden behind random rotations
    rng = np.random.default_rng(0)
    U = np.linalg.qr(rng.normal(size=(5, 5)))[0][:, :3]
    V = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    J = U @ np.diag([4.0, 2.0, 1.0]) @ V.T
    got = observability_indices(J)
    assert got["O1"] == pytest.approx(8 ** (1 / 3) / np.sqrt(5))   # (4*2*1)^(1/3) / sqrt(m)
    assert got["O2"] == pytest.approx(1 / 4)                      # sigma_L / sigma_1
    assert got["O3"] == pytest.approx(1.0)                        # sigma_L
    assert got["O4"] == pytest.approx(1 / 4)                      # sigma_L^2 / sigma_1
    assert got["O5"] == pytest.approx(1 / (1 / 4 + 1 / 2 + 1))    # 4/7
    assert got["kappa"] == pytest.approx(4.0)


def test_indices_of_a_rank_deficient_matrix_are_zero():
    got = indices_from_singular_values(np.array([3.0, 1.0, 0.0]), 6)
    assert all(got[k] == 0.0 for k in INDICES) and got["kappa"] == np.inf


@pytest.mark.parametrize("index", INDICES)
def test_fast_indices_from_eigenvalues_agree(index):
    s = np.array([5.0, 3.0, 0.7, 0.2])
    lam = np.sort(s**2)
    # the planner's objective is the index with m = 1
    assert _index_of_eigenvalues(lam, index) == pytest.approx(
        indices_from_singular_values(s, 1)[index])


@pytest.mark.parametrize("index", INDICES)
def test_screening_gradient_is_the_derivative(index):
    lam = np.array([0.04, 0.5, 2.0, 9.0, 25.0])
    h = 1e-7
    numeric = [(_index_of_eigenvalues(lam + h * e, index) - _index_of_eigenvalues(lam - h * e,
                index)) / (2 * h) for e in np.eye(lam.size)]
    np.testing.assert_allclose(_index_gradient(lam, index), numeric, rtol=1e-5, atol=1e-9)


# ----------------------------------------------------------------------------- the pool
@pytest.mark.parametrize("mode,pairs", MODES)
def test_pool_information_is_the_jacobians(nominal, pools, q_pool, mode, pairs):
    pool = pools[(mode, pairs)]
    seq = np.random.default_rng(1).choice(len(pool), 12, replace=False)
    J = identification_jacobian(nominal, q_pool[seq], mode=mode, pairs=pairs)[:, pool.keep]
    Js = J / pool.scale
    np.testing.assert_allclose(sequence_information(pool, seq), Js.T @ Js, rtol=1e-10,
                               atol=1e-10 * np.abs(Js.T @ Js).max())
    fast = sequence_indices(pool, seq)
    exact = jacobian_indices(nominal, q_pool[seq], mode, pairs, pool.keep, pool.scale)
    for k in fast:
        assert fast[k] == pytest.approx(exact[k], rel=1e-8)
    assert pool.n_params == {"relative": 31, "absolute": 34}[mode]


# ----------------------------------------------------------------------------- candidates
def test_candidates_are_visible_inside_the_margin_and_not_occluded(nominal, wam, camera, board):
    calls = []

    def occluded(q):  # a stand-in for the ray cast: joint 1 on the negative side is hidden
        calls.append(q.copy())
        return q[:, 0] < 0.0

    q = sample_candidates(nominal, wam.joint_limits_rad, camera, board, 200,
                          np.random.default_rng(3), ViewLimits(joint_margin_rad=0.2),
                          occluded=occluded)
    assert q.shape == (200, 7)
    assert visible(forward_kinematics(nominal, q), camera, board).all()
    lo, hi = wam.joint_limits_rad.T
    assert np.all(q >= lo + 0.2) and np.all(q <= hi - 0.2)
    assert np.all(q[:, 0] >= 0.0)
    # the callback only sees views that passed the geometric test
    seen = np.concatenate(calls)
    assert visible(forward_kinematics(nominal, seen), camera, board).all()


@pytest.mark.parametrize("setup,remedy", [("eye_to_hand", r"move the camera \(camera\.position"),
                                          ("eye_in_hand", r"move the board \(board\.placement")])
def test_an_impossible_view_raises_and_names_what_to_change(nominal, wam, camera, board,
                                                           setup, remedy):
    # the fixed camera is moved, the wrist camera's fixed board is (and its keys are named)
    with pytest.raises(ConfigError, match=r"only 0 of 10 usable views in 24576 random "
                       r"configurations: relax the view limits \(poses\.margin_px, "
                       r"poses\.max_angle_deg\) or " + remedy):
        sample_candidates(nominal, wam.joint_limits_rad, camera, board, 10,
                          np.random.default_rng(0), ViewLimits(max_angle_rad=1e-6),
                          max_draws=20_000, setup=setup)


# ----------------------------------------------------------------------------- planning
@pytest.mark.parametrize("mode,pairs", MODES)
def test_plan_halves_kappa_of_random_sets_and_stays_visible(nominal, pools, camera, board,
                                                            mode, pairs):
    pool = pools[(mode, pairs)]
    plan = plan_poses(pool, 15)
    kappa = sequence_indices(pool, plan.sequence)["kappa"]
    rand = random_indices(pool, 15, 50, np.random.default_rng(5))
    assert kappa <= 0.5 * np.median(rand["kappa"])
    assert plan.index == "O4" and plan.value > np.max(rand["O4"])  # beats every random draw
    assert len(set(plan.sequence.tolist())) == 15
    np.testing.assert_array_equal(plan.q_rad, pool.q_rad[plan.sequence])
    assert visible(forward_kinematics(nominal, plan.q_rad), camera, board).all()


@pytest.mark.parametrize("index", INDICES)
def test_every_index_is_raised_above_random_sets(pools, index):
    pool = pools[("relative", "consecutive")]
    plan = plan_poses(pool, 12, PlanOptions(index=index))
    rand = random_indices(pool, 12, 30, np.random.default_rng(6))
    assert sequence_indices(pool, plan.sequence)[index] > np.max(rand[index])


@pytest.mark.parametrize("mode,pairs", MODES)
def test_exchange_never_decreases_the_index(pools, mode, pairs):
    pool = pools[(mode, pairs)]
    rng = np.random.default_rng(11)
    for index in ("O1", "O3"):
        start = rng.choice(len(pool), 10, replace=False)
        before = sequence_indices(pool, start)[index]
        plan = refine(pool, start, PlanOptions(index=index))
        assert np.all(np.diff(plan.history) >= 0)
        after = sequence_indices(pool, plan.sequence)[index]
        assert after >= before
        assert plan.moves > 0 and after > before                 # random starts do improve
    # and after the greedy start of a full plan
    plan = plan_poses(pool, 10, PlanOptions(index="O2"))
    assert plan.history.size > 1 and np.all(np.diff(plan.history) >= 0)
    assert plan.value == pytest.approx(plan.history[-1])


@pytest.mark.parametrize("mode,pairs", [("absolute", "consecutive"), ("relative", "consecutive")])
def test_no_single_swap_improves_an_exhaustive_exchange(nominal, wam, q_pool, mode, pairs):
    pool = candidate_pool(nominal, q_pool[:150], mode, pairs,
                          joint_limits_rad=wam.joint_limits_rad)
    options = PlanOptions(index="O1", screen=len(pool), rel_tol=1e-6)
    plan = plan_poses(pool, 8, options)
    best = sequence_indices(pool, plan.sequence)["O1"]
    seq = plan.sequence.tolist()
    outside = np.setdiff1d(np.arange(len(pool)), seq)
    for p in range(len(seq)):
        for c in outside:
            trial = seq[:p] + [int(c)] + seq[p + 1:]
            assert sequence_indices(pool, trial)["O1"] <= best * (1 + 1e-6)


def test_too_few_poses_raise(pools):
    with pytest.raises(ConfigError, match="at least 7"):
        plan_poses(pools[("relative", "consecutive")], 6)
    with pytest.raises(ValueError, match="plan.index: expected one of O1, O2, O3, O4, O5, got "
                                         "'O6'"):
        PlanOptions(index="O6")


# ----------------------------------------------------------------------------- the figure
@pytest.mark.parametrize("mode,pairs", MODES)
def test_curve_plans_are_as_good_as_plans_from_scratch(pools, mode, pairs):
    # plans_for_curve warm-starts the smaller sizes from the larger plans; a full plan for
    # each size (plan_poses) is the reference: kappa within 5 %, and the largest plan is
    # exactly plan_poses's
    pool = pools[(mode, pairs)]
    sizes = [8, 10, 13, 16]
    fast = plans_for_curve(pool, 20, sizes)
    assert sorted(fast) == [8, 10, 13, 16, 20]
    np.testing.assert_array_equal(fast[20].sequence, plan_poses(pool, 20).sequence)
    for n in sizes:
        assert len(set(fast[n].sequence.tolist())) == n
        scratch = sequence_indices(pool, plan_poses(pool, n).sequence)["kappa"]
        assert sequence_indices(pool, fast[n].sequence)["kappa"] <= 1.05 * scratch, n


def test_plans_for_sizes_are_the_plans_of_each_size(pools):
    # one greedy order serves all sizes: each plan is the one plan_poses makes alone
    pool = pools[("relative", "star")]
    plans = plans_for_sizes(pool, [9, 7, 12])
    for n in (7, 9, 12):
        np.testing.assert_array_equal(plans[n].sequence, plan_poses(pool, n).sequence)


def test_bounded_evaluation_picks_what_evaluating_every_candidate_picks(pools):
    # _Search._values prunes candidates by a bound; the full evaluation is the reference
    from rmc.plan.search import _Search
    pool = pools[("relative", "consecutive")]
    s = _Search(pool, PlanOptions(index="O4"))
    rng = np.random.default_rng(4)
    for _ in range(20):
        seq = rng.choice(len(pool), 15, replace=False)
        M0 = sequence_information(pool, seq[1:])
        short = rng.choice(len(pool), 64, replace=False)
        Ms = M0 + s.P[short]
        _, _, V = s._screen_weights(M0)
        full = _index_of_eigenvalues(np.linalg.eigvalsh(Ms), "O4")
        bounded = s._values(Ms.__getitem__, len(Ms), V)
        assert np.argmax(bounded) == np.argmax(full)
        assert bounded.max() == full.max()
        kept = bounded > 0
        np.testing.assert_array_equal(bounded[kept], full[kept])


def test_best_update_is_the_best_of_every_candidate_formed_in_full(pools):
    # best_update bounds the candidates from A_c [V_r, v] and forms M only for those it
    # evaluates; the reference forms M0 + sum_k w_k (A_c - a_k)^T (A_c - a_k) for each
    from rmc.plan.search import _Search
    pool = pools[("relative", "consecutive")]
    s = _Search(pool, PlanOptions(index="O4", screen=64))
    rng = np.random.default_rng(5)
    for _ in range(10):
        seq = rng.choice(len(pool), 16, replace=False)
        M0 = sequence_information(pool, seq[2:])
        anchors, w = pool.A[seq[:2]], np.array([1.0, 1.0])
        allowed = np.zeros(len(pool), dtype=bool)
        allowed[rng.choice(len(pool), 60, replace=False)] = True   # all of them shortlisted
        allowed[seq] = False
        c, value = s.best_update(M0, anchors, w, allowed)
        cands = np.flatnonzero(allowed)
        D = pool.A[cands][:, None] - anchors[None]                  # (k, 2, 6, L)
        Ms = M0 + np.einsum("j,kjri,kjrl->kil", w, D, D)
        full = _index_of_eigenvalues(np.linalg.eigvalsh(Ms), "O4")
        assert c == cands[np.argmax(full)]
        assert value == pytest.approx(full.max(), rel=1e-12)


def test_prefix_kappa_in_one_batch_is_the_one_by_one(pools):
    pool = pools[("relative", "consecutive")]
    seqs = random_sequences(len(pool), 12, 5, np.random.default_rng(8))
    sizes = np.arange(7, 13)
    batch = kappa_of_prefixes_batch(pool, seqs, sizes)
    one = np.array([kappa_of_prefixes(pool, q, sizes) for q in seqs])
    # the batch squares J (Gram matrices): kappa to ~eps kappa^2 of the SVD's
    np.testing.assert_allclose(batch, one, rtol=1e-15 * one.max() ** 2 + 1e-14)
