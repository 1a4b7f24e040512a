"""Analytic scenes for the stereo model's fidelity checks: each pixel's ray cast exactly into a
plate, an inclined plate, a step or a slot under a camera looking straight down, so the checks
rest on exact geometry rather than on the renderer.

The left imager is at world (0, 0, height_m), the right one ``baseline_m`` along world +x; the
camera frame has +z down (world −z), +x along world +x, +y along world −y. Surfaces are given by
their world height z (m); a slot's floor and walls are part of the scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_crack.scenario import Stereo
from drake_crack.station.stereo_depth import ir_image, stereo_depth

# Uniform grey surfaces: matching must come from the projector's dots, not from texture.
SURFACE_REFLECTANCE = 0.6
GAP_REFLECTANCE = 0.35


@dataclass(frozen=True)
class Scene:
    kind: str                    # "plate", "incline", "step" or "slot"
    height_m: float              # camera height above the surface's top
    slope: float = 0.0           # incline: dz/dx
    step_x_m: float = 0.0        # step/slot: the edge's (or the slot's centre) world x
    step_up_m: float = 0.0       # step: height of the raised side (x > step_x_m)
    slot_width_m: float = 0.0
    slot_depth_m: float = 0.0


def rays(st: Stereo) -> tuple[np.ndarray, np.ndarray]:
    K = st.ir_K()
    u = np.arange(st.ir_width)[None, :]
    v = np.arange(st.ir_height)[:, None]
    rx = np.broadcast_to((u - K[0, 2]) / K[0, 0], (st.ir_height, st.ir_width))
    ry = np.broadcast_to((v - K[1, 2]) / K[1, 1], (st.ir_height, st.ir_width))
    return rx, ry


def cast(scene: Scene, camera_x_m: float, st: Stereo) -> tuple[np.ndarray, np.ndarray]:
    """(z-depth m, reflectance) of every pixel of an imager at world x ``camera_x_m``."""
    rx, _ = rays(st)
    h = scene.height_m
    reflect = np.full(rx.shape, SURFACE_REFLECTANCE)
    if scene.kind == "plate":
        return np.full(rx.shape, h), reflect
    if scene.kind == "incline":
        # h - t = a (x_c + t r_x)
        return (h - scene.slope * camera_x_m) / (1 + scene.slope * rx), reflect
    x_at = lambda t: camera_x_m + t * rx  # noqa: E731
    if scene.kind == "step":
        s = scene.step_up_m
        t_high = h - s
        depth = np.where(x_at(t_high) >= scene.step_x_m, t_high, h)
        crosses = (x_at(t_high) < scene.step_x_m) & (x_at(h) >= scene.step_x_m)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_wall = (scene.step_x_m - camera_x_m) / rx
        return np.where(crosses, t_wall, depth), reflect
    if scene.kind == "slot":
        half = scene.slot_width_m / 2
        c = scene.step_x_m
        inside = np.abs(x_at(h) - c) < half
        t_floor = h + scene.slot_depth_m
        on_floor = inside & (np.abs(x_at(t_floor) - c) < half)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_right = (c + half - camera_x_m) / rx
            t_left = (c - half - camera_x_m) / rx
        wall = np.where(x_at(t_floor) - c >= half, t_right, t_left)
        depth = np.where(inside, np.where(on_floor, t_floor, wall), h)
        return depth, np.where(inside, GAP_REFLECTANCE, reflect)
    raise ValueError(scene.kind)


def capture(scene: Scene, st: Stereo, seed: int = 0):
    """(stereo depth in the left imager's frame, true depth there, left IR, right IR)."""
    from drake_crack.station.stereo_depth import dot_pattern

    pattern = dot_pattern(st)
    rng = np.random.default_rng(seed)
    depth_l, reflect_l = cast(scene, 0.0, st)
    depth_r, reflect_r = cast(scene, st.baseline_m, st)
    half = st.baseline_m / 2
    left = ir_image(reflect_l, depth_l, -half, st, pattern, rng)
    right = ir_image(reflect_r, depth_r, half, st, pattern, rng)
    return stereo_depth(left, right, st), depth_l, left, right


def world_x(depth_m: np.ndarray, st: Stereo) -> np.ndarray:
    rx, _ = rays(st)
    return rx * depth_m
