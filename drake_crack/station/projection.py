"""Pinhole projection of structure-frame geometry into camera images (RealSense and webcam)."""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.math import RigidTransform


def project_points(p_CP: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pinhole projection of points (N, 3) in a camera frame to continuous pixel (u, v), (N, 2)."""
    p = np.asarray(p_CP, float)
    uvw = p @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def polygon_mask(polygons_S: list[dict], X_CS: RigidTransform, K: np.ndarray,
                 shape: tuple[int, int], plane_depth_m: float | None = None) -> np.ndarray:
    """Boolean mask of where polygons on the structure's top face (z_S = 0; ground-truth format:
    ``{"exterior": [[x, y], ...], "interiors": [...]}``) appear in a pinhole image.

    With ``plane_depth_m`` the points are first moved along the optical axis onto the plane
    z_C = plane_depth_m (an orthographic projection onto it): the GelSight height map's pixel
    grid, which is indexed by gel-plane point at Z_c."""
    shift = 4
    canvas = np.zeros(shape, np.uint8)
    for polygon in polygons_S:
        rings = [polygon["exterior"], *polygon["interiors"]]
        pixels = []
        for ring in rings:
            ring = np.asarray(ring, float)
            p_C = X_CS.multiply(np.column_stack([ring, np.zeros(len(ring))]).T).T
            if plane_depth_m is not None:
                p_C[:, 2] = plane_depth_m
            pixels.append(np.round(project_points(p_C, K) * (1 << shift)).astype(np.int32))
        cv2.fillPoly(canvas, [pixels[0]], 1, shift=shift)
        if len(pixels) > 1:
            cv2.fillPoly(canvas, pixels[1:], 0, shift=shift)
    return canvas.astype(bool)
