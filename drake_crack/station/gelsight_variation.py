"""What differs between real GelSight sensors, and over one sensor's life, applied to our
synthesised frames (``gelsight_image.TactileRenderer``): for training data that looks like more
than one sensor.

A *unit* (``draw_unit``: one sensor as built) has its own LED colours, intensities and placement,
background shading, optionally printed marker dots (black dots on a grid, as on GelSight pads
made for shear sensing), and wear (scratches, dust, a permanent dent in the gel). A *frame*
(``draw_frame``) adds what changes from one capture to the next: the gel's shear (the markers move
with it), exposure and white balance, JPEG compression. Each is drawn from a seeded generator and
each is switched off by its setting in ``SensorVariationConfig`` (a share or an amplitude of 0),
so a data set can be rebuilt exactly and any variation left out.

Simplified: the marker dots are drawn over the shaded image (a real pad's dots are printed on
the gel and shaded with it); shear is one translation and rotation of the whole pad (a real gel
shears more under the contact than at its rim); the dent is a Gaussian dimple in the gel's
surface, so it shows only where the gel touches.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from drake_crack.station.gelsight import GELSIGHT, GelSightGeometry
from drake_crack.station.gelsight_image import TactileRenderParams, TactileRenderer


@dataclass(frozen=True)
class SensorVariationConfig:
    """Ranges (uniform unless said) of the variations; a share or amplitude of 0 switches one
    off. Lengths in mm on the gel, angles in degrees."""

    led_color_jitter: float = 0.15            # each LED's RGB, relative, ± this
    led_intensity: tuple[float, float] = (0.75, 1.25)
    led_azimuth_deg: float = 12.0             # each LED's placement, ± this
    led_falloff: tuple[float, float] = (0.2, 0.5)
    background_gain: float = 0.12             # low-frequency shading across the pad, ± this
    marker_share: float = 0.5                 # of units, those with printed markers
    marker_spacing_mm: tuple[float, float] = (0.6, 1.2)
    marker_radius_mm: tuple[float, float] = (0.06, 0.12)
    shear_mm: float = 0.15                    # the gel's shear at a capture, ± this each way
    shear_rotation_deg: float = 1.5
    wear_share: float = 0.5                   # of units, those worn
    scratches: tuple[int, int] = (1, 6)
    dust: tuple[int, int] = (5, 40)
    dent_share: float = 0.3                   # of worn units, those with a dent
    dent_depth_mm: tuple[float, float] = (0.01, 0.04)
    dent_radius_mm: tuple[float, float] = (0.3, 1.0)
    exposure: tuple[float, float] = (0.8, 1.2)
    white_balance: float = 0.08               # each channel's gain, ± this
    jpeg_share: float = 0.5                   # of frames, those JPEG-compressed
    jpeg_quality: tuple[int, int] = (60, 95)


NO_VARIATION = SensorVariationConfig(
    led_color_jitter=0.0, led_intensity=(1.0, 1.0), led_azimuth_deg=0.0, led_falloff=(0.35, 0.35),
    background_gain=0.0, marker_share=0.0, shear_mm=0.0, shear_rotation_deg=0.0, wear_share=0.0,
    exposure=(1.0, 1.0), white_balance=0.0, jpeg_share=0.0)


@dataclass(frozen=True)
class SensorUnit:
    """One sensor as built (``draw_unit``)."""

    render: TactileRenderParams
    background: np.ndarray                 # (H, W) gain, 1 = none
    markers_px: np.ndarray                 # (n, 2) dot centres (u, v) at rest; empty: none
    marker_radius_px: float
    wear: np.ndarray                       # (H, W) additive grey levels of scratches and dust
    dent: tuple[float, float, float, float] | None   # (u, v, radius px, depth m)


@dataclass(frozen=True)
class FrameVariation:
    """One capture's variations (``draw_frame``)."""

    shear_px: tuple[float, float]
    rotation_rad: float
    exposure: float
    white_balance: tuple[float, float, float]
    jpeg_quality: int | None


