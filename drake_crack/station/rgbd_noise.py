"""Noise on rendered RGB-D images: Gaussian colour noise, and the ``!Gaussian`` depth model.

The renderer gives perfect images; a real D435i does not. Colour: Gaussian noise of
``camera.color_sigma`` levels. ``!Gaussian`` depth (``scenario.Gaussian``): the rendered depth plus
noise σ(z) = c·z², spatially correlated like stereo matching noise, quantised to the depth unit;
holes next to depth edges and a few random ones. It sees the floor of every gap, which a stereo
camera does not (``stereo_depth`` is the default model). Missing depth is NaN (a real D435i reports
0; the hardware port converts).

Noise is a pure function of (seed, capture time), so evaluating an output twice at the same time
gives the same image.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from drake_crack.scenario import Gaussian


def noisy_depth(depth_m: np.ndarray, config: Gaussian,
                rng: np.random.Generator) -> np.ndarray:
    """Applies the depth noise model to a true z-depth image (metres, 0 or inf = no return)."""
    depth = np.asarray(depth_m, np.float32).copy()
    valid = np.isfinite(depth) & (depth > 0)
    white = rng.standard_normal(depth.shape).astype(np.float32)
    if config.depth_noise_correlation_px > 0:
        white = cv2.GaussianBlur(white, (0, 0), config.depth_noise_correlation_px)
        white /= white.std() + 1e-12
    depth = depth + white * config.depth_sigma_per_m2 * np.where(valid, depth, 0.0) ** 2
    if config.depth_unit_m > 0:
        depth = np.round(depth / config.depth_unit_m) * config.depth_unit_m
    filled = np.where(valid, depth_m, 0.0).astype(np.float32)
    kernel = np.ones((3, 3), np.uint8)
    local_max = cv2.dilate(filled, kernel)
    local_min = cv2.erode(np.where(valid, filled, np.inf).astype(np.float32), kernel)
    edge = (local_max - local_min) > config.edge_jump_m
    lost = (edge & (rng.random(depth.shape) < config.edge_dropout)) | (
        rng.random(depth.shape) < config.random_dropout)
    depth[~valid | lost] = np.nan
    return depth


def noisy_color(rgba: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Adds Gaussian noise of ``sigma`` 8-bit levels to an RGBA image's colour channels."""
    out = np.asarray(rgba).copy()
    noise = rng.normal(0.0, sigma, out[..., :3].shape)
    out[..., :3] = np.clip(out[..., :3].astype(np.float32) + noise, 0, 255).astype(np.uint8)
    return out


def capture_rng(seed: int, stream: int, time_s: float) -> np.random.Generator:
    """The noise generator of one image stream at one capture time: evaluating an output twice
    at the same time gives the same image."""
    return np.random.default_rng([seed, stream, int(round(time_s * 1e6))])


# The noise streams of the camera's images, so each model draws its own.
COLOR_STREAM, DEPTH_STREAM = 1, 2


class ColorNoise(LeafSystem):
    """Adds sensor noise to an RgbdSensor's colour image.

    Input ``color_image_true`` (ImageRgba8U); output ``rgb_image`` (ImageRgba8U)."""

    def __init__(self, width: int, height: int, sigma: float, seed: int):
        super().__init__()
        self._sigma = sigma
        self._seed = seed
        self._color = self.DeclareAbstractInputPort(
            "color_image_true", AbstractValue.Make(ImageRgba8U(width, height)))
        self.DeclareAbstractOutputPort(
            "rgb_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)), self._calc)

    def _calc(self, context, output) -> None:
        image = output.get_mutable_value()
        image.mutable_data[:] = noisy_color(
            self._color.Eval(context).data, self._sigma,
            capture_rng(self._seed, COLOR_STREAM, context.get_time()))


class GaussianDepth(LeafSystem):
    """The ``!Gaussian`` depth model on an RgbdSensor's depth image.

    Input ``depth_image_true`` (ImageDepth32F, metres); output ``depth_image`` (ImageDepth32F,
    metres, NaN = missing)."""

    def __init__(self, width: int, height: int, config: Gaussian, seed: int):
        super().__init__()
        self._config = config
        self._seed = seed
        self._depth = self.DeclareAbstractInputPort(
            "depth_image_true", AbstractValue.Make(ImageDepth32F(width, height)))
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F(width, height)), self._calc)

    def _calc(self, context, output) -> None:
        image = output.get_mutable_value()
        image.mutable_data[:, :, 0] = noisy_depth(
            self._depth.Eval(context).data[:, :, 0], self._config,
            capture_rng(self._seed, DEPTH_STREAM, context.get_time()))
