"""Why a view yields no measurement: a reason (an enum whose value reads as text) and a detail
with numbers. A rejected view is reported, never dropped."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from ..exceptions import RmcError


class RejectReason(str, Enum):
    """Why a view yields no measurement. The value is the human-readable reason."""

    FILE_MISSING = "file missing"
    CORRUPT_IMAGE = "corrupt or unreadable image"
    IMAGE_SIZE = "image size differs from the camera's"
    BLANK_IMAGE = "blank image"
    BOARD_NOT_FOUND = "board not found"
    OUTSIDE_FRAME = "board partially outside the frame"
    INCOMPLETE_CORNERS = "incomplete corner set"
    ORDER_AMBIGUOUS = "order ambiguous"
    CORNERS_HIDDEN = "corners hidden"
    TOO_FEW_CORNERS = "too few corners"
    POSE_FAILED = "pose estimation failed"
    REPROJECTION = "reprojection error too large"
    POSE_UNCERTAIN = "pose too uncertain"


class ViewRejected(RmcError):
    """A view cannot be measured; :func:`measure_views` turns it into a :class:`Rejection`.

    Attributes
    ----------
    reason : RejectReason
    detail : str
        What was seen, with numbers (e.g. ``"rms 2.31 px > 1.00 px"``).
    """

    def __init__(self, reason: RejectReason, detail: str = ""):
        super().__init__(f"{reason.value}: {detail}" if detail else reason.value)
        self.reason = reason
        self.detail = detail

    def __reduce__(self):
        # workers send rejections back pickled; the default would pass the message as reason
        return (type(self), (self.reason, self.detail))


@dataclass(frozen=True)
class Rejection:
    """A view that produced no measurement.

    Attributes
    ----------
    pose_id : int
    reason : RejectReason
        Compares equal to its string value, e.g. ``"blank image"``.
    detail : str
    """

    pose_id: int
    reason: RejectReason
    detail: str = ""

