"""The candidate pool: per-pose identification blocks, and the information of a pose sequence.

At zero residual the information ``J^T J`` of a pose set is a sum of rank-6 terms built from one
world-frame block per pose, ``A_j = [dp_j ; dphi_j]`` (6 x L, the board's velocity and angular
velocity per unit parameter, `rmc.kinematics.board_twists`, on the identifiable columns; the
rotation rows of J are ``A_j``'s rotated into a pose frame, which ``J^T J`` does not see)::

    absolute        J^T J = sum_j A_j^T A_j
    relative star   J^T J = sum_j (A_j - A_r)^T (A_j - A_r)        reference r = pose 0
    consecutive     J^T J = sum_k (A_{s(k+1)} - A_{s(k)})^T (...)  order s matters

Every column is divided by a scale fixed once from the pool (its RMS norm per pose, absolute,
or per random pair of poses, relative: ``E|A_i - A_j|^2 = 2 Var``), so that indices of sets
drawn from one pool compare.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..dh import DHTable
from ..identify import structural_identifiability
from ..residuals import (
    MODES,
    PAIRINGS,
    Mode,
    Pairs,
    board_twists,
    identification_jacobian,
    pair_indices,
)
from .indices import indices_from_singular_values, observability_indices


@dataclass(frozen=True)
class CandidatePool:
    """Per-candidate identification blocks on the identifiable parameters, scaled.

    Attributes
    ----------
    q_rad : array, shape (n, 7)
    mode : {'relative', 'absolute'}
    pairs : {'consecutive', 'star'}
    keep : array of bool, shape (36,)
        The identifiable parameters (structural).
    scale : array, shape (L,)
        Column scale (m or rad per unit of the scaled column): the RMS norm of a column over
        the pool, per pose (absolute) or per random pair of poses (relative).
    A : array, shape (n, 6, L)
        ``[dp ; dphi]`` of each candidate (world frame, per unit parameter) divided by
        ``scale``: the rows one pose adds to J, up to the rotation of the last three.
    """

    q_rad: np.ndarray
    mode: str
    pairs: str
    keep: np.ndarray
    scale: np.ndarray
    A: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.q_rad.shape[0])

    @property
    def n_params(self) -> int:
        return int(self.A.shape[2])


#: Per-pose blocks ``[dp ; dphi]`` (n, 6, 36) of the board per unit parameter, world frame.
world_blocks = board_twists


def candidate_pool(dh: DHTable, q_rad: np.ndarray, mode: Mode = "relative",
                   pairs: Pairs = "consecutive", keep: np.ndarray | None = None,
                   joint_limits_rad: np.ndarray | None = None) -> CandidatePool:
    """Precompute the scaled blocks of a candidate pool.

    Parameters
    ----------
    dh : DHTable
    q_rad : array, shape (n, 7)
    mode, pairs
        As in `rmc.residuals.identification_jacobian`.
    keep : array of bool, shape (36,), optional
        Parameters to keep; by default the structural identifiability of ``mode`` and
        ``pairs`` at ``joint_limits_rad`` (then required).
    """
    if mode not in MODES or pairs not in PAIRINGS:
        raise ValueError(f"mode must be one of {MODES} and pairs one of {PAIRINGS}, "
                         f"got {mode!r}, {pairs!r}")
    q = np.asarray(q_rad, dtype=float)
    if keep is None:
        if joint_limits_rad is None:
            raise ValueError("candidate_pool needs keep or joint_limits_rad")
        keep, _ = structural_identifiability(dh, joint_limits_rad, mode, pairs)
    keep = np.asarray(keep, dtype=bool)
    A = world_blocks(dh, q)[:, :, keep]
    if mode == "absolute":
        ms = np.mean(np.sum(A**2, axis=1), axis=0)
    else:  # E|A_i - A_j|^2 over independent pairs = 2 Var
        ms = 2.0 * np.mean(np.sum((A - A.mean(axis=0)) ** 2, axis=1), axis=0)
    scale = np.sqrt(ms)
    scale = np.where(scale > 0, scale, 1.0)
    return CandidatePool(q, mode, pairs, keep, scale, A / scale)


def sequence_information(pool: CandidatePool, sequence: np.ndarray) -> np.ndarray:
    """``J^T J`` (scaled, identifiable columns) of an ordered pose set at zero residual.

    Parameters
    ----------
    pool : CandidatePool
    sequence : array of int, shape (N,)
        Pool indices in measurement order (star: the first is the reference).

    Returns
    -------
    M : array, shape (L, L)
    """
    B = _sequence_blocks(pool, np.asarray(sequence, dtype=int))
    return np.einsum("kri,krj->ij", B, B)


def _sequence_blocks(pool: CandidatePool, seq: np.ndarray) -> np.ndarray:
    A = pool.A[seq]
    if pool.mode == "absolute":
        return A
    ij = pair_indices(len(seq), pool.pairs)
    return A[ij[:, 1]] - A[ij[:, 0]]


def _rows(mode: str, n_poses: int) -> int:
    return 6 * n_poses if mode == "absolute" else 6 * (n_poses - 1)


def sequence_indices(pool: CandidatePool, sequence: np.ndarray) -> dict[str, float]:
    """O1..O5 and kappa of an ordered pose set from the pool's blocks (the planner's view)."""
    seq = np.asarray(sequence, dtype=int)
    B = _sequence_blocks(pool, seq).reshape(-1, pool.n_params)
    return indices_from_singular_values(np.linalg.svd(B, compute_uv=False),
                                        _rows(pool.mode, len(seq)))


def jacobian_indices(dh: DHTable, q_rad: np.ndarray, mode: Mode, pairs: Pairs,
                     keep: np.ndarray, scale: np.ndarray) -> dict[str, float]:
    """O1..O5 and kappa of the identification Jacobian of ``q_rad`` (in order).

    Computed from `rmc.residuals.identification_jacobian` (not from the planner's blocks) on
    the ``keep`` columns divided by ``scale``; also ``kappa_unit_columns`` (each column of this
    J scaled to unit norm, as `rmc.identify` reports ``condition_number_scaled``) and
    ``kappa_raw`` (m and rad columns).
    """
    J = identification_jacobian(dh, np.asarray(q_rad, float), mode=mode, pairs=pairs)[:, keep]
    out = observability_indices(J / scale)
    norms = np.linalg.norm(J, axis=0)
    out["kappa_unit_columns"] = observability_indices(J / np.where(norms > 0, norms, 1))["kappa"]
    out["kappa_raw"] = observability_indices(J)["kappa"]
    return out



__all__ = ["CandidatePool", "candidate_pool", "jacobian_indices", "sequence_indices",
           "sequence_information", "world_blocks"]
