"""Where the package's data lives, and a fingerprint of the code that makes results.

From a source tree (the editable install) the configs and the WAM model are the repository's
top-level ``configs/`` and ``assets/``; a wheel carries copies of both as ``rmc/_data/``
(setup.py's build step). The code fingerprint is a SHA-256 over the relative path and the
bytes of every ``*.py`` of the packages ``rmc`` and ``sim``, and of every file of the configs
and assets folders, in sorted order: any edit to what makes a result changes it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_REPO = _PACKAGE.parent


def data_dir(name: str) -> Path:
    """``configs`` or ``assets``: the source tree's folder, else the wheel's copy."""
    source = _REPO / name
    if source.is_dir() and (_REPO / "pyproject.toml").is_file():
        return source
    return _PACKAGE / "_data" / name


CONFIG_DIR = data_dir("configs")
ASSET_DIR = data_dir("assets") / "wam"


def _files(roots: list[tuple[str, Path, str]]) -> list[tuple[str, Path]]:
    out = []
    for label, root, pattern in roots:
        for p in root.rglob(pattern):
            if p.is_file() and "__pycache__" not in p.parts:
                out.append((f"{label}/{p.relative_to(root).as_posix()}", p))
    return sorted(out)


def code_roots() -> list[tuple[str, Path, str]]:
    """(label, folder, glob) of everything the fingerprint covers."""
    # Only sim's location, not the module: sim builds on rmc, never the reverse.
    spec = importlib.util.find_spec("sim")
    roots = [("rmc", _PACKAGE, "*.py")]
    if spec is not None and spec.origin:
        roots.append(("sim", Path(spec.origin).resolve().parent, "*.py"))
    return roots + [("configs", CONFIG_DIR, "*"), ("assets", ASSET_DIR, "*")]


def source_fingerprint(roots: list[tuple[str, Path, str]]) -> str:
    """SHA-256 (32 hex digits) of the relative paths and bytes of the files under ``roots``."""
    h = hashlib.sha256()
    for rel, path in _files(roots):
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:32]


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The fingerprint of this installation's rmc, sim, configs and assets (computed once)."""
    return source_fingerprint(code_roots())
