"""Glare on the rendered board: a seeded, saturating highlight in some views.

A glossy print under a lamp shows the lamp's blurred mirror image, a bright patch that washes
out black and white squares alike. MuJoCo's own specular term cannot make one: its lighting is
evaluated per vertex and the texture multiplies the specular colour too, so a specular board
material brightens the white squares only and the black ones stay black (checked with the EGL
renderer, docs/simulation.md). The patch is rendered instead as a veil on the printed face: a
stack of `N_LAYERS` concentric, emissive white discs of opacity ``a_i`` and radius
``rho_i R``, so that at distance r from its centre the face's grey level g becomes

    g' = 1 - (1 - g) prod_{i: r < rho_i R} (1 - a_i),

rising from the print at ``r = R`` to saturation (the innermost disc is opaque) at
``r < rho_{last} R``. It lies 0.1 mm in front of the face per layer, in the board's frame, so
the camera sees it in perspective, the arm in front hides it, and lens, blur and noise act on
it as on the print. It is in geom group 1, which the occlusion rays do not see.

Per view (`draw_glare`, from the view's own `GLARE` stream, `sim.simulate.glare_spots`): with
probability ``share`` a patch, its radius R uniform in ``radius_m``, its centre uniform over
the plate less R at each side (the patch never hangs off the plate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Discs of the veil, outermost first: radius as a fraction of R (1 down to the saturated
#: core's 1/4) and opacity such that a black square inside disc i shows ``b_i = ((i + 1) /
#: N)^2`` of white: ``a_i = 1 - (1 - b_i) / (1 - b_{i-1})``. The steps start small (1/576 of
#: white at R, so no edge there) and grow towards the core, as a lamp's blurred image does.
N_LAYERS = 24
LAYER_RADIUS = tuple(1.0 - 0.75 * i / (N_LAYERS - 1) for i in range(N_LAYERS))
_WHITE = tuple(((i + 1) / N_LAYERS) ** 2 for i in range(N_LAYERS))
LAYER_ALPHA = tuple(1.0 - (1.0 - b) / (1.0 - p) for b, p in zip(_WHITE, (0.0,) + _WHITE[:-1]))
#: Offset of each layer in front of the printed face (along board -z), m.
LAYER_STEP_M = 1e-4
#: Half-thickness of a disc, m.
DISC_HALF_M = 2e-5
#: Geom group of a shown veil (drawn, not seen by occlusion rays) and of a hidden one (not
#: drawn by `mujoco.MjvOption`'s defaults, groups 0-2 only).
SHOWN_GROUP, HIDDEN_GROUP = 1, 3


@dataclass(frozen=True)
class GlareSpot:
    """One view's highlight.

    Attributes
    ----------
    centre_board_m : array, shape (2,)
        Board-frame (x, y) of its centre, m.
    radius_m : float
        Radius R of its outermost disc, m.
    """

    centre_board_m: np.ndarray
    radius_m: float


def draw_glare(share: float, radius_m: tuple[float, float], plate_lo_m: np.ndarray,
               plate_hi_m: np.ndarray, rng: np.random.Generator) -> GlareSpot | None:
    """A view's highlight, or None (no glare in this view).

    Always draws four numbers from ``rng`` (whether, x, y, radius), so the stream's position
    does not depend on the outcome.

    Parameters
    ----------
    share : float
        Probability of a highlight, in [0, 1].
    radius_m : (float, float)
        Range of its radius R, m.
    plate_lo_m, plate_hi_m : array, shape (2,)
        Board-frame (x, y) of the plate's corners (`sim.scene.BoardTexture`): the patch
        stays on the plate, its centre uniform over the plate less R at each side (R at most
        half the plate's shorter side).
    rng : numpy.random.Generator
    """
    u, fx, fy, fr = rng.uniform(size=4)
    lo, hi = np.asarray(plate_lo_m, dtype=float), np.asarray(plate_hi_m, dtype=float)
    if not u < share:
        return None
    r = min(radius_m[0] + fr * (radius_m[1] - radius_m[0]), float(np.min(hi - lo)) / 2.0)
    return GlareSpot(lo + r + np.array([fx, fy]) * (hi - lo - 2.0 * r), float(r))


def glare_assets() -> list[str]:
    """The veil's materials, one per layer (MJCF ``<asset>`` lines)."""
    return [f'<material name="glare{i}" rgba="1 1 1 {a!r}" emission="1" specular="0" '
            f'shininess="0" reflectance="0"/>' for i, a in enumerate(LAYER_ALPHA)]


def glare_geoms() -> list[str]:
    """The veil's discs in the board body (MJCF ``<geom>`` lines), hidden, at the origin with
    radius R = 1 mm; `place_glare` shows, moves and sizes them per view."""
    return [f'<geom name="glare{i}" type="cylinder" group="{HIDDEN_GROUP}" contype="0" '
            f'conaffinity="0" pos="0 0 {-(i + 1) * LAYER_STEP_M!r}" '
            f'size="{1e-3 * LAYER_RADIUS[i]!r} {DISC_HALF_M!r}" material="glare{i}"/>'
            for i in range(N_LAYERS)]


def glare_geom_ids(model) -> np.ndarray | None:
    """Geom ids of the veil's discs in a compiled model, shape (N_LAYERS,); None without."""
    from ._mujoco import mujoco

    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"glare{i}")
           for i in range(N_LAYERS)]
    return None if min(ids) < 0 else np.array(ids)


def place_glare(model, geom_ids: np.ndarray, spot: GlareSpot | None) -> None:
    """Move the veil to ``spot`` (before the kinematics of the view), or hide it (None: its
    discs go to geom group `HIDDEN_GROUP`, which the renderer's default options do not
    draw)."""
    if spot is None:
        model.geom_group[geom_ids] = HIDDEN_GROUP
        return
    model.geom_group[geom_ids] = SHOWN_GROUP
    model.geom_pos[geom_ids, :2] = spot.centre_board_m
    model.geom_size[geom_ids, 0] = spot.radius_m * np.asarray(LAYER_RADIUS)
