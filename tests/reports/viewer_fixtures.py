"""A one-box scene with one known top-down grasp (held in its physics trial), stored with the real store."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from graspfactory.factory.testing.scenes import BoxSpec, grasp_table, synthetic_scene

TOP_DOWN = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # closing along world x, approach straight down
GRASP_POS = np.array([0.15, 0.15, 0.05])
GRASP_WIDTH = 0.05
#: A camera in front of the box, looking at the gripper's palm.
EYE, LOOK, FOV = (0.15, -0.12, 0.36), (0.15, 0.15, 0.09), math.radians(50)


def one_box_record():
    box = BoxSpec(size=(0.05, 0.03, 0.06), center_xy=(0.15, 0.15))
    gt = grasp_table([GRASP_POS], [TOP_DOWN], [GRASP_WIDTH], [True])
    gt = dataclasses.replace(gt, physics=np.array([1], np.uint8))  # GraspOutcome.SUCCESS: drawn green
    return synthetic_scene((box,), grasps=gt)


def write_one_box(url: str) -> str:
    from graspfactory.factory.store import write_records

    rec = one_box_record()
    write_records(url, [rec], spec_dict={"name": "one-box", "version": 1, "gripper": "franka"},
                  library_assets=list(rec.scene.assets), overwrite=True)
    return url
