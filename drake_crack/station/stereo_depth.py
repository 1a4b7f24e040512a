"""Depth by active IR stereo, as a RealSense D435 computes it (``camera.depth_model: !Stereo``).

A D435 does not measure depth per pixel: it matches two IR images of a projected dot pattern over
a window and triangulates. So it cannot see down a gap narrower than its window, it smears depth
edges over about the window, and it leaves no depth where one imager sees what the other does
not. This module produces that from rendered images (settings: ``scenario.Stereo``).

Modelled:
- two IR imagers ``baseline_m`` apart with the D435's depth field of view, rendered from the
  scene (their own RgbdSensors); the left imager is the depth frame;
- a fixed, seeded pattern of Gaussian dots thrown by a projector midway between them, landing on
  the surface each imager sees (from its rendered depth), over ambient IR; the surface's IR
  reflectance is the grey level of the rendered colour image there;
- optics blur and per-pixel sensor noise (a fresh draw per capture);
- OpenCV's semi-global block matching (``cv2.StereoSGBM``) with the window, penalties,
  uniqueness ratio, left–right check and speckle filter as settings; its disparity refined to
  subpixel by gradient matching over the same window (the D435's own subpixel step is not
  published; Intel quotes about 0.08 px RMS on good texture, against which the fidelity tests
  check the depth noise); depth = f·B / disparity, quantised to the depth unit;
- the invalid regions that follow from matching: the left band the right imager does not see,
  the shadow to the left of every occluding edge, and pixels the matcher rejects — all NaN;
- alignment to the colour image: each colour pixel takes the depth of the IR pixel on its ray.

Not modelled (simplifications): the colour camera sits at the left imager's centre (the D435i's is
beside it, so its alignment also reprojects and leaves a thin shadow of its own); the projector
casts no shadows of its own and its brightness does not fall with distance over the few
centimetres of depth an inspection spans; the IR reflectance is the visible one; no rolling
exposure, lens distortion, temperature drift or the ASIC's own post-filters.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from drake_crack.scenario import Stereo
from drake_crack.station.rgbd_noise import DEPTH_STREAM, capture_rng

# The pattern is sampled twice as finely as the IR pixels so a dot lands between pixels smoothly.
PATTERN_OVERSAMPLE = 2
# Room around the IR field of view in the pattern (the projector sits half a baseline aside).
PATTERN_MARGIN_PX = 64
# A subpixel step that moves the match by more than this is a failed refinement, not a match.
MAX_REFINE_SHIFT_PX = 1.0


def dot_pattern(st: Stereo) -> tuple[np.ndarray, float]:
    """The projector's pattern: an image over the projector's tangent plane (x/z, y/z) with its
    centre at the image centre, and its scale (pattern pixels per tangent unit). Brightness 1 at
    a dot's centre. The same for every capture and seed (it is the hardware's)."""
    scale = st.ir_focal_px * PATTERN_OVERSAMPLE
    width = (st.ir_width + 2 * PATTERN_MARGIN_PX) * PATTERN_OVERSAMPLE
    height = (st.ir_height + 2 * PATTERN_MARGIN_PX) * PATTERN_OVERSAMPLE
    rng = np.random.default_rng(st.pattern_seed)
    count = int(round(st.dot_density * width * height / PATTERN_OVERSAMPLE ** 2))
    pattern = np.zeros((height, width), np.float32)
    rows = rng.integers(0, height, count)
    cols = rng.integers(0, width, count)
    np.add.at(pattern, (rows, cols), 1.0)
    sigma = st.dot_sigma_px * PATTERN_OVERSAMPLE
    pattern = cv2.GaussianBlur(pattern, (0, 0), sigma) * np.float32(2 * np.pi * sigma ** 2)
    return np.minimum(pattern, 1.0), scale


def points_from_depth(depth_m: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each pixel's point (x, y, z) in its camera's frame, metres; z = 0 where depth is missing."""
    h, w = depth_m.shape
    z = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0).astype(np.float32)
    u = np.arange(w, dtype=np.float32)[None, :]
    v = np.arange(h, dtype=np.float32)[:, None]
    return (u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z


def ir_image(reflectance: np.ndarray, depth_m: np.ndarray, offset_x_m: float, st: Stereo,
             pattern: tuple[np.ndarray, float], rng: np.random.Generator) -> np.ndarray:
    """One IR imager's 8-bit image. ``reflectance`` (0–1) and ``depth_m`` are the imager's own
    renders; ``offset_x_m`` is the imager's position along the baseline from the projector
    (−B/2 left, +B/2 right)."""
    x, y, z = points_from_depth(depth_m, st.ir_K())
    image, scale = pattern
    seen = z > 0
    safe_z = np.where(seen, z, 1.0)
    map_x = ((x + offset_x_m) / safe_z * scale + image.shape[1] / 2).astype(np.float32)
    map_y = (y / safe_z * scale + image.shape[0] / 2).astype(np.float32)
    dots = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderValue=0.0)
    level = np.where(seen, reflectance * (st.ambient_level + st.projector_level * dots), 0.0)
    if st.optics_blur_px > 0:
        level = cv2.GaussianBlur(level.astype(np.float32), (0, 0), st.optics_blur_px)
    level = level + rng.normal(0.0, st.ir_noise_sigma, level.shape)
    return np.clip(np.round(level), 0, 255).astype(np.uint8)


