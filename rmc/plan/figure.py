"""Random baselines and the paper's Fig. 5 (kappa against the number of poses)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dataset import atomic_write_bytes
from .indices import REPORT_KEYS
from .pool import CandidatePool, _sequence_blocks, sequence_indices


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
    """`kappa_of_prefixes` of many sequences at once: one batched SVD per size.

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
    out = np.empty((len(seqs), len(sizes)))
    for j, n in enumerate(sizes):
        B = _sequence_blocks(pool, seqs[:, :n].T)                   # (pairs, draws, 6, L)
        B = np.moveaxis(B, 1, 0).reshape(len(seqs), -1, pool.n_params)
        s = np.clip(np.linalg.svd(B, compute_uv=False), 0.0, None)   # descending
        with np.errstate(divide="ignore"):
            out[:, j] = np.where(s[:, -1] > 0, s[:, 0] / s[:, -1], np.inf)
    return out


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



def plot_kappa_vs_poses(path: Path, curve: dict, *, index: str, mode: str, pairs: str,
                        n_candidates: int, random_draws: int) -> None:
    """kappa against the number of poses, random prefixes vs plans (Lu & Hayes Fig. 5).

    Parameters
    ----------
    path : Path
        The PNG written.
    curve : dict
        ``n_poses``, ``random_median``, ``random_p25``, ``random_p75`` (per N),
        ``planned_n_poses`` and ``planned`` (the planned sizes and their kappa).
    index, mode, pairs : str
        For the labels.
    n_candidates, random_draws : int
        For the labels.
    """
    from io import BytesIO

    from matplotlib.figure import Figure  # not pyplot: no backend or GUI machinery to load
    from matplotlib.ticker import MaxNLocator

    c = curve
    fig = Figure(figsize=(6.4, 4.2), dpi=120)
    ax = fig.subplots()
    ax.fill_between(c["n_poses"], c["random_p25"], c["random_p75"], color="tab:gray", alpha=0.3,
                    lw=0, label="random, 25-75 %")
    ax.plot(c["n_poses"], c["random_median"], color="tab:gray", lw=1.5,
            label=f"random: first N of a sequence (median of {random_draws})")
    ax.plot(c["planned_n_poses"], c["planned"], "o-", color="tab:blue", lw=1.5,
            label=f"planned for N ({index})")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("number of poses N")
    ax.set_ylabel("κ(J), identifiable columns, pool-scaled")
    ax.set_title(f"{mode} mode" + (f", {pairs} pairs" if mode == "relative" else "")
                 + f", {n_candidates} visible candidates")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    png = BytesIO()
    fig.savefig(png, format="png")
    atomic_write_bytes(path, png.getvalue())


__all__ = ["kappa_curve", "kappa_of_prefixes", "kappa_of_prefixes_batch", "plot_kappa_vs_poses",
           "random_indices", "random_sequences"]
