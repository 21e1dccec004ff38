"""``rmc-nominal robot=wam camera.position=[x,y,z] camera.look_at=[x,y,z] out=DIR``, or for a
camera on the flange ``rmc-nominal setup=eye_in_hand board.placement.position_base_m=[x,y,z]
board.placement.facing_base=[x,y,z] camera.mount=[...] out=DIR``.

Writes the dataset.yaml of a real rig (nominal_dh in the camera frame, or in the board frame
for eye-in-hand; joint_limits, board, camera when its intrinsics are given) from a rough
placement in the base frame (`rmc.settings.rig_nominal`).
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from .. import settings
from ..dataset import atomic_write_text, dataset_meta, yaml_text
from ..exceptions import ConfigError
from ._common import hydra_app, original_path, output_folder_problem, user_errors


@hydra_app("rmc-nominal", "rmc_nominal")
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-nominal"):
        c = OmegaConf.to_container(cfg, resolve=True)
        robot = settings.robot_spec(c["robot"])
        rig = settings.rig_nominal(c, robot)  # eye_to_hand or eye_in_hand (rmc.setup)
        nominal = rig.nominal
        out = original_path(settings.Section(c).str("out")) / "dataset.yaml"
        problem = output_folder_problem(out.parent)
        if problem:
            raise ConfigError(f"out={out.parent}: {problem}")
        before = out.read_text() if out.is_file() else None
        meta = dataset_meta(nominal, robot.joint_limits_rad,
                            settings.optional_camera(c["camera"]),
                            settings.board_spec(c["board"]),
                            {"robot": robot.name, "source": "rmc-nominal", **rig.info},
                            rig.setup)
        text = yaml_text(meta)
        backup = out.with_name("dataset.yaml.bak")
        replaced = before is not None and before != text
        if replaced:  # the folder's dataset.yaml may hold the user's own edits: keep it first
            atomic_write_text(backup, before)
        atomic_write_text(out, text)
        b = nominal.values[0]
        print(f"row b: theta {b[0]:.4f} rad, d {b[1]:.4f} m, a {b[2]:.4f} m, "
              f"alpha {b[3]:.4f} rad")
        print(f"wrote {out}" + (f" (the one it replaced is {backup})" if replaced else ""))


if __name__ == "__main__":
    main()
