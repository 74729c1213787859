"""Converter throughput: grasps/s and scenes/s per importer and exporter, MB/s of input read.

Synthetic inputs in each exact format are generated in a temporary folder (nothing is downloaded), then each
importer reads them into memory (SceneRecords, no store) and each exporter writes them back out.

    .venv/bin/python benchmarks/perf/convert_throughput.py [--scale 1.0] [--repeat 2]

GraspNet import should be bound by reading and decoding its files (PNG, .mat, compressed npz): the
``MB/s`` column is input bytes over wall time; the ``decode-only`` row times ``np.load`` + PNG decoding of
the same files alone for comparison (the ratio says how much the converter adds on top of decoding).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _box(extents):
    import trimesh

    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices), np.asarray(m.faces, np.int32)


def _dir_bytes(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


# --------------------------------------------------------------------------------------------- generators


def make_graspnet(root: Path, *, scenes: int, views: int, objects: int, points: int, H: int = 720, W: int = 1280,
                  rng: np.random.Generator) -> None:
    import scipy.io
    from PIL import Image

    from graspfactory.factory.converters.graspnet import write_annotation_xml
    from graspfactory.factory.converters.meshes import write_ply

    for oid in range(objects):
        v, f = _box((0.05 + 0.01 * oid, 0.04, 0.03))
        write_ply(root / "models" / f"{oid:03d}" / "nontextured.ply", v, f)
        cells = (points, 300, 12, 4)
        scores = np.full(cells, -1.0, np.float32)
        valid = rng.random(cells) < 0.15
        scores[valid] = rng.choice(np.float32([0.1, 0.2, 0.4, 0.6, 0.8, 1.0]), size=int(valid.sum()))
        off = np.empty((*cells, 3), np.float32)
        off[..., 0] = (np.arange(12) * np.pi / 12)[None, None, :, None]
        off[..., 1] = ((np.arange(4) + 1) * 0.01)[None, None, None, :]
        off[..., 2] = rng.uniform(0.01, 0.1, size=cells)  # continuous widths, as in the real labels
        (root / "grasp_label").mkdir(parents=True, exist_ok=True)
        np.savez_compressed(root / "grasp_label" / f"{oid:03d}_labels.npz", points=rng.uniform(-0.02, 0.02, (points, 3)).astype(np.float32),
                            offsets=off, collision=rng.random(cells) < 0.05, scores=scores)
    K = np.array([[927.17, 0, 651.32], [0, 927.37, 349.62], [0, 0, 1]])
    for s in range(scenes):
        sdir = root / "scenes" / f"scene_{s:04d}"
        cdir = sdir / "realsense"
        for d in ("depth", "label", "meta", "annotations"):
            (cdir / d).mkdir(parents=True, exist_ok=True)
        ids = list(range(objects))
        (sdir / "object_id_list.txt").write_text("".join(f"{i}\n" for i in ids))
        np.save(cdir / "camK.npy", K)
        cam0 = np.eye(4)
        cam0[:3, :3] = np.diag([1.0, -1.0, -1.0])
        cam0[2, 3] = 0.6
        np.save(cdir / "cam0_wrt_table.npy", cam0)
        np.save(cdir / "camera_poses.npy", np.tile(np.eye(4), (views, 1, 1)))
        Tt = np.tile(np.eye(4), (objects, 1, 1))
        Tt[:, 0, 3] = np.linspace(-0.2, 0.2, objects)
        Tc = np.linalg.inv(cam0)[None] @ Tt
        yy, xx = np.mgrid[:H, :W]
        for a in range(views):
            # sensor-like depth: smooth surfaces plus a few mm of noise and dropouts (real PNGs are ~1 MB each)
            depth = (550 + 40 * np.sin(xx / 90.0 + a) * np.cos(yy / 70.0) + rng.normal(0, 4, (H, W))).astype(np.uint16)
            depth[rng.random((H, W)) < 0.03] = 0
            label = ((xx // 160 + yy // 180) % (objects + 1)).astype(np.uint8)
            Image.fromarray(depth).save(cdir / "depth" / f"{a:04d}.png")
            Image.fromarray(label).save(cdir / "label" / f"{a:04d}.png")
            scipy.io.savemat(cdir / "meta" / f"{a:04d}.mat", {"poses": np.moveaxis(Tc[:, :3], 0, 2),
                                                               "cls_indexes": np.arange(1, objects + 1)[:, None],
                                                               "intrinsic_matrix": K, "factor_depth": np.array([[1000]])})
            write_annotation_xml(cdir / "annotations" / f"{a:04d}.xml", ids, Tc)
        (root / "collision_label" / f"scene_{s:04d}").mkdir(parents=True, exist_ok=True)
        np.savez_compressed(root / "collision_label" / f"scene_{s:04d}" / "collision_labels.npz",
                            *[rng.random((points, 300, 12, 4)) < 0.1 for _ in ids])


def make_acronym(root: Path, *, objects: int, grasps: int, rng: np.random.Generator) -> None:
    import h5py

    from graspfactory.factory.converters import dataset_frames as frames
    from graspfactory.factory.converters.meshes import write_obj
    from graspfactory.factory.core.frames import frame_from_axes

    for i in range(objects):
        v, f = _box((0.06 + 0.005 * i, 0.05, 0.04))
        write_obj(root / "meshes" / "Box" / f"b{i}.obj", v, f)
        a = rng.normal(size=(grasps, 3))
        c = rng.normal(size=(grasps, 3))
        T = np.tile(np.eye(4), (grasps, 1, 1))
        T[:, :3, :3] = frame_from_axes(a, c)
        T[:, :3, 3] = -0.03 * T[:, :3, 2] + rng.uniform(-0.01, 0.01, (grasps, 3))
        p = root / "grasps" / f"Box_b{i}_1.0.h5"
        p.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(p, "w") as fh:
            fh["grasps/transforms"] = frames.ours_to_panda(T)
            fh["grasps/qualities/flex/object_in_gripper"] = rng.integers(0, 2, grasps)
            fh["object/file"] = np.bytes_(f"meshes/Box/b{i}.obj".encode())
            fh["object/scale"] = np.float64(1.0)


def make_vgn(root: Path, *, scenes: int, grasps: int, rng: np.random.Generator) -> None:
    import csv
    import json

    (root / "scenes").mkdir(parents=True)
    (root / "setup.json").write_text(json.dumps({"size": 0.3, "intrinsic": {"width": 640, "height": 480,
                                                 "K": [540.0, 0, 320.0, 0, 540.0, 240.0, 0, 0, 1]},
                                                 "max_opening_width": 0.08, "finger_depth": 0.05}))
    with open(root / "grasps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scene_id", "qx", "qy", "qz", "qw", "x", "y", "z", "width", "label"])
        for s in range(scenes):
            sid = f"{s:032x}"
            q = np.array([0, 0, 0, 1.0])[None] + 0.0
            ext = np.tile(np.array([1.0, 0, 0, 0, -0.15, 0.15, 0.55], np.float32), (1, 1))
            np.savez_compressed(root / "scenes" / f"{sid}.npz", depth_imgs=rng.uniform(0.4, 0.6, (1, 480, 640)).astype(np.float32),
                                extrinsics=ext)
            for _ in range(grasps):
                w.writerow([sid, *q[0], *rng.uniform(0.05, 0.25, 3), 0.05, int(rng.integers(0, 2))])


def make_cgn(root: Path, *, scenes: int, objects: int, grasps: int, rng: np.random.Generator) -> None:
    from graspfactory.factory.converters.meshes import write_obj

    for i in range(objects):
        v, f = _box((0.05, 0.04 + 0.004 * i, 0.06))
        write_obj(root / "meshes" / "Box" / f"c{i}.obj", v, f)
    (root / "scene_contacts").mkdir(parents=True)
    for s in range(scenes):
        n = objects * grasps
        G = np.tile(np.eye(4), (n, 1, 1))
        G[:, :3, 3] = rng.uniform(-0.2, 0.2, (n, 3)) + [0, 0, 0.4]
        C = G[:, None, :3, 3] + rng.normal(0, 0.02, (n, 2, 3))
        OT = np.tile(np.eye(4), (objects, 1, 1))
        OT[:, :3, 3] = rng.uniform(-0.2, 0.2, (objects, 3)) + [0, 0, 0.33]
        np.savez(root / "scene_contacts" / f"{s:06d}.npz", grasp_transforms=G, scene_contact_points=C,
                 obj_paths=np.array([f"meshes/Box/c{i}.obj" for i in range(objects)]), obj_scales=np.ones(objects),
                 obj_transforms=OT, obj_grasp_idcs=np.arange(1, objects + 1) * grasps)


# --------------------------------------------------------------------------------------------- timing


def _best(fn, repeat: int):  # noqa: ANN001, ANN202
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


#: one printed row: format, step, scenes, grasps, best seconds, bytes read (imports) or written (exports)
Row = tuple[str, str, int, int, float, int]


def _count(recs: list) -> tuple[int, int]:
    """(scenes, grasps) of imported records."""
    return len(recs), sum(len(r.labels.grasps) for r in recs)


def _make_inputs(tmp: Path, sc: float, rng: np.random.Generator) -> tuple[Path, Path, Path, Path]:
    """Synthetic GraspNet, ACRONYM, VGN and Contact-GraspNet inputs under ``tmp``, sized by the scale ``sc``."""
    gn = tmp / "graspnet"
    make_graspnet(gn, scenes=max(1, int(2 * sc)), views=max(1, int(8 * sc)), objects=3, points=max(2, int(60 * sc)), rng=rng)
    acr = tmp / "acronym"
    make_acronym(acr, objects=max(1, int(8 * sc)), grasps=2000, rng=rng)
    vg = tmp / "vgn"
    make_vgn(vg, scenes=max(1, int(40 * sc)), grasps=120, rng=rng)
    cg = tmp / "cgn"
    make_cgn(cg, scenes=max(1, int(20 * sc)), objects=8, grasps=100, rng=rng)
    return gn, acr, vg, cg


def _decode_only(gn: Path) -> None:
    """Decode every PNG, npz and .mat file under ``gn`` and nothing else (the floor of the GraspNet import)."""
    import scipy.io
    from PIL import Image

    for p in sorted(gn.rglob("*")):
        if p.suffix == ".png":
            np.asarray(Image.open(p))
        elif p.suffix == ".npz":
            with np.load(p) as z:
                for k in z.files:
                    z[k]
        elif p.suffix == ".mat":
            scipy.io.loadmat(p)


def _time_graspnet_import(gn: Path, repeat: int, rows: list[Row]) -> list:
    """GraspNet import, capped at 2000 grasps per object, and decode-only; appends their rows, returns the
    uncapped import's records."""
    from graspfactory.factory.converters import graspnet

    stats: dict = {}

    def gn_import(cap: int | None = None) -> list:
        stats.clear()
        if cap is None:
            return list(graspnet.import_graspnet(gn, fric_max=0.4, stats=stats))
        return list(graspnet.import_graspnet(gn, fric_max=0.4, stats=stats, max_grasps_per_object=cap))

    t, recs = _best(gn_import, repeat)
    rows.append(("graspnet", "import", *_count(recs), t, stats["bytes_read"]))
    gn_recs = recs
    t, recs = _best(lambda: gn_import(2000), repeat)
    rows.append(("graspnet", "import (≤2000/object)", *_count(recs), t, stats["bytes_read"]))
    t_dec, _ = _best(lambda: _decode_only(gn), repeat)
    rows.append(("graspnet", "decode-only", len(gn_recs), 0, t_dec,
                 sum(p.stat().st_size for p in gn.rglob("*") if p.suffix in (".png", ".npz", ".mat"))))
    return gn_recs