def matcher(st: Stereo) -> cv2.StereoSGBM:
    area = st.block_size ** 2
    return cv2.StereoSGBM_create(
        minDisparity=st.min_disparity, numDisparities=st.num_disparities,
        blockSize=st.block_size, P1=int(round(st.p1_per_px * area)),
        P2=int(round(st.p2_per_px * area)), disp12MaxDiff=st.disp12_max_diff,
        uniquenessRatio=st.uniqueness_ratio, speckleWindowSize=st.speckle_window_px,
        speckleRange=st.speckle_range, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def refine_disparity(disparity_px: np.ndarray, left: np.ndarray, right: np.ndarray,
                     st: Stereo) -> np.ndarray:
    """Subpixel refinement: rounds of gradient (Lucas–Kanade) matching of each pixel's window of
    the left image against the right image shifted by its disparity. NaN stays NaN; a pixel
    whose refinement runs away from the matcher's disparity becomes NaN."""
    left = left.astype(np.float32)
    right = right.astype(np.float32)
    gradient = cv2.Sobel(right, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    h, w = left.shape
    cols = np.broadcast_to(np.arange(w, dtype=np.float32)[None, :], (h, w))
    rows = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    valid = np.isfinite(disparity_px)
    start = np.where(valid, disparity_px, 0.0).astype(np.float32)
    d = start.copy()
    window = (st.block_size, st.block_size)
    for _ in range(st.refine_iterations):
        map_x = cols - d
        warped = cv2.remap(right, map_x, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        g = cv2.remap(gradient, map_x, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        residual = warped - left
        num = cv2.boxFilter(g * residual, -1, window, normalize=False)
        den = cv2.boxFilter(g * g, -1, window, normalize=False)
        step = np.where(den > 0, num / np.maximum(den, 1e-6), 0.0)
        d = d + np.clip(step, -0.5, 0.5).astype(np.float32)
    ok = valid & (np.abs(d - start) <= MAX_REFINE_SHIFT_PX)
    return np.where(ok, d, np.nan).astype(np.float32)


def stereo_depth(left_ir: np.ndarray, right_ir: np.ndarray, st: Stereo) -> np.ndarray:
    """Depth (metres, NaN = none) in the left imager's frame from its IR pair."""
    raw = matcher(st).compute(left_ir, right_ir).astype(np.float32) / 16.0
    disparity = np.where(raw >= max(st.min_disparity, 1), raw, np.nan)
    disparity = refine_disparity(disparity, left_ir, right_ir, st)
    with np.errstate(invalid="ignore", divide="ignore"):
        depth = st.ir_focal_px * st.baseline_m / disparity
    depth[~(disparity > 0)] = np.nan
    return (np.round(depth / st.depth_unit_m) * st.depth_unit_m).astype(np.float32)


def align_to_color(depth_ir_m: np.ndarray, K_ir: np.ndarray, K_color: np.ndarray,
                   color_size: tuple[int, int]) -> np.ndarray:
    """The depth image in the colour camera's pixels (width, height), the two cameras sharing
    their centre and axes: each colour pixel takes the depth of the nearest IR pixel on its ray,
    without mixing depths across an edge."""
    w, h = color_size
    u = np.arange(w, dtype=np.float32)[None, :]
    v = np.arange(h, dtype=np.float32)[:, None]
    map_x = (u - K_color[0, 2]) * (K_ir[0, 0] / K_color[0, 0]) + K_ir[0, 2]
    map_y = (v - K_color[1, 2]) * (K_ir[1, 1] / K_color[1, 1]) + K_ir[1, 2]
    map_x = np.broadcast_to(map_x, (h, w)).astype(np.float32)
    map_y = np.broadcast_to(map_y, (h, w)).astype(np.float32)
    return cv2.remap(depth_ir_m.astype(np.float32), map_x, map_y, cv2.INTER_NEAREST,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)


def reflectance_of(rgba: np.ndarray) -> np.ndarray:
    """The surface's IR reflectance (0–1), taken as the grey level of its rendered colour."""
    grey = cv2.cvtColor(np.ascontiguousarray(rgba[..., :3]), cv2.COLOR_RGB2GRAY)
    return grey.astype(np.float32) / 255.0


class StereoDepth(LeafSystem):
    """The ``!Stereo`` depth model: the two IR imagers' renders in, the colour-aligned depth out.

    Inputs ``left_color_image``, ``right_color_image`` (ImageRgba8U) and ``left_depth_image``,
    ``right_depth_image`` (ImageDepth32F, metres), each the IR imager's own render (``ir_width`` ×
    ``ir_height``, ``Stereo.ir_K``). Output ``depth_image`` (ImageDepth32F, metres, NaN = no
    depth) in the colour camera's pixels (intrinsics ``K_color``). The sensor noise is a pure
    function of (seed, capture time)."""

    def __init__(self, st: Stereo, K_color: np.ndarray, color_size: tuple[int, int], seed: int):
        super().__init__()
        self._st = st
        self._K_color = np.asarray(K_color, float)
        self._color_size = color_size
        self._seed = seed
        self._pattern = dot_pattern(st)
        ir = (st.ir_width, st.ir_height)
        self._inputs = {
            name: self.DeclareAbstractInputPort(name, AbstractValue.Make(kind(*ir)))
            for name, kind in (("left_color_image", ImageRgba8U),
                               ("left_depth_image", ImageDepth32F),
                               ("right_color_image", ImageRgba8U),
                               ("right_depth_image", ImageDepth32F))}
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F(*color_size)), self._calc)

    def ir_pair(self, context) -> tuple[np.ndarray, np.ndarray]:
        """The left and right IR images of this capture (8-bit)."""
        rng = capture_rng(self._seed, DEPTH_STREAM, context.get_time())
        half = self._st.baseline_m / 2
        images = []
        for side, offset in (("left", -half), ("right", half)):
            rgba = self._inputs[f"{side}_color_image"].Eval(context).data
            depth = self._inputs[f"{side}_depth_image"].Eval(context).data[:, :, 0]
            images.append(ir_image(reflectance_of(rgba), depth, offset, self._st, self._pattern,
                                   rng))
        return images[0], images[1]

    def _calc(self, context, output) -> None:
        left, right = self.ir_pair(context)
        depth = stereo_depth(left, right, self._st)
        output.get_mutable_value().mutable_data[:, :, 0] = align_to_color(
            depth, self._st.ir_K(), self._K_color, self._color_size)
