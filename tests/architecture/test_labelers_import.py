"""``import graspfactory.labelers`` stays light, as its docstring promises: the heavy dependencies (MuJoCo, FCL, torch,
Open3D, trimesh, Embree, pybullet) load where they are used, not with the package (the scene-spec parser imports it
through ``labelers.spec``). Checked in a fresh interpreter, through ``sys.modules``."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("mujoco", "fcl", "torch", "open3d", "trimesh", "embreex", "pybullet")


def _loaded_after(statement: str) -> list[str]:
    code = (f"import json, sys; {statement}; "
            f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({list(HEAVY)!r}))))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_importing_the_labelers_loads_no_heavy_dependency() -> None:
    assert _loaded_after("import graspfactory.labelers") == []


def test_parsing_a_labels_spec_loads_no_heavy_dependency() -> None:
    assert _loaded_after("import graspfactory.labelers.spec; import graspfactory.factory.spec") == []
