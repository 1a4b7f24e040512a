"""One RGB-D capture of a scenario, without simulating: the arm at its initial configuration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_crack.scenario import Scenario
from drake_crack.station.info import StationInfo, station_info
from drake_crack.station.station import MakeStation


@dataclass(frozen=True)
class RgbdCapture:
    rgb: np.ndarray          # (H, W, 3) uint8
    depth_m: np.ndarray | None  # (H, W) float32, NaN = missing; None: not asked for
    info: StationInfo


def capture_rgbd(scenario: Scenario, with_depth: bool = True) -> RgbdCapture:
    """Builds the station and reads the noisy camera outputs at t = 0; the depth image (the
    costly one under ``!Stereo``) only ``with_depth``."""
    diagram = MakeStation(scenario)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("ur5.position").FixValue(context, scenario.arm.initial_q_rad)
    rgb = diagram.GetOutputPort("camera.rgb_image").Eval(context).data[..., :3].copy()
    depth = (diagram.GetOutputPort("camera.depth_image").Eval(context).data[..., 0].copy()
             if with_depth else None)
    return RgbdCapture(rgb=rgb, depth_m=depth, info=station_info(scenario))
