"""The vision baselines of the paper's Table III, from one RGB-D capture and its crack mask.

``vision``: the visual mask lifted by the depth image — each pixel at its own measured depth (the
camera sees into the gap, and its depth is noisy), through the believed camera pose.
``aligned_vision``: the mask projected onto the structure's surface — each pixel's ray cut with
the plane fitted to the surrounding non-crack depth (``planning.lifting``), which removes the
depth error along the ray but not the mask's or the calibration's. Each is scored like the
tactile methods, on its region's outline and centreline (``drake_crack.regions``); every mask
pixel is kept too, for the all-pixel reading of "point cloud".

The passive tactile baseline knows the part's footprint (its raster is planned from it), and a
yawed view's corners hang over the part's edge, where the tactile network can take the edge for a
crack: ``on_part`` keeps the points on the top face at least ``edge_margin_m`` inside its edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from drake_crack.planning.lifting import lift_pixels
from drake_crack.planning.part_outline import lift_to_world
from drake_crack.regions import region_pixels


@dataclass(frozen=True)
class VisionReconstruction:
    """A vision baseline's reconstruction of its mask (world, metres): the outline and the
    centreline of the detected region (``drake_crack.regions``, the rule the tactile methods'
    reconstructions follow) and every mask pixel (what "point cloud" may also mean)."""

    outline_W: np.ndarray          # (N, 3)
    centreline_W: np.ndarray       # (M, 3)
    all_pixels_W: np.ndarray       # (K, 3)


def _reconstruction(mask: np.ndarray, lifted_W: np.ndarray) -> VisionReconstruction:
    """``lifted_W`` (H, W, 3): each mask pixel's world point, NaN where the method has none."""
    pixels = region_pixels(mask)

    def kept(points_W: np.ndarray) -> np.ndarray:
        return points_W[np.isfinite(points_W).all(axis=1)].reshape(-1, 3)

    return VisionReconstruction(
        outline_W=kept(lifted_W[tuple(pixels.outline_rc.T)]),
        centreline_W=kept(lifted_W[tuple(pixels.centreline_rc.T)]),
        all_pixels_W=kept(lifted_W[np.asarray(mask, bool)]))


def vision_reconstruction(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                          X_WC: RigidTransform) -> VisionReconstruction:
    """``vision``: each pixel at its own measured depth (pixels without depth are dropped)."""
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth_m) & (depth_m > 0)
    lifted_W = np.where(valid[..., None], lift_to_world(depth_m, K, X_WC), np.nan)
    return _reconstruction(mask, lifted_W)


def aligned_vision_reconstruction(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                                  X_WC: RigidTransform) -> VisionReconstruction:
    """``aligned_vision``: each pixel's ray cut with the surface plane around it."""
    mask = np.asarray(mask, bool)
    lifted_W = np.full(mask.shape + (3,), np.nan)
    pixels = np.argwhere(mask)
    if len(pixels):
        lifted_W[mask] = lift_pixels(pixels, depth_m, K, X_WC, exclude=mask).p_W
    return _reconstruction(mask, lifted_W)


def on_part(points_W: np.ndarray, X_WS: RigidTransform, size_xy_m, edge_margin_m: float
            ) -> np.ndarray:
    """The rows of ``points_W`` (N, 3) over the part's top face (structure frame S centred on
    it, ``size_xy_m`` its sides), at least ``edge_margin_m`` inside the edge."""
    if len(points_W) == 0:
        return np.asarray(points_W).reshape(0, 3)
    p_S = X_WS.inverse().multiply(np.asarray(points_W, float).T).T
    half = np.asarray(size_xy_m[:2], float) / 2 - edge_margin_m
    return np.asarray(points_W)[np.all(np.abs(p_S[:, :2]) <= half, axis=1)]
