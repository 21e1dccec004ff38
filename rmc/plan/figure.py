"""Random baselines and the paper's Fig. 5 (kappa against the number of poses)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .indices import REPORT_KEYS
from .pool import CandidatePool, sequence_indices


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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    c = curve
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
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
    fig.savefig(path)
    plt.close(fig)


__all__ = ["kappa_of_prefixes", "plot_kappa_vs_poses", "random_indices", "random_sequences"]