def _uniform(rng: np.random.Generator, span) -> float:
    return float(rng.uniform(span[0], span[1])) if span[1] > span[0] else float(span[0])


def draw_unit(config: SensorVariationConfig, rng: np.random.Generator,
              geometry: GelSightGeometry = GELSIGHT,
              base: TactileRenderParams = TactileRenderParams()) -> SensorUnit:
    h, w = geometry.image_height_px, geometry.image_width_px
    px_per_mm = 1e-3 / geometry.pixel_m
    colors = np.asarray(base.light_colors) * (
        1.0 + rng.uniform(-1, 1, (3, 3)) * config.led_color_jitter)
    colors *= np.array([_uniform(rng, config.led_intensity) for _ in range(3)])[:, None]
    azimuths = np.asarray(base.light_azimuths_deg) + rng.uniform(-1, 1, 3) * config.led_azimuth_deg
    render = replace(base, light_colors=tuple(map(tuple, np.clip(colors, 0.0, 2.0))),
                     light_azimuths_deg=tuple(azimuths), falloff=_uniform(rng, config.led_falloff))
    background = np.ones((h, w), np.float32)
    if config.background_gain > 0:
        coarse = rng.uniform(-1, 1, (4, 5)).astype(np.float32)
        background += config.background_gain * cv2.resize(coarse, (w, h),
                                                          interpolation=cv2.INTER_CUBIC)
    markers, radius = np.zeros((0, 2)), 0.0
    if rng.random() < config.marker_share:
        spacing = _uniform(rng, config.marker_spacing_mm) * px_per_mm
        radius = _uniform(rng, config.marker_radius_mm) * px_per_mm
        u, v = np.meshgrid(np.arange(spacing / 2, w, spacing), np.arange(spacing / 2, h, spacing))
        markers = np.column_stack([u.ravel(), v.ravel()]) + rng.uniform(0, spacing, 2)
    wear = np.zeros((h, w), np.float32)
    dent = None
    if rng.random() < config.wear_share:
        for _ in range(int(rng.integers(config.scratches[0], config.scratches[1] + 1))):
            p0 = rng.uniform([0, 0], [w, h])
            p1 = p0 + rng.uniform(-1, 1, 2) * rng.uniform(40, 300)
            cv2.line(wear, tuple(map(int, p0)), tuple(map(int, p1)),
                     float(rng.choice([-1, 1]) * rng.uniform(10, 30)), int(rng.integers(1, 3)),
                     cv2.LINE_AA)
        for _ in range(int(rng.integers(config.dust[0], config.dust[1] + 1))):
            cv2.circle(wear, tuple(map(int, rng.uniform([0, 0], [w, h]))),
                       int(rng.integers(1, 4)), float(-rng.uniform(20, 60)), -1, cv2.LINE_AA)
        wear = cv2.GaussianBlur(wear, (0, 0), 0.8)
        if rng.random() < config.dent_share:
            dent = (float(rng.uniform(0, w)), float(rng.uniform(0, h)),
                    _uniform(rng, config.dent_radius_mm) * px_per_mm,
                    _uniform(rng, config.dent_depth_mm) * 1e-3)
    return SensorUnit(render, background, markers, radius, wear, dent)


def draw_frame(config: SensorVariationConfig, rng: np.random.Generator,
               geometry: GelSightGeometry = GELSIGHT) -> FrameVariation:
    shear = rng.uniform(-1, 1, 2) * config.shear_mm * 1e-3 / geometry.pixel_m
    wb = 1.0 + rng.uniform(-1, 1, 3) * config.white_balance
    return FrameVariation((float(shear[0]), float(shear[1])),
                          float(np.deg2rad(rng.uniform(-1, 1) * config.shear_rotation_deg)),
                          _uniform(rng, config.exposure), tuple(map(float, wb)),
                          int(rng.integers(config.jpeg_quality[0], config.jpeg_quality[1] + 1))
                          if rng.random() < config.jpeg_share else None)


