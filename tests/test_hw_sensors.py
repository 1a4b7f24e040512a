"""The real-sensor ports, driven without hardware: the GelSight webcam through cv2.VideoCapture
on a video file, the RealSense system on a stand-in camera object."""

import sys
import threading
import time

import cv2
import numpy as np
import pytest

from hw_ur5_rtde.gelsight_webcam import (GelSightWebcam, GelSightWebcamSystem, WebcamError,
                                         WebcamSettings)
from hw_ur5_rtde.realsense import (RealSenseError, RealSenseSettings, RealSenseSystem,
                                   _import_pyrealsense2)


def _video(path, frames):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30,
                             (frames[0].shape[1], frames[0].shape[0]))
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()


def test_webcam_averages_frames_and_measures_change_from_the_reference(tmp_path):
    flat = np.full((480, 640, 3), 120, np.uint8)
    pressed = flat.copy()
    pressed[200:280, :, 0] = 220                       # a crack's shading
    path = tmp_path / "gel.avi"
    _video(path, [flat] * 8 + [pressed] * 6)
    webcam = GelSightWebcam(WebcamSettings(device=str(path), average_frames=3, warmup_frames=2))
    reference = webcam.take_reference()               # frames 3-5: flat
    assert reference.shape == (480, 640, 3) and abs(float(reference.mean()) - 120) < 3
    webcam.capture()                                   # frames 6-8: flat
    frame = webcam.capture()                           # pressed
    assert webcam.contact_fraction(reference) == 0.0
    assert webcam.contact_fraction(frame) == pytest.approx(80 / 480, abs=0.02)
    webcam.close()


def test_webcam_errors_name_the_device(tmp_path):
    with pytest.raises(WebcamError, match="nope.avi"):
        GelSightWebcam(WebcamSettings(device=str(tmp_path / "nope.avi")))
    with pytest.raises(ValueError, match="average_frames"):
        WebcamSettings(average_frames=0)
    path = tmp_path / "short.avi"
    _video(path, [np.zeros((480, 640, 3), np.uint8)] * 3)
    webcam = GelSightWebcam(WebcamSettings(device=str(path), average_frames=2, warmup_frames=1))
    webcam.capture()
    with pytest.raises(WebcamError, match="no frame"):
        webcam.capture()


class SlowCapture:
    """A webcam whose every frame takes 1/30 s to arrive, as a real one's does; while ``held``
    is cleared its reads wait (up to ``HELD_READ_S``), as a stalled webcam's do."""

    HELD_READ_S = 5.0

    def __init__(self, frames):
        self._frames = list(frames)
        self._k = 0
        self.flowing = threading.Event()
        self.flowing.set()

    def isOpened(self):
        return True

    def set(self, *args):
        return True

    def read(self):
        time.sleep(1.0 / 30.0)
        self.flowing.wait(self.HELD_READ_S)
        if self._k >= len(self._frames):
            return False, None
        frame = cv2.cvtColor(self._frames[self._k], cv2.COLOR_RGB2BGR)
        self._k += 1
        return True, frame

    def release(self):
        pass


def _wait_for(condition, what: str, timeout_s: float = 60.0) -> None:
    """Polls ``condition`` (the grabber thread's progress) however loaded the machine is."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not after {timeout_s} s"
        time.sleep(0.02)


def test_webcam_system_reads_without_holding_up_the_diagram():
    """The reference frame is the one read the Diagram waits for; afterwards its events copy
    the newest frame a background grabber read, at once, however slow the webcam: with the
    webcam stalled, a blocking read would hold each event for 5 s."""
    from pydrake.systems.analysis import Simulator

    frames = [np.full((480, 640, 3), 60 + 4 * k, np.uint8) for k in range(40)]
    capture = SlowCapture(frames)
    webcam = GelSightWebcam(WebcamSettings(average_frames=3, warmup_frames=0),
                            capture_factory=lambda device: capture)
    system = GelSightWebcamSystem(webcam)
    simulator = Simulator(system)
    simulator.Initialize()
    try:
        context = simulator.get_mutable_context()
        first = system.GetOutputPort("gelsight.image").Eval(context).copy()
        assert np.array_equal(system.GetOutputPort("gelsight.reference_image").Eval(context),
                              webcam.reference)
        capture.flowing.clear()
        started = time.monotonic()
        simulator.AdvanceTo(0.5)                      # 15 of the system's events
        assert time.monotonic() - started < SlowCapture.HELD_READ_S / 2
        capture.flowing.set()
        _wait_for(lambda: (system.grabber.latest() or (None, 0, 0))[2] >= 5,
                  "the grabber's fifth capture")
        simulator.AdvanceTo(0.6)
        later = system.GetOutputPort("gelsight.image").Eval(context)
        assert later.mean() > first.mean() + 15
        # The reference stays the one frame taken at initialisation.
        assert np.array_equal(system.GetOutputPort("gelsight.reference_image").Eval(context),
                              first)
        assert system.GetOutputPort("gelsight.contact_fraction").Eval(context)[0] == 1.0

        def lost() -> bool:
            try:
                system.grabber.latest()
            except WebcamError:
                return True
            return False

        _wait_for(lost, "the webcam running out of frames")
        with pytest.raises(WebcamError, match="no frame"):
            simulator.AdvanceTo(0.7)
    finally:
        capture.flowing.set()
        system.grabber.stop()


def test_realsense_without_pyrealsense2_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(RealSenseError, match="realsense"):
        _import_pyrealsense2()


def test_realsense_system_exports_station_images():
    class StandIn:
        settings = RealSenseSettings(width=64, height=48)

        def capture(self):
            depth = np.full((48, 64), 0.33, np.float32)
            depth[0, 0] = np.nan
            return np.full((48, 64, 3), 7, np.uint8), depth

    system = RealSenseSystem(StandIn())
    from pydrake.systems.analysis import Simulator
    simulator = Simulator(system)
    simulator.Initialize()
    context = simulator.get_context()
    rgb = system.GetOutputPort("camera.rgb_image").Eval(context).data
    depth = system.GetOutputPort("camera.depth_image").Eval(context).data
    assert rgb.shape == (48, 64, 4) and rgb[..., 0].max() == 7 and rgb[..., 3].min() == 255
    assert np.isnan(depth[0, 0, 0]) and depth[1, 1, 0] == pytest.approx(0.33)
