"""The VisualCrackSegmenter system: the camera image in, crack probability and mask out.

Inference (≈ 0.5–1.5 s on two cores) runs in an unrestricted-update event, once per capture, and
its result is held in abstract state; the outputs read that state, so advancing time never reruns
the network (an output port's cache alone would recompute whenever time moves). A capture happens
at initialisation and then, if ``capture_period_s`` is set, periodically.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from drake_crack.paths import MODELS_DIR
from drake_crack.vision.model import (InferenceNetwork, load_weights, predict_probability,
                                      resolve_precision)

DEFAULT_VISION_WEIGHTS = MODELS_DIR / "weights" / "vision_default.safetensors"


@dataclass(frozen=True)
class VisualSegmentation:
    """One capture's result: crack probability (H, W) float32, mask (H, W) bool, capture time."""

    probability: np.ndarray
    mask: np.ndarray
    time_s: float


class VisualCrackSegmenter(LeafSystem):
    """Input ``rgb_image`` (ImageRgba8U). Outputs ``crack_probability`` (numpy (H, W) float32)
    and ``crack_mask`` (numpy (H, W) bool), both from the latest capture; ``segmentation``
    (VisualSegmentation) carries both with the capture time. ``threshold`` None: the weights
    file's calibrated one for a real camera, or for a ``rendered`` one (the simulation's) when
    the file has one (0.5 for a model given directly). The number of captures is state
    too (``inference_count``)."""

    def __init__(self, width: int, height: int, model: torch.nn.Module | None = None,
                 weights_path: str | Path = DEFAULT_VISION_WEIGHTS, threshold: float | None = None,
                 precision: str = "auto", capture_period_s: float | None = None,
                 input_scale: float = 1.0, rendered: bool = False):
        super().__init__()
        if model is None:
            model, config, _ = load_weights(weights_path, "vision")
            input_scale = config.input_scale
            threshold = config.threshold_for(rendered) if threshold is None else threshold
        self._network = InferenceNetwork(model)
        self._input_scale = input_scale
        self._threshold = 0.5 if threshold is None else threshold
        self._autocast = resolve_precision(precision)
        self._rgb = self.DeclareAbstractInputPort("rgb_image",
                                                  AbstractValue.Make(ImageRgba8U(width, height)))
        empty = VisualSegmentation(np.zeros((height, width), np.float32),
                                   np.zeros((height, width), bool), float("nan"))
        self._state = self.DeclareAbstractState(AbstractValue.Make(empty))
        self._count = self.DeclareAbstractState(AbstractValue.Make(0))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._capture)
        if capture_period_s is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(capture_period_s, capture_period_s,
                                                         self._capture)
        self.DeclareStateOutputPort("segmentation", self._state)
        self.DeclareAbstractOutputPort(
            "crack_probability", lambda: AbstractValue.Make(empty.probability),
            lambda context, out: out.set_value(self._latest(context).probability),
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})
        self.DeclareAbstractOutputPort(
            "crack_mask", lambda: AbstractValue.Make(empty.mask),
            lambda context, out: out.set_value(self._latest(context).mask),
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})

    def _latest(self, context) -> VisualSegmentation:
        return context.get_abstract_state(self._state).get_value()

    def inference_count(self, context) -> int:
        """How many captures the network has segmented in ``context``."""
        return context.get_abstract_state(self._count).get_value()

    def segment(self, rgb: np.ndarray, time_s: float = 0.0) -> VisualSegmentation:
        """The network on one (H, W, 3|4) uint8 image (also usable without a Diagram)."""
        probability = predict_probability(self._network, rgb[..., :3], self._autocast,
                                          self._input_scale)
        return VisualSegmentation(probability, probability > self._threshold, time_s)

    def _capture(self, context, state) -> None:
        rgb = self._rgb.Eval(context).data
        state.get_mutable_abstract_state(self._state).set_value(
            self.segment(rgb, context.get_time()))
        state.get_mutable_abstract_state(self._count).set_value(self.inference_count(context) + 1)
