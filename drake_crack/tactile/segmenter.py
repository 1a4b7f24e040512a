"""The TactileCrackSegmenter system: crack masks of the captured GelSight frames.

Inputs ``touch_log`` (TouchLog) and ``gelsight_reference`` (numpy (H, W, 3) uint8 RGB, the
GelSight's no-contact frame; read only by a model whose card says ``input: difference``). Every
``period_s`` an unrestricted update segments the captured touches it has not seen yet (each
exactly once) and keeps the results in abstract state; output ``tactile_results``
(TactileResults). ``segment`` runs the network on one image without a Diagram.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from drake_crack.motion.touch_log import TouchLog
from drake_crack.paths import MODELS_DIR
from drake_crack.scenario import WideGapConfig
from drake_crack.station.gelsight_variation import difference_image
from drake_crack.tactile.wide_gap import find_wide_gaps, with_wide_gaps
from drake_crack.vision.errors import WeightsError
from drake_crack.vision.model import (InferenceNetwork, load_weights, predict_probability,
                                      resolve_precision)

DEFAULT_TACTILE_WEIGHTS = MODELS_DIR / "weights" / "tactile_default.safetensors"


@dataclass(frozen=True)
class TactileResult:
    index: int                       # the touch record's index
    mask: np.ndarray                 # (H, W) bool
    crack_fraction: float            # share of the image predicted crack
    # (H, W) bool: flat gel the gel falls into from one side only, which the network may mark
    # too (``tactile.wide_gap.WideGaps.one_wall``) — a part's edge, or a gap one wall of which
    # is out of view; the reconstructor tells them apart by the part's outline. None: none.
    one_wall: np.ndarray | None = None


@dataclass(frozen=True)
class TactileResults:
    results: tuple[TactileResult, ...] = ()

    def by_index(self) -> dict[int, TactileResult]:
        return {r.index: r for r in self.results}

    def __deepcopy__(self, memo) -> "TactileResults":
        return TactileResults(self.results)      # immutable: share the masks


class TactileSegmentation:
    """The network and its settings, usable without a Diagram."""

    def __init__(self, weights_path: str | Path = DEFAULT_TACTILE_WEIGHTS,
                 model: torch.nn.Module | None = None, input_scale: float = 1.0,
                 threshold: float | None = None, precision: str = "auto",
                 wide_gaps: WideGapConfig | None = None):
        if model is None:
            model, config, _ = load_weights(weights_path, "tactile")
            input_scale = config.input_scale
            threshold = config.threshold if threshold is None else threshold
            self.input = config.input
        else:
            self.input = "rgb"
        self.network, self.input_scale = InferenceNetwork(model), input_scale
        self.threshold = 0.5 if threshold is None else threshold
        self.autocast = resolve_precision(precision)
        self.weights = Path(weights_path)
        self.wide_gaps = wide_gaps if wide_gaps is not None else WideGapConfig()

    def segment(self, image: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """The crack mask of one frame (``segment_with_one_wall``'s first)."""
        return self.segment_with_one_wall(image, reference)[0]

    def segment_with_one_wall(self, image: np.ndarray, reference: np.ndarray | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
        """The crack mask of one frame — the network's, and the gaps wider than it sees
        (``tactile.wide_gap``, ``wide_gaps``) — and the flat gel beside one wall only
        (``WideGaps.one_wall``). ``reference``, the sensor's no-contact frame, is needed by a
        model whose card says ``input: difference``; given, the gaps are read against it too (a
        real sensor's marker dots, wear and shading cancel)."""
        difference = None if reference is None else difference_image(image, reference)
        if self.input == "difference" and difference is None:
            raise WeightsError(f"{self.weights.name}: reads difference images (its card: "
                               "input difference) and was given a raw frame without the "
                               "sensor's no-contact reference frame")
        network_input = difference if self.input == "difference" else image
        probability = predict_probability(self.network, network_input, self.autocast,
                                          self.input_scale)
        found = find_wide_gaps(image if difference is None else difference, self.wide_gaps)
        return with_wide_gaps(probability > self.threshold, found.gaps), found.one_wall


class TactileCrackSegmenter(LeafSystem):
    """``frame_shape``: the GelSight frame's (H, W, 3). The network runs once on a blank frame at
    initialisation: its first real frame would otherwise pay the first inference's set-up
    (~0.3 s on two quiet cores, well over a second on busy ones) in the middle of a touch.

    With ``background`` (the inspection's choice) each frame is segmented on a worker thread and
    its result lands in the state at the first update after it is ready: one inference takes
    0.2–0.4 s on busy cores, longer than an arm's stream may stall (0.4 s), and in simulation it
    runs beside the physics on the other core. The frames in flight are kept in the system (like
    a driver's pending I/O), their results only ever in the state; ``busy`` says whether any is
    in flight, and the run waits for them before its report (the same masks either way; only
    when they land, in simulated time, depends on the machine). Without it each frame is
    segmented in the update that first sees it, at the same simulated time on every run."""

    def __init__(self, segmentation: TactileSegmentation, period_s: float,
                 frame_shape: tuple[int, int, int] = (480, 640, 3), background: bool = False):
        super().__init__()
        self._segmentation = segmentation
        self._frame_shape = tuple(frame_shape)
        self._worker = ThreadPoolExecutor(max_workers=1) if background else None
        self._in_flight: dict[int, Future] = {}
        self._log = self.DeclareAbstractInputPort("touch_log", AbstractValue.Make(TouchLog()))
        self._reference = self.DeclareAbstractInputPort(
            "gelsight_reference", AbstractValue.Make(np.zeros(self._frame_shape, np.uint8)))
        self._state = self.DeclareAbstractState(AbstractValue.Make(TactileResults()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._warm_up)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self.DeclareStateOutputPort("tactile_results", self._state)

    def busy(self) -> bool:
        """Whether a frame is being segmented in the background."""
        return bool(self._in_flight)

    def _reference_frame(self, context) -> np.ndarray | None:
        if self._segmentation.input != "difference":
            return None
        if not self._reference.HasValue(context):
            raise WeightsError(f"{self._segmentation.weights.name}: reads difference images "
                               "(its card) and the segmenter's gelsight_reference input is not "
                               "connected")
        return self._reference.Eval(context)

    def _segment(self, index: int, image: np.ndarray,
                 reference: np.ndarray | None) -> TactileResult:
        mask, one_wall = self._segmentation.segment_with_one_wall(image, reference)
        mask.setflags(write=False)
        one_wall.setflags(write=False)
        return TactileResult(index, mask, float(mask.mean()), one_wall if one_wall.any() else None)

    def _warm_up(self, context, state) -> None:
        blank = np.zeros(self._frame_shape, np.uint8)
        reference = self._reference_frame(context)
        if self._worker is None:
            self._segmentation.segment(blank, reference)
        else:
            # On the worker thread that will run the frames: its set-up is per thread.
            self._worker.submit(self._segmentation.segment, blank, reference).result()

    def _update(self, context, state) -> None:
        done: TactileResults = context.get_abstract_state(self._state).get_value()
        seen = {r.index for r in done.results}
        new = [self._in_flight.pop(i).result() for i in sorted(self._in_flight)
               if self._in_flight[i].done()]
        seen |= {r.index for r in new}
        for record in self._log.Eval(context).records:
            if not record.captured or record.index in seen or record.index in self._in_flight:
                continue
            reference = self._reference_frame(context)
            if self._worker is None:
                new.append(self._segment(record.index, record.image, reference))
            else:
                self._in_flight[record.index] = self._worker.submit(
                    self._segment, record.index, record.image, reference)
        if new:
            state.get_mutable_abstract_state(self._state).set_value(
                TactileResults(done.results + tuple(sorted(new, key=lambda r: r.index))))
