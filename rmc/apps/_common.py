"""What every entry point shares: the config folder, one-line user errors, the run folder.

`hydra_app` replaces ``@hydra.main``: before Hydra runs it prints a usage line with
``--help``, and refuses an override of a key no config defines (with or without ``+``) or a
missing mandatory value in one line (exit status 2, the nearest known key named); inside the
job it takes the run folder's lock and copies what the command prints into its log file.
"""

from __future__ import annotations

import contextlib
import difflib
import fcntl
import functools
import io
import json
import logging
import os
import sys
import textwrap
import threading
from collections.abc import Callable, Iterator, Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

from ..exceptions import ConfigError, RmcError
from ..resources import CONFIG_DIR, code_fingerprint
from ..settings import Section

#: The configs folder: the repository's configs/ (editable install) or the copy in the wheel.
CONFIG_PATH = str(CONFIG_DIR)

#: Mappings whose entries the user names (no config lists them all).
OPEN_MAPPINGS = ("errors.values",)

#: Top-level keys that do not change a run's results (left out of its settings fingerprint).
NOT_SETTINGS = ("resume", "progress", "cache")

#: Where the printed lines of a run are logged (configs/rmc_*.yaml: file handler only).
RUN_LOG = "rmc.run"
logging.getLogger(RUN_LOG).addHandler(logging.NullHandler())  # outside a job: nowhere


def _unique_stamp() -> str:
    """Time to the microsecond and the process id: no two runs share a default folder."""
    return f"{datetime.now():%H-%M-%S.%f}-p{os.getpid()}"


