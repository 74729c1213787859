"""Parallel-jaw gripper and suction-cup models: one spec each, from which every geometry is derived.

The gripper is described in the grasp frame of :mod:`factory.core.frames` (origin = grasp centre midway
between the finger pads, +z approach, +x closing, y = z × x)::

        z (approach) ↑ ... the object is ahead, at z > 0
                       |
     tip_offset  ─ ─ ┌─┐   o   ┌─┐ ─ ─ fingertips at z = +tip_offset
                     │ │       │ │      finger: thickness along x, width along y, finger_length along z
                     │ │       │ │
                  ┌──┴─┴───────┴─┴──┐   palm face at z = tip_offset - finger_length
                  │      palm       │   palm: length (x) × width (y) × thickness (z)
                  └────────┬────────┘
                           · hand base at z = -base_offset

The inner faces of the fingers (the pads) sit at x = ±width/2 for an opening ``width``. The
collision shape (:func:`collision_parts`: one convex part each for the palm and the two fingers) is used by FCL
and by the MuJoCo bodies of the physics trials alike, so the two never disagree. Its source is the spec's ``shape``
(:data:`SHAPES`):

* ``boxes`` — three boxes built from the numbers above (:meth:`GripperSpec.boxes`);
* ``franka_panda`` — the convex collision meshes of Franka's hand, ``hand.obj`` and ``finger.obj`` of the
  ``franka_panda`` model ``pybullet_data`` ships (the meshes VGN's ``hand.urdf`` uses; both meshes are convex,
  their hulls stick out by at most 0.11 mm). Hand link → grasp frame: x_g = y_h, y_g = −x_h, z_g = z_h − base_offset;
  the fingers' joints sit at z_h = 0.0584, the pads at y_h = ±width/2 (``panda.urdf``).

Which presets are built from their maker's geometry (``tests/labelers/test_gripper_meshes.py`` compares them):
``franka`` (Franka's collision meshes, above) and ``graspnet`` (the boxes graspnetAPI itself builds its gripper
from). ``robotiq_2f85`` is built from Robotiq's published datasheet dimensions: no package installed here ships its
meshes (they are in MuJoCo Menagerie, which the project does not depend on).
"""

from __future__ import annotations

import functools
import os
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PalmSpec:
    """Palm box, metres: ``length`` along x (closing), ``width`` along y, ``thickness`` along z."""

    length: float
    width: float
    thickness: float


