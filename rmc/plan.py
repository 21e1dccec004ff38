"""Calibration pose planning: observability indices and their maximisation over a pool.

The identification Jacobian ``J`` (DESIGN.md §3) of a pose set decides how well the set
identifies the parameters. Its singular values ``sigma_1 >= ... >= sigma_L`` on the
*identifiable* parameters (the structural keep mask, `rmc.identify.structural_identifiability`),
with every column divided by a scale fixed once from the candidate pool, give the observability
indices of Sun & Hollerbach ("Observability index selection for robot calibration", ICRA 2008)::

    O1 = (sigma_1 ... sigma_L)^(1/L) / sqrt(m)       Borm & Menq; D-optimality
    O2 = sigma_L / sigma_1 = 1 / kappa               inverse condition number
    O3 = sigma_L                                     minimum singular value (Nahvi); E-opt.
    O4 = sigma_L^2 / sigma_1                         noise amplification index (Nahvi & Hollerbach)
    O5 = 1 / (1/sigma_1 + ... + 1/sigma_L)           Sun & Hollerbach; related to A-optimality

(``m`` = rows of J.) At zero residual the information ``J^T J`` of a set is a sum of 6x6-rank
terms built from one world-frame block per pose, ``A_j = [dp_j ; dphi_j]`` (6 x L, the board's
velocity and angular velocity per unit parameter; the rotation rows of J are ``A_j``'s rotated
into a pose frame, which ``J^T J`` does not see):

    absolute        J^T J = sum_j A_j^T A_j
    relative star   J^T J = sum_j (A_j - A_r)^T (A_j - A_r)        reference r = pose 0
    consecutive     J^T J = sum_k (A_{s(k+1)} - A_{s(k)})^T (...)  order s matters

So adding or swapping a pose is a rank-6 (consecutive: rank-12) update of ``J^T J``. The planner
draws candidates that the camera sees (`sample_candidates`), precomputes their blocks
(`candidate_pool`), selects greedily and refines by exchange (DETMAX-like: swap a selected pose
for a candidate whenever that raises the chosen index, until no swap does). A swap is screened
over all candidates at once (D-optimal gain and the index's first-order gain, both from one
eigen-decomposition of the information without the removed pose) and the best few are evaluated
exactly. In relative mode the greedy start uses the centred information
``sum_j (A_j - mean A)^T (...)``, which needs neither a reference nor an order (half the expected
information of a random order of consecutive pairs); star pairs then take the best member as the
reference and exchange with it fixed (and the reference itself); consecutive pairs are ordered by
2-opt on the true consecutive index, alternating with position-wise exchange.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from .camera import BoardSpec, CameraIntrinsics
from .dh import DHTable, forward_kinematics
from .exceptions import ConfigError
from .identify import min_poses, structural_identifiability
from .residuals import (
    MODES,
    PAIRINGS,
    Mode,
    Pairs,
    board_twists,
    identification_jacobian,
    pair_indices,
)
from .setup import camera_view
from .visibility import facing_angle_rad, visible

INDICES: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
#: Keys of an index report: the five indices and the condition number (pool-scaled columns).
REPORT_KEYS: tuple[str, ...] = INDICES + ("kappa",)


# ----------------------------------------------------------------------------- indices
def indices_from_singular_values(s: np.ndarray, m: int) -> dict[str, float]:
    """The five observability indices and kappa from singular values.

    Parameters
    ----------
    s : array, shape (L,)
        Singular values of the (scaled, identifiable-column) Jacobian, any order.
    m : int
        Rows of the Jacobian (equations).

    Returns
    -------
    indices : dict
        ``O1..O5`` and ``kappa = sigma_1/sigma_L`` (inf when sigma_L = 0).
    """
    s = np.sort(np.clip(np.asarray(s, dtype=float), 0.0, None))[::-1]
    if s.size == 0:
        raise ValueError("no singular values")
    s1, sL = s[0], s[-1]
    with np.errstate(divide="ignore"):
        o1 = float(np.exp(np.mean(np.log(s))) / np.sqrt(m)) if sL > 0 else 0.0
        return {"O1": o1,
                "O2": float(sL / s1) if s1 > 0 else 0.0,
                "O3": float(sL),
                "O4": float(sL**2 / s1) if s1 > 0 else 0.0,
                "O5": float(1.0 / np.sum(1.0 / s)) if sL > 0 else 0.0,
                "kappa": float(s1 / sL) if sL > 0 else float("inf")}


def observability_indices(J: np.ndarray) -> dict[str, float]:
    """`indices_from_singular_values` of a Jacobian as it is (no column selection or scaling).

    Parameters
    ----------
    J : array, shape (m, L)
    """
    J = np.asarray(J, dtype=float)
    return indices_from_singular_values(np.linalg.svd(J, compute_uv=False), J.shape[0])


def _index_of_eigenvalues(lam: np.ndarray, index: str) -> np.ndarray:
    """Index (with m = 1) of information eigenvalues ``lam`` (..., L), ascending (eigvalsh)."""
    lam = np.clip(lam, 0.0, None)
    lo, hi = lam[..., 0], lam[..., -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        if index == "O1":
            v = np.exp(0.5 * np.mean(np.log(lam), axis=-1))
        elif index == "O2":
            v = np.sqrt(lo / hi)
        elif index == "O3":
            v = np.sqrt(lo)
        elif index == "O4":
            v = lo / np.sqrt(hi)
        elif index == "O5":
            v = 1.0 / np.sum(1.0 / np.sqrt(lam), axis=-1)
        else:
            raise ValueError(f"index must be one of {INDICES}, got {index!r}")
    return np.where(lo > 0, np.nan_to_num(v, nan=0.0), 0.0)


def _index_gradient(lam: np.ndarray, index: str) -> np.ndarray:
    """d index / d lambda_i at eigenvalues ``lam`` (L,), ascending, all > 0 (m = 1)."""
    g = np.zeros_like(lam)
    lo, hi = lam[0], lam[-1]
    if index == "O1":
        g = np.exp(0.5 * np.mean(np.log(lam))) / (2 * lam.size * lam)
    elif index == "O2":
        g[0], g[-1] = 0.5 / np.sqrt(lo * hi), -0.5 * np.sqrt(lo) / hi**1.5
    elif index == "O3":
        g[0] = 0.5 / np.sqrt(lo)
    elif index == "O4":
        g[0], g[-1] = 1.0 / np.sqrt(hi), -0.5 * lo / hi**1.5
    elif index == "O5":
        g = 0.5 * lam**-1.5 / np.sum(lam**-0.5) ** 2
    return g


# ----------------------------------------------------------------------------- candidates
def sample_candidates(dh: DHTable, joint_limits_rad: np.ndarray, camera: CameraIntrinsics,
                      board: BoardSpec, n: int, rng: np.random.Generator, *,
                      margin_rad: float = 0.1, margin_px: float = 20.0,
                      max_angle_rad: float = float(np.deg2rad(60.0)),
                      occluded: Callable[[np.ndarray], np.ndarray] | None = None,
                      max_draws: int = 2_000_000, batch: int = 8192,
                      setup: str = "eye_to_hand") -> np.ndarray:
    """Random joint configurations whose board view is usable.

    Drawn uniformly inside the joint limits less ``margin_rad``; kept when the checkered area
    (its outline and every inner corner) projects into the image at least ``margin_px`` from
    the border and the printed face turns towards the camera within ``max_angle_rad``
    (`rmc.visibility.visible`), and, when given, ``occluded`` says the view is clear.

    Parameters
    ----------
    dh : DHTable
        The model the views are predicted with (the nominal one).
    joint_limits_rad : array, shape (7, 2)
    camera : CameraIntrinsics
    board : BoardSpec
    n : int
        Candidates wanted.
    rng : numpy.random.Generator
    margin_rad, margin_px, max_angle_rad : float
    occluded : callable, optional
        ``occluded(q_rad (k, 7)) -> bool array (k,)``, True where something hides the board
        (or the configuration is otherwise unusable, e.g. hits the floor). Called only on views
        that pass the geometric test.
    max_draws : int
        Give up (`ConfigError`) after this many random configurations.
    batch : int
        Configurations drawn per round.
    setup : {'eye_to_hand', 'eye_in_hand'}
        What ``dh`` describes (`rmc.setup`): for eye-in-hand the camera in the board frame,
        whose inverse is the view tested.

    Returns
    -------
    q_rad : array, shape (n, 7)
        In the order drawn.
    """
    lo, hi = np.asarray(joint_limits_rad, dtype=float).T
    lo, hi = lo + margin_rad, hi - margin_rad
    if np.any(lo >= hi):
        raise ConfigError(f"joint margin {margin_rad} rad leaves an empty joint range")
    if n < 1:
        raise ConfigError(f"number of candidates must be >= 1, got {n}")
    kept: list[np.ndarray] = []
    count, drawn = 0, 0
    while count < n:
        if drawn >= max_draws:
            raise ConfigError(f"only {count} of {n} usable views in {drawn} random "
                              "configurations: relax the view limits or move the camera")
        q = rng.uniform(lo, hi, (batch, lo.size))
        drawn += batch
        T = camera_view(setup, forward_kinematics(dh, q))  # the camera's view (rmc.setup)
        # the facing test is cheap and removes most draws before the projection
        facing = facing_angle_rad(T, board) <= max_angle_rad
        q, T = q[facing], T[facing]
        q = q[visible(T, camera, board, margin_px=margin_px, max_angle_rad=max_angle_rad)]
        if occluded is not None and len(q):
            q = q[~np.asarray(occluded(q), dtype=bool)]
        kept.append(q[: n - count])
        count += len(kept[-1])
    return np.concatenate(kept)


# ----------------------------------------------------------------------------- the pool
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


# ----------------------------------------------------------------------------- the search
@dataclass(frozen=True)
class PlanOptions:
    """Settings of the pose planner.

    Attributes
    ----------
    index : {'O1', 'O2', 'O3', 'O4', 'O5'}
        The observability index maximised. The default, O4 (Nahvi & Hollerbach's noise
        amplification index ``sigma_L^2 / sigma_1``), raises the weakest direction and lowers
        kappa at once; on the WAM it gives the lowest or nearly the lowest kappa of the five
        and an O1 within about 10 % of the O1-optimal plan (docs/planning.md).
    screen : int
        Candidates evaluated exactly per move (the best by first-order D-optimal gain and by
        the index's first-order gain, half each; for O1 the two agree); all of them when the
        pool is smaller.
    max_passes : int
        Bound on the exchange passes over the selected poses; the exchange stops as soon as
        every pose was tried against the current set without improvement.
    rel_tol : float
        A move is taken when it raises the index by more than this fraction.
    """

    index: str = "O4"
    screen: int = 64
    max_passes: int = 30
    rel_tol: float = 1e-6

    def __post_init__(self) -> None:
        if self.index not in INDICES:
            raise ValueError(f"plan index must be one of {', '.join(INDICES)}, got {self.index!r}")
        if self.screen < 2 or self.max_passes < 0 or not self.rel_tol >= 0:
            raise ValueError("plan screen >= 2, max_passes >= 0 and rel_tol >= 0 required")


@dataclass(frozen=True)
class Plan:
    """A planned pose sequence.

    Attributes
    ----------
    sequence : array of int, shape (N,)
        Pool indices in measurement order (star: the first is the reference).
    q_rad : array, shape (N, 7)
    index : str
        The index maximised.
    value : float
        Its value (m = 1 for O1, i.e. without the 1/sqrt(m)) on the final sequence.
    history : array
        The objective after the greedy start and after every accepted move (non-decreasing:
        a move is taken only when it raises the index).
    moves : int
        Accepted exchange and 2-opt moves.
    selection, ordering : str
        How the set was chosen and ordered.
    """

    sequence: np.ndarray
    q_rad: np.ndarray
    index: str
    value: float
    history: np.ndarray
    moves: int
    selection: str
    ordering: str


class _Search:
    """What the moves share: the pool's blocks, their Gram matrices, the objective.

    Every move changes the information by ``sum_k w_k (A_c - a_k)^T (A_c - a_k)`` for the
    candidate c (anchors ``a_k``: zero, the star reference, the set's mean, the neighbours in
    the sequence), which is linear in ``P_c = A_c^T A_c`` and ``A_c``. So two screening scores,
    ``<dM_c, Q>`` for ``Q = (M0 + eps)^-1`` (first-order D-optimal gain) and ``Q = grad index``,
    cost one (n, L^2) product for all candidates; the best few by each are evaluated exactly.
    """

    def __init__(self, pool: CandidatePool, options: PlanOptions):
        self.A = pool.A
        self.n, _, self.L = pool.A.shape
        self.P = np.einsum("nri,nrj->nij", pool.A, pool.A)
        # Screening only ranks candidates: <P_c, Q> over the upper triangle (Q is symmetric) in
        # single precision, a quarter of the memory traffic of the full float64 product.
        self._iu = np.triu_indices(self.L)
        self.Pu = (self.P[:, self._iu[0], self._iu[1]]
                   * np.where(self._iu[0] == self._iu[1], 1.0, 2.0)).astype(np.float32)
        self.Af = pool.A.reshape(self.n, -1).astype(np.float32)
        self.index = options.index
        self.screen = options.screen
        self.rel_tol = options.rel_tol
        self.history: list[float] = []
        self.moves = 0

    def record(self, value: float) -> None:
        self.history.append(value)

    def better(self, new: float, cur: float) -> bool:
        return new > cur * (1.0 + self.rel_tol) if cur > 0 else new > 0

    def objective(self, M: np.ndarray) -> float:
        return float(_index_of_eigenvalues(np.linalg.eigvalsh(M), self.index))

    def _screen_weights(self, M0: np.ndarray) -> tuple[np.ndarray, float]:
        """``Q`` (t, L, L): the regularised inverse of M0 and the index's gradient there (for O1
        the gradient is proportional to the inverse: t = 1); and the eigenvalue floor."""
        lam, V = np.linalg.eigh(M0)
        floor = max(1e-9 * max(lam[-1], 0.0), 1e-12)
        lam_r = np.maximum(lam, floor)
        Q = [(V / lam_r) @ V.T]
        if self.index != "O1":
            Q.append((V * _index_gradient(lam_r, self.index)) @ V.T)
        return np.stack(Q), floor

    def _shortlist(self, scores: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        idx = np.flatnonzero(allowed)
        if idx.size <= self.screen:
            return idx
        k = self.screen // scores.shape[1]
        picks = [idx[np.argpartition(-scores[idx, j], k)[:k]] for j in range(scores.shape[1])]
        return np.unique(np.concatenate(picks))

    def _pick(self, Ms: np.ndarray, floor: float) -> tuple[int, float]:
        values = _index_of_eigenvalues(np.linalg.eigvalsh(Ms), self.index)
        if np.all(values <= 0):  # not yet full rank: the D-optimal criterion decides
            logdet = np.linalg.slogdet(Ms + floor * np.eye(self.L))[1]
            return int(np.argmax(logdet)), 0.0
        b = int(np.argmax(values))
        return b, float(values[b])

    def best_update(self, M0: np.ndarray, anchors: np.ndarray, w: np.ndarray,
                    allowed: np.ndarray) -> tuple[int, float]:
        """Best c for ``M0 + sum_k w_k (A_c - a_k)^T (A_c - a_k)``.

        Parameters
        ----------
        M0 : array, shape (L, L)
        anchors : array, shape (k, 6, L)
        w : array, shape (k,)
        allowed : array of bool, shape (n,)

        Returns
        -------
        c : int
            Pool index (-1 when nothing is allowed).
        value : float
            The index after the update (0 while not full rank).
        """
        W = float(np.sum(w))
        b = np.einsum("k,kri->ri", w, anchors)                       # (6, L)
        C0 = np.einsum("k,kri,krj->ij", w, anchors, anchors)
        Q, floor = self._screen_weights(M0)
        # einsum, not BLAS: a threaded gemm on a shared machine costs more than it saves
        Qu = Q[:, self._iu[0], self._iu[1]].astype(np.float32)
        bQ = (b @ Q).reshape(len(Q), -1).astype(np.float32)
        scores = (W * np.einsum("nk,tk->nt", self.Pu, Qu)
                  - 2.0 * np.einsum("nk,tk->nt", self.Af, bQ)).astype(float)
        short = self._shortlist(scores, allowed)
        if short.size == 0:
            return -1, -np.inf
        Ab = np.swapaxes(self.A[short], 1, 2) @ b                     # A_c^T b, (k, L, L)
        Ms = M0 + C0 + W * self.P[short] - Ab - np.swapaxes(Ab, 1, 2)
        k, value = self._pick(Ms, floor)
        return int(short[k]), value

    def best_matrix(self, M: np.ndarray, scores_of: Callable, delta_of: Callable
                    ) -> tuple[int, float]:
        """Best move k for ``M + dM_k``: ``scores_of(Q)`` gives ``<dM_k, Q_t>`` (moves, 2)
        cheaply, ``delta_of(k)`` the exact ``dM_k`` of a shortlist (len(k), L, L)."""
        Q, floor = self._screen_weights(M)
        scores = scores_of(Q)
        short = self._shortlist(scores, np.ones(len(scores), dtype=bool))
        k, value = self._pick(M + delta_of(short), floor)
        return int(short[k]), value


def _gram(B: np.ndarray) -> np.ndarray:
    return np.einsum("kri,krj->ij", B, B)


def _greedy(s: _Search, n_poses: int, centred: bool) -> list[int]:
    """Greedy additions on the absolute information or on the centred one (relative modes)."""
    A = s.A
    chosen: list[int] = []
    allowed = np.ones(s.n, dtype=bool)
    if centred:  # one pose alone carries no relative information: start with the farthest
        first = int(np.argmax(np.sum((A - A.mean(axis=0)) ** 2, axis=(1, 2))))
        chosen.append(first)
        allowed[first] = False
    zero = np.zeros((1,) + A.shape[1:])
    while len(chosen) < n_poses:
        if centred:
            k = len(chosen)
            M0 = _centred_information(A, chosen)
            c, _ = s.best_update(M0, A[chosen].mean(axis=0)[None], np.array([k / (k + 1.0)]),
                                 allowed)
        else:
            c, _ = s.best_update(_gram(A[chosen]) if chosen else np.zeros((s.L, s.L)), zero,
                                 np.ones(1), allowed)
        chosen.append(c)
        allowed[c] = False
    return chosen


def _centred_information(A: np.ndarray, members) -> np.ndarray:
    D = A[members] - A[members].mean(axis=0)
    return _gram(D)


def _set_information(A: np.ndarray, X: list[int], kind: str) -> np.ndarray:
    if kind == "absolute":
        return _gram(A[X])
    return _gram(A[X] - A[X[0]])  # star, X[0] the reference


def _exchange_sets(s: _Search, X: list[int], kind: str, max_passes: int) -> list[int]:
    """Exchange on an unordered set: kind 'absolute' or 'star' (X[0] the reference)."""
    A = s.A
    X = list(X)
    N = len(X)
    zero = np.zeros((1,) + A.shape[1:])
    cur = s.objective(_set_information(A, X, kind))
    s.record(cur)
    # visit the slots cyclically; stop once every slot was tried against the current set
    since, p = 0, 0
    for _ in range(max_passes * N):
        if since == N:
            break
        allowed = np.ones(s.n, dtype=bool)
        allowed[X] = False
        rest = X[:p] + X[p + 1:]
        if kind == "absolute":
            M0, anchors, w = _gram(A[rest]), zero, np.ones(1)
        elif p > 0:
            M0, anchors, w = _gram(A[rest] - A[X[0]]), A[X[0]][None], np.ones(1)
        else:
            # a new reference from outside: sum over the others of (A_c - A_x)^T (...)
            M0, anchors, w = np.zeros((s.L, s.L)), A[rest], np.ones(N - 1)
        c, val = s.best_update(M0, anchors, w, allowed)
        Xn = X[:p] + [c] + X[p + 1:]
        if kind == "star" and p == 0:
            # or a member as the reference (the set unchanged, roles swapped)
            vals = [s.objective(_gram(A[X] - A[j])) for j in X[1:]]
            j = int(np.argmax(vals))
            if vals[j] > val:
                val, Xn = vals[j], list(X)
                Xn[0], Xn[1 + j] = X[1 + j], X[0]
        if c >= 0 and s.better(val, cur):
            X = Xn
            cur = s.objective(_set_information(A, X, kind))
            s.moves += 1
            s.record(cur)
            since = 0
        since += 1
        p = (p + 1) % N
    return X


def _sequence_objective(s: _Search, seq: list[int]) -> float:
    return s.objective(_gram(s.A[seq[1:]] - s.A[seq[:-1]]))


@dataclass(frozen=True)
class _Reversals:
    """The 2-opt moves of a path of N poses: reverse positions i..j (0 <= i < j < N, not the
    whole path), which replaces the edges (i-1, i) and (j, j+1) by (i-1, j) and (i, j+1)."""

    i: np.ndarray
    j: np.ndarray

    @classmethod
    def of(cls, N: int) -> _Reversals:
        i, j = np.triu_indices(N, k=1)
        keep = ~((i == 0) & (j == N - 1))
        return cls(i[keep], j[keep])

    def _ends(self, N: int):
        i, j = self.i, self.j
        return i > 0, j < N - 1, np.maximum(i - 1, 0), np.minimum(j + 1, N - 1)

    def scores(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """``<dM, Q_t>`` of every move for the weights Q (2, L, L); B (N, 6, L) by position."""
        N = len(B)
        has_a, has_b, im, jp = self._ends(N)
        Bf = B.reshape(N, -1)
        out = np.empty((self.i.size, len(Q)))
        for t in range(len(Q)):
            BQ = (B @ Q[t]).reshape(N, -1)
            own = np.einsum("nk,nk->n", Bf, BQ)
            e = own[:, None] + own[None, :] - 2.0 * Bf @ BQ.T    # <E(x, y), Q>
            out[:, t] = (has_a * (e[im, self.j] - e[im, self.i])
                         + has_b * (e[self.i, jp] - e[self.j, jp]))
        return out

    def delta(self, B: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The information change of moves k, shape (len(k), L, L)."""
        has_a, has_b, im, jp = (x[k] for x in self._ends(len(B)))
        i, j = self.i[k], self.j[k]
        D = np.zeros((k.size,) + B.shape[2:] * 2)
        for cond, new, old in ((has_a, B[j] - B[im], B[i] - B[im]),
                               (has_b, B[jp] - B[i], B[jp] - B[j])):
            D += cond[:, None, None] * (_pair_gram(new) - _pair_gram(old))
        return D


