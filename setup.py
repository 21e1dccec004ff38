"""Ship the top-level configs/ and assets/ inside the wheel as rmc/_data/ (rmc.resources
finds them there when no source tree is beside the package). Metadata is in pyproject.toml."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

DATA = ("configs", "assets")


class BuildPyWithData(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):  # the source tree is used as it is
            return
        here = Path(__file__).resolve().parent
        for name in DATA:
            shutil.copytree(here / name, Path(self.build_lib) / "rmc" / "_data" / name,
                            dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithData})