def dented(height_map_m: np.ndarray, unit: SensorUnit) -> np.ndarray:
    """The height map of a gel with the unit's dent: a dimple the surface does not press into
    (the gel is indented less there), only where it touches."""
    if unit.dent is None:
        return height_map_m
    u0, v0, radius, depth = unit.dent
    v, u = np.mgrid[0:height_map_m.shape[0], 0:height_map_m.shape[1]]
    dimple = depth * np.exp(-((u - u0) ** 2 + (v - v0) ** 2) / (2 * radius ** 2))
    h = np.asarray(height_map_m, np.float32)
    return np.where(h > 0, np.maximum(h - dimple.astype(np.float32), 1e-7), 0).astype(np.float32)


def marker_centres_px(unit: SensorUnit, frame: FrameVariation, geometry: GelSightGeometry = GELSIGHT
                      ) -> np.ndarray:
    """Where the unit's dots are in this frame: moved with the gel's shear (a rotation about the
    image centre and a translation)."""
    if not len(unit.markers_px):
        return unit.markers_px
    centre = np.array([geometry.image_width_px / 2, geometry.image_height_px / 2])
    c, s = np.cos(frame.rotation_rad), np.sin(frame.rotation_rad)
    return (unit.markers_px - centre) @ np.array([[c, s], [-s, c]]) + centre + frame.shear_px


def finish(image: np.ndarray, unit: SensorUnit, frame: FrameVariation,
           geometry: GelSightGeometry = GELSIGHT) -> np.ndarray:
    """The unit's background, markers and wear and the frame's exposure, white balance and JPEG
    over a rendered uint8 RGB frame."""
    out = image.astype(np.float32) * unit.background[..., None] + unit.wear[..., None]
    if len(unit.markers_px):
        dots = np.zeros(image.shape[:2], np.uint8)
        for u, v in marker_centres_px(unit, frame, geometry):
            cv2.circle(dots, (int(round(u * 4)), int(round(v * 4))),
                       int(round(unit.marker_radius_px * 4)), 255, -1, cv2.LINE_AA, shift=2)
        darkness = cv2.GaussianBlur(dots, (0, 0), 0.7).astype(np.float32)[..., None] / 255.0
        out = out * (1.0 - 0.85 * darkness)
    out = out * frame.exposure * np.asarray(frame.white_balance, np.float32)
    out = np.clip(out, 0, 255).astype(np.uint8)
    if frame.jpeg_quality is not None:
        ok, data = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY,
                                                        frame.jpeg_quality])
        out = np.ascontiguousarray(cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1])
    return out


def render_varied(renderer: TactileRenderer, unit: SensorUnit, frame: FrameVariation,
                  height_map_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One frame of ``unit`` (``renderer`` built with ``unit.render``) pressed as
    ``height_map_m``."""
    return finish(renderer.render(dented(height_map_m, unit), rng), unit, frame,
                  renderer.geometry)


def reference_frame(renderer: TactileRenderer, unit: SensorUnit, frame: FrameVariation,
                    rng: np.random.Generator) -> np.ndarray:
    """The unit's no-contact frame (the pad in the air; markers at rest) under ``frame``'s
    exposure and white balance: what a real sensor's reference capture shows."""
    g = renderer.geometry
    at_rest = replace(frame, shear_px=(0.0, 0.0), rotation_rad=0.0)
    return finish(renderer.render_untouched(rng), unit, at_rest, g)


def difference_image(image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """A frame against its no-contact reference, offset to mid-grey (uint8 RGB): what the
    segmenter reads when its card says ``input: difference``."""
    if image.shape != reference.shape:
        raise ValueError(f"reference frame is {reference.shape}, the frame {image.shape}")
    return np.clip(image.astype(np.int16) - reference.astype(np.int16) + 128, 0,
                   255).astype(np.uint8)
