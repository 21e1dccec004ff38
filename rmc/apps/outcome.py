"""How a job and a sweep end (rmc-calibrate, rmc-identify): gates, status, exit status.

* `gate_settings` reads the ``gate.*`` keys before the job runs (a wrong key is one line, exit
  status 2, before any rendering); `finish`, after the job wrote its outputs, marks
  metrics.json ``status: ok``, evaluates the gates on the job's metrics (`rmc.gates`), records
  them in metrics.json, calibration.yaml and the report, writes ``gate.junit``, prints one
  line per gate and, in a single run, ends a failed gate with its line and exit status 3.
* `sweep_job`: in a multirun a job never ends the process (Hydra's joblib launcher would drop
  the other jobs): a user error or an exception becomes ``metrics.json`` with
  ``status: failed`` and the one-line ``reason``, and the sweep goes on.
* `SweepOutcome`, a Hydra callback (``hydra.callbacks`` in configs/rmc_*.yaml): at the end of
  a multirun it reads the sweep's job folders, prints each failed job and ``N of M jobs
  failed``; the exit status is N (at most 100) when jobs failed, else 3 when a job failed a
  gate, else 0.
"""

from __future__ import annotations

import contextlib
import json
import sys
import traceback
from collections.abc import Iterator
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from ..dataset import atomic_write_text
from ..exceptions import RmcError
from ..gates import (
    GateSpec,
    evaluate_gates,
    failure_line,
    figures_from_metrics,
    gate_spec,
    record_gates,
    write_junit,
)
from ._common import (
    REFUSED_FILE,
    RunRefused,
    _finished,
    exit_for_warnings,
    original_path,
    run_dir,
)

#: A gate failed (2 stays "your input is wrong").
EXIT_GATE_FAILED = 3
_MAX_EXIT = 100  # exit statuses above 125 mean signals to a shell


def in_multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def gate_settings(cfg: DictConfig) -> GateSpec:
    """The ``gate`` group of the composed config -> `GateSpec` (junit made absolute)."""
    spec = gate_spec(OmegaConf.to_container(cfg.gate, resolve=True) if "gate" in cfg else None)
    if spec.junit is None:
        return spec
    from dataclasses import replace

    return replace(spec, junit=str(original_path(spec.junit)))


def finished_before(out: Path) -> bool:
    """A run folder whose job finished (metrics.json with ``status: ok``, written last by
    `finish`): resume skips it (after `resume_check` compared its fingerprint); a failed or
    interrupted job is redone."""
    return _finished(out / "metrics.json")


def finish(prog: str, spec: GateSpec, out: Path, metrics: dict,
           allow_warnings: bool = False) -> None:
    """End a job that wrote its outputs into ``out``: status, gates, JUnit file, verdicts.

    ``metrics`` is what the job's metrics.json holds; it is rewritten with ``status: ok`` and
    ``gates`` after calibration.yaml and the report got theirs (written when the job has none).
    In a single run a failed gate exits with status 3 after everything is written; otherwise
    the run's warnings (``metrics['warnings']``) exit with status 4 unless ``allow_warnings``.
    """
    results = evaluate_gates(spec, figures_from_metrics(metrics))
    if spec.junit is not None:
        write_junit(spec.junit, results, f"{prog} gates", str(out))
    # metrics.json last, with its status: a job interrupted before is redone on resume
    record_gates(out, results, {**metrics, "status": "ok"})
    for r in results:
        print(f"{'PASS' if r.passed else 'FAIL'}: {r.message()}")
    if spec.junit is not None:
        print(f"wrote {spec.junit} (JUnit XML, {len(results)} "
              f"gate{'' if len(results) == 1 else 's'})")
    line = failure_line(results)
    if line is None:
        exit_for_warnings(prog, metrics.get("warnings") or [],
                          allow_warnings or in_multirun())
        return
    if in_multirun():  # the sweep's end reports it (SweepOutcome)
        print(f"{prog}: {line}")
        return
    sys.stdout.flush()
    print(f"{prog}: {line}", file=sys.stderr)
    sys.exit(EXIT_GATE_FAILED)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


