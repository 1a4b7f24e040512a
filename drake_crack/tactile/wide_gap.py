"""Gaps the pad bridges: the strip between two rims in a tactile frame (issue 25).

A gap wider than the tactile network has learnt (its training widths: 0.5–3 mm) shows it
nothing it knows: the pad rests on both rims and the gel stays undeformed over the gap, so the
frame is flat gel with two straight coloured lines where the gel bends over the walls. Flat gel
looks the same pressed or not, so what tells the gap from the part beside it is which way the gel
falls across each rim: a press pushes the touching gel towards the webcam, so the gel's height
drops into the gap at both walls. That slope's direction is read from the rim's colour through
the sensor's linearised photometric model (``colour_per_gradient``: the colour change per unit
slope along columns and rows); only its sign across the rim is used, which needs the LEDs'
layout more than an exact calibration (untested against a model other than the renderer's). A pair of straight walls falling towards each other, far
enough apart and with no other wall between them (two narrow cracks side by side are four
walls), bounds a strip of crack, cut where the walls end along it. Where the network already
marks most of a strip (a gap near the top of its range) its mask stands; elsewhere the strip
replaces what the network marked along it (``with_wide_gaps``).

Simplified: walls are straight lines (``WideGapConfig.min_span`` of the view, and within
``STRAIGHT_PX`` of a line) — a wide gap whose walls bend within one 14 mm view, a junction of
wide gaps, or a view holding only one wall is not found here. A wall is placed where the gel's
slope across its rim is (a line through the slope's centroid stretch by stretch); the gel's
wrap over the edge (``TactileRenderParams.elastomer_blur_px``) is not modelled back. On hardware
the photometric model is the simulated sensor's, since a sign is all it gives; a sensor whose
LEDs sit elsewhere needs its own ``colour_per_gradient``. Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from drake_crack.scenario import WideGapConfig
from drake_crack.station.gelsight import GELSIGHT, GelSightGeometry
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.tactile.rims import (RIM_BLUR_PX, departure, line_pixels, rim_span, same_line,
                                      straight_rims)

# A rim's slope is read from the departure within this many pixels of its line: the rim's
# shading (the gel's bend blurred by the elastomer, σ ≈ 5 px) lies inside it, and the blur's
# opposite lobes, which have the other sign, do not count.
SLOPE_BAND_PX = 1.5 * RIM_BLUR_PX
# A wall's line is refitted in a band laid along the last fit this many times: a rim's mean
# Hough line leans (0.2–0.5° on the 6 mm test presses) and the fit settles, to 0.1 px, in two.
WALL_FIT_ROUNDS = 4
# Each stretch this long along the band (px, 0.7 mm) gives one place of the wall: long enough
# that the sensor's noise averages out of its centroid, short enough to see where a wall ends.
WALL_STRETCH_PX = 32
# A stretch of a band with less slope per pixel than this share of the median stretch's is past
# the wall's end (a straight wall's stretches differ by the LEDs' fall-off, ±35 %).
WALL_PRESENT_SHARE = 0.25
# The slope across a wall is one-signed: at least this share of its band's slope (|Σ| / Σ||)
# falls the same way. Where the two walls of a narrow crack share one band it is ~0.
MIN_SLOPE_AGREEMENT = 0.3
# A wall's places lie within this of its line (px RMS, 0.07 mm): a bending wall is not a
# straight line, and a strip between straight lines would leave it.
STRAIGHT_PX = 3.0
# The network's marks within this of a strip (px, 0.5 mm) are its reading of the strip's rims.
REPLACE_NEAR_PX = 2 * SLOPE_BAND_PX
# A strip the network's mask covers this much of is a gap the network sees: its mask stands.
NETWORK_SEES_SHARE = 0.5


@cache
def simulated_colour_per_gradient() -> np.ndarray:
    """(3, 2) RGB per unit slope (columns, rows) of the simulated GelSight's default LEDs."""
    return TactileRenderer().colour_per_gradient()


