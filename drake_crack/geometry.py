"""Geometry shared by the camera, the GelSight and the planner: pinhole projection of points and
structure-frame polygons into an image (the RealSense and the GelSight webcam), and the seeded
calibration error between a pose the pipeline believes (camera hand-eye, GelSight mount) and the
true one the simulation uses; and the disc of pixels the image morphology of each uses."""

from __future__ import annotations

import cv2
import numpy as np
import shapely
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform
from skimage.draw import line as draw_line
from skimage.draw import polygon as draw_polygon

from drake_crack.scenario import PoseErrorConfig

def disc(radius_px: int) -> np.ndarray:
    """A disc-shaped structuring element of ``radius_px`` (at least one pixel across)."""
    radius_px = max(int(radius_px), 0)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))


# Streams of the scenario's random seed, one per calibrated pose.
CAMERA_STREAM = 0xCA11B
GELSIGHT_MOUNT_STREAM = 0x6E15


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
            inside = _ring_mask(project_points(p_C, K), shape)
            if k == 0:
                canvas |= inside
            else:
                canvas &= ~inside
    return canvas


def polyline_mask(lines_S: list, X_CS: RigidTransform, K: np.ndarray,
                  shape: tuple[int, int]) -> np.ndarray:
    """Boolean mask of the pixels polylines on the structure's top face (z_S = 0; (N, 2) or
    (N, 3) points, m) pass through in a pinhole image: each segment between its ends' nearest
    pixel centres, 8-connected (a one-point line: its pixel). The label of a crack narrower than
    a pixel, whose outline covers few pixel centres (``polygon_mask``) or none: an annotator
    draws it as a connected line. Segments are cut to the image first, and those with an end at
    or behind the camera's plane are left out."""
    h, w = shape
    canvas = np.zeros(shape, bool)
    for line in lines_S:
        line = np.asarray(line, float)
        line = line.reshape(-1, line.shape[-1])[:, :2]
        p_C = X_CS.multiply(np.column_stack([line, np.zeros(len(line))]).T).T
        ahead = p_C[:, 2] > 0.0
        uv = np.full((len(line), 2), np.nan)
        uv[ahead] = project_points(p_C[ahead], K)
        for piece in _pieces_in_image(uv, w, h):
            cols, rows = np.clip(np.round(piece), 0, [w - 1, h - 1]).astype(int).T
            canvas[rows, cols] = True
            for r0, c0, r1, c1 in zip(rows[:-1], cols[:-1], rows[1:], cols[1:]):
                canvas[draw_line(r0, c0, r1, c1)] = True
    return canvas


def _pieces_in_image(uv: np.ndarray, w: int, h: int) -> list[np.ndarray]:
    """A polyline's points (u, v; NaN where not ahead of the camera) cut to the image's pixel
    area: per segment with both ends known, its part inside; a one-point line, itself if inside."""
    low, high = (-0.5, -0.5), (w - 0.5, h - 0.5)
    if len(uv) == 1:
        inside = np.isfinite(uv).all() and (uv >= low).all() and (uv < high).all()
        return [uv] if inside else []
    pieces = []
    for a, b in zip(uv[:-1], uv[1:]):
        if np.isfinite(a).all() and np.isfinite(b).all():
            cut = shapely.clip_by_rect(shapely.LineString([a, b]), *low, *high)
            if not cut.is_empty:
                pieces.append(np.asarray(cut.coords))
    return pieces


def _ring_mask(uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The pixels whose centres lie inside a ring given in pixels (u, v). Rasterising costs the
    ring's vertices times its bounding box, and a GelSight view sees a few millimetres of a crack
    outline of thousands of vertices: a ring reaching out of the image is first cut to a pixel
    beyond it, which leaves every pixel centre of the image on the same side."""
    h, w = shape
    low, high = (-1.0, -1.0), (w + 1.0, h + 1.0)
    mask = np.zeros(shape, bool)
    if (uv.min(axis=0) >= low).all() and (uv.max(axis=0) <= high).all():
        pieces, holes = [uv], []
    else:
        cut = shapely.clip_by_rect(shapely.Polygon(uv), *low, *high)
        parts = [p for p in getattr(cut, "geoms", [cut])
                 if isinstance(p, shapely.Polygon) and not p.is_empty]
        pieces = [np.asarray(p.exterior.coords) for p in parts]
        # A ring cut to the image can enclose what it did not: a C whose opening lies outside.
        holes = [np.asarray(r.coords) for p in parts for r in p.interiors]
    for ring, value in [(r, True) for r in pieces] + [(r, False) for r in holes]:
        rows, cols = draw_polygon(ring[:, 1], ring[:, 0], shape)
        mask[rows, cols] = value
    return mask


def pose_error(config: PoseErrorConfig, seed: int, stream: int) -> RigidTransform:
    """An offset of exactly ``config.translation_m`` along a seeded random direction and
    ``config.rotation_deg`` about a seeded random axis."""
    rng = np.random.default_rng([seed, stream])
    direction = rng.standard_normal(3)
    axis = rng.standard_normal(3)
    return RigidTransform(AngleAxis(np.deg2rad(config.rotation_deg), axis / np.linalg.norm(axis)),
                          config.translation_m * direction / np.linalg.norm(direction))
