"""Open cracks the camera's depth sees and its colour network misses (issue 25).

The visual network finds an 8 mm crack poorly (IoU 0.29 for the default model, trained on every
width; 0.12 for ``vision_mixed``, trained on 0.5–3 mm): down such a gap the camera sees its
floor, or the table through a crack that runs through the part, and the network reads that dark
band as not part. The camera's depth (a
D435's active stereo, ``station.stereo_depth``) sees down a gap wider than its matching window as
a drop below the top face. So the contacts are planned on the visual mask together with the
pixels on the top face (``part_outline``) whose depth lifts to more than ``depth_gap_mm`` below
the face's plane, fitted to the face's depth without them. Left out:

- a band ``depth_gap_edge_band_mm`` inside the outline: beside the part's edges the stereo
  leaves a shadow and smears the drop to the table over its window;
- regions narrower than ``depth_gap_min_width_mm`` (an opening by a disc that wide, sized in
  pixels at the face's distance): the depth's noise, and the specks it sees of gaps too narrow for
  its window. Pixels the stereo left without depth count as gap where they join depth below
  the face, so that a floor seen in patches stays whole; a region must hold some.

What the network marks of a gap is mostly the wall the camera sees: the gap and the mask are
closed together and the holes between them filled, so that the skeleton runs along the
gap, not round loops. Painted look-alikes are flat and add nothing.

The outline comes from the visual mask's surroundings, so a crack the network finds none of is
not planned (the default model finds a piece of every 8 mm crack of the width sweep).
Simplified: the top face is a plane; a curved one would need a surface fitted. Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.math import RigidTransform

from drake_crack.geometry import disc, project_points
from drake_crack.planning.part_outline import lift_to_world
from drake_crack.scenario import PlannerConfig

# The gap and the visual mask are closed over a disc this many times the least width (a wall
# the network marked lies up to one width from the floor the depth sees), and holes are filled
# within this many widths of the gap: farther, a hole is the part (a loop of cracks round it).
CLOSE_WIDTHS = 2.0
HOLE_WIDTHS = 2.0


@dataclass(frozen=True)
class DepthGaps:
    """(H, W) bool masks of one capture: ``added`` the open gaps less the visual mask (what the
    contacts are planned on besides it); ``off_face`` the pixels near those gaps whose depth lies
    more than half ``depth_inlier_mm`` below the face's plane: depth down a gap or its sloping
    sides, which a fit to the surface must leave out — all of it, or a window left with only the
    sides' shallowest pixels fits them (the lifting takes a window whose depth spreads over half
    its band for another surface)."""

    added: np.ndarray
    off_face: np.ndarray


def below_face_m(p_W: np.ndarray, level_m: float, inlier_m: float) -> np.ndarray:
    """(N,) how far (m) each world point (N, 3) lies below the face's plane: fitted by least
    squares to the points within ``inlier_m`` of ``level_m``, then again to those within
    ``inlier_m`` of that plane (a tilted part's face is a plane, not a level). Fewer than three
    points near the level: the level itself."""
    A = np.column_stack([p_W[:, :2], np.ones(len(p_W))])
    below_m = level_m - p_W[:, 2]
    for _ in range(2):
        inliers = np.abs(below_m) <= inlier_m
        if inliers.sum() < 3:
            break
        plane, *_ = np.linalg.lstsq(A[inliers], p_W[inliers, 2], rcond=None)
        below_m = A @ plane - p_W[:, 2]
    return below_m


def face_pixels(shape: tuple[int, int], K: np.ndarray, X_WC: RigidTransform,
                outline_W: np.ndarray, band_m: float) -> tuple[np.ndarray, float]:
    """The image pixels (bool, ``shape``) of the top face ``outline_W`` ((4, 3) world corners)
    farther than ``band_m`` inside its outline, and the face's pixels per metre at its corners'
    median distance; none (and 0) when the outline is missing or not all in front of the
    camera."""
    face = np.zeros(shape, np.uint8)
    if len(outline_W) < 3:
        return face > 0, 0.0
    corners_C = X_WC.inverse().multiply(np.asarray(outline_W, float).T).T
    if (corners_C[:, 2] <= 0).any():
        return face > 0, 0.0
    px_per_m = float(K[0, 0]) / float(np.median(corners_C[:, 2]))
    cv2.fillConvexPoly(face, np.round(project_points(corners_C, K)).astype(np.int32), 1)
    return cv2.erode(face, disc(round(band_m * px_per_m))) > 0, px_per_m


def _holes_near(mask: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The holes of ``mask`` (background not connected to the image's border) lying wholly
    within ``near``."""
    count, labels = cv2.connectedComponents((~mask).astype(np.uint8), connectivity=4)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    outside_near = np.unique(labels[~near & ~mask])
    filled = np.ones(count, bool)
    filled[border] = filled[outside_near] = False
    return ~mask & filled[labels]


def find_depth_gaps(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                    outline_W: np.ndarray, params: PlannerConfig | None = None) -> DepthGaps:
    """The open gaps the depth (metres, NaN = missing) shows on the top face ``outline_W``
    beside the visual ``mask`` (bool), seen through the camera intrinsics ``K`` from the
    believed pose ``X_WC``, with ``params``' ``depth_gap*`` settings and ``depth_inlier_mm``;
    none when ``depth_gaps`` is off or there is no outline."""
    params = params or PlannerConfig()
    mask = np.asarray(mask, bool)
    depth_m = np.asarray(depth_m, float)
    empty = np.zeros(depth_m.shape, bool)
    if not params.depth_gaps:
        return DepthGaps(empty, empty)
    face, px_per_m = face_pixels(depth_m.shape, K, X_WC, outline_W,
                                 params.depth_gap_edge_band_mm / 1e3)
    p_W = lift_to_world(depth_m, K, X_WC)
    on_face = face & np.isfinite(p_W[..., 2])
    if not on_face.any():
        return DepthGaps(empty, empty)
    below_m = np.full(depth_m.shape, np.nan)
    below_m[on_face] = below_face_m(p_W[on_face], float(np.mean(outline_W[:, 2])),
                                    params.top_face_tolerance_mm / 1e3)
    with np.errstate(invalid="ignore"):
        deep = on_face & (below_m > params.depth_gap_mm / 1e3)
    width_px = params.depth_gap_min_width_mm / 1e3 * px_per_m
    opened = cv2.morphologyEx((deep | (face & ~on_face)).astype(np.uint8), cv2.MORPH_OPEN,
                              disc(round((width_px - 1) / 2)))
    count, labels = cv2.connectedComponents(opened, connectivity=8)
    holds_depth = np.zeros(count, bool)
    holds_depth[np.unique(labels[deep & (opened > 0)])] = True
    holds_depth[0] = False
    gaps = holds_depth[labels]
    if not gaps.any():
        return DepthGaps(empty, empty)
    closed = cv2.morphologyEx((mask | gaps).astype(np.uint8), cv2.MORPH_CLOSE,
                              disc(round(CLOSE_WIDTHS * width_px / 2))) > 0
    near = cv2.dilate(gaps.astype(np.uint8), disc(round(HOLE_WIDTHS * width_px))) > 0
    joined = mask | gaps | (closed & near)
    joined |= _holes_near(joined, near)
    # Only near a gap: elsewhere the pixels that far below are the depth's noise tail, and
    # leaving out one side of it would tilt the fits.
    with np.errstate(invalid="ignore"):
        off_face = near & on_face & (below_m > params.depth_inlier_mm / 2e3)
    return DepthGaps(joined & ~mask, off_face)
