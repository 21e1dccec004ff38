"""Named parameter blocks: what the identifier estimates, as data.

The solver sees one flat vector ``x`` (n,) and a Jacobian with one column per entry; people and
files see names and units. This module is the one place that maps between them, in the manner
of robot_calibration's named free parameters. A model's parameters are a sequence of blocks:

* ``dh``: the 9x4 DH table, 36 parameters ``FRAME.NAME`` (`rmc.dh`), m and rad;
* ``joint``: per-joint non-geometric terms of the effective joint angle
  ``q_eff = q + rho * q - c * tau`` (`rmc.joint_model`; tau the torque holding the arm):
  ``K.ratio`` (relative, 1) and ``K.compliance`` (rad/(N m));
* ``intrinsics``: the camera of a pixel residual (fx, fy, cx, cy in px, distortion, 1).

A block has names, units and an update rule (every block here is additive: ``x + dx``); its
columns are the slice of the flat vector it occupies, in the order of the blocks. The order
matters for the identifier: of a set of parameters that share one null direction the *latest*
is removed (`rmc.identify.identifiable_columns`), so the DH block comes first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .dh import IS_ANGLE, PARAMETER_NAMES, DHTable
from .joint_model import JOINT_MODELS, parameter_names

#: Display scale and unit of each internal unit (tables and plots).
DISPLAY_UNITS: dict[str, tuple[float, str]] = {
    "m": (1e3, "mm"),
    "rad": (180.0 / np.pi, "deg"),
    "1": (1e6, "ppm"),
    "rad/Nm": (1e6, "µrad/(N·m)"),
    "px": (1.0, "px"),
}


@dataclass(frozen=True)
class ParameterBlock:
    """One named group of parameters.

    Attributes
    ----------
    name : str
        ``'dh'``, ``'joint'``, ``'intrinsics'``.
    names : tuple of str
        One per parameter, unique across the blocks of a model.
    units : tuple of str
        Keys of `DISPLAY_UNITS`: ``'m'``, ``'rad'``, ``'1'``, ``'rad/Nm'``, ``'px'``.
    """

    name: str
    names: tuple[str, ...]
    units: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.names) != len(self.units):
            raise ValueError(f"block {self.name}: {len(self.names)} names, {len(self.units)} units")
        unknown = set(self.units) - set(DISPLAY_UNITS)
        if unknown:
            raise ValueError(f"block {self.name}: unknown units {sorted(unknown)}")

    def __len__(self) -> int:
        return len(self.names)

    def update(self, values: np.ndarray, step: np.ndarray) -> np.ndarray:
        """The update rule: additive."""
        return values + step


DH_BLOCK = ParameterBlock("dh", PARAMETER_NAMES,
                          tuple("rad" if a else "m" for a in IS_ANGLE))


#: The camera of a pixel residual (`rmc.pixels`): focal lengths and principal point (px) and
#: OpenCV's distortion k1, k2, p1, p2, k3 (unit 1).
INTRINSICS_BLOCK = ParameterBlock("intrinsics", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2",
                                                 "k3"), ("px",) * 4 + ("1",) * 5)
#: The same through a fisheye (`rmc.camera`, ``equidistant``): its k1..k4 (unit 1).
EQUIDISTANT_INTRINSICS_BLOCK = ParameterBlock("intrinsics", ("fx", "fy", "cx", "cy", "k1", "k2",
                                                             "k3", "k4"), ("px",) * 4 + ("1",) * 4)
#: The same for OpenCV's rational model (ROS's ``rational_polynomial``, 8 coefficients).
RATIONAL_INTRINSICS_BLOCK = ParameterBlock(
    "intrinsics", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
    ("px",) * 4 + ("1",) * 8)


def intrinsics_block(distortion_model: str, n_dist: int = 5) -> ParameterBlock:
    """The ``intrinsics`` block of a lens model (`rmc.camera.DISTORTION_MODELS`) with ``n_dist``
    coefficients (plumb_bob: 8 is the rational model, fewer the five of ``INTRINSICS_BLOCK``)."""
    if distortion_model == "equidistant":
        return EQUIDISTANT_INTRINSICS_BLOCK
    return RATIONAL_INTRINSICS_BLOCK if n_dist == 8 else INTRINSICS_BLOCK


def joint_block(joint_model: str) -> ParameterBlock | None:
    """The ``joint`` block of a joint model (`rmc.joint_model`): None for ``geometric``;
    ``K.compliance`` (rad/(N m)) and, for ``compliance_ratio``, ``K.ratio`` (1) first."""
    names = parameter_names(joint_model)
    if not names:
        return None
    return ParameterBlock("joint", names,
                          tuple("1" if n.endswith(".ratio") else "rad/Nm" for n in names))


@dataclass(frozen=True)
class Parameters:
    """A model's parameters: blocks and their values as one flat vector.

    Attributes
    ----------
    blocks : tuple of ParameterBlock
        The first is always ``dh``.
    values : array, shape (n,)
        Concatenated block values in block order (internal units: m, rad, 1, rad/(N m), px).
    """

    blocks: tuple[ParameterBlock, ...]
    values: np.ndarray

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=float).reshape(-1)
        n = sum(len(b) for b in self.blocks)
        if v.size != n:
            raise ValueError(f"{n} parameters in the blocks, {v.size} values")
        if not self.blocks or self.blocks[0].name != "dh":
            raise ValueError("the first parameter block must be 'dh'")
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"repeated parameter blocks: {names}")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "blocks", tuple(self.blocks))

    @classmethod
    def from_dh(cls, dh: DHTable, extra: Sequence[tuple[ParameterBlock, np.ndarray]] = ()
                ) -> Parameters:
        """The DH table and, optionally, further blocks with their values."""
        blocks = (DH_BLOCK,) + tuple(b for b, _ in extra)
        values = np.concatenate([dh.flat] + [np.asarray(v, float).reshape(-1) for _, v in extra])
        return cls(blocks, values)

    # --------------------------------------------------------------------------- naming
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for b in self.blocks for n in b.names)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(u for b in self.blocks for u in b.units)

    @property
    def size(self) -> int:
        return int(self.values.size)

    @property
    def is_angle(self) -> np.ndarray:
        """Whether each parameter is an angle (rad), shape (n,)."""
        return np.array([u == "rad" for u in self.units])

    def display_scale(self) -> np.ndarray:
        """Factor from internal to display units per parameter, shape (n,)."""
        return np.array([DISPLAY_UNITS[u][0] for u in self.units])

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"unknown parameter {name!r}") from None

    def slice(self, block: str) -> slice:
        """The columns of ``block`` in the flat vector."""
        start = 0
        for b in self.blocks:
            if b.name == block:
                return slice(start, start + len(b))
            start += len(b)
        raise KeyError(f"no parameter block {block!r}")

    def has(self, block: str) -> bool:
        return any(b.name == block for b in self.blocks)

    def block(self, name: str) -> np.ndarray:
        """The values of one block."""
        return self.values[self.slice(name)]

    # --------------------------------------------------------------------------- values
    @property
    def dh(self) -> DHTable:
        return DHTable.from_flat(self.values[:len(DH_BLOCK)])

    def with_values(self, values: np.ndarray) -> Parameters:
        return Parameters(self.blocks, values)

    def __add__(self, step: np.ndarray) -> Parameters:
        """Apply each block's update rule to its part of ``step``, shape (n,)."""
        step = np.asarray(step, dtype=float).reshape(-1)
        out = np.empty_like(self.values)
        for b in self.blocks:
            s = self.slice(b.name)
            out[s] = b.update(self.values[s], step[s])
        return Parameters(self.blocks, out)

    def __sub__(self, other: Parameters) -> np.ndarray:
        return self.values - other.values


def as_parameters(model: DHTable | Parameters) -> Parameters:
    """A DH table as the one-block parameter set; a parameter set as it is."""
    return model if isinstance(model, Parameters) else Parameters.from_dh(model)


__all__ = ["ParameterBlock", "Parameters", "DH_BLOCK", "INTRINSICS_BLOCK",
           "EQUIDISTANT_INTRINSICS_BLOCK", "RATIONAL_INTRINSICS_BLOCK", "intrinsics_block",
           "DISPLAY_UNITS", "JOINT_MODELS",
           "as_parameters", "joint_block"]
