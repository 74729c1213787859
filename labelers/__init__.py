"""Labelers: gripper and suction-cup models, candidate samplers, FCL collision, force closure, MuJoCo grasp
trials, suction scores and per-point labels. The grasp frame they label in is ``factory.core.frames``.

Public entry point: ``labelers.run_labels(labels, gripper, record, rng) -> LabelSet``; the registries
``LABELERS`` (labelers by name) and ``SAMPLERS`` (grasp samplers by the spec's ``sampler.type``).
Heavy dependencies (FCL, MuJoCo, Open3D, trimesh, Embree, torch) are imported where they are used, so importing
the package (done by the scene-spec parser through ``labelers.spec``) stays light
(``tests/architecture/test_labelers_import.py``). ``labelers.oracles`` holds the slow reference implementations the
fast paths are tested against; only the tests and ``benchmarks/perf/`` import it.
"""

from __future__ import annotations

from graspfactory.labelers.run import LABELERS, run_labels
from graspfactory.labelers.samplers import SAMPLERS

__all__ = ["run_labels", "LABELERS", "SAMPLERS"]
