"""GR-ConvNet as a graspfactory model: planar grasp maps from one depth / RGB / RGB-D view.

Samples: a square crop of one view (random shift, rotation and zoom when training), resized to
``input_size``; targets from the scene's successful grasps whose approach is within
``max_approach_angle`` of the camera axis, projected into the crop (see ``image.py``). Loss: the sum
of four Smooth-L1 terms (quality, cos 2θ, sin 2θ, width). Prediction: peaks → rectangles (source
image pixels) → 6-DoF grasps through the depth. :class:`PlanarGraspModel` holds everything but the
network, so Trans-CNN reuses it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.models.base import InputKind, Observation, Predictions
from graspfactory.models.closing import drop_closing_on_air
from graspfactory.models.config import ModelConfig, resolve_config
from graspfactory.models.precision import FastInference

from .image import (
    Rects,
    crop_affine,
    decode_maps,
    grasps_to_rects,
    image_input,
    rect_maps,
    rect_predictions,
    rects_to_grasps,
)
from .network import GenerativeResnet

INPUT_CHANNELS = {"depth": 1, "rgb": 3, "rgbd": 4}
MAP_KEYS = ("quality", "cos", "sin", "width")


@dataclass(frozen=True)
class PlanarConfig(ModelConfig):
    """Options shared by the image models (inputs, targets, augmentation, decoding)."""

    input: str = "rgbd"  #: "depth", "rgb" or "rgbd"
    input_size: int = 224  #: network input side S (px), divisible by 4
    crop_size: int = 0  #: square crop of the source view (px); 0 = the shorter image side
    # --- targets
    max_approach_angle: float = 20.0  #: deg; grasps within this of the camera axis become rectangles
    jaw_size: float = 0.02  #: m; rectangle size across the closing direction (finger pad size)
    gaussian_quality: bool = False  #: Trans-CNN's 2-D Gaussian quality labels instead of the middle third
    depth_offset: float = 0.01  #: m; grasp centre behind the observed surface along the camera ray
    # --- augmentation (train)
    augment_rotate: float = 180.0  #: deg; uniform turn in [−a, a]
    augment_shift: float = 0.1  #: fraction of the crop side
    augment_zoom: float = 0.1  #: zoom in [1 − z, 1 + z]
    random_view: bool = True  #: pick a random view in training (view 0 otherwise)
    # --- decoding
    q_sigma: float = 2.0
    angle_sigma: float = 2.0
    width_sigma: float = 1.0
    peak_min_distance: int = 20  #: px at input size
    peak_threshold: float = 0.2
    max_predictions: int = 10
    #: observed points (``models.closing``) a grasp's closing region must hold, else it closes on air and is dropped
    #: (0 = no check)
    closing_points: int = 3


@dataclass(frozen=True)
class GRConvNetConfig(PlanarConfig):
    """GR-ConvNet. Defaults = the paper (RGB-D, c = 32, 224 px, dropout 0.1)."""

    channels: int = 32
    num_residual: int = 5
    dropout: float = 0.1


PRESETS = {
    "full": GRConvNetConfig(),
    "lite": GRConvNetConfig(input="depth", channels=16, input_size=96, dropout=0.0, peak_min_distance=8),
}


class PlanarGraspModel(FastInference, nn.Module):
    """Everything of an image grasp model but the network (``self.net``: (B, C, S, S) → four maps)."""

    name = "planar"
    outputs = frozenset({"grasps", "rectangles"})  #: values of ``benchmarks.evaluators.Output``
    config: PlanarConfig
    conv_net = True  #: channels_last conv weights and inputs on the fast path (models.precision)
    uses_inference_copy = True  #: predictions run a rewritten copy (BatchNorm folded) in the plan's dtype (models.precision)

    def fuse_for_inference(self) -> None:
        """``self.net`` → its :class:`~.network.InferenceResnet` (BatchNorm folded, activations fused); called
        on the inference copy only."""
        self.net = self.net.inference_form()

    @property
    def input_kind(self) -> InputKind:  # type: ignore[override]
        return InputKind.DEPTH if self.config.input == "depth" else InputKind.RGBD

    def _check(self) -> None:
        c = self.config
        if c.input not in INPUT_CHANNELS:
            raise ValueError(f"{type(c).__name__}.input must be one of {sorted(INPUT_CHANNELS)}, got {c.input!r}")
        if c.input_size % 4:
            raise ValueError(f"{type(c).__name__}.input_size must be divisible by 4, got {c.input_size}")

    def inputs_for(self, record: SceneRecord) -> tuple[dict[str, Any], str]:
        """Config changes needed to train on data like ``record``, and why: ``({"input": "depth"}, reason)``
        when the configured input needs RGB images and the dataset has none (the shipped specs render depth
        only unless ``camera.rgb: true``); ``({}, "")`` when the data fits."""
        if self.config.input in ("rgb", "rgbd") and record.views.rgb is None:
            return {"input": "depth"}, (f"the dataset has no RGB images, so input {self.config.input!r} → 'depth' "
                                        f"(render with camera.rgb: true for the {self.config.input!r} input, "
                                        f"or pass --set input=... to choose)")
        return {}, ""

    @property
    def width_scale(self) -> float:
        return self.config.input_size / 2.0

    def net_forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.net(x)

    def forward(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        """batch["image"] (B, C, S, S) → quality, cos, sin, width (B, S, S)."""
        return self.net_forward(batch["image"])

    # ------------------------------------------------------------------ samples
    def record_fields(self) -> frozenset[str]:
        """What :meth:`make_sample` reads: the views' depth (+ colour for an RGB input) and the grasp table."""
        return frozenset({"depth", "grasps"} | ({"rgb"} if self.config.input in ("rgb", "rgbd") else set()))

    def make_sample(self, record: SceneRecord, rng: np.random.Generator, train: bool) -> dict[str, np.ndarray]:
        """image (C, S, S) float32, target maps quality/cos/sin/width (S, S) float32, affine (2, 3) float32
        (source pixels → input pixels) and view () int64."""
        c = self.config
        v = record.views
        view = int(rng.integers(v.num_views)) if (train and c.random_view and v.num_views > 1) else 0
        depth = v.depth[view]
        rgb = None if v.rgb is None else v.rgb[view]
        H, W = depth.shape
        side = c.crop_size if c.crop_size > 0 else min(H, W)
        if train:
            shift = tuple(rng.uniform(-c.augment_shift, c.augment_shift, size=2) * side)
            angle = math.radians(rng.uniform(-c.augment_rotate, c.augment_rotate))
            zoom = float(rng.uniform(1 - c.augment_zoom, 1 + c.augment_zoom))
        else:
            shift, angle, zoom = (0.0, 0.0), 0.0, 1.0
        A = crop_affine((H, W), c.crop_size, c.input_size, shift=shift, angle=angle, zoom=zoom)
        image = image_input(depth, rgb, c.input, A, c.input_size)
        rects, _ = grasps_to_rects(record.labels.grasps, v.K, v.T_world_cam[view], math.radians(c.max_approach_angle),
                                   c.jaw_size)
        maps = rect_maps(rects.transform(A), c.input_size, gaussian=c.gaussian_quality,
                         width_scale=self.width_scale)
        return {"image": image, **maps, "affine": A.astype(np.float32), "view": np.int64(view)}

    # ------------------------------------------------------------------ loss
    def loss(self, outputs: dict[str, torch.Tensor], batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        """Sum over the four maps of the mean Smooth-L1 between prediction and target."""
        terms = {k: F.smooth_l1_loss(outputs[k], batch[k].float()) for k in MAP_KEYS}
        total = sum(terms.values())
        return total, {"loss": float(total.detach()), **{f"l_{k}": float(v.detach()) for k, v in terms.items()}}

    # ------------------------------------------------------------------ inference
    def decode(self, maps: dict[str, np.ndarray]) -> tuple[Rects, np.ndarray]:
        """Maps (S, S) of one image → rectangles in network-input pixels and scores."""
        c = self.config
        return decode_maps(maps, q_sigma=c.q_sigma, angle_sigma=c.angle_sigma, width_sigma=c.width_sigma,
                           width_scale=self.width_scale, min_distance=c.peak_min_distance,
                           threshold=c.peak_threshold, num_peaks=c.max_predictions)

    def decode_to_predictions(self, maps: dict[str, np.ndarray], A: np.ndarray, depth: np.ndarray, K: np.ndarray,
                              T_world_cam: np.ndarray) -> Predictions:
        """Decoded maps of the crop ``A`` (src → input) → rectangles in source pixels + 6-DoF grasps."""
        rects, scores = self.decode(maps)
        Ainv = np.linalg.inv(np.vstack([A, [0.0, 0.0, 1.0]]))[:2]
        src = rects.transform(Ainv)
        return Predictions(grasps=rects_to_grasps(src, scores, depth, K, T_world_cam, self.config.depth_offset),
                           rectangles=rect_predictions(src, scores))

    @torch.no_grad()
    def predict(self, obs: Observation, precision: str | None = "auto") -> Predictions:
        """Grasps of one view; ``precision`` auto | fp32 | bf16 | fp16 (``models.precision``), recorded in provenance."""
        c = self.config
        if obs.depth is None or obs.K is None or obs.T_world_cam is None:
            raise ValueError(f"{self.name} needs a depth image with intrinsics and camera pose in the observation")
        A = crop_affine(obs.depth.shape, c.crop_size, c.input_size)
        x = image_input(obs.depth, obs.rgb, c.input, A, c.input_size)
        out = self.infer({"image": torch.from_numpy(x)[None].to(self._device())}, precision)
        maps = {k: out[k][0].float().cpu().numpy() for k in MAP_KEYS}
        pred = self.decode_to_predictions(maps, A, obs.depth, obs.K, obs.T_world_cam)
        if obs.workspace_min is not None and obs.workspace_max is not None and len(pred.grasps):
            # the image also shows the table beyond the workspace: keep 6-DoF grasps whose centre lies inside it
            g = pred.grasps
            inside = np.all((g.position >= obs.workspace_min) & (g.position <= obs.workspace_max), axis=1)
            pred = dataclasses.replace(pred, grasps=g.take(inside))
        # a peak whose pads hold nothing observed (the table around the objects) closes on air, whatever its score
        pred = dataclasses.replace(pred, grasps=drop_closing_on_air(pred.grasps, obs, c.closing_points))
        return self.with_provenance(pred)


class GRConvNet(PlanarGraspModel):
    name = "grconvnet"

    def __init__(self, config: GRConvNetConfig) -> None:
        super().__init__()
        self.config = config
        self._check()
        self.net = GenerativeResnet(INPUT_CHANNELS[config.input], config.channels, config.num_residual, config.dropout)


def build_grconvnet(config: str | dict | GRConvNetConfig = "lite") -> GRConvNet:
    return GRConvNet(resolve_config(GRConvNetConfig, config, PRESETS))