def register_resolvers() -> None:
    """``${rmc_unique:}`` for the run folders of configs/rmc_*.yaml (cached per config, so a
    sweep's jobs share one sweep folder, as Hydra's ``now`` does)."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("rmc_unique"):
        OmegaConf.register_new_resolver("rmc_unique", _unique_stamp, use_cache=True)


register_resolvers()


@contextlib.contextmanager
def user_errors(prog: str) -> Iterator[None]:
    """Turn a user's mistake into one line on stderr and exit status 2, without a traceback.

    A linear-algebra failure (numpy's LinAlgError, a ValueError) is no known mistake: one line
    that says so, the traceback in the run's log, exit status 1."""
    from numpy.linalg import LinAlgError

    try:
        yield
    except RmcError as exc:
        _fail(prog, str(exc))
    except LinAlgError as exc:
        logging.getLogger(RUN_LOG).error("linear algebra failed", exc_info=True)
        print(f"{prog}: error: a linear-algebra step failed ({exc}): the data is degenerate in "
              "a way rmc's input checks do not catch; the traceback is in the run folder's log "
              "(please report it)", file=sys.stderr)
        sys.exit(1)
    except (ValueError, KeyError) as exc:
        # Config values the core rejects (out of range, unknown names).
        msg = exc.args[0] if exc.args else repr(exc)
        _fail(prog, str(msg))
    except OSError as exc:  # a file or folder the user named: unreadable, read-only, disk full
        if exc.filename is None:
            raise
        _fail(prog, f"{exc.filename}: {exc.strerror}")


def output_folder_problem(path: Path) -> str | None:
    """Why a folder cannot be made or written at ``path`` (None when it can): the nearest
    existing folder on the way is a file, or not writable."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p.parent != p:
        p = p.parent
    if not p.is_dir():
        return f"{p} is a file, not a folder"
    if not os.access(p, os.W_OK | os.X_OK):
        return f"cannot write into {p} (permission denied)"
    return None


def _fail(prog: str, msg: str, log: bool = True) -> None:
    if log:
        logging.getLogger(RUN_LOG).error(f"error: {msg}")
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


def poses_file(poses: dict, robot: Mapping[str, Any] | None = None):
    """Joint angles of ``poses.file`` (a poses.csv), or None for random poses.

    With ``robot`` (configs/robot) every angle must lie within its ``joint_limits_rad``.
    """
    if not poses.get("file"):
        return None
    from rmc.dataset import read_poses

    limits = None
    if robot is not None:
        limits = Section(robot, "robot").array("joint_limits_rad", (7, 2))
    return read_poses(original_path(poses["file"]), limits).q_rad


def pose_count(poses: dict, q_given, what: str = "calibration") -> int:
    """How many poses a run uses, and a line saying where they come from.

    ``poses.file`` means exactly its poses; ``poses.fill=true`` fills up to ``poses.count``
    with random ones; without a file, ``poses.count`` random (or planned) poses.
    """
    p = Section(poses, "poses")
    count = p.int("count", min=1)
    if q_given is None or not p.mapping.get("file"):
        return count if q_given is None else len(q_given)
    k = len(q_given)
    fill = p.bool("fill", False)
    n = max(count, k) if fill else k
    if fill and n > k:
        how = f"the {k} poses of {p.mapping['file']} and {n - k} random ones (poses.fill=true)"
    else:
        how = f"exactly the {k} poses of {p.mapping['file']}" + \
            ("" if fill or count == k else
             f" (poses.count={count} ignored; poses.fill=true fills up with random ones)")
    print(f"{what} poses: {how}")
    return n


# ----------------------------------------------------------------------------- run folders
_LOCKS: dict[Path, int] = {}


def lock_run_dir(out: Path) -> None:
    """Hold ``out/.rmc.lock`` exclusively until the process ends; refuse a folder that
    another live run holds (the lock goes with its process, so a crashed run's folder is
    free again)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / ".rmc.lock"
    if path.resolve() in _LOCKS:
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise RmcError(f"{out}: another run is writing into this folder (it holds "
                       f"{path.name}); give another hydra.run.dir") from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    _LOCKS[path.resolve()] = fd


def save_hydra_configs(cfg, out: Path, now: bool = True) -> Callable[[bool], None]:
    """``.hydra/config.yaml``, ``hydra.yaml`` and ``overrides.yaml`` as Hydra writes them, but
    only once the run holds its folder (configs/rmc_*.yaml set ``hydra.output_subdir: null``,
    so that a refused run cannot overwrite a live run's record).

    The texts are made here; with ``now`` the files are written by a thread (each write waits
    for its fsync, 4 ms to 0.1 s on a busy disk, which the run need not wait for). Call the
    returned function with whether the run was taken before the job ends: it waits for the
    writes and raises what they raised; without ``now`` it writes them then if the run was
    taken (a folder of a finished run keeps its record until a run of it is not refused).
    """
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from ..dataset import atomic_write_text

    hydra_cfg = HydraConfig.instance().cfg
    texts = [(out / ".hydra" / name, OmegaConf.to_yaml(node))
             for name, node in (("config.yaml", cfg), ("hydra.yaml", hydra_cfg),
                                ("overrides.yaml", hydra_cfg.hydra.overrides.task))]
    errors: list[BaseException] = []

    def write() -> None:
        try:
            for path, text in texts:
                atomic_write_text(path, text)
        except BaseException as exc:  # re-raised by wait() in the job's thread
            errors.append(exc)

    writer = threading.Thread(target=write, name="rmc-hydra-record")
    if now:
        writer.start()

    def wait(taken: bool = True) -> None:
        if not now:
            if not taken:
                return
            writer.start()
        writer.join()
        if errors:
            raise errors[0]

    return wait


def settings_of(cfg) -> dict:
    """The resolved config of a job without the keys that do not change its results."""
    from omegaconf import OmegaConf

    c = OmegaConf.to_container(cfg, resolve=True)
    return {k: v for k, v in c.items() if k not in NOT_SETTINGS and k != "hydra"}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, Mapping):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out or {prefix[:-1]: {}}
    return {prefix[:-1]: d}


def _digest(obj: Any) -> str:
    import hashlib

    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


#: What a run refused by `resume_check` leaves in a folder of a finished run instead of
#: touching it (the sweep's end counts it as failed; a later run of the folder removes it).
REFUSED_FILE = "refused.json"


class RunRefused(ConfigError):
    """The run folder holds a finished run of other settings or code (`resume_check`)."""


def _finished(metrics: Path) -> bool:
    """Whether metrics.json says the job finished (``status: ok``; a failed or interrupted
    job is redone)."""
    try:
        return json.loads(metrics.read_text()).get("status") == "ok"
    except (OSError, ValueError):
        return False


