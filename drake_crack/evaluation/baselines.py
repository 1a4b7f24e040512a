"""The vision baselines of the paper's Table III, from one RGB-D capture and its crack mask.

``vision``: the point cloud of the visual mask from the depth image — each crack pixel at its own
measured depth (the camera sees into the gap, and its depth is noisy), through the believed camera
pose. ``aligned_vision``: that point cloud projected onto the structure's surface — each pixel's
ray cut with the plane fitted to the surrounding non-crack depth (``planning.lifting``), which
removes the depth error along the ray but not the mask's or the calibration's.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from drake_crack.planning.lifting import lift_pixels


def vision_points(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                  X_WC: RigidTransform) -> np.ndarray:
    rows, cols = np.nonzero(np.asarray(mask, bool))
    z = depth_m[rows, cols].astype(float)
    ok = np.isfinite(z) & (z > 0)
    rows, cols, z = rows[ok], cols[ok], z[ok]
    p_C = np.column_stack([(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z, z])
    return X_WC.multiply(p_C.T).T if len(p_C) else np.zeros((0, 3))


def aligned_vision_points(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                          X_WC: RigidTransform) -> np.ndarray:
    pixels = np.argwhere(np.asarray(mask, bool))
    if len(pixels) == 0:
        return np.zeros((0, 3))
    return lift_pixels(pixels, depth_m, K, X_WC, exclude=mask).p_W
