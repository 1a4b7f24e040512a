"""The vision baselines of the paper's Table III, from one RGB-D capture and its crack mask.

``vision``: the point cloud of the visual mask from the depth image — each crack pixel at its own
measured depth (the camera sees into the gap, and its depth is noisy), through the believed camera
pose. ``aligned_vision``: that point cloud projected onto the structure's surface — each pixel's
ray cut with the plane fitted to the surrounding non-crack depth (``planning.lifting``), which
removes the depth error along the ray but not the mask's or the calibration's.

The passive tactile baseline knows the part's footprint (its raster is planned from it), and a
yawed view's corners hang over the part's edge, where the tactile network can take the edge for a
crack: ``on_part`` keeps the points on the top face at least ``edge_margin_m`` inside its edge.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from drake_crack.planning.lifting import lift_pixels
from drake_crack.planning.part_outline import lift_to_world


def vision_points(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                  X_WC: RigidTransform) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        keep = np.asarray(mask, bool) & np.isfinite(depth_m) & (depth_m > 0)
    return lift_to_world(depth_m, K, X_WC)[keep].reshape(-1, 3)


def aligned_vision_points(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                          X_WC: RigidTransform) -> np.ndarray:
    pixels = np.argwhere(np.asarray(mask, bool))
    if len(pixels) == 0:
        return np.zeros((0, 3))
    return lift_pixels(pixels, depth_m, K, X_WC, exclude=mask).p_W


def on_part(points_W: np.ndarray, X_WS: RigidTransform, size_xy_m, edge_margin_m: float
            ) -> np.ndarray:
    """The rows of ``points_W`` (N, 3) over the part's top face (structure frame S centred on
    it, ``size_xy_m`` its sides), at least ``edge_margin_m`` inside the edge."""
    if len(points_W) == 0:
        return np.asarray(points_W).reshape(0, 3)
    p_S = X_WS.inverse().multiply(np.asarray(points_W, float).T).T
    half = np.asarray(size_xy_m[:2], float) / 2 - edge_margin_m
    return np.asarray(points_W)[np.all(np.abs(p_S[:, :2]) <= half, axis=1)]
