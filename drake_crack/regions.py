"""A detected crack region as the points it is scored on, by one rule for every method.

A region (a boolean mask: the visual network's in the camera image, the tactile network's in a
GelSight frame) is reconstructed as its *outline* — the crack pixels next to a non-crack pixel,
which the paper's Table III measures against the true outline — and its *centreline*, the
Zhang–Suen skeleton carried to the view's border (``region_centreline``), which with the
outline is what coverage is measured on. Each method lifts these pixels to the world its own
way (the tactile pinhole model, the depth image, the surface plane); the pixels are the same
function's. Pure functions of pixel arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drake_crack.skeleton import thin

_FOUR_NEIGHBOURS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)


def region_outline(mask: np.ndarray) -> np.ndarray:
    """Crack pixels next to a non-crack pixel of the view (4-neighbourhood). Where the view's
    border cuts a crack the cut is not the crack's edge: outside the image counts as crack, so
    the cut line (up to a crack width from the real outline) stays out. The outline runs through
    the outermost crack pixels; the edge lies half a pixel further out, below the resolution that
    matters here."""
    mask = np.asarray(mask, np.uint8)
    inner = cv2.erode(mask, _FOUR_NEIGHBOURS, borderType=cv2.BORDER_CONSTANT, borderValue=1)
    return mask.astype(bool) & ~inner.astype(bool)


def region_centreline(mask: np.ndarray) -> np.ndarray:
    """The Zhang–Suen skeleton (bool) of the mask carried on past the view's border — its border
    pixels repeated outwards by the widest crack's half-width — and cut back to the view. Where
    the border cuts a crack the crack goes on past it (as for ``region_outline``): its centreline
    runs straight to the border instead of forking into spurs to the cut's two corners, whose
    pixels would measure widths of a few pixels (the 6 mm gap of ``tests/test_touch.py`` pressed
    across the view, a scratch measurement: 459 skeleton pixels, median width 0.92 of the gap's,
    against 480 and 1.00). A crack running along the border, cut lengthwise, is carried past it
    too, so its centreline moves towards the border as its width is measured (twice the
    distance to the wall in view: ``tactile.reconstruction``)."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return np.zeros_like(mask)
    inside = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, 5)
    reach = min(int(np.ceil(inside.max())), min(mask.shape) // 2)
    h, w = mask.shape
    return thin(np.pad(mask, reach, mode="edge"))[reach:reach + h, reach:reach + w]


@dataclass(frozen=True)
class RegionPixels:
    outline_rc: np.ndarray          # (N, 2) int (row, col): ``region_outline``
    centreline_rc: np.ndarray       # (M, 2) int (row, col): ``region_centreline``


def region_pixels(mask: np.ndarray) -> RegionPixels:
    """The outline and centreline pixels of a crack mask."""
    mask = np.asarray(mask, bool)
    return RegionPixels(np.argwhere(region_outline(mask)), np.argwhere(region_centreline(mask)))
