"""The paper's Fig. 5 (kappa against the number of poses): random baselines, the plans of the
figure's sizes (`plans_for_curve`: one search for all, the smaller ones warm-started from the
larger plans) and the plot (`rmc.kappa_plot`, importable without the planner)."""

from __future__ import annotations

import numpy as np

from ..identify import min_poses
from ..kappa_plot import plot_kappa_vs_poses
from .indices import REPORT_KEYS
from .pool import CandidatePool, _sequence_blocks, sequence_indices
from .search import (
    Plan,
    PlanOptions,
    _check_size,
    _exchange_sequence,
    _exchanged_set_in_travel_order,
    _greedy,
    _index_of_eigenvalues,
    _pair_gram,
    _plan_of,
    _refine,
    _Search,
    _sequence_objective,
    _start,
    _two_opt,
    one_blas_thread,
)


def random_sequences(n_pool: int, n_poses: int, draws: int, rng: np.random.Generator
                     ) -> np.ndarray:
    """``draws`` random orderings of ``n_poses`` distinct pool indices, shape (draws, n_poses)."""
    return np.stack([rng.choice(n_pool, n_poses, replace=False) for _ in range(draws)])


def random_indices(pool: CandidatePool, n_poses: int, draws: int, rng: np.random.Generator
                   ) -> dict[str, np.ndarray]:
    """O1..O5 and kappa of random pose sequences of the pool, per draw.

    Returns
    -------
    values : dict of arrays, shape (draws,)
    """
    seqs = random_sequences(len(pool), n_poses, draws, rng)
    rows = [sequence_indices(pool, q) for q in seqs]
    return {k: np.array([r[k] for r in rows]) for k in REPORT_KEYS}


def kappa_of_prefixes(pool: CandidatePool, sequence: np.ndarray, sizes: np.ndarray
                      ) -> np.ndarray:
    """kappa of the first N poses of a sequence, for each N in ``sizes`` (the paper's Fig. 5)."""
    return np.array([sequence_indices(pool, sequence[:n])["kappa"] for n in sizes])


