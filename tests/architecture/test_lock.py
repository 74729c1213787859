"""The install is reproducible: requirements.lock pins every package the install brings, scripts/install.sh installs
exactly it, and pyproject.toml's ranges admit the locked versions. In the locked environment (the one install.sh made
without --newest) the installed versions equal the lock."""

from __future__ import annotations

import importlib.util
import pathlib
import re
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
LOCK = ROOT / "requirements.lock"


def _lock_diff():
    spec = importlib.util.spec_from_file_location("lock_diff", ROOT / "scripts" / "lock_diff.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _direct_requirements() -> list[str]:
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return list(meta["dependencies"]) + [r for extra in meta["optional-dependencies"].values() for r in extra]


def test_the_lock_pins_exact_versions_and_torch_to_the_cpu_wheel():
    lock = _lock_diff().read_lock(str(LOCK))
    assert len(lock) > 50  # direct and transitive
    assert all(re.fullmatch(r"[0-9][0-9A-Za-z.!+-]*", v) for v in lock.values()), lock
    assert lock["torch"] == "2.13.0" and "pip" in lock
    assert not any(n.startswith("nvidia-") for n in lock), "a CUDA torch build slipped into the lock"


def test_every_direct_dependency_has_both_bounds_and_admits_the_locked_version():
    from packaging.requirements import Requirement

    lock = _lock_diff().read_lock(str(LOCK))
    for line in _direct_requirements():
        req = Requirement(line)
        name = re.sub(r"[-_.]+", "-", req.name).lower()
        ops = {s.operator for s in req.specifier}
        assert ops == {"=="} or ({">=", "<"} <= ops), f"{line}: needs a lower and an upper bound"
        assert name in lock, f"{req.name} is a direct dependency but not in requirements.lock"
        assert req.specifier.contains(lock[name], prereleases=True), f"{line} excludes the locked {lock[name]}"


def _environment_mode() -> str:
    stamp = pathlib.Path(sys.prefix) / ".graspfactory-installed"
    return stamp.read_text().strip() if stamp.exists() else ""


def test_the_locked_environment_equals_the_lock(capsys):
    mode = _environment_mode()
    if mode != "locked":
        pytest.skip(f"not the locked environment made by scripts/install.sh (this one: {mode or 'made by hand'})")
    rc = _lock_diff().main(["lock_diff", str(LOCK)])
    assert rc == 0, capsys.readouterr().out
