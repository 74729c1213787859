"""``oracle``: the labelers run on the true scene; returns the best labelled grasps and suction points.

An upper bound for every evaluator: it sees what no model sees (the meshes and poses of the scene it is
asked about) and answers with the labels the dataset's own labelers give there. If it does not score near
the top of a benchmark table, the evaluator or the labels are wrong.

The truth is handed over explicitly, never smuggled in the observation: the evaluator calls
:meth:`OracleBaseline.observe_truth` with the scene record (for clutter removal: the current simulator state
and its fresh observation) before :meth:`predict`; ``predict`` without a truth raises. Models that need the
truth say so with ``uses_ground_truth = True``.

Labels (``labelers.run_labels``) with the config's sampler on the true meshes, collision checked, force closure
over GraspNet's μ list, and (``physics: true``) a MuJoCo trial per collision-free candidate — the same hand,
physics and success rule as the dataset's labels. Ranking: successful grasps only, by ascending minimal μ
(a grasp that holds at a lower μ is right at more of GraspNet's μ), then by approach from above
(score = 1 − μ/2.4 − 0.05·(1 + a_z)/2, in (0, 1]). Suction: the labelled points by score (collision-free,
score > 0).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import GraspTable, SceneRecord
from graspfactory.labelers.gripper import GripperSpec
from graspfactory.labelers.spec import (
    CollisionSpec,
    ForceClosureSpec,
    GraspLabelsSpec,
    LabelsSpec,
    PhysicsSpec,
    SamplerSpec,
    SuctionLabelsSpec,
)
from graspfactory.models.base import GraspPredictions, InputKind, Observation, Predictions, SuctionPredictions
from graspfactory.models.config import ModelConfig, resolve_config

from .common import AnalyticBaseline

#: The μ list of the labels the oracle makes (GraspNet's).
ORACLE_MU = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)


@dataclass(frozen=True)
class OracleConfig(ModelConfig):
    preset: str = "lite"
    sampler: str = "antipodal"  #: labelers sampler type (``labelers.samplers.SAMPLERS``) on the true meshes
    points: int = 64  #: sampled surface points (surface_normal / grid) or seed points (antipodal)
    pairs: int = 200  #: antipodal pairs
    yaws: int = 6
    success_mu: float = 0.4  #: force-closure success threshold when no physics trial runs
    physics: bool = False  #: run a MuJoCo trial per collision-free candidate (the labels' success rule)
    max_trials: int = 0  #: cap on trials per call (0 = every collision-free candidate)
    lift: float = 0.1
    max_grasps: int = 50
    suction_points: int = 512
    seed: int = 0


ORACLE_PRESETS = {"lite": OracleConfig(),
                  "full": OracleConfig(preset="full", points=200, pairs=600, suction_points=2048, max_grasps=100)}


def oracle_labels_spec(c: OracleConfig) -> LabelsSpec:
    """The labels section the oracle runs (grasps + suction on the true meshes)."""
    sampler = SamplerSpec(type=c.sampler, surface="mesh", points=c.points, pairs=c.pairs, yaws=c.yaws)
    physics = PhysicsSpec(lift=c.lift, max_trials=c.max_trials) if c.physics else None
    grasps = GraspLabelsSpec(sampler=sampler, collision=CollisionSpec(),
                             force_closure=ForceClosureSpec(mu=ORACLE_MU, success_mu=c.success_mu), physics=physics)
    suction = SuctionLabelsSpec(points=c.suction_points, surface="mesh") if c.suction_points > 0 else None
    return LabelsSpec(grasps=grasps, suction=suction, graspness=None)


class OracleBaseline(AnalyticBaseline):
    name = "oracle"
    input_kind = InputKind.NONE
    uses_ground_truth = True  #: the evaluator must call ``observe_truth`` before ``predict``
    outputs = frozenset({"grasps", "suction"})  #: values of ``benchmarks.evaluators.Output``

    def __init__(self, config: OracleConfig) -> None:
        super().__init__(config)
        self._truth: SceneRecord | None = None
        self._gripper: GripperSpec | None = None
        self._calls = 0

    def observe_truth(self, record: SceneRecord, gripper: GripperSpec | None = None,
                      physics: PhysicsSpec | None = None) -> None:
        """Hand the oracle the true scene the next :meth:`predict` is about. ``gripper`` None = the Franka hand;
        ``physics`` (optional) overrides the trial settings (clutter removal passes the trial it executes)."""
        self._truth = record
        self._gripper = gripper
        self._physics = physics

    def labels(self, rng: np.random.Generator) -> Any:
        """The ``LabelSet`` of the observed truth (``labelers.run_labels``)."""
        from graspfactory.labelers import run_labels

        if self._truth is None:
            raise RuntimeError("oracle: predict() needs the true scene first: call observe_truth(record) "
                               "(the benchmark evaluators do this for models with uses_ground_truth = True)")
        spec = oracle_labels_spec(self.config)
        if self.config.physics and getattr(self, "_physics", None) is not None and spec.grasps is not None:
            p = dataclasses.replace(self._physics, max_trials=self.config.max_trials)
            spec = dataclasses.replace(spec, grasps=dataclasses.replace(spec.grasps, physics=p))
        return run_labels(spec, self._gripper, self._truth, rng)

    def predict(self, obs: Observation) -> Predictions:
        c = self.config
        # deterministic per (seed, truth index, call): the same scene asked twice gets fresh draws
        rng = np.random.default_rng([c.seed, int(self._truth.index) if self._truth is not None else 0, self._calls])
        self._calls += 1
        ls = self.labels(rng)
        return Predictions(grasps=rank_grasps(ls.grasps, c.max_grasps), suction=rank_suction(ls.suction, c.max_grasps))


def rank_grasps(t: GraspTable, max_grasps: int) -> GraspPredictions:
    """The successful rows of a grasp table as predictions, best first (see the module docstring)."""
    ok = np.flatnonzero(np.asarray(t.success, bool))
    if len(ok) == 0:
        return GraspPredictions.empty()
    mu = np.asarray(t.min_mu, float)[ok]
    mu = np.where(np.isfinite(mu), mu, 2.4)
    az = quat_to_matrix(np.asarray(t.quat_xyzw, float)[ok])[:, 2, 2]
    score = 1.0 - mu / 2.4 - 0.05 * (1.0 + az) / 2.0
    order = np.argsort(-score, kind="stable")[:max_grasps]
    rows = ok[order]
    return GraspPredictions(position=np.asarray(t.position)[rows], quat_xyzw=np.asarray(t.quat_xyzw)[rows],
                            width=np.asarray(t.width)[rows], score=score[order].astype(np.float32))


def rank_suction(t: Any, max_points: int) -> SuctionPredictions:
    s = np.asarray(t.score, float)
    ok = np.flatnonzero(s > 0)
    if len(ok) == 0:
        return SuctionPredictions.empty()
    rows = ok[np.argsort(-s[ok], kind="stable")][:max_points]
    return SuctionPredictions(point=np.asarray(t.point)[rows], normal=np.asarray(t.normal)[rows],
                              score=s[rows].astype(np.float32))


def build_oracle(config: str | dict[str, Any] | OracleConfig = "lite") -> OracleBaseline:
    return OracleBaseline(resolve_config(OracleConfig, config, ORACLE_PRESETS))
