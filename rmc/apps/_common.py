"""What every entry point shares: the config folder, one-line user errors, the run folder."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

from ..exceptions import RmcError
from ..settings import Section

#: configs/ sits at the repository's top level; the editable install keeps this path valid.
CONFIG_PATH = str(Path(__file__).resolve().parents[2] / "configs")


@contextlib.contextmanager
def user_errors(prog: str) -> Iterator[None]:
    """Turn a user's mistake into one line on stderr and exit status 2, without a traceback."""
    try:
        yield
    except RmcError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except (ValueError, KeyError) as exc:
        # Config values the core rejects (out of range, unknown names).
        msg = exc.args[0] if exc.args else repr(exc)
        print(f"{prog}: error: {msg}", file=sys.stderr)
        sys.exit(2)


def run_dir() -> Path:
    """The Hydra run folder of this job (works under `hydra.run.dir=...` and in sweeps)."""
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def original_path(p: str | Path) -> Path:
    """A path from the command line, relative to where the user ran the command."""
    from hydra.utils import to_absolute_path

    return Path(to_absolute_path(str(p)))


def view_limits(poses: dict):
    """configs/poses -> `rmc.visibility.ViewLimits`."""
    import numpy as np

    from ..visibility import ViewLimits

    p = Section(poses, "poses")
    return ViewLimits(margin_px=p.float("margin_px", min=0.0),
                      max_angle_rad=float(np.deg2rad(p.float("max_angle_deg", min=0.0,
                                                             max=90.0))),
                      joint_margin_rad=p.float("joint_margin_rad", min=0.0),
                      floor_clearance_m=p.float("floor_clearance_m"))


def poses_file(poses: dict):
    """Joint angles of ``poses.file`` (a poses.csv), or None for random poses."""
    if not poses.get("file"):
        return None
    from rmc.dataset import read_poses

    return read_poses(original_path(poses["file"])).q_rad