@dataclass(frozen=True)
class GripperSpec:
    """A parallel-jaw gripper.

    Attributes (SI units)
    ---------------------
    name : str, preset name or the YAML file stem.
    max_opening : m, largest opening between the pads.
    finger_length : m, finger depth along the approach axis, palm face to fingertip (VGN's finger_depth).
    finger_width : m, finger extent along y (across the closing direction).
    finger_thickness : m, finger extent along x (closing direction), outward from the pad.
    tip_offset : m, fingertip position ahead of the grasp centre along +z (the pads' centre lies this far
        behind the tips).
    palm : PalmSpec.
    base_offset : m, distance from the grasp centre back to the hand base (mounting flange) along −z;
        ``T_grasp_base`` is a translation by (0, 0, −base_offset).
    max_force : N, grip force limit used by the physics trials (total, both fingers).
    mass : kg, hand mass in the physics trials.
    friction : sliding friction of the finger pads in the physics trials. MuJoCo uses the larger of the two
        geoms' frictions, so the default 0 lets each object's own friction govern its grasps.
    mesh_dir : str, optional directory of visual meshes (the Franka preset points at pybullet_data).
    shape : str, where the collision shape comes from (:data:`SHAPES`): ``boxes`` (built from the numbers above)
        or ``franka_panda`` (Franka's convex collision meshes from pybullet_data, placed by ``base_offset``).
    torsional_friction : m, the pads' torsional friction in the physics trials (resists an object turning about
        the closing axis; 0.005 ≈ a quarter of the pad's width). VGN's ``hand.urdf`` gives its fingers a spinning
        friction of 0.1, which the ``vgn-*`` specs set.
    """

    name: str
    max_opening: float
    finger_length: float
    finger_width: float
    finger_thickness: float
    tip_offset: float
    palm: PalmSpec
    base_offset: float
    max_force: float = 40.0
    mass: float = 0.7
    friction: float = 0.0
    mesh_dir: str = ""
    shape: str = "boxes"
    torsional_friction: float = 0.005

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"gripper {self.name!r}: unknown shape {self.shape!r}; known: {', '.join(SHAPES)}")
        if not 0 <= self.torsional_friction <= 1.0:
            raise ValueError(f"gripper {self.name!r}: torsional_friction must be in [0, 1] m, got {self.torsional_friction}")
        for k in ("max_opening", "finger_length", "finger_width", "finger_thickness", "max_force", "mass"):
            if not getattr(self, k) > 0:
                raise ValueError(f"gripper {self.name!r}: {k} must be > 0, got {getattr(self, k)}")
        if not (0 <= self.tip_offset < self.finger_length):
            raise ValueError(f"gripper {self.name!r}: tip_offset must be in [0, finger_length), got {self.tip_offset}")

    # ---------------------------------------------------------------- geometry in the grasp frame
    @property
    def palm_face_z(self) -> float:
        """z of the palm's front face (finger roots), grasp frame, m."""
        return self.tip_offset - self.finger_length

    @property
    def root_to_centre(self) -> float:
        """Distance from the finger roots (palm face) forward to the grasp centre (pads' centre) along +z, m:
        ``finger_length − tip_offset`` (Franka: 0.0412). VGN's TCP sits at the finger roots, so this is the
        offset between VGN's TCP and our centre."""
        return self.finger_length - self.tip_offset

    def boxes(self, width: float | None = None) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """Boxes ``(name, half_extents (3,), centre (3,))`` in the grasp frame, m: the collision boxes of a
        ``boxes`` shape, else the axis-aligned bounding box of each convex part (:func:`collision_parts`).

        ``width`` is the opening between the pads (default: ``max_opening``). Names are ``palm``,
        ``finger_left`` (x < 0) and ``finger_right`` (x > 0).
        """
        if self.shape != "boxes":
            out = []
            for name, v in collision_parts(self, width):
                lo, hi = v.min(axis=0), v.max(axis=0)
                out.append((name, (hi - lo) / 2, (hi + lo) / 2))
            return out
        return self._boxes(width)

    def _boxes(self, width: float | None = None) -> list[tuple[str, np.ndarray, np.ndarray]]:
        w = self.max_opening if width is None else float(width)
        t, fw, L = self.finger_thickness, self.finger_width, self.finger_length
        fz = self.tip_offset - L / 2.0
        p = self.palm
        palm_len = max(p.length, w + 2 * t)
        return [
            ("palm", np.array([palm_len / 2, p.width / 2, p.thickness / 2]),
             np.array([0.0, 0.0, self.palm_face_z - p.thickness / 2])),
            ("finger_left", np.array([t / 2, fw / 2, L / 2]), np.array([-(w / 2 + t / 2), 0.0, fz])),
            ("finger_right", np.array([t / 2, fw / 2, L / 2]), np.array([+(w / 2 + t / 2), 0.0, fz])),
        ]

    def to_dict(self) -> dict[str, Any]:
        """All fields; ``shape`` and ``torsional_friction`` only where they differ from their defaults (so gripper
        mappings written before these fields existed keep their content hash)."""
        d = asdict(self)
        d["palm"] = asdict(self.palm)
        for k, default in (("shape", "boxes"), ("torsional_friction", 0.005)):
            if d[k] == default:
                del d[k]
        return d