def _signed_distance(rho: float, theta: float, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    return cols * np.cos(theta) + rows * np.sin(theta) - rho


@dataclass(frozen=True)
class Wall:
    """A gap's wall in a tactile frame (pixels): the line col·cos θ + row·sin θ = ρ, the side
    the gap lies on (+1: col·cos θ + row·sin θ − ρ > 0), and where along the line the gel bends
    over it, ``t_from``–``t_to`` of t = −col·sin θ + row·cos θ (infinite where it runs out of
    the view)."""

    rho: float
    theta: float
    side: float
    t_from: float
    t_to: float

    def along(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return -cols * np.sin(self.theta) + rows * np.cos(self.theta)

    def into_gap(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """How far (px) each pixel lies on the gap's side of the wall."""
        return self.side * _signed_distance(self.rho, self.theta, rows, cols)

    def gap_direction(self) -> np.ndarray:
        """(col, row) unit vector from the wall into its gap."""
        return self.side * np.array([np.cos(self.theta), np.sin(self.theta)])


def wall(departed: np.ndarray, rho: float, theta: float, colour_per_gradient: np.ndarray,
         grid: tuple[np.ndarray, np.ndarray] | None = None) -> Wall | None:
    """The wall under the straight rim (ρ, θ): the line fitted to where the gel slopes across
    the rim within ``SLOPE_BAND_PX`` of it, the side the gel falls towards, and the stretches of
    ``WALL_STRETCH_PX`` along it where the slope per pixel is at least ``WALL_PRESENT_SHARE`` of
    its median stretch's (a crack's end, or its bend away, ends the wall there). None where the
    band's slope does not fall one way (``MIN_SLOPE_AGREEMENT``) or the wall is not straight
    (``STRAIGHT_PX``). ``grid``: the frame's (rows, cols) index arrays, if already made."""
    if grid is None:
        grid = _grid(departed.shape[:2])
    rows, cols = grid
    unmix = np.linalg.pinv(colour_per_gradient).T
    side = None
    for fit in range(WALL_FIT_ROUNDS + 1):
        normal = np.array([np.cos(theta), np.sin(theta)])
        along = np.array([-np.sin(theta), np.cos(theta)])
        distance = _signed_distance(rho, theta, rows, cols)
        band = np.abs(distance) <= SLOPE_BAND_PX
        if not band.any():
            return None
        # The gel's slope (d height / d column, d height / d row) at each pixel of the band, and
        # its part across the rim.
        across = (departed[band] @ unmix) @ normal
        if side is None:
            rising = float(across.sum())
            if abs(rising) < MIN_SLOPE_AGREEMENT * float(np.abs(across).sum()):
                return None
            side = -float(np.sign(rising))
        weight = np.maximum(-side * across, 0.0)
        # Where the slope lies across the band, stretch by stretch along it (weighted by how much
        # slope each holds), and the straight line through those places (offset a + b·t from
        # the line): a fit of all the band's pixels at once would lean to where the LEDs make
        # the rim brighter.
        t = cols[band] * along[0] + rows[band] * along[1]
        stretch = np.floor((t - t.min()) / WALL_STRETCH_PX).astype(int)
        mass = np.bincount(stretch, weight)
        felt = mass > 0
        if felt.sum() < 3:
            return None
        t_mean = np.bincount(stretch, weight * t)[felt] / mass[felt]
        d_mean = np.bincount(stretch, weight * distance[band])[felt] / mass[felt]
        if fit == WALL_FIT_ROUNDS:
            # Per pixel of the band: the view's border cuts the band's first and last stretch.
            density = mass / np.maximum(np.bincount(stretch), 1)
            present = density >= WALL_PRESENT_SHARE * np.median(density[felt])
            places = present[felt]
            if np.sqrt(np.average(d_mean[places] ** 2, weights=mass[felt][places])) > STRAIGHT_PX:
                return None
            first, last = np.nonzero(present)[0][[0, -1]]
            # A wall present up to the view's border goes on past it.
            t_from = -np.inf if first == 0 else t.min() + first * WALL_STRETCH_PX
            t_to = np.inf if last == len(density) - 1 else t.min() + (last + 1) * WALL_STRETCH_PX
            return Wall(float(rho), theta, side, float(t_from), float(t_to))
        b, a = np.polyfit(t_mean, d_mean, 1, w=np.sqrt(mass[felt]))
        normal = (normal - b * along) / np.hypot(1.0, b)
        rho, theta = (rho + a) / np.hypot(1.0, b), float(np.arctan2(normal[1], normal[0]))
    raise AssertionError("unreachable: the last round returns")


def _grid(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The (rows, cols) of every pixel, float32 (the distance arithmetic's cost halves)."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32)
    return rows, cols


def _midpoint(w: Wall, shape: tuple[int, int]) -> np.ndarray:
    """(row, col): the middle of the wall's line in view."""
    return line_pixels(w.rho, w.theta, shape).mean(axis=0)


def _angle_apart_deg(theta_a: float, theta_b: float) -> float:
    """The angle between two lines (degrees, 0–90)."""
    d = abs(theta_a - theta_b) % np.pi
    return float(np.degrees(min(d, np.pi - d)))


def find_walls(image: np.ndarray, config: WideGapConfig,
               colour_per_gradient: np.ndarray | None = None) -> list[Wall]:
    """The straight walls a tactile frame (uint8 RGB) shows: rims across ``config.min_span`` of
    the view (``tactile.rims.straight_rims``) with a one-signed slope across them, each once."""
    model = simulated_colour_per_gradient() if colour_per_gradient is None else colour_per_gradient
    departed = departure(image)
    rims, lines = straight_rims(departed, config.min_deviation, config.min_votes_fraction)
    lines = [line for line in lines if rim_span(rims, *line) >= config.min_span]
    if len(lines) < 2:               # a gap needs two walls
        return []
    grid = _grid(image.shape[:2])
    walls: list[Wall] = []
    for rho, theta in lines:
        found = wall(departed, rho, theta, model, grid)
        if found is None or not len(line_pixels(found.rho, found.theta, image.shape[:2])):
            continue
        # Rims of one wall (its band crossed at two angles) fit to one line.
        if any(same_line(found.rho, found.theta, w.rho, w.theta) is not None
               and found.gap_direction() @ w.gap_direction() > 0 for w in walls):
            continue
        walls.append(found)
    return walls


def wide_gap_mask(image: np.ndarray, config: WideGapConfig,
                  colour_per_gradient: np.ndarray | None = None,
                  geometry: GelSightGeometry = GELSIGHT) -> np.ndarray:
    """(H, W) bool: the strips between the walls (``find_walls``) of the wide gaps a tactile
    frame (uint8 RGB) shows — empty when ``config.enabled`` is false or none is there."""
    shape = image.shape[:2]
    mask = np.zeros(shape, bool)
    if not config.enabled:
        return mask
    walls = find_walls(image, config, colour_per_gradient)
    middle = [_midpoint(w, shape) for w in walls]
    min_width_px = config.min_width_mm * 1e-3 / geometry.pixel_m
    pairs = []
    for i, wall_i in enumerate(walls):
        for j in range(i + 1, len(walls)):
            wall_j = walls[j]
            if _angle_apart_deg(wall_i.theta, wall_j.theta) > config.parallel_deg:
                continue
            # Each wall's gel falls towards the other: the other lies on its gap's side.
            d_ij = float(wall_i.into_gap(*middle[j]))
            d_ji = float(wall_j.into_gap(*middle[i]))
            if d_ij <= 0 or d_ji <= 0 or 0.5 * (d_ij + d_ji) < min_width_px:
                continue
            between = any(wall_i.into_gap(*m) > SLOPE_BAND_PX
                          and wall_j.into_gap(*m) > SLOPE_BAND_PX
                          for k, m in enumerate(middle) if k not in (i, j))
            if not between:
                pairs.append((0.5 * (d_ij + d_ji), i, j))
    rows, cols = _grid(shape)
    used: set[int] = set()
    for _, i, j in sorted(pairs):
        if i in used or j in used:
            continue
        used |= {i, j}
        strip = np.ones(shape, bool)
        for w in (walls[i], walls[j]):
            t = w.along(rows, cols)
            strip &= (w.into_gap(rows, cols) > 0) & (t >= w.t_from) & (t <= w.t_to)
        mask |= strip
    return mask


def with_wide_gaps(network_mask: np.ndarray, strips: np.ndarray) -> np.ndarray:
    """The network's crack mask with the wide gaps' ``strips`` (``wide_gap_mask``): a strip the
    network already covers (``NETWORK_SEES_SHARE``) is left to it — it is trained there and
    follows a bending wall, which a strip does not; any other strip replaces the network's marks
    within ``REPLACE_NEAR_PX`` of it (its reading of the strip's rims)."""
    network_mask = np.asarray(network_mask, bool)
    if not strips.any():
        return network_mask
    count, labels = cv2.connectedComponents(strips.astype(np.uint8), connectivity=8)
    add = np.zeros_like(network_mask)
    for label in range(1, count):
        strip = labels == label
        if network_mask[strip].mean() < NETWORK_SEES_SHARE:
            add |= strip
    if not add.any():
        return network_mask
    size = 2 * int(REPLACE_NEAR_PX) + 1
    near = cv2.dilate(add.astype(np.uint8),
                      cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))) > 0
    return (network_mask & ~near) | add
