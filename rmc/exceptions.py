"""Errors a user can cause. The apps print them as one line and exit non-zero."""

from __future__ import annotations


class RmcError(Exception):
    """Base class: a user-facing problem, reported in one line without a traceback."""


class DatasetError(RmcError):
    """A dataset file is missing or malformed. The message names the file and row or field."""


class ConfigError(RmcError):
    """A configuration value is out of range or inconsistent."""


class RankDeficiencyError(RmcError):
    """The poses cannot identify parameters that the model itself could identify.

    Attributes
    ----------
    rank : int
        Rank of the identification Jacobian of the data.
    expected_rank : int
        Rank the model reaches with generic poses.
    affected : list of str
        Parameters that the data leaves unidentified beyond the structural ones.
    """

    def __init__(self, message: str, rank: int, expected_rank: int, affected: list[str]):
        super().__init__(message)
        self.rank = rank
        self.expected_rank = expected_rank
        self.affected = affected


class TooFewPosesError(RmcError):
    """Fewer valid poses remain than the identification needs."""


class BagError(RmcError):
    """A ROS bag cannot make a dataset (a missing topic, no still period, a wrong image size).

    The message names the bag and the problem.
    """
