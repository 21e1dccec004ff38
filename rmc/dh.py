"""The 9x4 Denavit-Hartenberg table of docs/method.md §1 and batched forward kinematics.

``T_w_board(q; zeta) = L_b . L_1(q1) ... L_7(q7) . L_n`` with the standard DH link
``L(theta, d, a, alpha) = Rz(theta) Tz(d) Tx(a) Rx(alpha)``; a joint row uses ``theta + q_k``.
Rows ``b, 1..7, n``; columns ``theta, d, a, alpha``; metres and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROWS: tuple[str, ...] = ("b", "1", "2", "3", "4", "5", "6", "7", "n")
COLS: tuple[str, ...] = ("theta", "d", "a", "alpha")
PARAMETER_NAMES: tuple[str, ...] = tuple(f"{r}.{c}" for r in ROWS for c in COLS)
N_ROWS = len(ROWS)
N_JOINTS = N_ROWS - 2
N_PARAMS = len(PARAMETER_NAMES)
#: Column index of each kind within a row, and whether it is an angle (rad) or a length (m).
THETA, D, A, ALPHA = range(4)
IS_ANGLE = np.tile(np.array([True, False, False, True]), N_ROWS)


@dataclass(frozen=True)
class DHTable:
    """A kinematic model: the 9x4 DH table of docs/method.md §1.

    Attributes
    ----------
    values : array, shape (9, 4)
        Rows ``b, 1..7, n``; columns ``theta [rad], d [m], a [m], alpha [rad]``.
    """

    values: np.ndarray

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=float)
        if v.shape != (N_ROWS, 4):
            raise ValueError(f"a DH table is {N_ROWS}x4 (rows b,1..7,n; theta,d,a,alpha), "
                             f"got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            r, c = np.argwhere(~np.isfinite(v))[0]
            raise ValueError(f"DH table entry {ROWS[r]}.{COLS[c]} is not finite")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)

    @property
    def flat(self) -> np.ndarray:
        """The 36 parameters in the order of `PARAMETER_NAMES`, shape (36,)."""
        return self.values.reshape(-1)

    @classmethod
    def from_flat(cls, x: np.ndarray) -> DHTable:
        return cls(np.asarray(x, dtype=float).reshape(N_ROWS, 4))

    def __add__(self, delta: np.ndarray) -> DHTable:
        """The table plus an error vector of shape (36,) or (9, 4)."""
        return DHTable(self.values + np.asarray(delta, dtype=float).reshape(N_ROWS, 4))

    def __sub__(self, other: DHTable) -> np.ndarray:
        """Parameter differences ``self - other``, shape (36,)."""
        return self.flat - other.flat

    def __getitem__(self, name: str) -> float:
        return float(self.flat[parameter_index(name)])

    def to_list(self) -> list[list[float]]:
        return [[float(x) for x in row] for row in self.values]


def parameter_index(name: str) -> int:
    """Index of ``FRAME.NAME`` (e.g. ``'3.d'``) in the flat parameter vector."""
    try:
        return PARAMETER_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown DH parameter {name!r}; expected FRAME.NAME with FRAME in "
                       f"{','.join(ROWS)} and NAME in {','.join(COLS)}") from None


def dh_link(theta: np.ndarray, d: np.ndarray, a: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, broadcast over the inputs.

    Returns
    -------
    T : array, shape (..., 4, 4)
    """
    theta, d, a, alpha = (np.asarray(x, dtype=float) for x in (theta, d, a, alpha))
    # each input at its own shape (a row's d, a, alpha once); the entries broadcast
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    T = np.zeros(np.broadcast_shapes(theta.shape, d.shape, a.shape, alpha.shape) + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def _joint_thetas(dh: DHTable, q_rad: np.ndarray) -> np.ndarray:
    """theta of every row at every pose, shape (n_poses, 9)."""
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    if q.ndim != 2 or q.shape[1] != N_JOINTS:
        raise ValueError(f"q_rad must have shape (n_poses, {N_JOINTS}), got {np.shape(q_rad)}")
    theta = np.empty((q.shape[0], N_ROWS))
    theta[:] = dh.values[:, THETA]
    theta[:, 1:1 + N_JOINTS] += q
    return theta


def link_transforms(dh: DHTable, q_rad: np.ndarray) -> np.ndarray:
    """Every row's link transform at every pose.

    Parameters
    ----------
    dh : DHTable
    q_rad : array, shape (n_poses, 7)

    Returns
    -------
    L : array, shape (n_poses, 9, 4, 4)
    """
    theta = _joint_thetas(dh, q_rad)
    v = dh.values
    return dh_link(theta, v[:, D], v[:, A], v[:, ALPHA])


def chain_frames(dh: DHTable, q_rad: np.ndarray) -> np.ndarray:
    """The frames along the chain: ``F[:, k]`` is the frame *before* row k, ``F[:, 9]`` the board.

    ``F[:, 0] = I`` (the world/camera frame), ``F[:, k+1] = F[:, k] . L_k``.

    Returns
    -------
    F_w : array, shape (n_poses, 10, 4, 4)
        Poses in the world (camera) frame.
    """
    L = link_transforms(dh, q_rad)
    n = L.shape[0]
    F = np.empty((n, N_ROWS + 1, 4, 4))
    F[:, 0] = np.eye(4)
    F[:, 1] = L[:, 0]
    for k in range(1, N_ROWS):  # 9 rows, vectorised over poses; written in place
        np.matmul(F[:, k], L[:, k], out=F[:, k + 1])
    return F


def forward_kinematics(dh: DHTable, q_rad: np.ndarray) -> np.ndarray:
    """Board pose in the world (camera) frame.

    Parameters
    ----------
    dh : DHTable
    q_rad : array, shape (n_poses, 7)

    Returns
    -------
    T_w_board : array, shape (n_poses, 4, 4)
    """
    L = link_transforms(dh, q_rad)
    T = L[:, 0]
    for k in range(1, N_ROWS):
        T = T @ L[:, k]
    return T