def _franka() -> GripperSpec:
    # Panda hand: 8 cm opening, VGN's 5 cm finger depth (its TCP, the palm face of finger_length, sits 0.062 m up the
    # hand link, VGN's 0.022 m ahead of the hand's COM at 0.04); pads 8.8 mm behind the tips (z_h = 0.1122) and the
    # hand base 0.1034 m behind the pad centre (ACRONYM / Contact-GraspNet control points, formats.md §1.2).
    # Collision shape: Franka's convex collision meshes (shape franka_panda); the numbers below are their extents
    # (finger 21 × 26.4 mm, palm 204.4 × 63.2 × 91.9 mm; tests/labelers/test_gripper_meshes.py) for code that
    # wants boxes. Grip force 2 × 20 N, the finger joints' effort limit in panda.urdf.
    return GripperSpec(
        name="franka", max_opening=0.08, finger_length=0.05, finger_width=0.021, finger_thickness=0.0264,
        tip_offset=0.0088, palm=PalmSpec(length=0.2044, width=0.0632, thickness=0.0919), base_offset=0.1034,
        max_force=40.0, mass=0.73, friction=0.0, mesh_dir="pybullet_data:franka_panda/meshes", shape="franka_panda",
    )


def _robotiq_2f85() -> GripperSpec:
    # Robotiq 2F-85: 85 mm stroke, 22 mm wide pads, about 0.15 m coupling-to-pad-centre.
    return GripperSpec(
        name="robotiq_2f85", max_opening=0.085, finger_length=0.045, finger_width=0.022, finger_thickness=0.012,
        tip_offset=0.01, palm=PalmSpec(length=0.135, width=0.06, thickness=0.09), base_offset=0.145,
        max_force=100.0, mass=0.9, friction=0.0,
    )


def _graspnet() -> GripperSpec:
    # GraspNet-1Billion's gripper model as its evaluator builds it (graspnetAPI eval_utils: fingers 1 cm thick,
    # 2 cm high, reaching from 2 cm behind the grasp point to `depth` <= 4 cm past it, a 1 cm bottom plate, at most
    # 10 cm open). As one rigid hand: 6 cm fingers, tips up to 4 cm past the point, pads' centre 1 cm behind the
    # tips. No arm, no wrist: the thin model GraspNet's dense labels are judged with.
    return GripperSpec(
        name="graspnet", max_opening=0.1, finger_length=0.06, finger_width=0.02, finger_thickness=0.01,
        tip_offset=0.01, palm=PalmSpec(length=0.12, width=0.02, thickness=0.01), base_offset=0.06,
        max_force=40.0, mass=0.3, friction=0.0,
    )


# ------------------------------------------------------------------------------------------- shapes

#: Collision-shape sources of a gripper (``GripperSpec.shape``).
SHAPES = ("boxes", "franka_panda")
#: Franka hand (panda.urdf): z of the finger joints on the hand link, m.
FRANKA_FINGER_Z = 0.0584


def pybullet_data_path(rel: str) -> str:
    """Absolute path of ``rel`` inside the installed ``pybullet_data`` package (a dependency)."""
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover
        raise ImportError("the franka_panda gripper shape needs pybullet_data: pip install pybullet") from e
    path = os.path.join(pybullet_data.getDataPath(), rel)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{rel} is not in pybullet_data ({pybullet_data.getDataPath()})")
    return path


def _obj_vertices(path: str) -> np.ndarray:
    """(V, 3) float64 vertices of a Wavefront OBJ file (``v`` lines only; faces are not needed for a hull)."""
    out = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                out.append([float(x) for x in line.split()[1:4]])
    return np.unique(np.round(np.asarray(out, float), 9), axis=0)


