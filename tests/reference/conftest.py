"""Shared pieces of the reference tests: the cached graspnetAPI environment and clutter records with one view."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspfactory.factory.camera import look_at
from graspfactory.factory.core.payloads import DepthViews, SceneRecord
from graspfactory.factory.testing.labelers import clutter_state, make_record

from . import venvs


@pytest.fixture(scope="module")
def reference_python():
    """The python of the graspnetAPI 1.2.11 reference environment (built from PyPI once, then cached)."""
    try:
        return venvs.ensure("graspnetapi-1.2.11", venvs.GRASPNETAPI)
    except Exception as e:  # a build that fails is a failure, not a skip: the comparison is the point
        pytest.fail(f"could not build the graspnetAPI reference environment: {e}")


def clutter_record(seed: int, eye: tuple[float, float, float], cloud_points: int) -> tuple[SceneRecord, SceneRecord]:
    """(the record without views, the same with one 160 × 120 view from ``eye`` looking at (0.15, 0.15, 0)): a
    clutter scene of 4 primitives built in code, its cloud sampled on the true surfaces."""
    st = clutter_state(np.random.default_rng(seed), n=4)
    rec = make_record(st, cloud_points=cloud_points, seed=seed, index=seed)
    T = look_at(np.array(eye), np.array([0.15, 0.15, 0.0]), up=(0, 0, 1))[None]
    views = DepthViews(K=np.array([[300.0, 0, 80], [0, 300.0, 60], [0, 0, 1]]), T_world_cam=T,
                       depth=np.full((1, 120, 160), 0.6, np.float32), mask=np.full((1, 120, 160), -1, np.int16))
    return rec, dataclasses.replace(rec, views=views)