def _pair_gram(B: np.ndarray) -> np.ndarray:
    return np.einsum("kri,krj->kij", B, B)


def _two_opt(s: _Search, seq: list[int], cur: float, max_moves: int = 10_000
             ) -> tuple[list[int], float]:
    """Best-improvement 2-opt on the consecutive index (`_Reversals`)."""
    if len(seq) < 3:
        return seq, cur
    moves = _Reversals.of(len(seq))
    for _ in range(max_moves):
        B = s.A[seq]                                           # (N, 6, L) by position
        M = _gram(B[1:] - B[:-1])
        k, val = s.best_matrix(M, partial(moves.scores, B), partial(moves.delta, B))
        if not s.better(val, cur):
            break
        i, j = int(moves.i[k]), int(moves.j[k])
        seq = seq[:i] + seq[i:j + 1][::-1] + seq[j + 1:]
        cur = _sequence_objective(s, seq)
        s.moves += 1
        s.record(cur)
    return seq, cur


def _exchange_sequence(s: _Search, seq: list[int], cur: float, max_passes: int
                       ) -> tuple[list[int], float]:
    """Position-wise exchange on the consecutive index (rank-12 updates), cyclically until
    every position was tried against the current sequence."""
    A = s.A
    N = len(seq)
    since, p = 0, 0
    for _ in range(max_passes * N):
        if since == N:
            break
        allowed = np.ones(s.n, dtype=bool)
        allowed[seq] = False
        edges = np.ones(N - 1, dtype=bool)
        edges[max(p - 1, 0):p + 1] = False                      # the edges at position p
        M0 = _gram((A[seq[1:]] - A[seq[:-1]])[edges])
        neighbours = [seq[q] for q in (p - 1, p + 1) if 0 <= q < N]
        c, val = s.best_update(M0, A[neighbours], np.ones(len(neighbours)), allowed)
        if c >= 0 and s.better(val, cur):
            seq = seq[:p] + [c] + seq[p + 1:]
            cur = _sequence_objective(s, seq)
            s.moves += 1
            s.record(cur)
            since = 0
        since += 1
        p = (p + 1) % N
    return seq, cur