def _time_other_imports(acr: Path, vg: Path, cg: Path, repeat: int, rows: list[Row]) -> tuple[list, list, list]:
    """ACRONYM (with and without contacts), VGN and Contact-GraspNet imports; appends their rows, returns the
    records of ACRONYM (with contacts), VGN and Contact-GraspNet."""
    from graspfactory.factory.converters import acronym, contact_graspnet, vgn

    t, recs = _best(lambda: acronym.import_acronym(acr / "grasps", acr), repeat)
    rows.append(("acronym", "import", *_count(recs), t, _dir_bytes(acr)))
    acr_recs = recs
    t, recs = _best(lambda: acronym.import_acronym(acr / "grasps", acr, contacts=False), repeat)
    rows.append(("acronym", "import (no contacts)", *_count(recs), t, _dir_bytes(acr)))
    t, recs = _best(lambda: vgn.import_vgn(vg), repeat)
    rows.append(("vgn", "import", *_count(recs), t, _dir_bytes(vg)))
    vgn_recs = recs
    t, recs = _best(lambda: contact_graspnet.import_contact_graspnet(cg, cg), repeat)
    rows.append(("contact-graspnet", "import", *_count(recs), t, _dir_bytes(cg)))
    return acr_recs, vgn_recs, recs


def _time_exports(tmp: Path, recs_by_format: dict[str, list], repeat: int, rows: list[Row]) -> None:
    """Each exporter writing its format's imported records back out under ``tmp``; appends their rows."""
    from graspfactory.factory.converters import acronym, contact_graspnet, graspnet, vgn

    exporters = {"graspnet": graspnet.export_graspnet, "acronym": acronym.export_acronym, "vgn": vgn.export_vgn,
                 "contact-graspnet": contact_graspnet.export_contact_graspnet}
    for name, fn in exporters.items():
        recs = recs_by_format[name]

        def run(fn=fn, recs=recs, name=name):  # noqa: ANN001, ANN202
            d = tmp / f"out-{name}"
            shutil.rmtree(d, ignore_errors=True)
            fn(recs, d)
            return d

        t, d = _best(run, repeat)
        rows.append((name, "export", *_count(recs), t, _dir_bytes(d)))


