"""Calibration targets as data: what a board is, where its corners are, and which corner is
which.

A target is a small frozen description that a user can write in ``dataset.yaml`` (key
``board``) or a config without code, in the manner of Kalibr's target YAML and OpenCV's
``CharucoBoard((X, Y), square, marker, dictionary)``. Everything downstream (detection,
corner order, PnP, visibility, rendering) reads the corners from here, by *corner id*:

* `BoardSpec` (``type: chessboard``): ``cols`` x ``rows`` inner corners, ids row by row
  (``id = r * cols + c`` at ``(c s, r s, 0)``), the frame at the first inner corner.
  ``origin_square`` says which colour the square diagonally outside corner 0 has; a board
  with one odd and one even square count cannot be rotated onto itself, so the colour fixes
  the 180-degree ambiguity of the detected order. ``auto`` lets the measurement decide once
  per dataset (`rmc.measure`).
* `CharucoSpec` (``type: charuco``): OpenCV's ChArUco board, ``squares = (X, Y)`` squares,
  its ``(X-1)(Y-1)`` chessboard corners with OpenCV's ids and OpenCV's own board frame
  (``CharucoBoard.getChessboardCorners()``: corner ``id`` at ``((id % (X-1) + 1) s,
  (id // (X-1) + 1) s, 0)``). The markers fix the order, so a partly hidden board is usable.

In both frames the printed face is the board's -z side (z points into the board, as OpenCV
has it when the camera looks at the print).
"""

from __future__ import annotations

import difflib
import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

TARGET_TYPES = ("chessboard", "charuco")
ORIGIN_SQUARES = ("white", "black", "auto")


@dataclass(frozen=True)
class BoardSpec:
    """A chessboard target (``type: chessboard``).

    Attributes
    ----------
    cols, rows : int
        Inner corners along the board's x (columns) and y (rows); the board has
        ``cols+1`` by ``rows+1`` squares, one count odd and one even.
    square_m : float
        Side of a square, m.
    origin_square : {'white', 'black', 'auto'}
        Colour of the square diagonally outside corner 0 (at ``(-s/2, -s/2)``); ``auto``:
        decided from the data.
    """

    cols: int
    rows: int
    square_m: float
    origin_square: str = "auto"

    kind = "chessboard"

    def __post_init__(self) -> None:
        if int(self.cols) < 2 or int(self.rows) < 2:
            raise ValueError("board cols and rows (inner corners) must be >= 2")
        if (int(self.cols) + int(self.rows)) % 2 == 0:
            raise ValueError(f"board {self.cols}x{self.rows} inner corners: one square count must "
                             "be odd and the other even, or the corner order can flip")
        if not float(self.square_m) > 0:
            raise ValueError("board square_m must be positive")
        if self.origin_square not in ORIGIN_SQUARES:
            raise ValueError(f"board origin_square must be one of {', '.join(ORIGIN_SQUARES)}, "
                             f"got {self.origin_square!r}")
        object.__setattr__(self, "cols", int(self.cols))
        object.__setattr__(self, "rows", int(self.rows))
        object.__setattr__(self, "square_m", float(self.square_m))

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    @property
    def corner_ids(self) -> np.ndarray:
        """All corner ids, shape (n_corners,)."""
        return np.arange(self.n_corners)

    def object_points(self) -> np.ndarray:
        """Inner corners in the board frame, by corner id (OpenCV's row-by-row order).

        Returns
        -------
        X_board : array, shape (rows*cols, 3)
            Corner ``(c, r)`` at index ``r*cols + c`` and position ``(c*s, r*s, 0)``, m.
        """
        c, r = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        X = np.zeros((self.n_corners, 3))
        X[:, 0] = c.ravel() * self.square_m
        X[:, 1] = r.ravel() * self.square_m
        return X

    def pattern_outline(self) -> np.ndarray:
        """The four outer corners of the checkered area, board frame, shape (4, 3), m."""
        s = self.square_m
        x0, y0, x1, y1 = -s, -s, self.cols * s, self.rows * s
        return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])

    def with_origin_square(self, origin_square: str) -> BoardSpec:
        return BoardSpec(self.cols, self.rows, self.square_m, origin_square)

    def to_mapping(self) -> dict[str, Any]:
        """The ``board`` entry of dataset.yaml."""
        return {"type": "chessboard", "cols": self.cols, "rows": self.rows,
                "square_m": self.square_m, "origin_square": self.origin_square}