def _travel_order(q: np.ndarray, first: int = 0) -> np.ndarray:
    """Nearest-neighbour tour in joint space from ``first`` (order-free modes: shorter moves)."""
    left = list(range(len(q)))
    order = [left.pop(first)]
    while left:
        d = np.abs(q[left] - q[order[-1]]).max(axis=1)
        order.append(left.pop(int(np.argmin(d))))
    return np.array(order)


def refine(pool: CandidatePool, sequence: np.ndarray, options: PlanOptions = PlanOptions()
           ) -> Plan:
    """Exchange refinement (and, for consecutive pairs, 2-opt ordering) from a given sequence.

    Every accepted move raises the index: the returned ``history`` is non-decreasing.

    Parameters
    ----------
    pool : CandidatePool
    sequence : array of int, shape (N,)
        Starting pose set, pool indices in order (star: the first is the reference).
    options : PlanOptions
    """
    s = _Search(pool, options)
    return _refine(s, pool, [int(i) for i in sequence], options, "given")


def _refine(s: _Search, pool: CandidatePool, seq: list[int], options: PlanOptions,
            selection: str) -> Plan:
    if pool.mode == "relative" and pool.pairs == "consecutive":
        cur = _sequence_objective(s, seq)
        s.record(cur)
        seq, cur = _two_opt(s, seq, cur)
        for _ in range(options.max_passes):
            seq, cur = _exchange_sequence(s, seq, cur, options.max_passes)
            seq, reordered = _two_opt(s, seq, cur)
            if reordered <= cur:  # 2-opt found nothing: every position was just tried
                break
            cur = reordered
        ordering = "2-opt, alternating with position-wise exchange, on the consecutive pairs"
    else:
        kind = "absolute" if pool.mode == "absolute" else "star"
        seq = _exchange_sets(s, seq, kind, options.max_passes)
        # the index does not depend on the order: shorten the robot's path instead
        order = _travel_order(pool.q_rad[seq], 0)
        seq = [seq[k] for k in order]
        ordering = ("reference first, then nearest neighbour in joint space"
                    if kind == "star" else "nearest neighbour in joint space")
    value = s.objective(sequence_information(pool, seq))
    return Plan(np.array(seq), pool.q_rad[seq], s.index, value, np.array(s.history), s.moves,
                selection, ordering)