def _hull_vertices(v: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    return v[np.sort(ConvexHull(v).vertices)]


@functools.lru_cache(maxsize=4)
def franka_mesh_parts() -> tuple[np.ndarray, np.ndarray]:
    """Hull vertices of Franka's collision meshes in their own link frames, m: (hand (V, 3) in the hand link frame,
    finger (F, 3) in the left finger's frame, pad face moved onto y = 0, outward +y, root at z = 0)."""
    d = "franka_panda/meshes/collision"
    hand = _hull_vertices(_obj_vertices(pybullet_data_path(f"{d}/hand.obj")))
    finger = _hull_vertices(_obj_vertices(pybullet_data_path(f"{d}/finger.obj")))
    # the mesh's flat inner face lies 0.13 mm outside its frame's y = 0 (the pads 79.7 mm apart at q = 0.04): moved
    # onto y = 0 so that the pads sit exactly at x = ±width/2, the grasp frame's definition of the opening
    finger = finger - np.array([0.0, finger[:, 1].min(), 0.0])
    hand.setflags(write=False)
    finger.setflags(write=False)
    return hand, finger


def collision_parts(g: GripperSpec, width: float | None = None) -> list[tuple[str, np.ndarray]]:
    """The gripper's convex collision parts ``(name, vertices (V, 3) float64 m, grasp frame)`` at the opening
    ``width`` (default ``max_opening``): ``palm``, ``finger_left`` (x < 0), ``finger_right`` (x > 0). Each part
    is the convex hull of its vertices (a ``boxes`` shape: the 8 corners of each box)."""
    w = g.max_opening if width is None else float(width)
    if g.shape == "boxes":
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return [(n, c + corners * h) for n, h, c in g._boxes(w)]
    hand, finger = franka_mesh_parts()
    H = g.base_offset
    palm = np.column_stack([hand[:, 1], -hand[:, 0], hand[:, 2] - H])
    # the left finger of panda.urdf (+y_h) is the grasp frame's x > 0 finger; the right one is rotated by pi about z
    right = np.column_stack([w / 2 + finger[:, 1], -finger[:, 0], FRANKA_FINGER_Z + finger[:, 2] - H])
    left = np.column_stack([-w / 2 - finger[:, 1], finger[:, 0], FRANKA_FINGER_Z + finger[:, 2] - H])
    return [("palm", palm), ("finger_left", left), ("finger_right", right)]


#: Preset grippers by name.
PRESETS: dict[str, GripperSpec] = {"franka": _franka(), "robotiq_2f85": _robotiq_2f85(), "graspnet": _graspnet()}


def preset(name: str) -> GripperSpec:
    if name not in PRESETS:
        raise KeyError(f"unknown gripper preset {name!r}; known: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]


# ------------------------------------------------------------------------------------------- suction


@dataclass(frozen=True)
class SuctionCupSpec:
    """A suction cup modelled as a ring of perimeter springs (Dex-Net 3.0 / SGSIN quasi-static model).

    Attributes (SI units)
    ---------------------
    radius : m, cup rim radius (SuctionNet: 0.01).
    rim_points : number of rim bins, one polygon vertex at each bin centre (SuctionNet: 72, the default;
        Dex-Net 3.0: 8).
    height : m, cup height; the cone (flexion) springs run from the apex ``height`` above the rim plane
        to each rim vertex, rest length sqrt(height² + radius²).
    max_deformation : spring deformation ratio at which the seal score reaches 0 (seal = 1 − Δl_max / this;
        1.0 is SGSIN's eq. 13 with σ = 1).
    max_torque : N·m, maximum tolerated torque (SuctionNet: k·r·π with k = 15.6 N/m·… → 0.49 for r = 0.01).
    approach_length : m, length of the approach cylinder checked for collision (SuctionNet: 0.1).
    approach_clearance : m, the first part of the approach cylinder above the point that is not checked
        (SuctionNet: 0.01), so the surface itself does not count.
    flat_radius : m, neighbourhood radius of the flatness plane fit (default: the cup radius).
    """

    radius: float = 0.01
    rim_points: int = 72
    height: float = 0.01
    max_deformation: float = 0.5
    max_torque: float = 15.6 * 0.01 * np.pi
    approach_length: float = 0.1
    approach_clearance: float = 0.01
    flat_radius: float = 0.0

    def __post_init__(self) -> None:
        if not self.radius > 0 or self.rim_points < 8 or not self.height > 0 or not self.max_deformation > 0:
            raise ValueError(f"invalid suction cup {self}")

    @property
    def fit_radius(self) -> float:
        return self.flat_radius if self.flat_radius > 0 else self.radius

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


__all__ = ["GripperSpec", "PalmSpec", "SuctionCupSpec", "PRESETS", "SHAPES", "collision_parts", "preset"]
