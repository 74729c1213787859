"""dex-net model files for graspnetAPI's evaluation of an exported root: ``models/III/textured.obj`` and
``textured.sdf`` beside each exported ``nontextured.ply`` (GraspNet ships them; ``export graspnet`` does not).

The SDF is :func:`labelers.graspnet_rule.sdf_grid` (the grid ``graspnet_ap`` judges on), written in SDFGen's text
layout as dex-net's ``SdfFile`` reads it (dims; origin; cell size; values with x fastest, 6 significant digits).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from graspfactory.labelers.graspnet_rule import model_sdf


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in np.asarray(vertices, float)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, np.int64)]
    path.write_text("\n".join(lines) + "\n")


def write_sdf(path: Path, grid) -> None:  # noqa: ANN001
    """``grid``: a ``labelers.graspnet_rule.SdfGrid`` (the one ``graspnet_ap`` judges on)."""
    values, origin, res = grid.values, grid.origin, grid.res
    nx, ny, nz = values.shape
    flat = values.transpose(2, 1, 0).reshape(-1)  # k outer, j, i inner: SdfFile's read order
    with open(path, "w") as f:
        f.write(f"{nx} {ny} {nz}\n{origin[0]:g} {origin[1]:g} {origin[2]:g}\n{res:g}\n")
        f.write("\n".join(f"{x:g}" for x in flat))  # SDFGen writes C++ ostream defaults: 6 significant digits
        f.write("\n")


def write_dexnet_models(root: Path, assets_by_id: dict[int, object]) -> None:
    """textured.obj / textured.sdf for every exported model id (the true mesh, object frame)."""
    for i, a in assets_by_id.items():
        d = Path(root) / "models" / f"{i:03d}"
        d.mkdir(parents=True, exist_ok=True)
        write_obj(d / "textured.obj", a.vertices, a.faces)
        write_sdf(d / "textured.sdf", model_sdf(a))


def exported_assets(root: Path, records) -> dict[int, object]:  # noqa: ANN001
    """Exported model id → asset, from ``models/graspfactory_ids.json`` and the records' assets."""
    ids = json.loads((Path(root) / "models" / "graspfactory_ids.json").read_text())
    by_hash = {a.mesh_hash: a for r in records for a in r.scene.assets}
    return {int(k): by_hash[v["mesh_hash"]] for k, v in ids.items()}