def kappa_of_prefixes_batch(pool: CandidatePool, sequences: np.ndarray, sizes: np.ndarray
                            ) -> np.ndarray:
    """`kappa_of_prefixes` of many sequences at once, from the Gram matrices of the prefixes.

    A prefix's blocks are a prefix of the sequence's blocks (its pairs, or its poses), so the
    Gram matrices ``B^T B`` of all prefixes are one cumulative sum of the blocks' own, and kappa
    is ``sqrt(lambda_max / lambda_min)`` of them: one batched eigenvalue call for every size
    and draw. Squaring costs accuracy: kappa to about ``eps kappa^2`` relative (1e-11 at
    kappa ~ 400), far below what a median over random draws resolves.

    Parameters
    ----------
    pool : CandidatePool
    sequences : array of int, shape (draws, N)
    sizes : array of int, shape (k,)
        Prefix lengths, each <= N.

    Returns
    -------
    kappa : array, shape (draws, k)
        ``sigma_1 / sigma_L`` of each prefix's blocks (inf where sigma_L = 0).
    """
    seqs = np.asarray(sequences, dtype=int)
    sizes = np.asarray(sizes, dtype=int)
    B = _sequence_blocks(pool, seqs.T)                              # (blocks, draws, 6, L)
    G = np.cumsum(np.swapaxes(B, 2, 3) @ B, axis=0)                 # of the first k blocks
    blocks = sizes if pool.mode == "absolute" else sizes - 1
    lam = np.linalg.eigvalsh(G[blocks - 1])                         # (k, draws, L)
    lo, hi = np.clip(lam[..., 0], 0.0, None), lam[..., -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(lo > 0, np.sqrt(hi / lo), np.inf).T


def kappa_curve(pool: CandidatePool, random: np.ndarray, plans: dict, n_min: int,
                n_max: int) -> dict:
    """The data of the paper's Fig. 5: kappa of the first N poses of random sequences (median
    and quartiles per N) and kappa of the plan made for N, at the planned sizes.

    Parameters
    ----------
    pool : CandidatePool
    random : array of int, shape (draws, n_max)
        Random sequences of the pool.
    plans : dict
        Size -> `Plan` (`rmc.plan.search.plans_for_sizes`).
    n_min, n_max : int
        The range of N.

    Returns
    -------
    curve : dict
        ``n_poses``, ``random_median``, ``random_p25``, ``random_p75`` (lists over N) and
        ``planned_n_poses``, ``planned`` (the planned sizes and kappa of each plan).
    """
    sizes = np.arange(n_min, n_max + 1)
    prefix = kappa_of_prefixes_batch(pool, random, sizes)
    q25, q50, q75 = np.percentile(prefix, [25, 50, 75], axis=0)
    grid = sorted(plans)
    return {"n_poses": sizes.tolist(), "random_median": q50.tolist(),
            "random_p25": q25.tolist(), "random_p75": q75.tolist(),
            "planned_n_poses": [int(n) for n in grid],
            "planned": [float(sequence_indices(pool, plans[n].sequence)["kappa"])
                        for n in grid]}



def _drop_weakest(s: _Search, pool: CandidatePool, seq: list[int], n_poses: int) -> list[int]:
    """Remove poses one at a time, each time the one whose removal leaves the highest index,
    down to ``n_poses`` (consecutive pairs: the neighbours of a removed pose become a pair;
    star pairs: the reference stays)."""
    A = s.A
    seq = list(seq)
    while len(seq) > n_poses:
        B = A[seq]
        if pool.mode == "absolute":
            G = _pair_gram(B)
            Ms = G.sum(axis=0) - G
        elif pool.pairs == "star":
            G = _pair_gram(B[1:] - B[0])
            Ms = np.concatenate([np.full((1,) + G.shape[1:], -np.inf), G.sum(axis=0) - G])
        else:
            G = _pair_gram(B[1:] - B[:-1])                      # the edges (k, k+1)
            Ms = np.repeat(G.sum(axis=0)[None], len(seq), axis=0)
            Ms[1:] -= G
            Ms[:-1] -= G
            Ms[1:-1] += _pair_gram(B[2:] - B[:-2])              # the new edges (k-1, k+1)
        values = np.full(len(seq), -np.inf)
        ok = np.isfinite(Ms[:, 0, 0])
        values[ok] = _index_of_eigenvalues(np.linalg.eigvalsh(Ms[ok]), s.index)
        seq.pop(int(np.argmax(values)))
    return seq


def _polish(s: _Search, pool: CandidatePool, seq: list[int], selection: str) -> Plan:
    """One exchange pass (consecutive pairs: between two 2-opt orderings)."""
    if pool.mode == "relative" and pool.pairs == "consecutive":
        cur = _sequence_objective(s, seq)
        s.record(cur)
        seq, cur = _two_opt(s, seq, cur)
        seq, cur = _exchange_sequence(s, seq, cur, 1)
        seq, cur = _two_opt(s, seq, cur)
        ordering = "2-opt, one position-wise exchange pass, 2-opt, on the consecutive pairs"
    else:
        seq, ordering = _exchanged_set_in_travel_order(s, pool, seq, 1)
    return _plan_of(s, pool, seq, selection, ordering)


def plans_for_curve(pool: CandidatePool, n_poses: int, sizes,
                    options: PlanOptions | None = None) -> dict[int, Plan]:
    """The plan for ``n_poses`` (the one `plan_poses` gives) and quicker plans for smaller
    sizes, for the kappa-vs-poses figure.

    One search and one greedy order serve all sizes (`plans_for_sizes`). Going down from
    ``n_poses``, each size starts from the plan of the next larger one less its weakest poses
    (`_drop_weakest`) and gets one exchange pass (with 2-opt for consecutive pairs) instead of
    the full exchange: a good set less a few poses is close to a good smaller set. Near the
    minimum pose count (up to two above it) a subset of a larger plan is a poor start (each of
    the few poses must cover many directions), and a full plan from the greedy start is cheap
    there: those sizes are planned as `plan_poses` does. On the WAM (40 of 2000 candidates)
    kappa stays within 5 % of a full plan at every size (tests/rmc/test_plan.py).

    Parameters
    ----------
    pool : CandidatePool
    n_poses : int
        The plan's size (the largest).
    sizes : sequence of int
        Further sizes, each <= ``n_poses``.
    options : PlanOptions, optional
        Default ``PlanOptions()``.

    Returns
    -------
    plans : dict
        Size -> Plan, ``n_poses`` included.
    """
    options = options or PlanOptions()
    sizes = sorted({int(n) for n in sizes} - {int(n_poses)}, reverse=True)
    _check_size(pool, n_poses)
    for n in sizes:
        _check_size(pool, n)
        if n > n_poses:
            raise ValueError(f"curve size {n} exceeds the plan's {n_poses} poses")
    scratch = min_poses(pool.n_params, pool.mode, pool.pairs) + 2
    with one_blas_thread():
        s = _Search(pool, options)
        order = _greedy(s, n_poses, centred=pool.mode != "absolute")
        X, selection = _start(s, pool, order)
        plans = {n_poses: _refine(s, pool, X, options, selection)}
        seq = plans[n_poses].sequence.tolist()
        for n in sizes:
            sn = s.fork()
            if n <= scratch:
                X, selection = _start(sn, pool, order[:n])
                plans[n] = _refine(sn, pool, X, options, selection)
                continue
            seq = _drop_weakest(sn, pool, seq, n)
            plans[n] = _polish(sn, pool, seq, f"the plan for more poses less its weakest, "
                                               f"down to {n}")
            seq = plans[n].sequence.tolist()
    return plans


__all__ = ["kappa_curve", "kappa_of_prefixes", "kappa_of_prefixes_batch", "plans_for_curve",
           "plot_kappa_vs_poses", "random_indices", "random_sequences"]