@dataclass(frozen=True)
class CharucoSpec:
    """An OpenCV ChArUco board (``type: charuco``).

    Attributes
    ----------
    squares : tuple of int
        ``(X, Y)`` squares along the board's x and y, as `cv2.aruco.CharucoBoard`.
    square_m, marker_m : float
        Side of a square and of a marker, m (``marker_m < square_m``).
    dictionary : str
        An OpenCV predefined dictionary name, e.g. ``'DICT_5X5_100'``.
    legacy_pattern : bool
        OpenCV's pre-4.6 layout for boards with an even number of rows.
    """

    squares: tuple[int, int]
    square_m: float
    marker_m: float
    dictionary: str = "DICT_5X5_100"
    legacy_pattern: bool = False

    kind = "charuco"
    origin_square = "auto"  # the markers fix the order; no phase to decide

    def __post_init__(self) -> None:
        sq = tuple(int(v) for v in np.asarray(self.squares).reshape(-1))
        if len(sq) != 2 or min(sq) < 2:
            raise ValueError(f"board squares must be two counts >= 2, got {self.squares!r}")
        if not float(self.square_m) > 0 or not 0 < float(self.marker_m) < float(self.square_m):
            raise ValueError("board square_m must be positive and 0 < marker_m < square_m")
        known = _aruco_dictionaries()
        if str(self.dictionary) not in known:
            near = difflib.get_close_matches(str(self.dictionary).upper(), known, 1, 0.8)
            raise ValueError(f"board.dictionary: {self.dictionary!r} is not an OpenCV predefined "
                             "dictionary" + (f"; did you mean {near[0]!r}?" if near else
                                             f" (one of {', '.join(known[:4])}, ...)"))
        object.__setattr__(self, "squares", sq)
        object.__setattr__(self, "square_m", float(self.square_m))
        object.__setattr__(self, "marker_m", float(self.marker_m))
        object.__setattr__(self, "dictionary", str(self.dictionary))
        object.__setattr__(self, "legacy_pattern", bool(self.legacy_pattern))

    @property
    def cols(self) -> int:
        """Chessboard corners along x."""
        return self.squares[0] - 1

    @property
    def rows(self) -> int:
        """Chessboard corners along y."""
        return self.squares[1] - 1

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    @property
    def corner_ids(self) -> np.ndarray:
        return np.arange(self.n_corners)

    def object_points(self) -> np.ndarray:
        """Chessboard corners in OpenCV's ChArUco board frame, by corner id.

        Returns
        -------
        X_board : array, shape (n_corners, 3)
            Corner ``id`` at ``((id % cols + 1) s, (id // cols + 1) s, 0)``, m (equal to
            ``CharucoBoard.getChessboardCorners()``).
        """
        ids = self.corner_ids
        X = np.zeros((self.n_corners, 3))
        X[:, 0] = (ids % self.cols + 1) * self.square_m
        X[:, 1] = (ids // self.cols + 1) * self.square_m
        return X

    def pattern_outline(self) -> np.ndarray:
        """The four outer corners of the board's squares, board frame, shape (4, 3), m."""
        x1, y1 = self.squares[0] * self.square_m, self.squares[1] * self.square_m
        return np.array([[0.0, 0.0, 0.0], [x1, 0.0, 0.0], [x1, y1, 0.0], [0.0, y1, 0.0]])

    def cv_board(self):
        """The `cv2.aruco.CharucoBoard` this describes."""
        import cv2

        name = self.dictionary
        if not hasattr(cv2.aruco, name):
            raise ValueError(f"board dictionary {name!r} is not an OpenCV predefined dictionary")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
        board = cv2.aruco.CharucoBoard(self.squares, self.square_m, self.marker_m, dictionary)
        board.setLegacyPattern(self.legacy_pattern)
        return board

    def to_mapping(self) -> dict[str, Any]:
        return {"type": "charuco", "squares": list(self.squares), "square_m": self.square_m,
                "marker_m": self.marker_m, "dictionary": self.dictionary,
                "legacy_pattern": self.legacy_pattern}


Target = BoardSpec | CharucoSpec


@functools.cache
def _aruco_dictionaries() -> tuple[str, ...]:
    """OpenCV's predefined ArUco dictionary names (``DICT_4X4_50``, ...)."""
    import cv2

    return tuple(sorted((n for n in dir(cv2.aruco) if n.startswith("DICT_")),
                        key=lambda n: getattr(cv2.aruco, n)))


def target_from_mapping(m: Mapping[str, Any], where: str = "board") -> Target:
    """A target from its plain description (dataset.yaml's ``board``, configs/board).

    Raises
    ------
    ValueError
        Naming the field (``board.square_m: ...``) and what was expected.
    """
    if not isinstance(m, Mapping):
        raise ValueError(f"{where}: expected a mapping with type, ... got {m!r}")
    kind = m.get("type", "chessboard")
    if kind not in TARGET_TYPES:
        raise ValueError(f"{where}.type: expected one of {', '.join(TARGET_TYPES)}, got {kind!r}")

    def need(key: str, conv):
        if m.get(key) is None:
            raise ValueError(f"{where}.{key}: missing (a {kind} board needs it)")
        try:
            v = conv(m[key])
        except (TypeError, ValueError):
            raise ValueError(f"{where}.{key}: expected a number, got {m[key]!r}") from None
        return v

    def integer(x):
        if isinstance(x, bool) or float(x) != int(float(x)):
            raise ValueError
        return int(float(x))

    try:
        if kind == "chessboard":
            return BoardSpec(need("cols", integer), need("rows", integer),
                             need("square_m", float), str(m.get("origin_square") or "auto"))
        squares = m.get("squares")
        if not isinstance(squares, (list, tuple)) or len(squares) != 2:
            raise ValueError(f"{where}.squares: expected [X, Y] square counts, got {squares!r}")
        return CharucoSpec((integer(squares[0]), integer(squares[1])), need("square_m", float),
                           need("marker_m", float), str(m.get("dictionary") or "DICT_5X5_100"),
                           bool(m.get("legacy_pattern", False)))
    except ValueError as exc:
        msg = str(exc)
        prefixed = msg.startswith((f"{where}.", f"{where}:"))
        raise ValueError(msg if prefixed else f"{where}: {msg}") from None


__all__ = ["BoardSpec", "CharucoSpec", "Target", "TARGET_TYPES", "ORIGIN_SQUARES",
           "target_from_mapping"]
