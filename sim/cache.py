"""A content-addressed cache of rendered and measured views, shared across runs and sweeps.

An entry is keyed by everything that determines the images and their measurements (robot,
camera, board, plate, noise, injected-error model, seed, poses, measurement settings, a
format version) and by the code that made it (`rmc.resources.code_fingerprint`: a hash of
rmc's and sim's sources, the configs and the assets), and holds the dataset folder exactly as
a run writes it (images, truth, measurements.csv) plus the rejected views. Entries are written
to a temporary folder and renamed into place, so an interrupted run never leaves a
half-written entry. Images are hard-linked between the cache and the run folders (copied
across file systems); every other file is copied. Restoring an entry marks it used
(``COMPLETE``'s mtime), and `ViewCache.prune` removes the least recently used first.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rmc.resources import code_fingerprint

#: Bump when what an entry holds, or how it is made, changes.
CACHE_FORMAT = 1


def _plain(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {"__type__": type(x).__name__,
                **{f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}}
    if isinstance(x, np.ndarray):
        return {"__array__": list(x.shape), "data": [repr(float(v)) for v in x.ravel()]}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in sorted(x.items())}
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def fingerprint(**parts: Any) -> str:
    """A stable hex key of dataclasses, arrays and plain values (float bits included), and
    of the code (`rmc.resources.code_fingerprint`)."""
    text = json.dumps({"format": CACHE_FORMAT, "code": code_fingerprint(),
                       **{k: _plain(v) for k, v in parts.items()}},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


#: Bookkeeping of a run folder that is no part of a cached result.
RUN_FILES = (".rmc.lock", "fingerprint.json")

#: What is hard-linked rather than copied (large, and never edited in place).
LINKED = (".png",)


def _link_or_copy(src: str, dst: str) -> str:
    """Hard-link images (copy across file systems, or where links are refused); copy the
    rest, so that a user who edits a run's text files never changes the cache."""
    if src.endswith(LINKED):
        with contextlib.suppress(OSError):
            if os.path.lexists(dst):
                os.unlink(dst)
            os.link(src, dst)
            return dst
    return shutil.copy2(src, dst)


@dataclasses.dataclass(frozen=True)
class CacheEntry:
    """One entry: ``kind`` (views or results), ``key``, size in bytes, last use (epoch s)."""

    kind: str
    key: str
    path: Path
    size_bytes: int
    used_s: float


def _size(folder: Path, seen: set[tuple[int, int]]) -> int:
    """Bytes of the files under ``folder``, each inode once (hard links share their data)."""
    total = 0
    for p in folder.rglob("*"):
        st = p.lstat()
        if p.is_file() and (st.st_dev, st.st_ino) not in seen:
            seen.add((st.st_dev, st.st_ino))
            total += st.st_size
    return total


class ViewCache:
    """Cached views (``views/<key>``) and finished results (``results/<key>``) under ``root``.

    A views entry is a run's dataset folder (images, truth, measurements.csv) and its
    rejected views; a results entry is everything else a run wrote (calibration.yaml,
    report, figures, exports, metrics.json), for a job whose every setting is the same.
    """

    def __init__(self, root: Path | str):
        self.root = Path(root)

    def path(self, kind: str, key: str) -> Path:
        return self.root / kind / key

    def has(self, kind: str, key: str) -> bool:
        return (self.path(kind, key) / "COMPLETE").is_file()

    def store(self, kind: str, key: str, folder: Path, extra_files: dict[str, str] | None = None,
              ignore: tuple[str, ...] = ()) -> None:
        """Copy ``folder`` in as entry ``kind/key`` (atomically), with extra text files."""
        parent = self.root / kind
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{key}."))
        try:
            shutil.copytree(folder, tmp / "payload", copy_function=_link_or_copy,
                            ignore=shutil.ignore_patterns(*ignore, *RUN_FILES))
            for name, text in (extra_files or {}).items():
                (tmp / name).write_text(text)
            (tmp / "COMPLETE").write_text("")
            try:
                os.rename(tmp, self.path(kind, key))
            except OSError:  # another job stored the same entry first: keep theirs
                shutil.rmtree(tmp, ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def restore(self, kind: str, key: str, folder: Path) -> Path:
        """The entry's payload into ``folder``: images hard-linked (copied across file
        systems), other files copied. Marks the entry used; returns the entry's folder."""
        folder.mkdir(parents=True, exist_ok=True)
        entry = self.path(kind, key)
        shutil.copytree(entry / "payload", folder, dirs_exist_ok=True,
                        copy_function=_link_or_copy)
        with contextlib.suppress(OSError):
            os.utime(entry / "COMPLETE")
        return entry

    def entries(self) -> list[CacheEntry]:
        """Every complete entry, least recently used first."""
        out, seen = [], set()
        for kind_dir in sorted(p for p in self.root.glob("*") if p.is_dir()):
            for e in sorted(kind_dir.iterdir()):
                if (e / "COMPLETE").is_file():
                    out.append(CacheEntry(kind_dir.name, e.name, e, _size(e, seen),
                                          (e / "COMPLETE").stat().st_mtime))
        return sorted(out, key=lambda e: e.used_s)

    def prune(self, max_bytes: int) -> list[CacheEntry]:
        """Remove the least recently used entries until the rest hold at most ``max_bytes``
        (and unfinished temporary folders). Returns the removed entries."""
        for tmp in self.root.glob("*/.*"):
            # a live job may be writing one: only those untouched for a day are left-overs
            if tmp.is_dir() and time.time() - tmp.stat().st_mtime > 86400:
                shutil.rmtree(tmp, ignore_errors=True)
        entries = self.entries()
        total = sum(e.size_bytes for e in entries)
        removed = []
        for e in entries:
            if total <= max_bytes:
                break
            shutil.rmtree(e.path, ignore_errors=True)
            total -= e.size_bytes
            removed.append(e)
        return removed