@contextlib.contextmanager
def sweep_job(prog: str) -> Iterator[None]:
    """In a multirun, turn a failed job into metrics.json ``status: failed`` (with the one-line
    reason) instead of an exit that would end the sweep; outside one, change nothing."""
    if not in_multirun():
        yield
        return
    try:
        yield
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: B036 - a job's sys.exit must not end the sweep
        if isinstance(exc, SystemExit) and exc.code in (None, 0):
            return
        from numpy.linalg import LinAlgError

        if isinstance(exc, RunRefused):  # the finished run stays as it is; the refusal beside it
            reason = _one_line(str(exc))
            from hydra.core.hydra_config import HydraConfig

            atomic_write_text(run_dir() / REFUSED_FILE, json.dumps(
                {"status": "refused", "reason": reason,      # the job's own, for the sweep's end
                 "overrides": list(HydraConfig.get().overrides.task)}, indent=2) + "\n")
            print(f"{prog}: error: {reason} (the sweep goes on)", file=sys.stderr)
            return
        if isinstance(exc, SystemExit):
            reason = f"exited with status {exc.code}"
        elif isinstance(exc, LinAlgError):  # a ValueError, but no known mistake (user_errors)
            reason = _one_line(f"a linear-algebra step failed ({exc}): the data is degenerate in "
                               "a way rmc's input checks do not catch")
            traceback.print_exception(exc)
        elif isinstance(exc, (RmcError, ValueError, KeyError)):  # as user_errors reports them
            reason = _one_line(exc.args[0] if exc.args else repr(exc))
        else:
            reason = _one_line(f"{type(exc).__name__}: {exc}")
            traceback.print_exception(exc)
        out = run_dir()
        atomic_write_text(out / "metrics.json", json.dumps(
            {"status": "failed", "reason": reason, "error": type(exc).__name__}, indent=2) + "\n")
        print(f"{prog}: error: {reason} (job {out.name}; the sweep goes on)", file=sys.stderr)


def _expected_jobs(config: DictConfig) -> list[frozenset[str]] | None:
    """The override lists of the sweep's jobs, as Hydra's basic sweeper expands them (None
    for another sweeper)."""
    if not str(config.hydra.sweeper.get("_target_", "")).endswith("BasicSweeper"):
        return None
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = [f"{k}={v}" for k, v in (config.hydra.sweeper.get("params") or {}).items()]
    args = params + list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    batches = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(args), None)
    return [frozenset(job) for batch in batches for job in batch]


def sweep_folders(config: DictConfig, folders: list[Path]
                  ) -> tuple[list[Path], list[frozenset[str]]]:
    """The job folders of the sweep ``config`` describes, in its order, and the overrides of
    its jobs that have none (never started). A sweeper whose jobs cannot be listed: every
    folder, none missing."""
    expected = _expected_jobs(config)
    if expected is None:
        return folders, []
    mine = {_job_overrides(f): f for f in folders}
    return [mine[o] for o in expected if o in mine], [o for o in expected if o not in mine]


def _job_overrides(folder: Path) -> frozenset[str]:
    """The overrides of the job that last ran in ``folder``: a refused one's (its refusal
    keeps the finished run's record), else the record's."""
    import yaml

    refused = folder / REFUSED_FILE
    if refused.is_file():
        return frozenset(str(x) for x in json.loads(refused.read_text()).get("overrides", []))
    f = folder / ".hydra" / "overrides.yaml"
    return frozenset(str(x) for x in (yaml.safe_load(f.read_text()) or [])) if f.is_file() \
        else frozenset()


def _gate_line(g: dict) -> str:
    """A gate entry of metrics.json in one line: name, value, limit, verdict."""
    v, u = g.get("value"), f" {g['unit']}" if g.get("unit") else ""
    value = "n/a" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
    return f"{g['name']}: {value}{u}, limit {g['limit']}{u} ({g['verdict']})"


class SweepOutcome(Callback):
    """At the end of a multirun: which jobs failed (and why), which failed a gate; sets the
    exit status (see the module docstring)."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        from .aggregate import job_folders, read_job

        root = Path(str(config.hydra.sweep.dir))
        folders, missing = sweep_folders(config, job_folders(root) if root.is_dir() else [])
        refused = {f: json.loads((f / REFUSED_FILE).read_text())["reason"] for f in folders
                   if (f / REFUSED_FILE).is_file()}
        jobs = [read_job(f) for f in folders]
        n = len(jobs) + len(missing)
        failed = [j for j in jobs if j.status == "failed"]
        gated = [j for j in jobs if j.status == "ok" and j.failed_gates and j.folder not in refused]
        for f, reason in refused.items():
            print(f"sweep: job {f.relative_to(root)} refused, its finished run kept: {reason}")
        for j in failed:
            print(f"sweep: job {j.folder.relative_to(root)} "
                  f"({' '.join(f'{k}={v}' for k, v in j.overrides.items())}) failed: {j.reason}")
        for o in missing:
            print(f"sweep: job ({' '.join(sorted(o))}) failed: no job folder (it never started)")
        for j in gated:
            print(f"sweep: job {j.folder.relative_to(root)} "
                  f"({' '.join(f'{k}={v}' for k, v in j.overrides.items())}) failed "
                  + "; ".join(_gate_line(g) for g in j.failed_gates))
        n_failed = len(failed) + len(missing) + len(refused)
        sys.stdout.flush()
        if n_failed:
            print(f"sweep: {n_failed} of {n} jobs failed ({root})", file=sys.stderr)
            sys.exit(min(n_failed, _MAX_EXIT))
        if gated:
            print(f"sweep: {len(gated)} of {n} jobs failed a gate ({root})", file=sys.stderr)
            sys.exit(EXIT_GATE_FAILED)
        print(f"sweep: 0 of {n} jobs failed ({root})")
