"""The situations of issue 14 that concern run folders, resume, the cache, typos, poses.file,
the install, file modes and --help, each replayed as a user meets it."""

import fcntl
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO, one_line_error
from rmc.dataset import atomic_write_text, read_dataset
from rmc.exceptions import DatasetError
from rmc.resources import code_fingerprint, code_roots, source_fingerprint

BIN = Path(sys.executable).parent
SMALL = REPO / "tests/data/wam_small"
SMOKE = ("experiment=smoke", "progress=false")
SMALL_VIEWS = ("camera.width=640", "camera.height=480", "progress=false")  # rmc-simulate


def run(prog: str, *args: str, cwd: Path, cache: Path, bin_dir: Path = BIN,
        ) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=str(cache))
    return subprocess.run([str(bin_dir / prog), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


# ----------------------------------------------------------------------------- run folders
@pytest.fixture(scope="module")
def two_runs(tmp_path_factory) -> tuple[Path, Path, list[Path]]:
    """Two rmc-calibrate runs started at the same moment from one folder (seeds 11, 12)."""
    cwd = tmp_path_factory.mktemp("together")
    cache = cwd / "cache"
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=str(cache))
    procs = [subprocess.Popen([str(BIN / "rmc-calibrate"), *SMOKE, f"seed={s}"], cwd=cwd,
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for s in (11, 12)]
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    return cwd, cache, sorted(cwd.glob("outputs/calibrate/*/*"))


def test_two_runs_at_once_get_their_own_folders_and_results(two_runs):
    _, _, folders = two_runs
    assert len(folders) == 2
    seeds = []
    for f in folders:
        assert {p.name for p in f.glob(".hydra/*")} == {"config.yaml", "hydra.yaml",
                                                         "overrides.yaml"}
        overrides = yaml.safe_load((f / ".hydra/overrides.yaml").read_text())
        seed = int(next(o for o in overrides if o.startswith("seed=")).split("=")[1])
        assert yaml.safe_load((f / ".hydra/config.yaml").read_text())["seed"] == seed
        hydra_cfg = yaml.safe_load((f / ".hydra/hydra.yaml").read_text())["hydra"]
        assert hydra_cfg["runtime"]["output_dir"] == str(f.resolve())
        m = json.loads((f / "metrics.json").read_text())
        assert m["seed"] == seed and m["n_rejected"] == 0 and m["n_calibration"] == 15
        assert yaml.safe_load((f / "calibration.yaml").read_text())["rank"] == 31
        seeds.append(seed)
    assert sorted(seeds) == [11, 12]
    # the two seeds' views differ: each folder holds its own run's images
    a, b = (np.asarray(read_dataset(f / "dataset").poses.q_rad) for f in folders)
    assert not np.allclose(a, b)
    # the name: time to the microsecond and the process id
    assert all(len(f.name.split("-p")) == 2 and "." in f.name for f in folders)


def test_log_file_holds_what_was_printed(two_runs):
    f = two_runs[2][0]
    log = (f / "calibrate.log").read_text()
    assert "rmc-calibrate experiment=smoke" in log
    assert "rank 31, kappa" in log and "wrote " in log and "report.md" in log


def test_a_folder_held_by_a_live_run_is_refused(tmp_path):
    out = tmp_path / "run"
    (out / ".hydra").mkdir(parents=True)
    (out / ".hydra/overrides.yaml").write_text("- seed=11\n")  # the live run's record
    (out / "calibrate.log").write_text("live\n")
    fd = os.open(out / ".rmc.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        p = run("rmc-calibrate", *SMOKE, f"hydra.run.dir={out}", cwd=tmp_path,
                cache=tmp_path / "cache")
    finally:
        os.close(fd)
    assert "another run is writing into this folder" in one_line_error(p, "rmc-calibrate")
    assert not (out / "dataset").exists()
    assert (out / ".hydra/overrides.yaml").read_text() == "- seed=11\n"
    assert (out / "calibrate.log").read_text() == "live\n"
    assert sorted(p.name for p in out.glob(".hydra/*")) == ["overrides.yaml"]


# ----------------------------------------------------------------------------- resume
def test_resume_skips_only_the_same_settings_and_code(two_runs, tmp_path):
    cwd, cache, folders = two_runs
    out = tmp_path / "run"
    shutil.copytree(folders[0], out)
    seed = json.loads((out / "metrics.json").read_text())["seed"]
    (out / ".rmc.lock").unlink()
    same = run("rmc-calibrate", *SMOKE, f"seed={seed}", f"hydra.run.dir={out}", cwd=cwd,
               cache=cache)
    assert same.returncode == 0, same.stderr
    assert "finished before with the same settings and code" in same.stdout
    # other settings into the same folder: one line naming what differs, nothing rewritten
    before = (out / "metrics.json").read_text()
    record = (out / ".hydra/overrides.yaml").read_text()
    other = run("rmc-calibrate", *SMOKE, "seed=6", "mode=absolute", f"hydra.run.dir={out}",
                cwd=cwd, cache=cache)
    line = one_line_error(other, "rmc-calibrate")
    assert f"seed: {seed} -> 6" in line and "mode: relative -> absolute" in line
    assert "resume=false" in line and (out / "metrics.json").read_text() == before
    assert (out / ".hydra/overrides.yaml").read_text() == record   # the run's record kept
    # other code: the fingerprint's code hash differs
    fp = json.loads((out / "fingerprint.json").read_text())
    assert fp["code"] == code_fingerprint()
    (out / "fingerprint.json").write_text(json.dumps(dict(fp, code="0" * 32)))
    stale = run("rmc-calibrate", *SMOKE, f"seed={seed}", f"hydra.run.dir={out}", cwd=cwd,
                cache=cache)
    assert "holds a finished run of other code" in one_line_error(stale, "rmc-calibrate")
    # resume=false redoes it with the new settings
    redo = run("rmc-calibrate", *SMOKE, "seed=6", "mode=absolute", "resume=false",
               f"hydra.run.dir={out}", cwd=cwd, cache=cache)
    assert redo.returncode == 0, redo.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert (m["seed"], m["mode"]) == (6, "absolute")
    assert json.loads((out / "fingerprint.json").read_text())["values"]["seed"] == 6


# ----------------------------------------------------------------------------- the cache
def test_cache_misses_entries_of_edited_code(tmp_path, monkeypatch):
    import sim.cache as sc

    # the same sources copied elsewhere hash alike (the hash is of relative paths and bytes)
    copy = []
    for label, root, pattern in code_roots():
        shutil.copytree(root, tmp_path / label, ignore=shutil.ignore_patterns("__pycache__"))
        copy.append((label, tmp_path / label, pattern))
    assert source_fingerprint(copy) == code_fingerprint()
    # one edited line of the measurement
    module = sorted((tmp_path / "rmc").glob("measure*"))[0]
    module = module if module.is_file() else sorted(module.rglob("*.py"))[0]
    module.write_text(module.read_text() + "\n# an edit\n")
    edited = source_fingerprint(copy)
    assert edited != code_fingerprint()

    cache = sc.ViewCache(tmp_path / "cache")
    (tmp_path / "views").mkdir()
    (tmp_path / "views/a.txt").write_text("x")
    key = sc.fingerprint(seed=3)
    cache.store("views", key, tmp_path / "views")
    assert cache.has("views", sc.fingerprint(seed=3))
    monkeypatch.setattr(sc, "code_fingerprint", lambda: edited)
    assert sc.fingerprint(seed=3) != key and not cache.has("views", sc.fingerprint(seed=3))


def _entry_folder(folder: Path, n_bytes: int) -> Path:
    (folder / "images").mkdir(parents=True)
    (folder / "images/000.png").write_bytes(b"\x89PNG" + bytes(n_bytes))
    (folder / "poses.csv").write_text("pose_id\n0\n")
    return folder


def test_restore_links_images_and_copies_text(tmp_path, monkeypatch):
    import sim.cache as sc

    cache = sc.ViewCache(tmp_path / "cache")
    cache.store("views", "k", _entry_folder(tmp_path / "src", 1000))
    cache.restore("views", "k", tmp_path / "job1")
    entry = cache.path("views", "k") / "payload"
    png, csv = Path("images/000.png"), Path("poses.csv")
    assert (tmp_path / "job1" / png).stat().st_ino == (entry / png).stat().st_ino
    assert (tmp_path / "job1" / csv).stat().st_ino != (entry / csv).stat().st_ino
    # editing the run's text files leaves the cache as it was
    (tmp_path / "job1" / csv).write_text("changed")
    assert (entry / csv).read_text() == "pose_id\n0\n"

    def cross_device(src, dst):
        raise OSError(18, "Invalid cross-device link")

    monkeypatch.setattr(sc.os, "link", cross_device)
    cache.restore("views", "k", tmp_path / "job2")
    copied = tmp_path / "job2" / png
    assert copied.stat().st_ino != (entry / png).stat().st_ino
    assert copied.read_bytes() == (entry / png).read_bytes()


def test_prune_removes_the_least_recently_used_first(tmp_path, capsys):
    from rmc.apps.cache import main
    from sim.cache import ViewCache

    cache = ViewCache(tmp_path / "cache")
    for k, key in enumerate(("old", "mid", "new")):
        cache.store("views", key, _entry_folder(tmp_path / key, 100_000))
        os.utime(cache.path("views", key) / "COMPLETE", (1e9 + k, 1e9 + k))
    cache.restore("views", "old", tmp_path / "job")  # using it makes it the latest
    sizes = {e.key: e.size_bytes for e in cache.entries()}
    assert [e.key for e in cache.entries()] == ["mid", "new", "old"]
    main(["info", f"dir={cache.root}"])
    assert "3 entries" in capsys.readouterr().out
    keep = sizes["new"] + sizes["old"]
    main(["prune", f"max_gb={keep / 1e9}", f"dir={cache.root}"])
    assert "removed 1 entries" in capsys.readouterr().out
    assert sorted(e.key for e in cache.entries()) == ["new", "old"]
    with pytest.raises(SystemExit) as exc:
        main(["prune", "max_gb=lots", f"dir={cache.root}"])
    assert exc.value.code == 2


def test_make_clean_removes_the_cache_and_bench_runs_every_benchmark():
    clean = subprocess.run(["make", "-n", "clean"], cwd=REPO, capture_output=True, text=True)
    assert ".cache/rmc" in clean.stdout
    bench = subprocess.run(["make", "-n", "bench"], cwd=REPO, capture_output=True, text=True)
    names = sorted(p.name for p in (REPO / "benchmarks").glob("*.py"))
    assert names and all(f"benchmarks/{n}" in bench.stdout for n in names)


# ----------------------------------------------------------------------------- implausible input
def _dataset_with(tmp_path: Path, q: np.ndarray) -> Path:
    ds = tmp_path / "ds"
    shutil.copytree(SMALL, ds)
    lines = ["pose_id,q1,q2,q3,q4,q5,q6,q7"] + \
        [",".join([str(i)] + [repr(float(v)) for v in row]) for i, row in enumerate(q)]
    (ds / "poses.csv").write_text("\n".join(lines) + "\n")
    (ds / "measurements.csv").unlink()
    return ds


def test_joint_angles_in_degrees_are_refused_with_a_hint(tmp_path):
    q = np.asarray(read_dataset(SMALL).poses.q_rad)
    ds = _dataset_with(tmp_path, np.rad2deg(q))
    with pytest.raises(DatasetError) as exc:
        read_dataset(ds)
    msg = str(exc.value)
    lim = np.asarray(yaml.safe_load((SMALL / "dataset.yaml").read_text())["joint_limits"])
    bad = (np.rad2deg(q) < lim[:, 0]) | (np.rad2deg(q) > lim[:, 1])
    i, j = np.argwhere(bad)[0]
    assert msg.startswith(f"{ds / 'poses.csv'}: line {i + 2}: q{j + 1} = ")
    assert "outside the joint limits" in msg and "degrees?" in msg
    # just outside, in rad: no hint
    q2 = q.copy()
    q2[3, 1] = lim[1, 1] + 0.05
    with pytest.raises(DatasetError) as exc:
        read_dataset(_dataset_with(tmp_path / "b", q2))
    assert ": line 5: q2 = " in str(exc.value) and "degrees?" not in str(exc.value)


def test_poses_file_in_degrees_is_one_line(tmp_path):
    q = np.rad2deg(np.asarray(read_dataset(SMALL).poses.q_rad))[:15]
    ds = _dataset_with(tmp_path, q)
    for prog, args in (("rmc-calibrate", SMOKE), ("rmc-simulate", SMALL_VIEWS)):
        p = run(prog, *args, f"poses.file={ds / 'poses.csv'}", cwd=tmp_path,
                cache=tmp_path / "cache")
        assert "degrees?" in one_line_error(p, prog)


# ----------------------------------------------------------------------------- typos
@pytest.mark.parametrize(("prog", "args", "named"), [
    ("rmc-calibrate", ("pose.count=10",), "did you mean poses.count?"),
    ("rmc-calibrate", ("+poses.cout=10",), "did you mean poses.count?"),
    ("rmc-calibrate", ("-m", "poses.count=8,10", "+noise.pixel_sigm=1"),
     "did you mean noise.pixel_sigma?"),
    ("rmc-simulate", ("sed=3",), "did you mean seed?"),
    ("rmc-identify", (), "missing value for 'dataset'"),
])
def test_unknown_and_missing_keys_are_one_line(tmp_path, prog, args, named):
    p = run(prog, *args, *SMOKE[1:], cwd=tmp_path, cache=tmp_path / "cache")
    assert named in one_line_error(p, prog)
    assert not (tmp_path / "outputs").exists() and not (tmp_path / "multirun").exists()


def test_open_mappings_and_known_keys_pass(tmp_path):
    from rmc.apps._common import check_overrides

    # would exit on an unknown key; errors.values names parameters freely
    check_overrides("rmc-calibrate", "rmc_calibrate",
                    ["errors=table", "+errors.values.3.d=0.001", "poses.count=12", "seed=2",
                     "hydra.run.dir=x", "-m", "noise=none", "mode=relative,absolute"])


@pytest.mark.parametrize("prog, config, argv", [
    ("rmc-calibrate", "rmc_calibrate", ["experiment=hard_glare", "seed=3"]),
    ("rmc-calibrate", "rmc_calibrate", ["-m", "seed=0,1", "setup=eye_in_hand"]),
    ("rmc-plan", "rmc_plan", ["poses.count=40"]),
    ("rmc-identify", "rmc_identify", ["dataset=x", "identify.residual=pixels"]),
    ("rmc-simulate", "rmc_simulate", ["hydra.run.dir=x"]),
])
def test_the_run_mode_handed_to_hydra_is_the_one_hydra_composes(prog, config, argv):
    """hydra_app hands Hydra the ``hydra.mode`` that check_overrides composed instead of
    Hydra composing the config again to read it: the same value Hydra's own get_mode gives."""
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.global_hydra import GlobalHydra

    from rmc.apps._common import CONFIG_PATH, check_overrides

    known, mode = check_overrides(prog, config, argv)
    assert known
    GlobalHydra.instance().clear()
    try:
        hydra = Hydra.create_main_hydra2(task_name=prog,
                                         config_search_path=create_config_search_path(CONFIG_PATH))
        overrides = [a for a in argv if a != "-m"]
        assert mode == hydra.get_mode(config, overrides)
        # a config that sets the mode: Hydra's own reading is kept
        assert check_overrides(prog, config, [*argv, "hydra.mode=MULTIRUN"])[0] is False
        assert check_overrides(prog, config, [*argv, "hydra/launcher=basic"])[0] is False
    finally:
        GlobalHydra.instance().clear()


# ----------------------------------------------------------------------------- poses.file
def test_poses_file_means_exactly_its_poses_unless_filled(tmp_path):
    q = np.asarray(read_dataset(SMALL).poses.q_rad)[:6]
    ds = _dataset_with(tmp_path, q)
    args = (*SMALL_VIEWS, f"poses.file={ds / 'poses.csv'}", "poses.count=9")
    exact = run("rmc-simulate", *args, "hydra.run.dir=exact", cwd=tmp_path, cache=tmp_path)
    assert exact.returncode == 0, exact.stderr
    assert "exactly the 6 poses of" in exact.stdout and "poses.count=9 ignored" in exact.stdout
    got = np.asarray(read_dataset(tmp_path / "exact/dataset").poses.q_rad)
    np.testing.assert_allclose(got, q, atol=1e-12)
    fill = run("rmc-simulate", *args, "poses.fill=true", "hydra.run.dir=fill", cwd=tmp_path,
               cache=tmp_path)
    assert fill.returncode == 0, fill.stderr
    assert "the 6 poses of" in fill.stdout and "3 random ones (poses.fill=true)" in fill.stdout
    got = np.asarray(read_dataset(tmp_path / "fill/dataset").poses.q_rad)
    assert got.shape == (9, 7)
    np.testing.assert_allclose(got[:6], q, atol=1e-12)


def test_pose_count_of_rmc_calibrate():
    from rmc.apps._common import pose_count

    q = np.zeros((15, 7))
    assert pose_count({"count": 40, "file": "p.csv"}, q) == 15
    assert pose_count({"count": 40, "file": "p.csv", "fill": True}, q) == 40
    assert pose_count({"count": 10, "file": "p.csv", "fill": True}, q) == 15
    assert pose_count({"count": 40, "file": None}, None) == 40


# ----------------------------------------------------------------------------- file modes
@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_writes_apply_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "calibration.yaml", "a: 1\n")
    finally:
        os.umask(old)
    assert (tmp_path / "calibration.yaml").stat().st_mode & 0o777 == mode


def test_run_files_are_readable_as_the_umask_says(two_runs):
    mask = os.umask(0o022)
    os.umask(mask)  # the runs inherited this process's umask
    f = two_runs[2][0]
    for name in ("calibration.yaml", "metrics.json", "report.md", "report.html",
                 "calibrated/dh.yaml", "calibrated/robot.urdf", "dataset/poses.csv",
                 "dataset/dataset.yaml", "fingerprint.json"):
        assert (f / name).stat().st_mode & 0o777 == 0o666 & ~mask, name


# ----------------------------------------------------------------------------- --help
@pytest.mark.parametrize("prog", ["rmc-calibrate", "rmc-identify", "rmc-simulate", "rmc-plan"])
def test_help_starts_with_usage_and_main_keys(tmp_path, prog):
    p = run(prog, "--help", cwd=tmp_path, cache=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f"usage: {prog}")
    keys, _, hydra_part = p.stdout.partition("Hydra's own help follows.")
    assert "main keys" in keys and "\n  seed: 0" in keys and "hydra:" not in keys
    assert ("\n  mode: relative" in keys) == (prog != "rmc-simulate")
    assert "powered by Hydra" in hydra_part


# ----------------------------------------------------------------------------- a real install
SOURCES = ("rmc", "sim", "configs", "assets", "pyproject.toml", "setup.py", "MANIFEST.in",
           "README.md")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src, out = tmp_path_factory.mktemp("src"), tmp_path_factory.mktemp("wheel")
    for name in SOURCES:
        (shutil.copytree if (REPO / name).is_dir() else shutil.copy2)(
            REPO / name, src / name, **({"ignore": shutil.ignore_patterns("__pycache__")}
                                        if (REPO / name).is_dir() else {}))
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                        "--no-build-isolation", str(src), "-w", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    (whl,) = out.glob("rmc-*.whl")
    return whl


def test_wheel_holds_the_configs_and_the_model(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = {f"rmc/_data/configs/{p.relative_to(REPO / 'configs').as_posix()}"
               for p in (REPO / "configs").rglob("*.yaml")}
    assets = {f"rmc/_data/assets/{p.relative_to(REPO / 'assets').as_posix()}"
              for p in (REPO / "assets").rglob("*") if p.is_file()}
    assert "rmc/_data/configs/experiment/smoke.yaml" in configs
    assert "rmc/_data/assets/wam/scene.xml" in assets
    assert configs <= names and assets <= names
    assert {"rmc/apps/_common.py", "rmc/resources.py", "sim/cache.py"} <= names
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry).decode()
    assert all(f"rmc-{c} = " in text for c in ("calibrate", "identify", "simulate", "plan",
                                                 "aggregate", "cache"))


@pytest.mark.slow
def test_installed_wheel_runs_the_smoke_job_elsewhere(wheel, tmp_path):
    import site
    import venv

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path("
                              "'purelib'))"], capture_output=True, text=True).stdout.strip()
    # the dependencies of this environment, without its (editable) rmc
    deps = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    deps += [p for p in site.getsitepackages() if p not in deps]
    Path(purelib, "deps.pth").write_text("\n".join(deps) + "\n")
    p = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                        "--no-deps", str(wheel)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    where = subprocess.run([str(py), "-c", "import rmc, rmc.resources as r; "
                            "print(rmc.__file__, r.CONFIG_DIR)"], cwd=tmp_path,
                           capture_output=True, text=True)
    assert purelib in where.stdout and "/_data/configs" in where.stdout, where
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    job = run("rmc-calibrate", *SMOKE, cwd=elsewhere, cache=tmp_path / "cache",
              bin_dir=env_dir / "bin")
    assert job.returncode == 0, job.stderr
    (metrics,) = elsewhere.glob("outputs/calibrate/*/*/metrics.json")
    assert json.loads(metrics.read_text())["rank"] == 31