def resume_check(cfg, out: Path, resume: bool) -> bool:
    """Record the run's fingerprint (settings and code) in ``out/fingerprint.json``; True
    when the folder already holds a finished run of the same settings and code.

    A finished run of other settings or code is an error naming what differs (unless
    ``resume`` is false: then it is redone).
    """
    from ..dataset import atomic_write_text

    settings = settings_of(cfg)
    mine = {"settings": _digest(settings), "code": code_fingerprint(),
            "values": _flat(settings)}
    fp_path = out / "fingerprint.json"
    done = _finished(out / "metrics.json")
    if done and resume:
        try:
            old = json.loads(fp_path.read_text())
        except (OSError, ValueError):
            raise RunRefused(f"{out}: holds a finished run without a fingerprint.json (of an "
                             "older rmc): resume=false redoes it") from None
        if old.get("settings") == mine["settings"] and old.get("code") == mine["code"]:
            (out / REFUSED_FILE).unlink(missing_ok=True)
            print(f"{out}: finished before with the same settings and code "
                  f"(fingerprint {mine['settings'][:12]}/{mine['code'][:12]}), skipped")
            return True
        diffs = []
        if old.get("settings") != mine["settings"]:
            a, b = old.get("values", {}), mine["values"]
            for k in sorted(set(a) | set(b)):
                if a.get(k, "<unset>") != b.get(k, "<unset>"):
                    diffs.append(f"{k}: {a.get(k, '<unset>')} -> {b.get(k, '<unset>')}")
            what = "other settings (" + (", ".join(diffs[:4]) or "?") + \
                (f", {len(diffs) - 4} more" if len(diffs) > 4 else "") + ")"
        else:
            what = f"other code (rmc sources {old.get('code', '?')[:12]} -> " \
                   f"{mine['code'][:12]})"
        from .outcome import in_multirun

        raise RunRefused(f"{out}: holds a finished run of {what}; resume=false redoes it, or "
                         f"give another {'hydra.sweep.dir' if in_multirun() else 'hydra.run.dir'}")
    (out / REFUSED_FILE).unlink(missing_ok=True)
    if (out / "metrics.json").is_file():  # redone: old results must not pass for this run's
        (out / "metrics.json").unlink()
    atomic_write_text(fp_path, json.dumps(mine, indent=2, default=repr) + "\n")
    return False


# ----------------------------------------------------------------------------- the entry point
def hydra_app(prog: str, config_name: str, early: Callable[[list[str]], None] | None = None
              ) -> Callable[[Callable], Callable[[], None]]:
    """``@hydra_app("rmc-x", "rmc_x")`` in place of ``@hydra.main(...)`` (see the module
    docstring); ``early(argv)`` is called first, before Hydra composes the config (work to
    start in the background, e.g. worker processes' imports)."""
    import hydra

    def decorate(task: Callable) -> Callable[[], None]:
        @functools.wraps(task)
        def job(cfg) -> Any:
            log = logging.getLogger(RUN_LOG)
            try:
                lock_run_dir(run_dir())
            except RmcError as exc:  # not logged: the log file is the live run's
                _fail(prog, str(exc), log=False)
            except OSError as exc:  # a read-only run folder
                _fail(prog, f"hydra.run.dir: cannot write into {run_dir()} ({exc.strerror})",
                      log=False)
            # a folder of a finished run keeps its record until this run is taken
            fresh = not _finished(run_dir() / "metrics.json")
            recorded = save_hydra_configs(cfg, run_dir(), now=fresh)
            log.info(f"{prog} {' '.join(_task_overrides())}")
            real = sys.stdout
            sys.stdout = _Tee(real, log)
            try:
                return task(cfg)
            finally:
                sys.stdout.flush()
                sys.stdout = real
                # the record follows the run that holds the folder: a fresh one, or one that
                # redoes the finished run (whose metrics.json it removed); a refused or
                # skipped one leaves the finished run's record
                recorded(fresh or not _finished(run_dir() / "metrics.json"))

        hydra_main = hydra.main(version_base="1.3", config_path=CONFIG_PATH,
                                config_name=config_name)(job)

        def run() -> None:
            argv = sys.argv[1:]
            if "--help" in argv or "-h" in argv:
                print(usage(prog, config_name, sys.modules[task.__module__].__doc__))
            else:
                if early is not None:
                    early(argv)
                known, mode = check_overrides(prog, config_name, argv)
                if known:
                    with _known_mode(mode):
                        hydra_main()
                    return
            hydra_main()

        @functools.wraps(task)
        def main() -> None:
            try:
                run()
                sys.stdout.flush()
            except BrokenPipeError:
                # the reader left (``--help | head``): no traceback, and none at exit either
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                sys.exit(1)

        return main

    return decorate


