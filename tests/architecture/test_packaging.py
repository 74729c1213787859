"""One import root: the wheel and the editable install both import as ``graspfactory.*``, and a user's own
``models/`` or ``benchmarks/`` folder in the working directory shadows nothing."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROBE = ("import graspfactory.factory.cli as c, graspfactory.models.base as b, graspfactory.labelers as l; "
         "print(c.__file__); print(b.__file__)")


def _user_project(tmp_path: Path) -> Path:
    proj = tmp_path / "user_project"
    for name in ("models", "benchmarks", "factory", "reports", "labelers"):
        (proj / name).mkdir(parents=True)
        (proj / name / "__init__.py").write_text("raise ImportError('the user project was imported')\n")
    return proj


def test_editable_install_ignores_a_users_models_folder(tmp_path: Path) -> None:
    proj = _user_project(tmp_path)
    r = subprocess.run([sys.executable, "-c", PROBE], cwd=proj, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert all(line.startswith(str(ROOT)) for line in r.stdout.split()), r.stdout
    r = subprocess.run([str(Path(sys.executable).parent / "graspfactory"), "models", "--help"], cwd=proj,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_wheel_installs_everything_under_one_root(tmp_path: Path) -> None:
    """A non-editable wheel holds only ``graspfactory/...`` and imports from its install folder."""
    src = tmp_path / "src"  # build from a copy: setuptools writes build/ next to the sources
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    wheels = tmp_path / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels),
                        str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = wheels.glob("graspfactory-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    tops = {n.split("/")[0] for n in names if not n.startswith("graspfactory-")}
    assert tops == {"graspfactory"}, tops
    assert "graspfactory/factory/core/frames.py" in names and "graspfactory/models/trainer.py" in names
    dev = [n for n in names if n.startswith(("graspfactory/factory/testing/", "graspfactory/benchmarks/perf/"))]
    assert not dev, f"test fixtures or perf scripts in the wheel: {dev[:5]}"
    target = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(target)
    proj = _user_project(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(target))
    r = subprocess.run([sys.executable, "-c", PROBE], cwd=proj, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert all(line.startswith(str(target)) for line in r.stdout.split()), r.stdout