def test_pool_workers_import_rmc_not_a_folder_named_rmc_in_the_working_folder(tmp_path):
    """Run from the folder that holds a clone named rmc/, the fork server (``python -c``)
    found the clone first on sys.path as a namespace package: rmc.setup was the clone's
    setup.py and every pool died. Here a folder named rmc/ whose modules exit stands in for
    it; the pool's workers must import the installed rmc."""
    work, driver = tmp_path / "work", tmp_path / "driver"
    (work / "rmc").mkdir(parents=True)
    (work / "rmc" / "geometry.py").write_text("raise SystemExit('the folder rmc/ was imported')\n")
    driver.mkdir()
    (driver / "pool.py").write_text(
        "from concurrent.futures import ProcessPoolExecutor\n"
        "import numpy as np\n"
        "from rmc.processes import pool_context\n"
        "if __name__ == '__main__':\n"
        "    with ProcessPoolExecutor(1, mp_context=pool_context('rmc.geometry')) as ex:\n"
        "        import rmc.geometry as g\n"
        "        print(ex.submit(g.so3_exp, np.zeros(3)).result().trace())\n"
        "    import os\n"
        "    print(os.environ.get('PYTHONSAFEPATH'), os.getcwd())\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    p = subprocess.run([sys.executable, str(driver / "pool.py")], cwd=work, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    # and the process's own environment and folder are as they were
    assert p.stdout.split("\n")[:2] == ["3.0", f"None {work}"]


def test_a_cache_that_cannot_be_written_is_one_line_before_any_rendering(tmp_path):
    """It was found after every view had been rendered and measured ("Operation not
    permitted", without saying it was the cache), once in three runs ending in an abort."""
    (tmp_path / "file").write_text("not a folder\n")
    p = run("rmc-calibrate", *SMOKE, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path,
            cache=tmp_path / "file" / "sub")
    assert one_line_error(p, "rmc-calibrate") == (
        f"cache.dir={tmp_path / 'file/sub'} (or $RMC_CACHE_DIR): {tmp_path / 'file'} is a file, "
        "not a folder; cache.enabled=false runs without the cache")
    assert not (tmp_path / "run/dataset").exists()
