"""The real GelSight: its webcam read through ``cv2.VideoCapture``, and the Drake system that
exports its frame as the station's ``gelsight.image`` port.

A GelSight frame is only comparable to the next when the webcam's exposure and white balance are
locked (auto-exposure would "correct" the contact shading away), and its sensor noise matters
at the sub-millimetre scale, so a capture averages ``average_frames`` frames. A *reference*
frame, taken with the pad in the air, lets the change between a frame and the reference serve
as a second contact signal (docs/facts.md: a CB3's current-based force is too noisy for a gentle press):
the share of pixels changed by more than ``contact_change_levels`` is the pad's contact fraction.

``device`` is a V4L2 index (``0``) or anything ``cv2.VideoCapture`` opens (a device path, or a
video file, which is how the tests drive it).
"""

from __future__ import annotations

import atexit
import threading
import time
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


class FrameGrabber:
    """Reads averaged captures from a webcam in a thread of its own and keeps the newest: a
    capture blocks for its frames (three at 30 Hz: 0.1 s), and a Diagram waiting for it would
    stall the arm's stream, which runs on the Diagram's events. Captures are paced to the
    webcam's rate (a video file delivers frames at once). ``latest()`` never waits; the error
    that stopped the thread (the webcam lost) is raised by the next ``latest()``."""

    def __init__(self, webcam: GelSightWebcam):
        self._webcam = webcam
        self._lock = threading.Lock()
        self._latest: tuple[np.ndarray, float, int] | None = None
        self._error: WebcamError | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="gelsight-grabber",
                                            daemon=True)
            self._thread.start()
            # A thread still inside the webcam's read when the interpreter tears OpenCV down
            # aborts the process: stop it first.
            atexit.register(self.stop)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None

    def _run(self) -> None:
        s = self._webcam.settings
        interval = s.average_frames / s.fps
        count = 0
        while not self._stop.is_set():
            started = time.monotonic()
            try:
                frame = self._webcam.capture()
            except WebcamError as e:
                with self._lock:
                    self._error = e
                return
            count += 1
            latest = (frame, self._webcam.contact_fraction(frame), count)
            with self._lock:
                self._latest = latest
            self._stop.wait(max(0.0, interval - (time.monotonic() - started)))

    def latest(self) -> tuple[np.ndarray, float, int] | None:
        """The newest (frame, contact fraction, capture number), None before the first."""
        with self._lock:
            if self._error is not None:
                raise self._error
            return self._latest


class GelSightWebcamSystem(LeafSystem):
    """Output ``gelsight.image`` (numpy (H, W, 3) uint8 RGB): the newest averaged frame, copied
    from the ``FrameGrabber`` in a periodic unrestricted update every ``period_s`` (default: one
    webcam frame), which never waits for the webcam; the output is a pure read of the state.
    Output ``gelsight.contact_fraction`` (1,): the share of the view changed from the reference
    frame taken at initialisation (the pad must be in the air then; taking it is the only read
    the Diagram waits for, before the arm moves). Output ``gelsight.reference_image``: that
    reference frame (blank until initialisation)."""

    def __init__(self, webcam: GelSightWebcam, period_s: float | None = None):
        super().__init__()
        self._webcam = webcam
        self.grabber = FrameGrabber(webcam)
        if period_s is None:
            period_s = 1.0 / webcam.settings.fps
        blank = np.zeros((webcam.settings.height, webcam.settings.width, 3), np.uint8)
        self._frame = self.DeclareAbstractState(AbstractValue.Make(blank))
        self._reference = self.DeclareAbstractState(AbstractValue.Make(blank))
        self._contact_fraction = self.DeclareDiscreteState(1)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._read)
        self.DeclareAbstractOutputPort(
            "gelsight.image", lambda: AbstractValue.Make(blank),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._frame).get_value()))
        self.DeclareAbstractOutputPort(
            "gelsight.reference_image", lambda: AbstractValue.Make(blank),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._reference).get_value()))
        self.DeclareStateOutputPort("gelsight.contact_fraction", self._contact_fraction)

    def _initialise(self, context, state) -> EventStatus:
        self.grabber.stop()
        frame = self._webcam.take_reference()
        state.get_mutable_abstract_state(self._frame).set_value(frame.copy())
        state.get_mutable_abstract_state(self._reference).set_value(frame.copy())
        state.get_mutable_discrete_state(self._contact_fraction).set_value([0.0])
        self.grabber = FrameGrabber(self._webcam)
        self.grabber.start()
        return EventStatus.Succeeded()

    def _read(self, context, state) -> EventStatus:
        latest = self.grabber.latest()
        if latest is not None:
            frame, fraction, _ = latest
            state.get_mutable_abstract_state(self._frame).set_value(frame)
            state.get_mutable_discrete_state(self._contact_fraction).set_value([fraction])
        return EventStatus.Succeeded()