def _task_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    return list(HydraConfig.get().overrides.task)


class _Tee(io.TextIOBase):
    """Print as usual and log each complete line to the run's log file."""

    def __init__(self, stream, log: logging.Logger):
        self.stream, self.log, self.pending = stream, log, ""

    def write(self, s: str) -> int:
        self.stream.write(s)
        self.pending += s
        *lines, self.pending = self.pending.split("\n")
        for line in lines:
            if line.strip():
                self.log.info(line)
        return len(s)

    def flush(self) -> None:
        if self.pending.strip():
            self.log.info(self.pending)
        self.pending = ""
        self.stream.flush()

    def isatty(self) -> bool:
        return self.stream.isatty()

    def fileno(self) -> int:
        return self.stream.fileno()

    @property
    def encoding(self) -> str:
        return getattr(self.stream, "encoding", "utf-8")


def usage(prog: str, config_name: str, doc: str | None) -> str:
    """The usage line (from the app module's docstring) and the primary config's keys with
    their comments (the config file without its ``hydra:`` block)."""
    pars = [p.strip("\n") for p in (doc or prog).replace("``", "").strip().split("\n\n")]
    line = next((p for p in pars[1:] if p.strip().startswith(prog)), None)
    if line is not None:
        use, desc = textwrap.dedent(line).strip(), pars[0].strip()
    else:
        use, _, desc = pars[0].strip().rstrip(".").partition(": ")
        desc = desc or (pars[1].strip() if len(pars) > 1 else "")
    if use.startswith(prog + ":"):
        use = prog + " [key=value ...]"
    desc = textwrap.fill(" ".join(desc.split()), 79)  # the docstring's own line breaks out
    lines = (Path(CONFIG_PATH) / f"{config_name}.yaml").read_text().splitlines()
    end = next((k for k, t in enumerate(lines) if t.startswith("hydra:")), len(lines))
    while end > 0 and (not lines[end - 1].strip() or lines[end - 1].startswith("#")):
        end -= 1
    keys = "\n".join("  " + t for t in lines[:end])
    return (f"usage: {use}\n\n{desc}\n\n"
            f"main keys (key=value on the command line; configs/{config_name}.yaml):\n"
            f"{keys}\n\nGroups are the folders of {CONFIG_PATH} (e.g. noise=none); "
            "Hydra's own help follows.\n")


def _leaves(d: Any, prefix: str = "") -> list[str]:
    """Every key path of a nested mapping (inner ones too)."""
    out = []
    if isinstance(d, Mapping):
        for k, v in d.items():
            key = f"{prefix}{k}"
            out.append(key)
            out.extend(_leaves(v, key + "."))
    return out


def _groups() -> set[str]:
    root = Path(CONFIG_PATH)
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_dir()}


