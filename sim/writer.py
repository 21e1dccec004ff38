"""Write a simulated experiment in the dataset format of DESIGN.md §4."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from rmc.dataset import Poses, Truth, atomic_write_bytes, write_dataset, write_truth
from rmc.robot import RobotSpec

from .simulate import SimulatedDataset, contact_sheet
from .truth import CameraPlacement


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a grey (H, W) or RGB (H, W, 3) uint8 image."""
    img = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def write_simulated_dataset(folder: Path | str, sim: SimulatedDataset, *, robot: RobotSpec,
                            placement: CameraPlacement, pose_ids: np.ndarray | None = None,
                            validation_pose_ids: list[int] | None = None,
                            preview: bool = True) -> Path:
    """dataset.yaml, poses.csv (with images), images/, truth.yaml and preview.png.

    Parameters
    ----------
    folder : path
    sim : SimulatedDataset
    robot : RobotSpec
        Its name and joint limits go to dataset.yaml.
    placement : CameraPlacement
        Written to dataset.yaml for information (the nominal camera placement).
    pose_ids : array of int, shape (n,), optional
        Default ``0..n-1``.
    validation_pose_ids : list of int, optional
        Poses held out of the identification (``rmc-identify`` honours the list).
    """
    root = Path(folder)
    n = sim.n_poses
    ids = np.arange(n) if pose_ids is None else np.asarray(pose_ids)
    images = None
    if sim.images is not None:
        images = tuple(f"images/{int(i):04d}.png" for i in ids)
        for name, img in zip(images, sim.images):
            atomic_write_bytes(root / name, encode_png(img))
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
                  board=sim.board, extra=extra)
    noise = dataclasses.asdict(sim.noise)
    joint = {}
    if sim.truth.has_joint_errors:
        joint = {"joint_compliance_rad_per_Nm": sim.truth.joint_compliance_rad_per_Nm.tolist(),
                 "transmission_ratio": sim.truth.transmission_ratio.tolist()}
    write_truth(root, Truth(sim.true_dh, sim.injected_errors, noise, ids,
                            np.array(sim.q_actual_rad), np.array(sim.T_cam_board),
                            None if sim.tau_true_Nm is None else np.array(sim.tau_true_Nm)),
                extra={"seed": int(sim.seed),
                       "T_cam_base_true": np.asarray(sim.truth.T_cam_base_true).tolist(),
                       **joint})
    if preview and sim.images:
        atomic_write_bytes(root / "preview.png", encode_png(contact_sheet(sim.images)))
    return root

