"""The ``rectangle`` evaluator end to end with the real image models: GR-ConvNet and Trans-CNN whose network
returns the scene's own target maps (``make_sample``'s quality / cos 2θ / sin 2θ / width, built from the labelled
top-down grasps) go through the real predict path — crop, forward, decode (peaks, angle, width), inverse crop,
rectangles in source pixels — and the evaluator's own ground-truth projection and matching (IoU > 0.25, angle
< 30°). Perfect maps must score accuracy 1.0; the same maps turned by 90° (cos 2θ, sin 2θ negated) or shifted far
from every grasp must score 0. Scenes: synthetic boxes on the table seen from above (analytic depth, no renderer)."""

import numpy as np
import pytest
import torch

from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext, evaluate_cell
from graspfactory.benchmarks.evaluators.rectangle import RectangleParams
from graspfactory.factory.testing.scenes import BoxSpec, synthetic_scene, three_box_scene
from graspfactory.models.grconvnet.model import MAP_KEYS, GRConvNet, build_grconvnet
from graspfactory.models.transcnn.model import TransCNN, build_transcnn


class _PerfectTargets:
    """The real planar model, except that its network returns the target maps of the true scene.

    ``turn``: the angle maps of a grasp turned by 90° (cos 2θ, sin 2θ negated); ``shift``: every map rolled by
    ``shift`` input pixels along u (the image column)."""

    uses_ground_truth = True  # the evaluator hands the truth over (``observe_truth``) before ``predict``
    # on a bf16 machine ``infer`` would run a cached deep copy of the model (``models.precision.FastInference.inference_copy``), which
    # keeps the truth of the first scene; the maps come from the truth, so run ``forward`` itself (autocast only)
    uses_inference_copy = False
    turn = False
    shift = 0

    def observe_truth(self, record, gripper=None, physics=None):
        self._truth = record

    def net_forward(self, x):
        s = self.make_sample(self._truth, np.random.default_rng(0), False)
        maps = {k: torch.from_numpy(np.asarray(s[k], np.float32))[None] for k in MAP_KEYS}
        if self.turn:
            maps["cos"], maps["sin"] = -maps["cos"], -maps["sin"]
        if self.shift:
            maps = {k: torch.roll(v, self.shift, dims=-1) for k, v in maps.items()}
        assert maps["quality"].shape[-1] == x.shape[-1]  # the maps match the network input the crop made
        return maps


class PerfectGRConvNet(_PerfectTargets, GRConvNet):
    pass


class PerfectTransCNN(_PerfectTargets, TransCNN):
    pass


def _perfect(name: str, **kw):
    if name == "grconvnet":
        m = PerfectGRConvNet(build_grconvnet("lite").config)
    else:
        m = PerfectTransCNN(build_transcnn("lite").config)
    for k, v in kw.items():
        setattr(m, k, v)
    return m


@pytest.fixture(scope="module")
def scenes():
    """Four boxes (three with a top-down grasp), a turned box, and a box seen by a camera tilted 0.3 rad."""
    return [three_box_scene(index=0),
            synthetic_scene([BoxSpec((0.03, 0.05, 0.04), (0.15, 0.15), 0.5)], index=1),
            synthetic_scene([BoxSpec((0.04, 0.06, 0.05), (0.14, 0.16), -0.8)], tilt=0.3, index=2)]


def _accuracy(model, scenes):
    ctx = EvalContext(model=model, model_name=model.name, dataset=scenes, scene_spec=None, params=RectangleParams(),
                      seed=0, rng=np.random.default_rng(0), executor=None)
    res = evaluate_cell(EVALUATORS.get("rectangle")(), ctx)
    m = {(v.metric, v.split): v for v in res.metrics}
    return m[("accuracy", "all")], res.raw["views"]


@pytest.mark.parametrize("name", ["grconvnet", "transcnn"])
def test_perfect_target_maps_score_one_and_turned_or_shifted_maps_score_zero(name, scenes):
    torch.manual_seed(0)
    acc, views = _accuracy(_perfect(name), scenes)
    assert acc.count == 3 and (views["n_gt"] > 0).all() and (views["n_predicted"] > 0).all()
    assert acc.value == 1.0, views
    assert (views["iou"] > 0.5).all(), views  # not a near miss: the decoded rectangles sit on the grasps

    turned, tv = _accuracy(_perfect(name, turn=True), scenes)
    assert turned.value == 0.0, tv
    assert (tv["iou"] == 0.0).all()  # no ground-truth rectangle within 30° of any top-1 prediction

    size = _perfect(name).config.input_size
    shifted, sv = _accuracy(_perfect(name, shift=size // 2), scenes)
    assert shifted.value == 0.0, sv
    assert (sv["n_predicted"] > 0).all()  # it still predicts, just in the wrong place
