"""rmc-import's time on a bag of full-size images: the pass over every frame (stamps, the
change that checks the camera clock), the still periods, and the images it writes.

    .venv/bin/python benchmarks/import_bag.py [--stops 20] [--width 1280] [--height 960]
                                              [--encoding mono8|bgr8|jpeg]

The bag (written with the tests' writer, `tests/bagfiles.py`: 100 Hz joint states, 10 Hz
images, 1 s stops and 0.8 s moves) holds a textured view per stop and one that slides while
the arm moves. One JSON line: frames, bag size, the import's wall time, per frame and per
written image.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bagfiles import WAM_JOINTS, image_times, stop_and_go, write_bag  # noqa: E402

from rmc.bag import import_bag  # noqa: E402
from rmc.dh import DHTable  # noqa: E402
from rmc.targets import BoardSpec  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stops", type=int, default=20)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=960)
    ap.add_argument("--encoding", default="mono8", choices=["mono8", "bgr8", "jpeg"])
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    shape = (a.height, a.width) if a.encoding == "mono8" else (a.height, a.width, 3)
    texture = rng.integers(0, 256, (shape[0], 2 * shape[1]) + shape[2:], dtype=np.uint8)
    stills = [np.roll(texture, 37 * k, axis=1)[:, :a.width] for k in range(a.stops)]
    rec = stop_and_go(rng.uniform(-1, 1, (a.stops, 7)))
    K = np.array([[1791.0, 0, (a.width - 1) / 2], [0, 1791.0, (a.height - 1) / 2], [0, 0, 1]])
    with tempfile.TemporaryDirectory() as tmp:
        bag = write_bag(Path(tmp) / "bag", "db3", rec, still_image=lambda k: stills[k],
                        moving_image=lambda t: np.roll(texture, int(300 * t), axis=1)[:, :a.width],
                        K=K, encoding=a.encoding)
        size_mb = sum(f.stat().st_size for f in Path(bag).rglob("*") if f.is_file()) / 1e6
        t0 = time.perf_counter()
        res = import_bag(bag, Path(tmp) / "ds", joint_names=WAM_JOINTS,
                         nominal_dh=DHTable(np.eye(9, 4)),
                         joint_limits_rad=np.tile([-2.0, 2.0], (7, 1)),
                         board=BoardSpec(9, 6, 0.035))
        wall = time.perf_counter() - t0
    frames = len(image_times(rec))
    print(json.dumps({"benchmark": "import_bag", "encoding": a.encoding,
                      "image": f"{a.width}x{a.height}", "frames": frames, "poses": len(res.poses),
                      "bag_mb": round(size_mb, 1), "wall_s": round(wall, 2),
                      "ms_per_frame": round(1e3 * wall / frames, 2),
                      "clock_estimate_s": round(res.time_offset.offset_s, 3),
                      "clock_trusted": res.time_offset.trusted}))


if __name__ == "__main__":
    main()