def check_overrides(prog: str, config_name: str, argv: list[str]) -> tuple[bool, Any]:
    """Refuse, in one line and with exit status 2, an override of a key that the composed
    config does not define (with or without ``+``; the nearest known key is named), and a
    mandatory value (``???``) that no override gives.

    Returns ``(known, mode)``: whether the composition here fixes Hydra's run mode (the
    command line's group selections composed, no ``hydra.mode`` override), and that mode
    (``hydra.mode``: None unless a config sets it), which `hydra_app` hands to Hydra instead
    of Hydra composing the whole config once more to read it."""
    from hydra import compose, initialize_config_dir
    from hydra._internal.utils import get_args_parser
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf, open_dict

    try:
        args = get_args_parser().parse_args(argv)
        overrides = OverridesParser.create().parse_overrides(args.overrides)
    except BaseException:  # Hydra reports malformed command lines itself
        return False, None
    if args.config_name or args.config_path or args.config_dir or args.info \
            or args.shell_completion or args.hydra_help:
        return False, None
    groups = _groups()
    selections, keys, mode_given, folders_given = [], [], False, {}
    for o in overrides:
        key = o.key_or_group
        if key in ("hydra.run.dir", "hydra.sweep.dir") and not o.is_sweep_override():
            folders_given[key] = o.value()
        if key == "hydra" or key.startswith(("hydra.", "hydra/")):
            # a launcher or sweeper group could set hydra.mode: Hydra reads it then
            mode_given = mode_given or key in ("hydra", "hydra.mode") or key.startswith("hydra/")
            continue
        if key in groups:
            if not o.is_sweep_override() and not o.is_delete():
                selections.append(o.input_line)
        else:
            keys.append(o)
    try:
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
            cfg = compose(config_name, overrides=selections, return_hydra_config=True)
    except Exception as exc:  # e.g. a group option that does not exist
        msg = " ".join(str(exc).split("\nConfig search path")[0].split())
        head, _, options = msg.partition(" Available options in ")
        if options:  # "'noise': default none" -> "(noise: default, none)"
            group, _, names = options.partition(": ")
            head += f" (options of {group}: {', '.join(names.split())})"
        _fail(prog, head)
    finally:
        GlobalHydra.instance().clear()
    mode = cfg.hydra.mode
    # Hydra makes the run (or sweep) folder before any job starts: check it here
    folder_key = "hydra.sweep.dir" if args.multirun or str(mode).upper().endswith("MULTIRUN") \
        else "hydra.run.dir"
    try:
        folder = Path(str(folders_given[folder_key] if folder_key in folders_given
                          else OmegaConf.select(cfg, folder_key)))
    except Exception:  # an interpolation only Hydra's run resolves: Hydra's own check
        folder = None
    with open_dict(cfg):  # the rest is the job's config (hydra's node refers to job values)
        del cfg["hydra"]
    container = OmegaConf.to_container(cfg, resolve=False, throw_on_missing=False)
    known = _leaves(container)
    known_set = set(known)
    given = set()
    for o in keys:
        key = o.key_or_group
        given.add(key)
        if key in known_set or any(key.startswith(m + ".") for m in OPEN_MAPPINGS
                                   if m in known_set):
            continue
        near = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]}?" if near else ""
        _fail(prog, f"unknown config key '{key}' in '{o.input_line}': no config defines "
                    f"it{hint} (`{prog} --help` lists the keys)")
    for key in sorted(OmegaConf.missing_keys(cfg)):  # a set: name the same one every time
        if key not in given and not key.startswith("hydra."):
            _fail(prog, f"missing value for '{key}': give {key}=... on the command line "
                        f"(`{prog} --help` says what it is)")
    problem = None if folder is None else output_folder_problem(folder)
    if problem:
        _fail(prog, f"{folder_key}={folder}: {problem}", log=False)
    return not mode_given, mode


@contextlib.contextmanager
def _known_mode(mode: Any):
    """Hydra's ``get_mode`` returning ``mode`` (what `check_overrides` composed) instead of
    composing the config once more to read ``hydra.mode`` (0.1 s of every command); Hydra
    1.3 calls it once, before the run or multirun."""
    from hydra._internal.hydra import Hydra

    original = Hydra.get_mode
    Hydra.get_mode = lambda self, config_name, overrides: mode
    try:
        yield
    finally:
        Hydra.get_mode = original


def exit_for_warnings(prog: str, warnings: list[str], allow: bool) -> None:
    """Print the run's warnings; exit with status 4 unless ``allow_warnings=true``.

    Exit statuses: 2 a user's mistake (the input), 3 a failed gate, 4 a result with warnings.
    """
    for w in warnings:
        print(f"{prog}: warning: {w}", file=sys.stderr)
    if warnings and not allow:
        print(f"{prog}: {len(warnings)} warning(s): the outputs are written, but the result is "
              "doubtful (exit 4; allow_warnings=true accepts it)", file=sys.stderr)
        sys.exit(4)