def _print_rows(rows: list[Row], repeat: int) -> None:
    """The table: per format and step scenes, grasps, seconds, scenes/s, grasps/s, MB and MB/s."""
    print(f"converter throughput (best of {repeat}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; "
          f"python {sys.version.split()[0]})")
    print(f"{'format':<18}{'step':<22}{'scenes':>7}{'grasps':>9}{'s':>8}{'scenes/s':>10}{'grasps/s':>11}{'MB':>8}{'MB/s':>8}")
    for fmt, step, n_s, n_g, t, nbytes in rows:
        mb = nbytes / 1e6
        io = "read" if step != "export" else "written"
        print(f"{fmt:<18}{step:<22}{n_s:>7}{n_g:>9}{t:>8.2f}{n_s / t:>10.2f}{n_g / t:>11.0f}{mb:>8.1f}{mb / t:>8.1f}"
              + ("" if step == "export" else f"   ({io})"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the synthetic input sizes")
    ap.add_argument("--repeat", type=int, default=2, help="best of N timings")
    ap.add_argument("--keep", type=Path, default=None, help="generate into this folder and keep it")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    tmp = Path(tempfile.mkdtemp(prefix="gf-convert-bench-")) if args.keep is None else args.keep
    rows: list[Row] = []
    try:
        gn, acr, vg, cg = _make_inputs(tmp, args.scale, rng)
        gn_recs = _time_graspnet_import(gn, args.repeat, rows)
        acr_recs, vgn_recs, cgn_recs = _time_other_imports(acr, vg, cg, args.repeat, rows)
        _time_exports(tmp, {"graspnet": gn_recs, "acronym": acr_recs, "vgn": vgn_recs, "contact-graspnet": cgn_recs},
                      args.repeat, rows)
    finally:
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    _print_rows(rows, args.repeat)
    return 0

if __name__ == "__main__":
    sys.exit(main())
