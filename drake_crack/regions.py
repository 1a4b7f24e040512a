"""A detected crack region as the points it is scored on, by one rule for every method.

A region (a boolean mask: the visual network's in the camera image, the tactile network's in a
GelSight frame) is reconstructed as its *outline* — the crack pixels next to a non-crack pixel,
which the paper's Table III measures against the true outline — and its *centreline*, the
Zhang–Suen skeleton, which with the outline is what coverage is measured on. Each method lifts
these pixels to the world its own way (the tactile pinhole model, the depth image, the surface
plane); the pixels are the same function's. Pure functions of pixel arrays.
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


@dataclass(frozen=True)
class RegionPixels:
    outline_rc: np.ndarray          # (N, 2) int (row, col): ``region_outline``
    centreline_rc: np.ndarray       # (M, 2) int (row, col): the skeleton


def region_pixels(mask: np.ndarray) -> RegionPixels:
    """The outline and centreline pixels of a crack mask."""
    mask = np.asarray(mask, bool)
    return RegionPixels(np.argwhere(region_outline(mask)), np.argwhere(thin(mask)))
