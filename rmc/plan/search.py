"""The search: greedy selection and DETMAX-like exchange over a candidate pool.

Adding or swapping a pose is a rank-6 (consecutive pairs: rank-12) update of the information
``J^T J`` (`rmc.plan.pool`). The planner selects greedily and refines by exchange (DETMAX-like:
swap a selected pose for a candidate whenever that raises the chosen index, until no swap does).
A swap is screened over all candidates at once (D-optimal gain and the index's first-order gain,
both from one eigen-decomposition of the information without the removed pose) and the best few
are evaluated exactly. In relative mode the greedy start uses the centred information
``sum_j (A_j - mean A)^T (...)``, which needs neither a reference nor an order (half the expected
information of a random order of consecutive pairs); star pairs then take the best member as the
reference and exchange with it fixed (and the reference itself); consecutive pairs are ordered by
2-opt on the true consecutive index, alternating with position-wise exchange.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..blas import one_blas_thread
from ..exceptions import ConfigError
from ..identify import min_poses
from .indices import INDICES, _index_gradient, _index_of_eigenvalues
from .pool import CandidatePool, sequence_information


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
            raise ValueError(f"plan.index: expected one of {', '.join(INDICES)}, got "
                             f"{self.index!r}")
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


#: Indices with cheap bounds (`_Search._values`), the Ritz subspace of the bound on
#: lambda_min, and the candidates evaluated exactly per round.
_BOUNDED = ("O2", "O3", "O4")
_RITZ = 8
_CHUNK = 8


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

    def fork(self) -> _Search:
        """A search on the same pool products, with its own history and move count."""
        other = copy.copy(self)
        other.history, other.moves = [], 0
        return other

    def record(self, value: float) -> None:
        self.history.append(value)

    def better(self, new: float, cur: float) -> bool:
        return new > cur * (1.0 + self.rel_tol) if cur > 0 else new > 0

    def objective(self, M: np.ndarray) -> float:
        return float(_index_of_eigenvalues(np.linalg.eigvalsh(M), self.index))

    def _screen_weights(self, M0: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """``Q`` (t, L, L): the regularised inverse of M0 and the index's gradient there (for O1
        the gradient is proportional to the inverse: t = 1); the eigenvalue floor; and the
        eigenvectors of M0 (L, L), ascending, for the bounds of `_values`."""
        lam, V = np.linalg.eigh(M0)
        floor = max(1e-9 * max(lam[-1], 0.0), 1e-12)
        lam_r = np.maximum(lam, floor)
        Q = [(V / lam_r) @ V.T]
        if self.index != "O1":
            Q.append((V * _index_gradient(lam_r, self.index)) @ V.T)
        return np.stack(Q), floor, V

    def _shortlist(self, scores: np.ndarray, allowed: np.ndarray) -> np.ndarray:
        idx = np.flatnonzero(allowed)
        if idx.size <= self.screen:
            return idx
        k = self.screen // scores.shape[1]
        picks = [idx[np.argpartition(-scores[idx, j], k)[:k]] for j in range(scores.shape[1])]
        return np.unique(np.concatenate(picks))

    def _values(self, matrices: Callable, n: int, V: np.ndarray,
                projections: Callable | None = None) -> np.ndarray:
        """The index of each of n matrices ``Ms`` (L, L), or 0 where it provably cannot be the
        largest.

        O2..O4 grow with lambda_min and fall with lambda_max, and both have cheap bounds for
        any orthonormal basis V: lambda_min(M) <= lambda_min(V_r^T M V_r) for the r columns
        V_r (Rayleigh-Ritz; V's weakest directions make it tight) and lambda_max(M) >=
        v^T M v (v: V's last column). Candidates are evaluated exactly in the order of their
        bound, a few at a time, until no bound exceeds the best value found: the largest value
        is the one that evaluating every candidate gives, at a fraction of the eigenvalues.
        O1 and O5 depend on every eigenvalue: all are evaluated.

        Parameters
        ----------
        matrices : callable
            ``matrices(rows) -> Ms[rows]`` (len(rows), L, L), rows an index array or slice:
            only the matrices evaluated exactly are formed.
        n : int
        V : array, shape (L, L)
        projections : callable, optional
            ``projections(Vr, v) -> (Vr^T Ms Vr (n, r, r), v^T Ms v (n,))`` without forming
            Ms; default from ``matrices``.
        """
        if self.index not in _BOUNDED or n <= _CHUNK:
            return _index_of_eigenvalues(np.linalg.eigvalsh(matrices(slice(None))), self.index)
        Vr, v = V[:, :_RITZ], V[:, -1]
        if projections is None:
            Ms = matrices(slice(None))
            ritz, hi = Vr.T @ Ms @ Vr, (Ms @ v) @ v
        else:
            ritz, hi = projections(Vr, v)
        # rounding: eigenvalues are exact to ~1e-16 lambda_max, so the bound on lambda_min is
        # raised by far more (values at that level, a rank-deficient M, are all evaluated)
        lo = np.clip(np.linalg.eigvalsh(ritz)[:, 0], 0.0, None) + 1e-10 * np.max(np.abs(hi))
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = {"O2": np.sqrt(lo / hi), "O3": np.sqrt(lo), "O4": lo / np.sqrt(hi)}[
                self.index]
        bound = np.where(hi > 0, bound * (1.0 + 1e-9), np.inf)
        order = np.argsort(-bound, kind="stable")
        values = np.zeros(n)
        best, i = 0.0, 0
        while i < n and bound[order[i]] > best:
            chunk = order[i:i + _CHUNK]
            values[chunk] = _index_of_eigenvalues(np.linalg.eigvalsh(matrices(chunk)),
                                                  self.index)
            best = max(best, float(values[chunk].max()))
            i += _CHUNK
        return values

    def _pick(self, matrices: Callable, n: int, floor: float, V: np.ndarray,
              projections: Callable | None = None) -> tuple[int, float]:
        """The best of n matrices by `_values` (arguments as there)."""
        values = self._values(matrices, n, V, projections)
        if np.all(values <= 0):  # not yet full rank: the D-optimal criterion decides
            logdet = np.linalg.slogdet(matrices(slice(None)) + floor * np.eye(self.L))[1]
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
        Q, floor, V = self._screen_weights(M0)
        # BLAS products (single precision, (n, L^2) x (L^2, t)): einsum's loop is 4x slower
        Qu = Q[:, self._iu[0], self._iu[1]].astype(np.float32)
        bQ = (b @ Q).reshape(len(Q), -1).astype(np.float32)
        scores = (W * (self.Pu @ Qu.T) - 2.0 * (self.Af @ bQ.T)).astype(float)
        short = self._shortlist(scores, allowed)
        if short.size == 0:
            return -1, -np.inf
        A_short = self.A[short]
        Ab = np.swapaxes(A_short, 1, 2) @ b                           # A_c^T b, (k, L, L)
        base = M0 + C0

        def matrices(rows):
            # M0 + C0 + W P_c - Ab - Ab^T, in place in one copy
            Ms = self.P[short[rows]]
            Ms *= W
            Ms += base
            Ms -= Ab[rows]
            Ms -= np.swapaxes(Ab[rows], 1, 2)
            return Ms

        def projections(Vr, v):
            # U^T Ms U for U = [Vr, v] from A_c U (k, 6, r + 1): no (k, L, L) product
            U = np.concatenate([Vr, v[:, None]], axis=1)
            AU = A_short @ U
            cross = np.swapaxes(AU, 1, 2) @ (b @ U)
            G = W * (np.swapaxes(AU, 1, 2) @ AU) + U.T @ base @ U - cross \
                - np.swapaxes(cross, 1, 2)
            return G[:, :-1, :-1], G[:, -1, -1]

        k, value = self._pick(matrices, short.size, floor, V, projections)
        return int(short[k]), value

    def best_matrix(self, M: np.ndarray, scores_of: Callable, delta_of: Callable
                    ) -> tuple[int, float]:
        """Best move k for ``M + dM_k``: ``scores_of(Q)`` gives ``<dM_k, Q_t>`` (moves, 2)
        cheaply, ``delta_of(k)`` the exact ``dM_k`` of a shortlist (len(k), L, L)."""
        Q, floor, V = self._screen_weights(M)
        scores = scores_of(Q)
        short = self._shortlist(scores, np.ones(len(scores), dtype=bool))
        Ms = M + delta_of(short)
        k, value = self._pick(lambda rows: Ms[rows], len(Ms), floor, V)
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
    with one_blas_thread():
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
        seq, ordering = _exchanged_set_in_travel_order(s, pool, seq, options.max_passes)
    return _plan_of(s, pool, seq, selection, ordering)


def _exchanged_set_in_travel_order(s: _Search, pool: CandidatePool, seq: list[int],
                                   passes: int) -> tuple[list[int], str]:
    """Absolute errors or star pairs: exchange the set, then order it for the robot (the index
    does not depend on the order, so the robot's path is shortened instead)."""
    kind = "absolute" if pool.mode == "absolute" else "star"
    seq = _exchange_sets(s, seq, kind, passes)
    order = _travel_order(pool.q_rad[seq], 0)
    seq = [seq[k] for k in order]
    return seq, ("reference first, then nearest neighbour in joint space"
                 if kind == "star" else "nearest neighbour in joint space")


def _plan_of(s: _Search, pool: CandidatePool, seq: list[int], selection: str,
             ordering: str) -> Plan:
    value = s.objective(sequence_information(pool, seq))
    return Plan(np.array(seq), pool.q_rad[seq], s.index, value, np.array(s.history), s.moves,
                selection, ordering)


def _check_size(pool: CandidatePool, n_poses: int) -> None:
    need = min_poses(pool.n_params, pool.mode, pool.pairs)
    if n_poses < need:
        raise ConfigError(f"{n_poses} poses cannot identify the {pool.n_params} identifiable "
                          f"parameters of {pool.mode} mode: at least {need} are needed")
    if n_poses > len(pool):
        raise ConfigError(f"poses.count={n_poses}: more than the {len(pool)} candidates of the "
                          "pool (plan.candidates)")


def _start(s: _Search, pool: CandidatePool, greedy: list[int]) -> tuple[list[int], str]:
    """The start of the exchange from a greedy selection, and how it was made."""
    X = list(greedy)
    if pool.mode == "absolute":
        return X, "greedy, then exchange, on sum A_j^T A_j"
    selection = "greedy on the centred information sum (A_j - mean A)^T (...)"
    if pool.pairs == "star":
        A = pool.A
        r = int(np.argmax([s.objective(_gram(A[X] - A[r])) for r in X]))
        X = [X[r]] + X[:r] + X[r + 1:]
        selection += ("; the best member as the reference (pose 0); exchange on the star pairs, "
                      "the reference too")
    return X, selection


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
    return plans_for_sizes(pool, [n_poses], options)[n_poses]


def plans_for_sizes(pool: CandidatePool, sizes, options: PlanOptions = PlanOptions()
                    ) -> dict[int, Plan]:
    """`plan_poses` for each of several sizes, sharing the work that they have in common.

    The pool's products (`_Search`) are computed once, and the greedy selection once, for the
    largest size: a greedy step depends only on the poses chosen before it, so the greedy
    start of every smaller size is a prefix of that order. Each size is then refined from its
    own start, so each plan is the one `plan_poses` gives for that size alone.

    Parameters
    ----------
    pool : CandidatePool
    sizes : sequence of int
    options : PlanOptions

    Returns
    -------
    plans : dict
        Size -> Plan.
    """
    sizes = sorted({int(n) for n in sizes})
    for n in sizes:
        _check_size(pool, n)
    with one_blas_thread():
        s = _Search(pool, options)
        order = _greedy(s, sizes[-1], centred=pool.mode != "absolute")
        plans = {}
        for n in sizes:
            sn = s.fork()
            X, selection = _start(sn, pool, order[:n])
            plans[n] = _refine(sn, pool, X, options, selection)
    return plans


__all__ = ["Plan", "PlanOptions", "one_blas_thread", "plan_poses", "plans_for_sizes",
           "refine"]
