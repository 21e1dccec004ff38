"""Write a simulated experiment in the dataset format of the README."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from rmc.dataset import Poses, Truth, atomic_write_bytes, write_dataset, write_truth
from rmc.robot import RobotSpec

from .simulate import SimulatedDataset, contact_sheet, sheet_layout
from .truth import BoardPlacement, CameraPlacement

#: zlib's fastest level, Huffman coding only, each row as differences to its left neighbour:
#: 10 ms for a noisy 1280x960 grey view against 12.5 ms for OpenCV's default (run-length
#: coding), 1 % smaller; a plain store would take 1 ms but 2.8 times the disk.
_PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1,
               cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
               cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a grey (H, W) or RGB (H, W, 3) uint8 image (lossless)."""
    img = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img, _PNG_PARAMS)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def image_files(pose_ids: np.ndarray) -> tuple[str, ...]:
    """poses.csv's ``image`` of each pose: ``images/NNNN.png`` under the dataset folder."""
    return tuple(f"images/{int(i):04d}.png" for i in pose_ids)


def _rendering_truth(sim: SimulatedDataset, ids: np.ndarray) -> dict:
    """truth.yaml keys of what was rendered: the printed phase, the occlusion per pose."""
    out: dict = {"occlusion": dataclasses.asdict(sim.occlusion),
                 "render": {k: (list(v) if isinstance(v, tuple) else v)
                            for k, v in dataclasses.asdict(sim.render).items()}}
    # the printed pattern's size over the dataset's square_m (sim.scene.PlateSpec.print_scale)
    out["board_print_scale"] = float(sim.plate.print_scale)
    if sim.board.kind == "chessboard":  # the colour the texture has (auto renders white)
        out["board_origin_square"] = "black" if sim.board.origin_square == "black" else "white"
    if sim.hidden_corners is not None:
        out["hidden_corners"] = [
            {"pose_id": int(p), "count": int(h.sum()),
             "corner_ids": [int(c) for c in np.flatnonzero(h)]}
            for p, h in zip(ids, sim.hidden_corners)]
    return out


def write_simulated_dataset(folder: Path | str, sim: SimulatedDataset, *, robot: RobotSpec,
                            placement: CameraPlacement | BoardPlacement,
                            pose_ids: np.ndarray | None = None,
                            validation_pose_ids: list[int] | None = None,
                            preview: bool = True, streamed: bool = False) -> Path:
    """dataset.yaml, poses.csv (with images), images/, truth.yaml and preview.png.

    Parameters
    ----------
    folder : path
    sim : SimulatedDataset
    robot : RobotSpec
        Its name and joint limits go to dataset.yaml.
    placement : CameraPlacement or BoardPlacement
        Written to dataset.yaml for information (the nominal camera placement, or the board's
        and the camera mount for eye-in-hand, whose dataset.yaml also says ``setup``).
    pose_ids : array of int, shape (n,), optional
        Default ``0..n-1``.
    validation_pose_ids : list of int, optional
        Poses held out of the identification (``rmc-identify`` honours the list).
    preview : bool
        Write preview.png (a contact sheet of ``sim.images``).
    streamed : bool
        ``sim.images`` is None because the caller renders and writes the views itself
        (`sim.stream`, into `image_files`): poses.csv lists them all the same.
    """
    root = Path(folder)
    n = sim.n_poses
    ids = np.arange(n) if pose_ids is None else np.asarray(pose_ids)
    images = image_files(ids) if sim.images is not None or streamed else None
    if sim.images is not None:
        for name, img in zip(images, sim.images):
            atomic_write_bytes(root / name, encode_png(img))
    if isinstance(placement, BoardPlacement):  # eye-in-hand: the board is what stands still
        extra = {"robot": robot.name, "source": "rmc-simulate",
                 "board_placement": {"position_base_m": list(placement.position_base_m),
                                     "facing_base": list(placement.facing_base),
                                     "x_axis_base": None if placement.x_axis_base is None
                                     else list(placement.x_axis_base)},
                 "camera_mount": np.asarray(robot.mount_row).tolist()}
    else:
        extra = {"robot": robot.name, "source": "rmc-simulate",
                 "camera_placement": {"position_base_m": list(placement.position_base_m),
                                      "target_base_m": list(placement.target_base_m),
                                      "up_base": list(placement.up_base)}}
    if validation_pose_ids:
        extra["validation_pose_ids"] = [int(i) for i in validation_pose_ids]
    write_dataset(root, nominal_dh=sim.nominal_dh, joint_limits_rad=robot.joint_limits_rad,
                  poses=Poses(ids, np.array(sim.q_commanded_rad), images,
                              None if sim.tau_nominal_Nm is None else np.array(sim.tau_nominal_Nm)),
                  camera=sim.camera,
                  board=sim.board, extra=extra, setup=sim.setup)
    noise = dataclasses.asdict(sim.noise)
    # the base plate in the true reference frame: the camera's, or the eye-in-hand board's
    base_key = "T_board_base_true" if sim.setup == "eye_in_hand" else "T_cam_base_true"
    truth_extra = {"seed": int(sim.seed),
                   base_key: np.asarray(sim.truth.T_cam_base_true).tolist()}
    truth_extra.update(_rendering_truth(sim, ids))
    if sim.truth.has_joint_errors:
        truth_extra["joint_compliance_rad_per_Nm"] = \
            sim.truth.joint_compliance_rad_per_Nm.tolist()
        truth_extra["transmission_ratio"] = sim.truth.transmission_ratio.tolist()
    write_truth(root, Truth(sim.true_dh, sim.injected_errors, noise, ids,
                            np.array(sim.q_actual_rad), np.array(sim.T_cam_board),
                            T_cam_board_commanded=sim.T_cam_board_commanded,
                            injected_extra=sim.truth.joint_parameters() or None,
                            tau_g_Nm=None if sim.tau_true_Nm is None else
                            np.array(sim.tau_true_Nm)),
                extra=truth_extra)
    if preview and sim.images:
        atomic_write_bytes(root / "preview.png", encode_png(contact_sheet(
            sim.images, *sheet_layout(len(sim.images)))))
    return root


def read_hidden_corners(folder: Path | str, n_corners: int) -> tuple[np.ndarray, np.ndarray]:
    """The hidden corners truth.yaml records (written by `write_simulated_dataset`).

    Returns
    -------
    pose_id : array of int, shape (n,)
    hidden : array of bool, shape (n, n_corners)
        ``hidden[i, id]``: corner ``id`` was hidden in pose ``pose_id[i]``.
    """
    import yaml

    entries = yaml.safe_load((Path(folder) / "truth.yaml").read_text()).get(
        "hidden_corners") or []
    pid = np.array([int(e["pose_id"]) for e in entries], dtype=np.int64)
    hidden = np.zeros((len(entries), int(n_corners)), dtype=bool)
    for i, e in enumerate(entries):
        hidden[i, [int(c) for c in e["corner_ids"]]] = True
    return pid, hidden
