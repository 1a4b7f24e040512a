"""Refining the visual crack mask with touch (the paper: "the profile of the crack can be refined
by aligning the RGB-D image and the tactile images").

1. The visual mask loses the pixels of the edges touch rejected (``rejection.refine_mask``).
2. Alignment: the tactile crack regions, in the world through the arm's kinematics, are projected
   into the camera image through the *believed* camera pose, which is off by the hand-eye error
   (a few pixels at 0.33 m). The image shift that best lays the projected tactile centrelines on
   the visual mask's skeleton is found by a few robust (median) iterations of nearest-pixel
   matching, translation only — the error of a good hand-eye calibration at this range is mostly
   a shift.
3. Inside every touched footprint, where touch is the better witness, the visual mask is replaced
   by the shifted tactile regions rasterised at the camera's resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.math import RigidTransform

from drake_crack.station.projection import project_points

MAX_SHIFT_PX = 15.0


@dataclass(frozen=True)
class Footprint:
    """A touch's view on the surface: its four world corners, and its crack pixels in the
    world (both metres)."""

    corners_W: np.ndarray        # (4, 3)
    region_W: np.ndarray         # (N, 3)
    centreline_W: np.ndarray     # (M, 3)


def _project(points_W: np.ndarray, K: np.ndarray, X_WC: RigidTransform) -> np.ndarray:
    if len(points_W) == 0:
        return np.zeros((0, 2))
    return project_points(X_WC.inverse().multiply(np.asarray(points_W).T).T, K)


def alignment_shift(centrelines_uv: np.ndarray, visual_mask: np.ndarray,
                    iterations: int = 6) -> np.ndarray:
    """(du, dv) moving projected tactile centreline pixels onto the visual skeleton's nearest
    pixels; zero when there is nothing to align."""
    from skimage.morphology import skeletonize

    skeleton = skeletonize(np.asarray(visual_mask, bool))
    if len(centrelines_uv) == 0 or not skeleton.any():
        return np.zeros(2)
    seeds = (~skeleton).astype(np.uint8)
    _, labels = cv2.distanceTransformWithLabels(seeds, cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    rows, cols = np.nonzero(skeleton)
    label_pixel = np.zeros((labels.max() + 1, 2))
    label_pixel[labels[rows, cols]] = np.column_stack([cols, rows])
    h, w = skeleton.shape
    shift = np.zeros(2)
    for _ in range(iterations):
        uv = np.round(centrelines_uv + shift).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        if not inside.any():
            break
        nearest = label_pixel[labels[uv[inside, 1], uv[inside, 0]]]
        step = np.median(nearest - (centrelines_uv[inside] + shift), axis=0)
        shift = np.clip(shift + step, -MAX_SHIFT_PX, MAX_SHIFT_PX)
        if np.linalg.norm(step) < 0.1:
            break
    return shift


def refine_with_touch(mask_after_rejection: np.ndarray, visual_mask: np.ndarray,
                      footprints: list[Footprint], K: np.ndarray, X_WC: RigidTransform
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The refined mask and the alignment shift (px)."""
    refined = np.asarray(mask_after_rejection, bool).copy()
    if not footprints:
        return refined, np.zeros(2)
    centrelines = np.concatenate([_project(f.centreline_W, K, X_WC) for f in footprints])
    shift = alignment_shift(centrelines, visual_mask)
    h, w = refined.shape
    for footprint in footprints:
        corners = _project(footprint.corners_W, K, X_WC) + shift
        area = np.zeros((h, w), np.uint8)
        cv2.fillPoly(area, [np.round(corners).astype(np.int32)], 1)
        touched = area.astype(bool)
        felt = np.zeros((h, w), np.uint8)
        uv = np.round(_project(footprint.region_W, K, X_WC) + shift).astype(int)
        keep = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        felt[uv[keep, 1], uv[keep, 0]] = 1
        refined[touched] = felt.astype(bool)[touched]
    return refined, shift
