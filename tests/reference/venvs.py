"""Cached virtual environments holding the original benchmark tools (graspnetAPI, suctionnetAPI) for the slow
reference tests, built from PyPI with pip and kept apart from the product's environment (and its lock).

Each environment lives in ``$GRASPFACTORY_REFERENCE_VENVS`` (default ``~/.cache/graspfactory/reference``)/<name>,
is created once with ``python -m venv``, sees the product environment's packages through a ``.pth`` file (NumPy,
SciPy, Open3D, trimesh come from there) and gets, from PyPI, the tool and what its evaluation imports, with
``--no-deps`` so nothing of the product environment is replaced. A ``sitecustomize.py`` restores the NumPy names
removed in NumPy 2 (``np.float``, ``np.int``, …) that the tools' code still uses. A ``.ready`` file marks a
complete build; delete the folder to rebuild.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

#: graspnetAPI 1.2.11 and what ``graspnetAPI.utils.eval_utils.eval_grasp`` imports (its vendored dex-net code
#: included), pinned to the versions the reference test was written against.
GRASPNETAPI = {
    "packages": ["graspnetAPI==1.2.11", "autolab_core==1.1.1", "cvxopt==1.3.3", "transforms3d==0.4.2",
                 "scikit-image==0.26.0", "scikit-learn==1.9.1", "opencv-python-headless==5.1.0.95",
                 "ruamel.yaml==0.19.1", "colorlog==6.12.0", "setproctitle==1.3.8", "lazy_loader==0.6",
                 "joblib==1.6.0", "threadpoolctl==3.8.0", "cloudpickle==3.1.3", "multiprocess==0.70.19",
                 "wheel"],
    # compiled against the NumPy the environment sees, so built without isolation
    "no_isolation": ["grasp_nms==1.0.2"],
    "check": "from graspnetAPI.utils.eval_utils import eval_grasp; from graspnetAPI import GraspGroup",
}

_SHIM = '''"""NumPy 2 removed aliases that the reference tools still use (np.float, np.int, ...)."""
import warnings as _w

import numpy as _np

with _w.catch_warnings():
    _w.simplefilter("ignore")
    for _n, _t in (("float", float), ("int", int), ("bool", bool), ("object", object), ("complex", complex),
                   ("str", str)):
        if _n not in _np.__dict__:
            setattr(_np, _n, _t)
'''


def root() -> Path:
    return Path(os.environ.get("GRASPFACTORY_REFERENCE_VENVS", Path.home() / ".cache" / "graspfactory" / "reference"))


def _run(cmd: list[str], log: Path) -> None:
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, check=False)
    if r.returncode:
        raise RuntimeError(f"{' '.join(cmd[:6])} ... failed (exit {r.returncode}); see {log}")


def _see_product(py: Path) -> str:
    """Point the reference environment ``py`` at this product environment's packages (a ``.pth`` file); its
    site-packages folder."""
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "zz_graspfactory_product.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return site


def ensure(name: str, recipe: dict) -> Path:
    """The python executable of the reference environment ``name`` (built from ``recipe`` when missing)."""
    d = root() / name
    py = d / "bin" / "python"
    if (d / ".ready").is_file() and py.is_file():
        _see_product(py)  # the product environment may have moved (another checkout, a rebuilt .venv)
        return py
    d.parent.mkdir(parents=True, exist_ok=True)
    log = d.parent / f"{name}.log"
    log.write_text("")
    _run([sys.executable, "-m", "venv", str(d)], log)
    site = _see_product(py)
    Path(site, "sitecustomize.py").write_text(_SHIM)
    pip = [str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-deps"]
    _run(pip + recipe["packages"], log)
    if recipe.get("no_isolation"):
        _run(pip + ["--no-build-isolation"] + recipe["no_isolation"], log)
    _run([str(py), "-c", recipe["check"]], log)
    (d / ".ready").write_text("ok\n")
    return py
