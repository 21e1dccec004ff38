"""Random joint configurations whose board view is usable: the one sampler of visible poses.

A configuration is drawn uniformly in the joint box less a margin,
``q ~ U([lo + margin, hi - margin])`` per joint, and kept when its predicted view (forward
kinematics of the given model, pinhole projection) passes `rmc.visibility`: the checkered area
(its outline and every inner corner) lies inside the image with a pixel margin and the printed
face turns towards the camera within an angle. For eye-in-hand the chain ends at the camera in
the board frame and the view tested is its inverse (`rmc.setup.camera_view`). What hides the
board (the arm, the floor) is a question for a scene: the caller passes it in as
``occluded(q_rad) -> bool array``; the MuJoCo ray cast of ``sim.poses`` is one. Draws come in
batches from one generator, and the result is the first ``n`` usable configurations in the
order drawn, so it depends only on the seed, the batch size and the limits (the planner draws
8192 per batch, the simulator ``max(256, 8 n)``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..camera import BoardSpec, CameraIntrinsics
from ..dh import DHTable, forward_kinematics
from ..exceptions import ConfigError
from ..setup import DEFAULT_SETUP, camera_view
from ..visibility import ViewLimits, facing_angle_rad, visible

#: ``occluded(q_rad (k, 7)) -> bool array (k,)``: True where the view is hidden or unusable.
Occlusion = Callable[[np.ndarray], np.ndarray]


class NoUsableViewsError(ConfigError, RuntimeError):
    """Too few usable views among the configurations drawn (a `ConfigError`, reported in one
    line by the apps; also a RuntimeError, for callers that treat it as a failed draw)."""


def _joint_box(joint_limits_rad: np.ndarray, margin_rad: float) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(joint_limits_rad, dtype=float).T
    lo, hi = lo + margin_rad, hi - margin_rad
    if np.any(lo >= hi):
        raise ConfigError(f"joint margin {margin_rad} rad leaves an empty joint range")
    return lo, hi


def random_configurations(joint_limits_rad: np.ndarray, n: int, rng: np.random.Generator,
                          margin_rad: float = 0.0) -> np.ndarray:
    """Joint angles drawn uniformly inside the limits less a margin.

    Parameters
    ----------
    joint_limits_rad : array, shape (7, 2)
    n : int
    rng : numpy.random.Generator
    margin_rad : float

    Returns
    -------
    q_rad : array, shape (n, 7)
    """
    lo, hi = _joint_box(joint_limits_rad, margin_rad)
    return rng.uniform(lo, hi, (n, lo.size))


def _first_clear(q_rad: np.ndarray, need: int, occluded: Occlusion) -> np.ndarray:
    """The first ``need`` rows of ``q_rad`` that ``occluded`` passes, testing no more rows
    than that takes (a ray cast per view is the costly test)."""
    out, start = [q_rad[:0]], 0
    while need > 0 and start < len(q_rad):
        chunk = q_rad[start:start + need]
        start += len(chunk)
        clear = chunk[~np.asarray(occluded(chunk), dtype=bool)]
        out.append(clear)
        need -= len(clear)
    return np.concatenate(out)


def sample_candidates(dh: DHTable, joint_limits_rad: np.ndarray, camera: CameraIntrinsics,
                      board: BoardSpec, n: int, rng: np.random.Generator,
                      limits: ViewLimits | None = None, *, occluded: Occlusion | None = None,
                      max_draws: int = 2_000_000, batch: int = 8192,
                      setup: str = DEFAULT_SETUP) -> np.ndarray:
    """Random joint configurations whose board view is usable.

    Parameters
    ----------
    dh : DHTable
        The model the views are predicted with (the planner: the nominal one; the simulator:
        the robot it renders).
    joint_limits_rad : array, shape (7, 2)
    camera : CameraIntrinsics
    board : BoardSpec
    n : int
        Configurations wanted.
    rng : numpy.random.Generator
    limits : ViewLimits, optional
        Joint margin, image margin and facing angle (``floor_clearance_m`` is the business of
        ``occluded``); default ``ViewLimits()``.
    occluded : callable, optional
        ``occluded(q_rad (k, 7)) -> bool array (k,)``, True where something hides the board
        (or the configuration is otherwise unusable, e.g. hits the floor). Called only on views
        that pass the geometric test, and only on as many as are still needed.
    max_draws : int
        Give up (`NoUsableViewsError`) after this many random configurations.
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
    limits = limits or ViewLimits()
    lo, hi = _joint_box(joint_limits_rad, limits.joint_margin_rad)
    if n < 1:
        raise ConfigError(f"number of candidates must be >= 1, got {n}")
    kept: list[np.ndarray] = []
    count, drawn = 0, 0
    while count < n:
        if drawn >= max_draws:
            # what moves the view: the fixed camera, or (eye-in-hand) the fixed board
            move = ("the board (board.placement) or widen the camera's view (camera.fovy_deg)"
                    if setup == "eye_in_hand" else "the camera (camera.position_base_m)")
            raise NoUsableViewsError(f"only {count} of {n} usable views in {drawn} random "
                                     "configurations: relax the view limits (poses.margin_px, "
                                     f"poses.max_angle_deg) or move {move}")
        q = rng.uniform(lo, hi, (batch, lo.size))
        drawn += batch
        T = camera_view(setup, forward_kinematics(dh, q))  # the camera's view (rmc.setup)
        # the facing test is cheap and removes most draws before the projection
        facing = facing_angle_rad(T, board) <= limits.max_angle_rad
        q, T = q[facing], T[facing]
        q = q[visible(T, camera, board, margin_px=limits.margin_px,
                      max_angle_rad=limits.max_angle_rad)]
        if occluded is not None:
            q = _first_clear(q, n - count, occluded)
        kept.append(q[: n - count])
        count += len(kept[-1])
    return np.concatenate(kept)


__all__ = ["NoUsableViewsError", "Occlusion", "random_configurations", "sample_candidates"]
