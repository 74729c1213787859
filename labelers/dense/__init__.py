"""GraspNet-1Billion-style dense grasp labels: every (point, view, in-plane angle, depth) cell of an object.

GraspNet's per-object label (``grasp_label/III_labels.npz``, ``docs/CONVERTERS.md``) stores, for points sampled on
the object's surface in its model frame, a grid of 300 views × 12 in-plane angles × 4 depths:

* view v: the Fibonacci lattice ``z_i = (2i + 1)/V − 1``, ``φ = (√5 − 1)/2``, ``(x, y) = r (cos, sin)(2π i φ)``
  (:func:`labelers.samplers.fibonacci_views`); the approach is ``−view`` (the hand comes from the viewpoint);
* angle a: ``a·π/A`` about the approach, from GraspNet's horizontal closing axis (−a_y, a_x, 0)
  (:func:`labelers.samplers.graspnet_frames`, mapped to our axes: our x = GraspNet y, our z = GraspNet x);
* depth d: how far GraspNet's fingertips reach past the point along the approach (0.01 … 0.04 m). In our grasp
  frame (``factory.core.frames``) the cell is the grasp whose fingertips sit at ``point + d·z``, i.e. whose centre
  (the pads' centre) is ``point + (d − tip_offset)·z`` — the grid sampler's convention (``labelers.samplers``).

Per cell (:func:`label_cells`):

``collision``
    the open hand — :meth:`GripperSpec.boxes` at ``max_opening``, each box swept back ``approach`` m along −z
    (:func:`labelers.collision.swept_boxes`; 0 = at the pose only, as GraspNet's evaluator) — meets the object's
    convex parts (``ObjectAsset.hulls``, the parts FCL and MuJoCo collide). Tested in numpy, batched over all
    cells of a point: a box collides when a vertex of the parts' outer surfaces, subdivided to edges <=
    ``DenseConfig.sample_spacing``, lies strictly inside it, or when its centre lies deep inside a part (a box
    swallowed whole; :class:`Obstacles`). It equals FCL's box-vs-convex answer except for penetrations shallower
    than about 0.6 × the spacing (tested against ``labelers.collision.SceneCollider``). :func:`hand_hits` culls
    before any per-cell work (reach, per-view slab and annulus, per-sample angle window, a coarse sample pass, then
    the remaining samples by 8 mm cubes only for the cells still free) and gives the same answer as the first
    batched version, the oracle :func:`labelers.oracles.hand_hits_reference` (kept for the tests and the
    benchmark, tested equal).
``scores``
    GraspNet's μ: the smallest level of ``mu_levels`` (0.1, 0.2, …, 1.0) at or above μ*, the minimal friction
    coefficient of force closure (:func:`labelers.quality.min_friction`) of the two contacts the closing pads make
    (:func:`labelers.collision.finger_contacts` on the convex parts, pad grid ``pad_rows × pad_levels``, the
    labelers' matched-pad-line contacts); −1 where the fingers do not both touch the object (empty closing
    volume, depth beyond the object), where μ* > the last level, and — unless ``score_colliding`` — where the cell
    is in collision (its μ is not computed; GraspNet consumers drop colliding cells anyway).
``width``
    the opening at which the two (coupled, symmetric about the grasp axis) pads first touch the object, closing
    from ``max_opening``: ``max_opening − 2·free_travel`` (the contact width when the object is centred between
    the pads; wider by twice the offset when it is not, so GraspNet's symmetric finger boxes at ±width/2 clear
    it), plus 2 × ``width_clearance``, capped at ``max_opening``; 0 where the score is −1.

Scene collision (:func:`scene_collision_masks`): the same hand test against the *other* objects' convex parts at
their settled poses and the table (the half-space below its top, within its extent: no grasp from under the
table), OR the object's own ``collision`` — so, as in GraspNet's released ``collision_labels`` that ``loadGrasp``
uses alone, a cell free in the scene is free of its own object too.

The package: :mod:`.config` (the settings and the payload), :mod:`.obstacles` (the acceleration structures),
:mod:`.kernel` (the hand-vs-points and hand-vs-table hit kernels), :mod:`.labels` (labelling an object, a scene's
collision masks).
"""

from __future__ import annotations

from graspfactory.labelers.dense.config import (
    GRASPNET_DEPTHS,
    GRASPNET_MU_LEVELS,
    INVALID,
    DenseConfig,
    DenseObjectLabels,
    grid_frames,
)
from graspfactory.labelers.dense.kernel import hand_hits, table_hits
from graspfactory.labelers.dense.labels import dense_object_labels, label_cells, object_points, scene_collision_masks
from graspfactory.labelers.dense.obstacles import HandBoxes, Obstacles

__all__ = ["DenseConfig", "DenseObjectLabels", "GRASPNET_DEPTHS", "GRASPNET_MU_LEVELS", "HandBoxes", "INVALID",
           "Obstacles", "dense_object_labels", "grid_frames", "hand_hits", "label_cells", "object_points",
           "scene_collision_masks", "table_hits"]
