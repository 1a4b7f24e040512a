"""Straight rims of a tactile frame: where the gel bends over an edge it rests on.

Flat gel looks the same pressed or not; the picture changes only where the gel's surface slopes,
which on a rigid part is at an edge the gel rests on — a crack's wall, the part's own edge. A
straight such edge is a straight line in the picture that departs from the picture's blur
(``RIM_BLUR_PX``). ``straight_rims`` finds them (Hough lines on the departure, the lines of one
rim averaged into one); ``drake_crack.tactile.reconstruction.felt_part_edge`` picks the part's edge
among them; ``drake_crack.tactile.wide_gap`` reads the rims round a gap the pad bridges, straight
or not, from the same departure. Lines are written as OpenCV's Hough lines: col·cos θ + row·sin θ
= ρ (pixels). Pure functions.
"""

from __future__ import annotations

import cv2
import numpy as np

# Hough lines closer than this in angle and offset are one rim of the tactile image: a rim and
# the blur round it are ~40 px (0.9 mm) across.
SAME_RIM_DEG = 5.0
SAME_RIM_PX = 40.0
# A rim is where the tactile image departs from its blur at this scale (px, σ): wider than a
# wall's shading, so the rim stands out of it, narrow enough not to spread it.
RIM_BLUR_PX = 8.0
# The Hough accumulator's steps for rims.
HOUGH_RHO_PX = 2
HOUGH_THETA_DEG = 1.0


def departure(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32: the picture less its blur at ``RIM_BLUR_PX`` (8-bit levels)."""
    picture = np.asarray(image, np.float32)
    return picture - cv2.GaussianBlur(picture, (0, 0), RIM_BLUR_PX)


def same_line(rho: float, theta: float, rho_ref: float, theta_ref: float,
              max_offset_px: float = SAME_RIM_PX) -> tuple[float, float] | None:
    """The Hough line (ρ, θ) written like the reference line — (ρ, θ) and (−ρ, θ ± π) are one
    line — if it lies within ``SAME_RIM_DEG`` and ``max_offset_px`` of it; else None."""
    for r, t in ((rho, theta), (-rho, theta - np.pi), (-rho, theta + np.pi)):
        if abs(t - theta_ref) < np.radians(SAME_RIM_DEG) and abs(r - rho_ref) < max_offset_px:
            return r, t
    return None


def line_pixels(rho: float, theta: float, shape: tuple[int, int]) -> np.ndarray:
    """(N, 2) (row, col) points, one pixel apart, of the line col·cos θ + row·sin θ = ρ inside
    an image of ``shape``."""
    h, w = shape
    c, s = np.cos(theta), np.sin(theta)
    t = np.arange(-int(np.hypot(h, w)) - abs(int(rho)), int(np.hypot(h, w)) + abs(int(rho)))
    cols, rows = rho * c - t * s, rho * s + t * c
    inside = (cols >= 0) & (cols <= w - 1) & (rows >= 0) & (rows <= h - 1)
    return np.column_stack([rows[inside], cols[inside]])


def straight_rims(departed: np.ndarray, min_deviation: float, min_votes_fraction: float
                  ) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The rim pixels — where the picture departs from its blur (``departed``, from
    ``departure``) by more than ``min_deviation`` (8-bit levels summed over the channels) — as
    an (H, W) uint8 image, and the straight rims through them with votes of at least
    ``min_votes_fraction`` of the image's short side, each ``(ρ, θ)`` the mean of its Hough
    lines, strongest first."""
    rims = (np.abs(departed).sum(axis=2) > min_deviation).astype(np.uint8)
    lines = cv2.HoughLines(rims, HOUGH_RHO_PX, np.radians(HOUGH_THETA_DEG),
                           int(min_votes_fraction * min(rims.shape)))
    if lines is None:
        return rims, []
    return rims, rims_of_lines(lines[:, 0, 0], lines[:, 0, 1])


def rims_of_lines(rho: np.ndarray, theta: np.ndarray) -> list[tuple[float, float]]:
    """Hough lines (ρ, θ), strongest first, gathered into rims: each line joins the first rim
    whose first (strongest) line it matches (``same_line``), written like that line; each rim
    is the mean of its lines."""
    # Rim by rim: the first line no earlier rim took heads the next one, and the lines after it
    # that no earlier rim took and that match it join it — the order of joining line by line.
    rho, theta = np.asarray(rho, float), np.asarray(theta, float)
    variants = np.stack([np.column_stack([rho, theta]), np.column_stack([-rho, theta - np.pi]),
                         np.column_stack([-rho, theta + np.pi])], axis=1)      # (N, 3, 2)
    free = np.ones(len(rho), bool)
    means = []
    while free.any():
        head = variants[np.argmax(free), 0]
        close = ((np.abs(variants[:, :, 1] - head[1]) < np.radians(SAME_RIM_DEG))
                 & (np.abs(variants[:, :, 0] - head[0]) < SAME_RIM_PX))        # (N, 3)
        joins = free & close.any(axis=1)
        means.append(variants[joins, np.argmax(close[joins], axis=1)].mean(axis=0))
        free &= ~joins
    return [(float(r), float(t)) for r, t in means]
