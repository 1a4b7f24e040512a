"""The real GelSight: its webcam read through ``cv2.VideoCapture``, and the Drake system that
exports its frame as the station's ``gelsight.image`` port.

A GelSight frame is only comparable to the next when the webcam's exposure and white balance are
locked (auto-exposure would "correct" the contact shading away), and its sensor noise matters
at the sub-millimetre scale, so a capture averages ``average_frames`` frames. A *reference*
frame, taken with the pad in the air, lets the change between a frame and the reference serve
as a second contact signal (GUIDE.md: a CB3's current-based force is too noisy for a gentle press):
the share of pixels changed by more than ``contact_change_levels`` is the pad's contact fraction.

``device`` is a V4L2 index (``0``) or anything ``cv2.VideoCapture`` opens (a device path, or a
video file, which is how the tests drive it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem


class WebcamError(RuntimeError):
    """The GelSight webcam could not be opened or stopped delivering frames."""


@dataclass
class WebcamSettings:
    """``exposure`` is the driver's raw value (V4L2: 100 µs units) or None to leave it alone;
    ``width``/``height`` in pixels (the GelSight delivers 640×480)."""

    device: int | str = 0
    width: int = 640
    height: int = 480
    exposure: float | None = None
    fps: float = 30.0
    average_frames: int = 3
    warmup_frames: int = 5
    contact_change_levels: float = 10.0

    def __post_init__(self) -> None:
        if self.average_frames < 1:
            raise ValueError(f"average_frames: must be ≥ 1, got {self.average_frames}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"width/height: must be positive, got {self.width}×{self.height}")


class GelSightWebcam:
    """An open GelSight webcam. Frames are RGB uint8 (height, width, 3)."""

    def __init__(self, settings: WebcamSettings, capture_factory=cv2.VideoCapture):
        self.settings = settings
        self._capture = capture_factory(settings.device)
        if not self._capture.isOpened():
            raise WebcamError(f"GelSight webcam: cannot open device {settings.device!r}")
        self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, settings.width)
        self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, settings.height)
        if settings.exposure is not None:
            # V4L2's "manual" auto-exposure mode is 1 (0.25 through some backends' mapping).
            self._capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)
            self._capture.set(cv2.CAP_PROP_EXPOSURE, settings.exposure)
            self._capture.set(cv2.CAP_PROP_AUTO_WB, 0)
        for _ in range(settings.warmup_frames):      # the first frames are still adapting
            self._read_one()
        self.reference: np.ndarray | None = None

    def _read_one(self) -> np.ndarray:
        ok, frame_bgr = self._capture.read()
        if not ok or frame_bgr is None:
            raise WebcamError(f"GelSight webcam {self.settings.device!r}: no frame")
        if frame_bgr.shape[:2] != (self.settings.height, self.settings.width):
            frame_bgr = cv2.resize(frame_bgr, (self.settings.width, self.settings.height),
                                   interpolation=cv2.INTER_AREA)
        return cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2RGB)

    def capture(self) -> np.ndarray:
        """The mean of ``average_frames`` consecutive frames, RGB uint8."""
        frames = [self._read_one().astype(np.float32) for _ in range(self.settings.average_frames)]
        return np.clip(np.rint(np.mean(frames, axis=0)), 0, 255).astype(np.uint8)

    def take_reference(self) -> np.ndarray:
        """Capture the pad in the air as the reference for ``change``."""
        self.reference = self.capture()
        return self.reference

    def change(self, frame: np.ndarray) -> np.ndarray:
        """Per-pixel largest channel difference from the reference, grey levels (H, W)."""
        if self.reference is None:
            raise WebcamError("GelSight webcam: take_reference() before change()")
        return np.max(np.abs(frame.astype(np.int16) - self.reference.astype(np.int16)), axis=2)

    def contact_fraction(self, frame: np.ndarray) -> float:
        """Share of the view that changed by more than ``contact_change_levels``."""
        return float(np.mean(self.change(frame) > self.settings.contact_change_levels))

    def close(self) -> None:
        self._capture.release()


class GelSightWebcamSystem(LeafSystem):
    """Output ``gelsight.image`` (numpy (H, W, 3) uint8 RGB): the latest averaged frame, read in
    a periodic unrestricted update every ``period_s`` (default: the time an averaged capture
    takes, so reading never holds up the Diagram; hardware I/O only in events; the output
    is a pure read of the state). Output ``gelsight.contact_fraction`` (1,): the share of the
    view changed from the reference frame taken at initialisation (the pad must be in the air
    then)."""

    def __init__(self, webcam: GelSightWebcam, period_s: float | None = None):
        super().__init__()
        self._webcam = webcam
        if period_s is None:
            period_s = webcam.settings.average_frames / webcam.settings.fps
        blank = np.zeros((webcam.settings.height, webcam.settings.width, 3), np.uint8)
        self._frame = self.DeclareAbstractState(AbstractValue.Make(blank))
        self._contact_fraction = self.DeclareDiscreteState(1)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._read)
        self.DeclareAbstractOutputPort(
            "gelsight.image", lambda: AbstractValue.Make(blank),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._frame).get_value()))
        self.DeclareStateOutputPort("gelsight.contact_fraction", self._contact_fraction)

    def _initialise(self, context, state) -> EventStatus:
        frame = self._webcam.take_reference()
        state.get_mutable_abstract_state(self._frame).set_value(frame.copy())
        state.get_mutable_discrete_state(self._contact_fraction).set_value([0.0])
        return EventStatus.Succeeded()

    def _read(self, context, state) -> EventStatus:
        frame = self._webcam.capture()
        state.get_mutable_abstract_state(self._frame).set_value(frame)
        state.get_mutable_discrete_state(self._contact_fraction).set_value(
            [self._webcam.contact_fraction(frame)])
        return EventStatus.Succeeded()
