"""Sweeps as users run them: Hydra's joblib launcher, submitit's local executor, the cache,
resumption and rmc-aggregate."""

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

from conftest import REPO

BIN = Path(sys.executable).parent


def run(prog: str, *args: str, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=str(cache))
    return subprocess.run([str(BIN / prog), *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=900)


SWEEP = ("-m", "experiment=smoke", "noise.pixel_sigma=0.5,2.0", "poses.count=8,10",
         "poses.validation_count=4", "seed=0,1", "progress=false",
         "allow_warnings=true")  # 8 and 10 poses: little redundancy, on purpose (fast)


def test_joblib_sweep_aggregate_cache_and_resume(tmp_path):
    cache = tmp_path / "cache"
    first = tmp_path / "sweep1"
    p = run("rmc-calibrate", *SWEEP, f"hydra.sweep.dir={first}", cache=cache)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Joblib.Parallel" in p.stdout + p.stderr
    p = run("rmc-aggregate", str(first), cache=cache)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader((first / "summary.csv").open()))
    assert len(rows) == 8
    assert {(r["noise.pixel_sigma"], r["n_calibration"], r["seed"]) for r in rows} == {
        (s, n, seed) for s in ("0.5", "2.0") for n in ("8", "10") for seed in ("0", "1")}
    assert all(r["rank"] == "31" and r["converged"] == "True" for r in rows)
    assert all(float(r["val_rel_position_after_mm"]) < float(r["val_rel_position_before_mm"])
               for r in rows)
    for png in ("validation_vs_poses.png", "kappa_vs_poses.png"):
        assert (first / png).stat().st_size > 10_000
    # the same sweep again, in a new folder: every job's views and results come from the cache
    second = tmp_path / "sweep2"
    p = run("rmc-calibrate", *SWEEP, f"hydra.sweep.dir={second}", cache=cache)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.count("(views from the cache)") == 8
    run("rmc-aggregate", str(second), cache=cache)
    again = list(csv.DictReader((second / "summary.csv").open()))
    assert [r["val_rel_position_after_mm"] for r in again] == \
        [r["val_rel_position_after_mm"] for r in rows]
    # and into the first folder: finished jobs are skipped
    p = run("rmc-calibrate", *SWEEP, f"hydra.sweep.dir={first}", cache=cache)
    assert p.returncode == 0
    assert p.stdout.count("finished before with the same settings and code") == 8
    # other settings into it: every job refused, its finished run left as it was (the first
    # version replaced each metrics.json by the refusal and rewrote the job's overrides, so
    # the finished runs no longer aggregated)
    kept = {f: f.read_bytes() for f in sorted(first.glob("*/metrics.json"))
            + sorted(first.glob("*/.hydra/overrides.yaml"))}
    p = run("rmc-calibrate", *SWEEP, "mode=absolute", f"hydra.sweep.dir={first}", cache=cache)
    assert p.returncode == 8 and p.stdout.count("refused, its finished run kept") == 8
    assert "mode: relative -> absolute" in p.stdout and "hydra.sweep.dir" in p.stdout
    assert {f: f.read_bytes() for f in kept} == kept
    assert run("rmc-aggregate", str(first), cache=cache).returncode == 0
    assert [r["val_rel_position_after_mm"] for r in csv.DictReader(
        (first / "summary.csv").open())] == [r["val_rel_position_after_mm"] for r in rows]
    # the first settings again: skipped, and the refusals gone
    p = run("rmc-calibrate", *SWEEP, f"hydra.sweep.dir={first}", cache=cache)
    assert p.returncode == 0 and not list(first.glob("*/refused.json"))
    # a sweep stopped before its last two jobs: rmc-aggregate names them from multirun.yaml
    stopped = tmp_path / "stopped"
    shutil.copytree(first, stopped)
    for k in ("6", "7"):
        shutil.rmtree(stopped / k)
    p = run("rmc-aggregate", str(stopped), cache=cache)
    assert p.returncode == 0 and p.stdout.count(") never started: no folder") == 2
    assert "(6 jobs; 2 of the sweep's 8 never started)" in p.stdout
    # a baseline no job matches compares nothing: an error, not a pass
    with (first / "summary.csv").open() as f:
        table = list(csv.DictReader(f))
    other = tmp_path / "other.csv"
    with other.open("w", newline="") as f:   # the same sweep at other seeds
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows({**r, "seed": str(int(r["seed"]) + 100)} for r in table)
    p = run("rmc-aggregate", str(first), f"baseline={other}", cache=cache)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"rmc-aggregate: error: no job has a partner in {other}, so nothing was compared (a "
        "baseline of other settings, or of another sweep's layout?)")


def test_submitit_local_sweep_takes_the_cluster_code_path(tmp_path):
    sweep = tmp_path / "submitit"
    p = run("rmc-calibrate", "-m", "hydra/launcher=submitit_local", "experiment=smoke",
            "poses.count=8", "poses.validation_count=4", "seed=0,1", "progress=false",
            "allow_warnings=true", "hydra.launcher.timeout_min=10", f"hydra.sweep.dir={sweep}",
            cache=tmp_path / "c")
    assert p.returncode == 0, p.stderr[-2000:]
    assert (sweep / ".submitit").is_dir()
    p = run("rmc-aggregate", str(sweep), cache=tmp_path / "c")
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader((sweep / "summary.csv").open()))
    assert sorted(r["seed"] for r in rows) == ["0", "1"]


def test_slurm_launcher_config_composes():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(REPO / "configs"), version_base="1.3"):
        cfg = compose("rmc_calibrate", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    assert cfg.hydra.launcher.cpus_per_task == 2


def test_aggregate_of_a_folder_without_jobs_is_one_line(tmp_path):
    p = run("rmc-aggregate", str(tmp_path), cache=tmp_path)
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0
    assert "no job folder with a metrics.json" in p.stderr
