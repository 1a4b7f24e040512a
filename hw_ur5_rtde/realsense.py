"""The real RGB-D camera: an Intel RealSense D435i through ``pyrealsense2`` (the optional extra
``pip install drake_crack[realsense]``), and the Drake system exporting its frames as the
station's ``camera.rgb_image`` / ``camera.depth_image`` ports.

Depth is aligned to the colour stream (``rs.align``) so a mask pixel and its depth are the same
pixel, as the planner assumes; zero depth (no return) becomes NaN, the station's "missing". The
intrinsics the planner needs come from the colour stream's profile (``intrinsics_K``); the camera
pose ``X_WC`` comes from the hand-eye calibration in the scenario, not from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U


class RealSenseError(RuntimeError):
    """pyrealsense2 is missing, no camera matches, or frames stopped arriving."""


@dataclass
class RealSenseSettings:
    serial: str = ""              # empty: the first D435i found
    width: int = 1280
    height: int = 720
    fps: int = 30
    frame_timeout_ms: int = 2000


def _import_pyrealsense2():
    try:
        import pyrealsense2 as rs
    except ImportError as error:
        raise RealSenseError("the RealSense port needs pyrealsense2: "
                             "pip install 'drake_crack[realsense]'") from error
    return rs


class RealSenseD435i:
    """An open D435i streaming aligned colour (RGB8) and depth (Z16)."""

    def __init__(self, settings: RealSenseSettings):
        rs = _import_pyrealsense2()
        self.settings = settings
        self._pipeline = rs.pipeline()
        config = rs.config()
        if settings.serial:
            config.enable_device(settings.serial)
        config.enable_stream(rs.stream.color, settings.width, settings.height, rs.format.rgb8,
                             settings.fps)
        config.enable_stream(rs.stream.depth, settings.width, settings.height, rs.format.z16,
                             settings.fps)
        try:
            profile = self._pipeline.start(config)
        except RuntimeError as error:
            raise RealSenseError(f"RealSense {settings.serial or '(first)'}: {error}") from error
        self._depth_scale_m = profile.get_device().first_depth_sensor().get_depth_scale()
        self._align = rs.align(rs.stream.color)
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.intrinsics_K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy],
                                      [0.0, 0.0, 1.0]])

    def capture(self) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 metres with NaN where missing)."""
        try:
            frames = self._pipeline.wait_for_frames(self.settings.frame_timeout_ms)
        except RuntimeError as error:
            raise RealSenseError(f"RealSense: no frames within "
                                 f"{self.settings.frame_timeout_ms} ms ({error})") from error
        frames = self._align.process(frames)
        rgb = np.asanyarray(frames.get_color_frame().get_data()).copy()
        raw = np.asanyarray(frames.get_depth_frame().get_data())
        depth = raw.astype(np.float32) * self._depth_scale_m
        depth[raw == 0] = np.nan
        return rgb, depth

    def close(self) -> None:
        self._pipeline.stop()


class RealSenseSystem(LeafSystem):
    """Outputs ``camera.rgb_image`` (ImageRgba8U) and ``camera.depth_image`` (ImageDepth32F, m,
    NaN = missing) from one capture in an initialisation event and then every ``period_s``
    (None: the initial capture only, as the inspection needs)."""

    def __init__(self, camera, period_s: float | None = None):
        super().__init__()
        self._camera = camera
        w, h = camera.settings.width, camera.settings.height
        self._rgb = self.DeclareAbstractState(AbstractValue.Make(ImageRgba8U(w, h)))
        self._depth = self.DeclareAbstractState(AbstractValue.Make(ImageDepth32F(w, h)))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._capture)
        if period_s is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._capture)
        self.DeclareAbstractOutputPort(
            "camera.rgb_image", lambda: AbstractValue.Make(ImageRgba8U(w, h)),
            lambda context, out: out.set_value(context.get_abstract_state(self._rgb).get_value()))
        self.DeclareAbstractOutputPort(
            "camera.depth_image", lambda: AbstractValue.Make(ImageDepth32F(w, h)),
            lambda context, out: out.set_value(
                context.get_abstract_state(self._depth).get_value()))

    def _capture(self, context, state) -> EventStatus:
        rgb, depth = self._camera.capture()
        h, w = depth.shape
        rgba = ImageRgba8U(w, h)
        rgba.mutable_data[..., :3] = rgb
        rgba.mutable_data[..., 3] = 255
        image_depth = ImageDepth32F(w, h)
        image_depth.mutable_data[..., 0] = depth
        state.get_mutable_abstract_state(self._rgb).set_value(rgba)
        state.get_mutable_abstract_state(self._depth).set_value(image_depth)
        return EventStatus.Succeeded()
