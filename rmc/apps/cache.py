"""``rmc-cache info|prune [max_gb=G] [dir=DIR]``: the size of the view and results cache, and
a bound on it.

``info`` lists the number of entries and their size per kind (views, results) and the oldest
and latest use; ``prune`` removes the least recently used entries until the cache holds at
most ``max_gb`` GB (default 5). The cache is ``dir``, else $RMC_CACHE_DIR, else .cache/rmc
(as configs/rmc_calibrate.yaml's ``cache.dir``).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

PROG = "rmc-cache"
USAGE = f"usage: {PROG} info|prune [max_gb=G] [dir=DIR]"


def _fail(msg: str) -> None:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    sys.exit(2)


def _parse(argv: list[str]) -> tuple[str, dict[str, str]]:
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE + "\n\n" + (__doc__ or "").split("\n\n", 1)[1].strip())
        sys.exit(0 if argv else 2)
    command, opts = argv[0], {}
    if command not in ("info", "prune"):
        _fail(f"unknown command '{command}' ({USAGE})")
    for a in argv[1:]:
        key, eq, value = a.partition("=")
        if not eq or key not in ("max_gb", "dir"):
            _fail(f"unknown argument '{a}' ({USAGE})")
        opts[key] = value
    return command, opts


def _gb(n: int) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 1e8 else f"{n / 1e6:.1f} MB"


def main(argv: list[str] | None = None) -> None:
    from sim.cache import ViewCache

    command, opts = _parse(sys.argv[1:] if argv is None else argv)
    root = Path(opts.get("dir") or os.environ.get("RMC_CACHE_DIR") or ".cache/rmc")
    cache = ViewCache(root)
    if command == "prune":
        try:
            max_gb = float(opts.get("max_gb", "5"))
        except ValueError:
            _fail(f"max_gb: expected a number of GB, got {opts['max_gb']!r}")
        if not max_gb >= 0:
            _fail(f"max_gb: expected a number >= 0, got {opts['max_gb']!r}")
        removed = cache.prune(int(max_gb * 1e9))
        print(f"{root}: removed {len(removed)} entries ({_gb(sum(e.size_bytes for e in removed))}"
              f", least recently used first); {_gb(sum(e.size_bytes for e in cache.entries()))}"
              f" remain (max_gb={max_gb:g})")
        return
    entries = cache.entries()
    if not entries:
        print(f"{root}: empty")
        return
    print(f"{root}: {len(entries)} entries, {_gb(sum(e.size_bytes for e in entries))}")
    for kind in sorted({e.kind for e in entries}):
        es = [e for e in entries if e.kind == kind]
        print(f"  {kind}: {len(es)} entries, {_gb(sum(e.size_bytes for e in es))}, last used "
              f"{time.strftime('%Y-%m-%d %H:%M', time.localtime(es[0].used_s))} .. "
              f"{time.strftime('%Y-%m-%d %H:%M', time.localtime(es[-1].used_s))}")


if __name__ == "__main__":
    main()
