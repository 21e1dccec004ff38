"""Views rendered and written as a stream, in worker processes: memory flat in the number of
views.

Each worker compiles the scene from its inputs (the MJCF is regenerated from the same
frozen values, so every process renders the same model), opens its own EGL context and
`BoardRenderer`, and for each view it is given renders it at the actual joint angles,
corrupts it with that view's own noise generator (`sim.simulate.image_streams`), writes the
PNG and returns a thumbnail for the contact sheet. The parent holds only thumbnails: no view
outlives its worker's task. The order of completion does not matter: every random draw of a
view comes with its job.

Given a `DetectSource`, the worker also detects the board in the very array it wrote
(`rmc.measure.batch.detect_view`; PNG is lossless, so reading the file back gives the same
array) and returns the detection, a few hundred bytes. The parent then measures the folder as
`rmc-identify` measures one (`rmc.measure.measure_dataset`: the chessboard's phase decided once
per dataset, then each pose) from those detections instead of reading every image again:
detection overlaps rendering, and the result is the folder's measurement bit for bit.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import (
    FIRST_COMPLETED,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    as_completed,
    wait,
)
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rmc.camera import CameraIntrinsics
from rmc.dataset import atomic_write_bytes, read_dataset
from rmc.dh import DHTable
from rmc.measure.batch import ViewDetection, detect_view
from rmc.measure.dataset import predicted_board_poses
from rmc.measure.detect import MIN_CORNERS
from rmc.processes import in_worker, pool_context, start_server
from rmc.robot import RobotSpec
from rmc.targets import Target

from .glare import GlareSpot
from .noise import NoiseSpec, corrupt_image
from .render import BoardRenderer
from .scene import PlateSpec, RenderSpec, build_scene_for
from .simulate import (
    ContactSheet,
    SimulatedDataset,
    glare_spots,
    image_streams,
    sheet_layout,
    thumbnail,
)
from .truth import CameraPlacement
from .writer import encode_png, write_simulated_dataset

#: Fewer views than this per worker are rendered in this process (a pool costs ~0.5 s).
MIN_VIEWS_PER_WORKER = 4


@dataclass(frozen=True)
class SceneSource:
    """What a worker compiles its scene from (`sim.scene.build_scene_for`'s arguments)."""

    dh: DHTable
    robot: RobotSpec
    camera: CameraIntrinsics
    board: Target
    plate: PlateSpec
    render: RenderSpec = RenderSpec()
    grayscale: bool = True
    setup: str = "eye_to_hand"


@dataclass(frozen=True)
class DetectSource:
    """What a worker detects each view with: the dataset's own board and camera (dataset.yaml),
    as `rmc.measure.measure_dataset` reads them, and its ``min_corners``."""

    board: Target
    camera: CameraIntrinsics
    min_corners: int = MIN_CORNERS


@dataclass(frozen=True)
class ViewJob:
    """One view to render, write and measure.

    Attributes
    ----------
    index : int
        Row of the view in poses.csv (and its place in the contact sheet).
    q_rad : array, shape (7,)
        Actual joint angles.
    light_scale : float
    rng : numpy.random.Generator
        The view's image-noise generator, positioned at its first draw.
    image : str
        Path of its PNG under the dataset folder.
    T_cam_board_pred : array, shape (4, 4), optional
        The nominal prediction of the board pose (`rmc.measure.dataset.predicted_board_poses`)
        for the detection, m.
    glare : GlareSpot, optional
        Its highlight (`sim.simulate.glare_spots`).
    """

    index: int
    q_rad: np.ndarray
    light_scale: float
    rng: np.random.Generator
    image: str
    T_cam_board_pred: np.ndarray | None = None
    glare: GlareSpot | None = None


@dataclass(frozen=True)
class StreamedViews:
    """What the parent keeps of the views.

    Attributes
    ----------
    preview : array of uint8
        Contact sheet of every view (`sim.simulate.contact_sheet`'s, laid out by
        `sim.simulate.sheet_layout`).
    detections : tuple of ViewDetection, or None
        Each view's detection, by job index (with a `DetectSource`).
    """

    preview: np.ndarray
    detections: tuple[ViewDetection, ...] | None = None


class _Worker:
    """A process's scene and renderer."""

    def __init__(self, source: SceneSource, noise: NoiseSpec, root: Path,
                 thumb_width_px: int, detect: DetectSource | None = None) -> None:
        scene = build_scene_for(source.setup, source.dh, source.robot, source.camera,
                                source.board, source.plate, source.render)
        self.renderer = BoardRenderer(scene, grayscale=source.grayscale)
        self.noise, self.root = noise, Path(root)
        self.thumb_width_px = thumb_width_px
        self.detect = detect
        # writes the PNG (its fsync waits ~4 ms for the disk, no CPU) while the view is
        # detected and shrunk
        self._io = ThreadPoolExecutor(1)

    def run(self, job: ViewJob) -> tuple[int, np.ndarray, ViewDetection | None]:
        image = corrupt_image(self.renderer.render(job.q_rad, job.light_scale, job.glare),
                              self.noise, job.rng)
        written = self._io.submit(atomic_write_bytes, self.root / job.image, encode_png(image))
        d, det = self.detect, None
        if d is not None:  # on the array as the file holds it (BGR when in colour)
            stored = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
            det = detect_view(stored, d.board, d.camera, job.T_cam_board_pred,
                              min_corners=d.min_corners)
        thumb = thumbnail(image, self.thumb_width_px)
        written.result()  # a view is done once its file is whole on disk
        return job.index, thumb, det

    def close(self) -> None:
        self._io.shutdown()
        self.renderer.close()


_WORKER: _Worker | None = None


def _init_worker(*args) -> None:
    global _WORKER
    cv2.setNumThreads(1)  # the processes already fill the cores
    _WORKER = _Worker(*args)


def _run(job: ViewJob):
    return _WORKER.run(job)


def _pool_context() -> multiprocessing.context.BaseContext:
    return pool_context(__name__)


def use_pool(n_views: int, workers: int | None = None) -> int:
    """Worker processes `stream_views` starts for ``n_views`` (0: renders in this process)."""
    workers = max(1, min(int(workers or os.cpu_count() or 1), n_views // MIN_VIEWS_PER_WORKER))
    nested = in_worker()
    return 0 if workers == 1 or nested else workers


def prestart(n_views: int, workers: int | None = None) -> None:
    """Start the fork server (it imports this module, ~0.5 s) while the caller prepares the
    views, when `stream_views` will use worker processes."""
    if use_pool(n_views, workers):
        start_server(__name__)


def stream_views(root: Path | str, source: SceneSource, noise: NoiseSpec,
                 jobs: Iterable[ViewJob], n_views: int, *, workers: int | None = None,
                 progress: bool = False, on_tail: Callable[[], None] | None = None,
                 detect: DetectSource | None = None) -> StreamedViews:
    """Render and write ``n_views`` views into the dataset folder ``root`` (and detect the
    board in each, with ``detect``).

    Parameters
    ----------
    root : path
        The dataset folder; each job's PNG goes to ``root / job.image``.
    source : SceneSource
    noise : NoiseSpec
    jobs : iterable of ViewJob, length n_views
        Consumed while the workers render (their generators may be made lazily).
    n_views : int
    workers : int, optional
        Processes; default all cores. One, fewer than `MIN_VIEWS_PER_WORKER` views per worker,
        or a caller that is itself a pool's worker (a sweep job): in this process.
    progress : bool
    on_tail : callable, optional
        Called once every job is handed out (the last views are in flight): work to start
        while the cores finish them (e.g. the report's imports), not earlier, which would
        hold its memory through the whole stream.
    detect : DetectSource, optional
        Detect the board in each view as it is written (the jobs carry their predictions).

    Returns
    -------
    StreamedViews
    """
    root = Path(root)
    (root / "images").mkdir(parents=True, exist_ok=True)
    workers = use_pool(n_views, workers)
    columns, thumb_width_px = sheet_layout(n_views)
    args = (source, noise, root, thumb_width_px, detect)
    sheet: ContactSheet | None = None
    detections: dict[int, ViewDetection] = {}
    from tqdm import tqdm

    def collect(index, thumb, det) -> None:
        nonlocal sheet
        if sheet is None:
            sheet = ContactSheet(n_views, (source.camera.height, source.camera.width)
                                 + thumb.shape[2:], columns, thumb_width_px)
        sheet.add(index, thumb)
        if det is not None:
            detections[index] = det
        bar.update()

    with tqdm(total=n_views, desc="render", unit="view",
              disable=not progress) as bar:
        if not workers:
            worker = _Worker(*args)
            try:
                for job in jobs:
                    collect(*worker.run(job))
                if on_tail is not None:
                    on_tail()
            finally:
                worker.close()
        else:
            with ProcessPoolExecutor(workers, mp_context=_pool_context(),
                                     initializer=_init_worker, initargs=args) as pool:
                # a few views in flight per worker: results are collected (and dropped) as
                # they come, jobs made as they are needed
                pending: set = set()
                for job in jobs:
                    pending.add(pool.submit(_run, job))
                    if len(pending) >= 3 * workers:
                        done, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for fut in done:
                            collect(*fut.result())
                if on_tail is not None:
                    on_tail()
                for fut in as_completed(pending):
                    collect(*fut.result())
    if sheet is None:
        raise ValueError("stream_views needs at least one view")
    if detect is None:
        return StreamedViews(sheet.image)
    return StreamedViews(sheet.image, tuple(detections[k] for k in range(n_views)))


def render_dataset(folder: Path | str, sim: SimulatedDataset, *, robot: RobotSpec,
                   placement: CameraPlacement, validation_pose_ids: list[int] | None = None,
                   workers: int | None = None, progress: bool = False,
                   on_tail: Callable[[], None] | None = None,
                   detect_min_corners: int | None = None) -> StreamedViews:
    """Write a simulated dataset drawn without images (``simulate_dataset(render=False)``)
    with its views: dataset.yaml, poses.csv, truth.yaml, then the images streamed
    (`stream_views`) and preview.png.

    Parameters
    ----------
    folder : path
    sim : SimulatedDataset
        With ``images`` None; pose ids ``0..n-1``.
    robot, placement, validation_pose_ids
        As for `sim.writer.write_simulated_dataset`.
    workers, progress, on_tail
        As for `stream_views`.
    detect_min_corners : int, optional
        Detect the board in each view as `rmc.measure.measure_dataset` would in the written
        folder with this ``min_corners`` (the board, camera and predictions of the dataset
        read back): pass ``StreamedViews.detections`` to ``measure_dataset``.

    Returns
    -------
    StreamedViews
    """
    root = Path(folder)
    write_simulated_dataset(root, sim, robot=robot, placement=placement,
                            validation_pose_ids=validation_pose_ids, preview=False,
                            streamed=True)
    ds = read_dataset(root)
    streams = image_streams(sim.seed, sim.n_poses, sim.noise, sim.n_validation)
    detect, T_pred = None, [None] * sim.n_poses
    if detect_min_corners is not None:
        detect = DetectSource(ds.board, ds.camera, int(detect_min_corners))
        T_pred = predicted_board_poses(ds)
    spots = glare_spots(sim.seed, sim.n_poses, sim.render, sim.board, sim.plate,
                        sim.n_validation)
    jobs = (ViewJob(k, sim.q_actual_rad[k], light, rng, ds.poses.image[k], T_pred[k],
                    spots[k])
            for k, (light, rng) in enumerate(streams))
    out = stream_views(root, SceneSource(sim.true_dh, robot, sim.camera, sim.board, sim.plate,
                                         sim.render, setup=sim.setup), sim.noise, jobs,
                       sim.n_poses,
                       workers=workers, progress=progress, on_tail=on_tail, detect=detect)
    atomic_write_bytes(root / "preview.png", encode_png(out.preview))
    return out
