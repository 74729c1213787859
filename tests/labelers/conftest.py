"""Scenes built in code for the labeler tests (primitives on a table, analytic answers)."""

import numpy as np
import pytest
from cup_fixtures import cup_asset

from graspfactory.factory.testing.labelers import box_asset, clutter_state, make_record, make_state, resting
from graspfactory.labelers.gripper import preset


@pytest.fixture(scope="session")
def franka():
    return preset("franka")


@pytest.fixture(scope="session")
def franka_boxes():
    """The Franka preset as it was before its collision shape came from Franka's meshes: three boxes, 12 mm thick
    fingers, the palm face at VGN's TCP (for the regression checks recorded with that hand)."""
    import dataclasses

    from graspfactory.labelers.gripper import PalmSpec

    return dataclasses.replace(preset("franka"), shape="boxes", finger_thickness=0.012,
                               palm=PalmSpec(length=0.204, width=0.063, thickness=0.0622))


@pytest.fixture(scope="session")
def box_scene():
    """One 4.5 cm cube resting on the table at (0.15, 0.15)."""
    box = box_asset((0.045, 0.045, 0.045), friction=0.8)
    return make_state([(box, resting(box, 0.15, 0.15))])


@pytest.fixture(scope="session")
def clutter_record():
    return make_record(clutter_state(np.random.default_rng(1), 5), cloud_points=2000)



@pytest.fixture(scope="session")
def cup_scene():
    """The thin-walled cup (4 cm radius, 8 cm tall, 4 mm wall) upright on the table at (0.15, 0.15)."""
    cup = cup_asset()
    return make_state([(cup, resting(cup, 0.15, 0.15))])