def plan_poses(pool: CandidatePool, n_poses: int, options: PlanOptions = PlanOptions()) -> Plan:
    """Choose and order ``n_poses`` poses of the pool that maximise the chosen index.

    Absolute mode: greedy on ``sum A_j^T A_j``, then exchange. Relative modes: greedy on the
    centred information (which needs neither a reference nor an order); then star pairs: the
    best member as the reference and exchange on the star pairs (the reference too);
    consecutive pairs: 2-opt ordering alternating with position-wise exchange.

    Parameters
    ----------
    pool : CandidatePool
    n_poses : int
    options : PlanOptions

    Returns
    -------
    Plan
    """
    need = min_poses(pool.n_params, pool.mode, pool.pairs)
    if n_poses < need:
        raise ConfigError(f"{n_poses} poses cannot identify the {pool.n_params} identifiable "
                          f"parameters of {pool.mode} mode: at least {need} are needed")
    if n_poses > len(pool):
        raise ConfigError(f"{n_poses} poses requested from a pool of {len(pool)} candidates")
    s = _Search(pool, options)
    if pool.mode == "absolute":
        X = _greedy(s, n_poses, centred=False)
        return _refine(s, pool, X, options, "greedy, then exchange, on sum A_j^T A_j")
    X = _greedy(s, n_poses, centred=True)
    selection = "greedy on the centred information sum (A_j - mean A)^T (...)"
    if pool.pairs == "star":
        A = pool.A
        r = int(np.argmax([s.objective(_gram(A[X] - A[r])) for r in X]))
        X = [X[r]] + X[:r] + X[r + 1:]
        selection += ("; the best member as the reference (pose 0); exchange on the star pairs, "
                      "the reference too")
    return _refine(s, pool, X, options, selection)


# ----------------------------------------------------------------------------- baselines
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


__all__ = ["INDICES", "REPORT_KEYS", "CandidatePool", "Plan", "PlanOptions", "candidate_pool",
           "indices_from_singular_values", "jacobian_indices", "kappa_of_prefixes",
           "observability_indices", "plan_poses", "random_indices", "random_sequences", "refine",
           "sample_candidates", "sequence_indices", "sequence_information", "world_blocks"]
