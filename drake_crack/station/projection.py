"""Pinhole projection of structure-frame geometry into camera images (RealSense and webcam)."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from skimage.draw import polygon as draw_polygon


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
    grid, which is indexed by gel-plane point at Z_c.

    A pixel is in the mask when its centre (u = column, v = row: OpenCV's convention) lies inside
    a polygon. ``cv2.fillPoly`` is not that: it rounds vertices to whole pixels and fills every
    pixel the outline passes through, which grows a polygon by about half a pixel all round (a
    2-pixel crack drawn 3 wide)."""
    canvas = np.zeros(shape, bool)
    for polygon in polygons_S:
        for k, ring in enumerate([polygon["exterior"], *polygon["interiors"]]):
            ring = np.asarray(ring, float)
            p_C = X_CS.multiply(np.column_stack([ring, np.zeros(len(ring))]).T).T
            if plane_depth_m is not None:
                p_C[:, 2] = plane_depth_m
            uv = project_points(p_C, K)
            rows, cols = draw_polygon(uv[:, 1], uv[:, 0], shape)
            canvas[rows, cols] = k == 0
    return canvas
