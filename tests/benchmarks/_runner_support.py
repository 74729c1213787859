"""Tiny evaluators and matrices for the runner tests (importable by a subprocess and picklable for Ray).

``top_score`` is deterministic: per test scene, the model's grasps for one view chosen with the cell's rng; it
emits the mean top-1 score, the mean number of grasps and the fraction of scenes whose top grasp lies within
3 cm of a labelled grasp centre. ``boom`` raises (a failed cell). ``slow_top_score`` sleeps first (so a test
can kill a run in the middle).
"""

from __future__ import annotations

import os
import pathlib
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output

ROOT = pathlib.Path(__file__).resolve().parents[2]
QUICK = ROOT / "scene_specs" / "quickstart.yaml"


class TopScore:
    name: ClassVar[str] = "top_score"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})

    @dataclass(frozen=True)
    class Params:
        radius: float = 0.03
        sleep_s: float = 0.0

    metrics: ClassVar[tuple] = (MetricInfo("top_score"), MetricInfo("num_grasps"), MetricInfo("near_label"))

    def run(self, ctx: EvalContext) -> EvalResult:
        import pandas as pd

        from graspfactory.models.base import Observation
        from graspfactory.models.precision import predict_with_plan

        if ctx.params.sleep_s:
            time.sleep(ctx.params.sleep_s)
        tops, counts, near, raw = [], [], [], []
        for i in range(len(ctx.dataset)):
            rec = ctx.dataset[i]
            view = int(ctx.rng.integers(rec.views.num_views))
            pred = predict_with_plan(ctx.model, Observation.from_record(rec, view), ctx.precision).grasps
            n = len(pred)
            counts.append(n)
            tops.append(float(pred.score[0]) if n else 0.0)
            lab = np.asarray(rec.labels.grasps.position, np.float64) if len(rec.labels.grasps) else np.zeros((0, 3))
            d = float(np.min(np.linalg.norm(lab - pred.position[0], axis=1))) if n and len(lab) else np.inf
            near.append(d <= ctx.params.radius)
            raw.append({"scene": i, "view": view, "grasps": n, "top_score": tops[-1], "distance": d})
        k = len(tops)
        return EvalResult(metrics=(MetricValue("top_score", float(np.mean(tops)), count=k),
                                   MetricValue("num_grasps", float(np.mean(counts)), count=k),
                                   MetricValue("near_label", float(np.mean(near)), count=k)),
                          raw={"per_scene": pd.DataFrame(raw)})


class SlowTopScore(TopScore):
    name: ClassVar[str] = "slow_top_score"


class Boom:
    name: ClassVar[str] = "boom"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})

    @dataclass(frozen=True)
    class Params:
        pass

    metrics: ClassVar[tuple] = ()

    def run(self, ctx: EvalContext) -> EvalResult:
        raise RuntimeError(f"boom in {ctx.model_name}")


class SuctionOnly(Boom):
    name: ClassVar[str] = "suction_only"
    needs: ClassVar[frozenset] = frozenset({Output.SUCTION})


for _cls in (TopScore, SlowTopScore, Boom, SuctionOnly):
    if _cls.name not in EVALUATORS:
        EVALUATORS.add(_cls.name, _cls)


def matrix_yaml(evaluators: str = "top_score: {}", models: str = "random: {}\n  antipodal: {}", *,
                seeds: str = "[0]", name: str = "tiny", extra_dataset: str = "") -> str:
    """A matrix over 2 quickstart scenes (1 view, no physics trials) named ``pile``."""
    return f"""version: 1
name: {name}
seeds: {seeds}
device: cpu
threads: 1
datasets:
  pile:
    spec: {QUICK}
    scenes: 2
    split: all
    set: ["camera.views=1", "labels.grasps.physics=null", "camera.width=160", "camera.height=120",
          "camera.fx=135", "camera.fy=135", "camera.cx=80", "camera.cy=60"]
    train: {{scenes: 2, split: all}}
{extra_dataset}models:
  {models}
evaluators:
  {evaluators}
"""


def write(path: pathlib.Path, text: str) -> pathlib.Path:
    path.write_text(text)
    return path


if __name__ == "__main__":  # a bench run in a subprocess: python _runner_support.py MATRIX OUT CACHE
    import sys

    from graspfactory.benchmarks.matrix import load_matrix
    from graspfactory.benchmarks.runner import run_matrix

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run_matrix(load_matrix(sys.argv[1]), sys.argv[2], cache=sys.argv[3], progress=False)
