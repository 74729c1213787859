"""Record fields: the parts of a :class:`~graspfactory.factory.core.payloads.SceneRecord` a reader can load alone.

A model declares the fields its ``make_sample`` reads (``model.record_fields()``); the store then reads just
those arrays of a shard (Zarr reads per array, so a projection costs no copy) and :func:`project_record`
gives the same record from one already in memory.

=================  ==========================================================  ==========================
field              record part                                                 shard arrays read
=================  ==========================================================  ==========================
``tsdf``           ``record.tsdf.tsdf``, ``record.tsdf.weight``                ``tsdf/tsdf``, ``tsdf/weight``
``depth``          ``record.views.depth``                                      ``views/depth``
``mask``           ``record.views.mask``                                       ``views/mask``
``rgb``            ``record.views.rgb``                                        ``views/rgb``
``objects``        ``record.scene.assets``, ``record.scene.T_world_obj``       ``objects/*``
``cloud``          ``record.cloud`` (fused)                                    ``tables/cloud/*``
``view_clouds``    ``record.view_clouds``                                      ``tables/view_clouds/*``
``grasps``         ``record.labels.grasps``                                    ``tables/grasps/*``
``suction``        ``record.labels.suction``                                   ``tables/suction/*``
``point_labels``   ``record.labels.point_labels``                              ``tables/point_labels/*``
=================  ==========================================================  ==========================

Always present, whatever the projection: index, seed, spec hash, workspace bounds, table size, removed notes,
settle steps, the TSDF's origin / voxel size / truncation, the intrinsics ``views.K`` and the camera poses
``views.T_world_cam`` (V × 128 bytes), so ``record.views.num_views`` is right in every projection.

A part left out is an empty placeholder of the right dtype, never a wrong value: a table has 0 rows, an image
stack has shape (V, 0, 0) (``rgb`` (V, 0, 0, 3) when the dataset has colour, ``None`` when it has none),
the TSDF arrays (0, 0, 0), the objects ``assets == ()`` and ``T_world_obj`` (0, 4, 4).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np

from graspfactory.factory.core.payloads import SceneRecord

#: Every field a reader can project to (see the module docstring for what each holds).
RECORD_FIELDS: tuple[str, ...] = ("tsdf", "depth", "mask", "rgb", "objects", "cloud", "view_clouds", "grasps",
                                  "suction", "point_labels")
ALL_FIELDS: frozenset[str] = frozenset(RECORD_FIELDS)
#: The record fields that are ragged tables (``tables/<name>/*`` in a shard).
TABLE_FIELDS: tuple[str, ...] = ("cloud", "view_clouds", "grasps", "suction", "point_labels")


def check_fields(fields: Iterable[str] | None, where: str = "record fields") -> frozenset[str]:
    """``fields`` as a frozenset (``None`` → every field); a ``ValueError`` naming unknown ones and the known."""
    if fields is None:
        return ALL_FIELDS
    if isinstance(fields, str):
        raise TypeError(f"{where}: expected a collection of field names, got the string {fields!r}")
    out = frozenset(str(f) for f in fields)
    unknown = sorted(out - ALL_FIELDS)
    if unknown:
        raise ValueError(f"{where}: unknown record field(s) {unknown}; known: {', '.join(RECORD_FIELDS)}")
    return out


def project_record(record: SceneRecord, fields: Iterable[str] | None) -> SceneRecord:
    """``record`` with every part outside ``fields`` replaced by its empty placeholder (module docstring).

    Equal, array for array, to what the store reads for the same fields (a test checks it)."""
    f = check_fields(fields)
    if f == ALL_FIELDS:
        return record
    v, t, s, lab = record.views, record.tsdf, record.scene, record.labels
    V = v.num_views
    views = dataclasses.replace(
        v, depth=v.depth if "depth" in f else np.zeros((V, 0, 0), np.float32),
        mask=v.mask if "mask" in f else np.zeros((V, 0, 0), np.int16),
        rgb=v.rgb if ("rgb" in f or v.rgb is None) else np.zeros((V, 0, 0, 3), np.uint8))
    tsdf = t if "tsdf" in f else dataclasses.replace(t, tsdf=np.zeros((0, 0, 0), np.float32),
                                                     weight=np.zeros((0, 0, 0), np.float32))
    scene = s if "objects" in f else dataclasses.replace(s, assets=(), T_world_obj=np.zeros((0, 4, 4), np.float64))
    labels = dataclasses.replace(
        lab, grasps=lab.grasps if "grasps" in f else type(lab.grasps).empty(),
        suction=lab.suction if "suction" in f else type(lab.suction).empty(),
        point_labels=lab.point_labels if "point_labels" in f else type(lab.point_labels).empty())
    return dataclasses.replace(record, views=views, tsdf=tsdf, scene=scene, labels=labels,
                               cloud=record.cloud if "cloud" in f else type(record.cloud).empty(),
                               view_clouds=record.view_clouds if "view_clouds" in f else type(record.view_clouds).empty())


def record_nbytes(record: SceneRecord) -> int:
    """Bytes of the numpy arrays a record holds (views, TSDF, object poses, tables; the shared library meshes of
    its assets are not counted: they live once in the dataset's library)."""
    n = 0
    for part in (record.views, record.tsdf):
        for fld in dataclasses.fields(part):
            a = getattr(part, fld.name)
            if isinstance(a, np.ndarray):
                n += a.nbytes
    n += np.asarray(record.scene.T_world_obj).nbytes
    for tab in (record.cloud, record.view_clouds, record.labels.grasps, record.labels.suction,
                record.labels.point_labels):
        n += sum(np.asarray(c).nbytes for c in tab.to_columns().values())
    return int(n)
