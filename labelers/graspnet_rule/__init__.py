"""GraspNet-1Billion's grasp rule (graspnetAPI 1.2.11 ``eval_utils`` and its vendored dex-net), on our geometry.

graspnetAPI judges a grasp ``(t, R_gn, width, depth)`` — frame of graspnetAPI: x approach, y closing, z height,
``t`` the grasp point — in two steps, both reproduced here as pure numpy functions:

1. **Hand points** (:func:`hand_point_test`, ``eval_utils.collision_detection``): scene points (the object models'
   points voxel-downsampled at 8 mm plus a point grid of the table, cropped to the assigned object's box ± 5 cm)
   are moved into the grasp frame; the hand is four open boxes — two fingers ``x ∈ (−0.02, depth)``,
   ``w/2 < |y| < w/2 + 0.01``, ``|z| < 0.01`` and a bottom plate ``x ∈ (−0.03, −0.02)`` across both fingers. A point
   strictly inside a box is a *collision*; fewer than 10 points between the fingers (``|y| <= w/2``, same x and z)
   is *empty*. Either makes the grasp wrong at every friction.
2. **Force closure** (:func:`fingertip_contacts`, :func:`contact_angle`, :func:`quality_from_angle`; dex-net's
   ``ParallelJawPtGrasp3D.close_fingers`` and ``PointGraspMetrics3D.force_closure``): one contact line at the
   fingertips, ``centre = t + depth · x``; each jaw starts at ``centre ∓ (w/2) · y`` and moves towards the centre
   (at most ``w/2``) until it meets the assigned object's surface (dex-net finds the SDF's zero crossing; we cast
   a ray on the true mesh; a jaw that starts inside the object meets its far side, as dex-net's line search does).
   Both jaws must meet it. The contacts then lie on the closing line, and with ``use_abs_value`` the test is
   unsigned: the grasp is in force closure at μ when the angle α between the line and each contact's normal
   *axis* is at most ``atan μ``. graspnetAPI's score is the smallest μ of ``(0.2, 0.4, …, 1.2)`` that closes the
   grasp (tried from 1.2 down, stopping at the first failure), −1 when none does.

Constants are graspnetAPI's (:data:`GN_HAND`). The frame conversion of our grasps (:func:`to_graspnet`) puts
GraspNet's fingertips at ours and GraspNet's bottom plate at our palm face, as ``export graspnet`` does.

The package, one step a module: :mod:`.grasps` (the parametrisation and constants), :mod:`.points` (step 1, the hand
points), :mod:`.closure` (step 2 on a mesh), :mod:`.sdf` (step 2 on dex-net's SDF), :mod:`.scene` (one scene, the
verdict).
"""

from __future__ import annotations

from graspfactory.labelers.graspnet_rule.closure import (
    MeshCaster,
    TipContacts,
    contact_angle,
    fingertip_contacts,
    min_friction_gn,
    quality_from_angle,
)
from graspfactory.labelers.graspnet_rule.grasps import (
    GN_FC_LIST,
    GN_HAND,
    M_GN,
    WIDTH_CLEARANCE,
    GNGrasps,
    graspnet_depth,
    to_graspnet,
)
from graspfactory.labelers.graspnet_rule.points import hand_point_test, table_points, voxel_down_sample, workspace_crop
from graspfactory.labelers.graspnet_rule.scene import (
    MODEL_EDGE,
    GraspNetScene,
    GraspNetVerdict,
    graspnet_min_friction,
    judge_grasps,
    model_points,
    model_sdf,
    model_surface,
)
from graspfactory.labelers.graspnet_rule.sdf import SdfGrid, round_significant, sdf_grid, sdf_tip_contacts

__all__ = ["GN_FC_LIST", "GN_HAND", "M_GN", "MODEL_EDGE", "WIDTH_CLEARANCE", "GNGrasps", "GraspNetScene",
           "GraspNetVerdict", "MeshCaster", "SdfGrid", "TipContacts", "contact_angle", "fingertip_contacts",
           "graspnet_depth", "graspnet_min_friction", "hand_point_test", "judge_grasps", "min_friction_gn",
           "model_points", "model_sdf", "model_surface", "quality_from_angle", "round_significant", "sdf_grid",
           "sdf_tip_contacts", "table_points", "to_graspnet", "voxel_down_sample", "workspace_crop"]
