"""The layers of the README hold: the core never imports the simulator, MuJoCo, Hydra or the
apps; the simulator never imports the apps. Checked on the source (every import statement,
also inside functions) and at run time (what importing the whole core pulls in)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "rmc": ("sim", "mujoco", "hydra", "omegaconf", "rmc.apps"),
    "sim": ("rmc.apps", "hydra", "omegaconf"),
}


def _modules(package: str) -> list[Path]:
    files = sorted((REPO / package).rglob("*.py"))
    if package == "rmc":
        files = [f for f in files if "apps" not in f.relative_to(REPO / "rmc").parts]
    return files


def _imports(path: Path, pkg: str | None = None) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in a file of package ``pkg``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    if pkg is None:
        pkg = ".".join(path.relative_to(REPO).with_suffix("").parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            # "from . import apps" names a module too
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_crosses_a_layer(package):
    bad = []
    for f in _modules(package):
        for line, mod in _imports(f):
            for forbidden in FORBIDDEN[package]:
                if mod == forbidden or mod.startswith(forbidden + "."):
                    bad.append(f"{f.relative_to(REPO)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_forbidden_import(tmp_path):
    # the walk reports an import inside a function, relative or absolute
    f = tmp_path / "probe.py"
    f.write_text("def g():\n    from .apps import calibrate\n    import mujoco\n")
    names = [m for _, m in _imports(f, "rmc")]
    assert "rmc.apps" in names and "rmc.apps.calibrate" in names and "mujoco" in names


def test_importing_the_whole_core_loads_no_simulator_or_hydra():
    mods = [".".join(f.relative_to(REPO).with_suffix("").parts) for f in _modules("rmc")]
    mods = [m[: -len(".__init__")] if m.endswith(".__init__") else m for m in mods]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
              "('mujoco', 'hydra', 'omegaconf', 'sim') or m.startswith('rmc.apps'))\n"
              "print(','.join(bad))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == ""


def test_the_readme_layout_names_every_module():
    text = (REPO / "README.md").read_text()
    layout = text[text.index("## Layout"):text.index("## Choices where the design was silent")]
    missing = []
    for package in ("rmc", "sim"):
        for f in sorted((REPO / package).rglob("*.py")):
            rel = f.relative_to(REPO / package)
            if f.name == "__init__.py" or rel.parts[0] == "apps":
                continue
            if f.name not in layout:
                missing.append(str(f.relative_to(REPO)))
    assert not missing, f"README's layout does not name: {missing}"
