"""Gaps the pad bridges: flat gel enclosed by walls the gel falls into (issue 25).

A gap wider than the tactile network has learnt (its training widths: 0.5–3 mm) shows it
nothing it knows: the pad rests on the part round it and the gel stays undeformed over it, so
the frame is flat gel with coloured rims where the gel bends over the walls. Flat gel looks the
same pressed or not, so what tells the gap from the part beside it is which way the gel falls
across the rims round it: a press pushes the touching gel towards the webcam, so the gel's height
drops into the gap at every wall. The rims (pixels departing from the frame's blur,
``tactile.rims.departure``) cut the flat gel into regions; for each, the slope across the rims
just outside it is read from their colour — the frame less the colour of the flat gel around
(interpolated from flat pixels only, so the rim's own colour is not blurred into it) — through
the sensor's linearised photometric model (``colour_per_gradient``: the colour change per unit
slope along columns and rows). Only its sign across the rim is used, which needs the LEDs'
layout more than an exact calibration: read against the sensor's no-contact reference frame
(``difference_image``), the varied sensors of ``station.gelsight_variation`` — LEDs moved by up
to 12°, marker dots, wear, shading, JPEG — keep it (``tests/test_wide_gap.py``); on their raw
frames a 6 mm gap was found on 1 unit of 8 (a scratch run, not a test; a part's edge or a ridge
gave no false gap on any), so a frame without its reference is read well only for a sensor like
the default one (untested against a model other than the renderer's). A region
is a gap when the gel falls into it along its rims (``MIN_FALLING_SHARE``), its walls face each
other from opposite sides (``MAX_ONE_SIDEDNESS``: a part's edge, or one wall of a gap running off
the view, falls the same way but from one side only) and it is at least ``min_width_mm`` wide
with its walls. The walls need not be straight: a gap that bends or turns within the view, or
ends in it, is one region. Each wall lies where the gel's fall across its rim is (its centroid,
stretch by stretch along the rim, over a band reaching as far past the wall as the region's
edge lies before it); the mask is the region grown to it. A gap the network
already covers by half fills the holes of its mask; any other replaces what the network marked
along it (``with_wide_gaps``).

A region the gel falls into from one side only is kept apart (``WideGaps.one_wall``): the frame
alone cannot tell a part's edge from a gap one wall of which lies outside the view (wider than
the view, or the pad set along one wall), so the inspection decides by the part's outline
(``tactile.reconstructor``: one lying on the part, away from its outline, is a gap).

Simplified: a region leaking through a break in its rim into the part beside it is read with the
part's rims and not taken; forks of wide gaps are not tested. The gel's wrap over the edge
(``TactileRenderParams.elastomer_blur_px``) is not modelled back: the wall is the middle of
the rim's fall, as in the renderer, whose blur is symmetric about it; a real gel that drapes
into the gap only would put it at the fall's part-side end. On hardware the photometric
model is the simulated sensor's, since a sign is all it gives; a sensor whose LEDs sit elsewhere
would need its own ``colour_per_gradient`` (``find_wide_gaps`` takes one; the segmenter passes
none). Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from drake_crack.geometry import disc
from drake_crack.scenario import WideGapConfig
from drake_crack.station.gelsight import GELSIGHT, GelSightGeometry
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.tactile.rims import RIM_BLUR_PX, departure

# The frame is smoothed by this σ (px) before its rims are read: the webcam's noise and JPEG's
# blocks depart from the blur by about the rim threshold pixel by pixel, a rim (~40 px across)
# by several times it.
NOISE_SIGMA_PX = 2.0
# A pixel is a rim where its departure exceeds the threshold and this many times the frame's
# median departure (a noisy or worn sensor's flat gel departs by 7–15 levels at the median in
# the difference image, up to 45 in the raw frame of a unit with dense marker dots).
RIM_OVER_MEDIAN = 3.0
# A printed marker dot is this much darker than the gel round it (its brightest channel under
# this share of the surroundings'); dots and the ring their blur leaves (this many px round them)
# are neither rim nor flat gel: they say nothing of the slope.
MARKER_DARKNESS = 0.6
MARKER_RING_PX = 6
# Rim pixels are grown by this (px) before the flat gel is cut into regions: a rim's departure
# dips under the threshold here and there (the LEDs light it unevenly), and a region must not
# leak through such a nick into the part beside it.
SEAL_PX = 3
# The flat gel's own colour under a rim comes from the flat pixels within this σ (px): wider
# than a rim (~40 px across) so that both sides reach under its middle.
BACKGROUND_SIGMA_PX = 3 * RIM_BLUR_PX
# Blurs over the flat gel's colour are computed this many times coarser (``_wide_blur``).
WIDE_BLUR_STEP = 4
# Whether the gel falls into a region, and from which sides, is read across its rims within this
# many pixels outside it (the thresholds below were set on this band).
WALL_BAND_PX = 3.5 * RIM_BLUR_PX
# A wall lies at the middle of the gel's fall across its rim, and the rim's departure spreads
# as far onto the part past the wall as into the gap before it, the farther the deeper the
# press: over a 6 or 8 mm gap the flat gel starts 25 px either side of the wall at a 0.3 mm
# press, 27 px at 0.6 mm and 28–29 px at 1.0 mm (a scratch script on the renders). So the band
# a wall is read over is grown to twice the wall's distance from the region, starting from
# ``WALL_BAND_PX``, in ``WALL_STEPS`` steps (on renders of 4 and 8 mm gaps at 0.3–1.0 mm
# presses it settles within half a pixel by the second), up to ``MAX_WALL_BAND_PX`` (about
# twice the 28–29 px of a 1 mm press: 12 N, the top of the press range, on half the pad). A
# band of fixed width stopped near the wall and read the walls 2–7 px inside the gap, the
# deeper the press the more; grown, they lie within a pixel of the renders' at 0.3–1.0 mm
# (``tests/test_wide_gap.py``). The walls so read lie farther out than before, so a region
# passes ``min_width_px`` a little narrower.
WALL_STEPS = 3
MAX_WALL_BAND_PX = 2 * WALL_BAND_PX
# A wall's place is read over stretches of its rim this long (σ, px; 0.35 mm): long enough that
# the sensor's noise averages out, short enough to follow a wall that bends.
WALL_STRETCH_PX = 16.0
# A gap's edge is smoothed over this σ (px): the pixel steps ``outside <= local_px`` leaves
# along a wall go, a wall's bend (tens of pixels) stays.
EDGE_SMOOTHING_PX = 3.0
# Flat gel enclosed within a region by a hole's rim smaller than this (px²) is the region's: a
# marker dot (radius 3–5 px, with its rim ~15 px across) or a speck of dust, not part.
MAX_HOLE_AREA_PX2 = np.pi * (2 * RIM_BLUR_PX) ** 2
# The gel falls into a gap along its rims: of the slope across them (weighted by its size), at
# least this share falls into the region. A gap's regions read +1.0 in the renders, the pressed
# part beside them −1.0 (``tests/test_wide_gap.py``'s frames). A tilted shallow press over a
# narrow crack reads between: the gel falls into the crack from the deep side and off the
# part where the pad lifts, and the flat part between took the crack's rim for a wall (0.50–0.64
# on five held-out views of the varied set, a quarter to three quarters of a frame each,
# presses tilted 2.7–4.1° and 0.16–0.44 mm deep). In the training splits
# of the varied and wide varied sets the 27 regions that were gaps read 0.84 and over (26 over
# 0.97), and none of the 14 read 0.5–0.8 was more than 0.56 crack (a scratch script's count).
MIN_FALLING_SHARE = 0.8
# The resultant of the directions into the region along its rims, over their sum (weighted by the
# fall): a gap across the view reads 0.07, one turning by 40° 0.25, one ending in the view
# 0.28–0.34; one wall alone — a part's edge, a gap whose other wall is off the view — 1.0, a
# part's corner 0.73 (``tests/test_wide_gap.py``'s frames).
MAX_ONE_SIDEDNESS = 0.5
# The network's marks within this of a gap (px, 0.6 mm: a wall's band) are its reading of the
# gap's rims.
REPLACE_NEAR_PX = WALL_BAND_PX
# A gap the network's mask covers this much of is one it sees: its mask keeps its edges there.
NETWORK_SEES_SHARE = 0.5


@cache
def simulated_colour_per_gradient() -> np.ndarray:
    """(3, 2) RGB per unit slope (columns, rows) of the simulated GelSight's default LEDs."""
    return TactileRenderer().colour_per_gradient()


def _wide_blur(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """A Gaussian blur of ``sigma_px`` (float32) computed at a quarter of the resolution: what
    it leaves is smooth on that scale, and at full size these blurs were most of the finder's
    time (cProfile of a 6 mm gap's frame)."""
    h, w = image.shape[:2]
    small = cv2.resize(image, (w // WIDE_BLUR_STEP, h // WIDE_BLUR_STEP),
                       interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), sigma_px / WIDE_BLUR_STEP)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def gel_slope(image: np.ndarray, flat: np.ndarray, colour_per_gradient: np.ndarray
              ) -> np.ndarray:
    """(H, W, 2) float32: the gel's slope (d height / d column, d height / d row; up is towards
    the part) read from the frame's colour less the flat gel's around it — interpolated from the
    ``flat`` pixels only, over ``BACKGROUND_SIGMA_PX`` — through ``colour_per_gradient``."""
    picture = np.asarray(image, np.float32)
    weight = flat.astype(np.float32)
    spread = _wide_blur(weight, BACKGROUND_SIGMA_PX)
    background = (_wide_blur(picture * weight[..., None], BACKGROUND_SIGMA_PX)
                  / np.maximum(spread, 1e-3)[..., None])
    unmix = np.linalg.pinv(colour_per_gradient).T.astype(np.float32)
    return (picture - background) @ unmix


def marker_pixels(picture: np.ndarray) -> np.ndarray:
    """(H, W) bool: printed marker dots (``MARKER_DARKNESS``) and ``MARKER_RING_PX`` round them
    in a frame (float RGB). In a frame's difference against its reference only where the gel's
    shear moved a dot off its place at rest is it dark; where the dot was, the difference is
    bright and is left to the rims (a speck: a filled hole or noise in a wall's band)."""
    value = picture.max(axis=2)
    around = _wide_blur(value, BACKGROUND_SIGMA_PX)
    dark = (value < MARKER_DARKNESS * around).astype(np.uint8)
    return cv2.dilate(dark, disc(MARKER_RING_PX)) > 0


def _with_small_holes(region: np.ndarray) -> np.ndarray:
    """The region (uint8) with its holes under ``MAX_HOLE_AREA_PX2`` filled."""
    holes = (region == 0).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
    h, w = region.shape
    x, y, bw, bh, area = stats.T
    small = (area < MAX_HOLE_AREA_PX2) & (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h)
    small[0] = False                                 # the region itself
    return np.where(small[labels], 1, region).astype(np.uint8)


@dataclass(frozen=True)
class WideGaps:
    """(H, W) bool masks of one frame: ``gaps`` with walls on opposite sides, ``one_wall`` the
    flat gel the gel falls into from one side only (a part's edge, or a gap one wall of which
    lies outside the view), each grown to its walls."""

    gaps: np.ndarray
    one_wall: np.ndarray


def gap_region(region: np.ndarray, rims: np.ndarray, slope: np.ndarray, min_width_px: float
               ) -> tuple[np.ndarray, bool] | None:
    """The gap (bool, ``region``'s shape) a region of flat gel (uint8) bounded by ``rims`` is,
    grown to its walls, and whether the gel falls into it from opposite sides
    (``MAX_ONE_SIDEDNESS``) — or None where the gel does not fall into it
    (``MIN_FALLING_SHARE``) or it is narrower than ``min_width_px``."""
    filled = _with_small_holes(region)
    inside = cv2.distanceTransform(filled, cv2.DIST_L2, 5)
    outside = cv2.distanceTransform(1 - filled, cv2.DIST_L2, 5)
    # The grown band holds only the rims the region's edge lies on (as sealed into flat gel):
    # another feature's rim farther out, a narrow crack beside the wall, is not this wall.
    _, sealed = cv2.connectedComponents(cv2.dilate(rims.astype(np.uint8), disc(SEAL_PX)),
                                        connectivity=8)
    own = np.unique(sealed[(outside > 0) & (outside <= WALL_BAND_PX) & rims])
    reach = ((outside > 0) & (outside <= MAX_WALL_BAND_PX) & rims
             & np.isin(sealed, own[own > 0]))
    d_row, d_col = np.gradient(outside)
    norm = np.maximum(np.hypot(d_row, d_col), 1e-6)
    into_col, into_row = -d_col[reach] / norm[reach], -d_row[reach] / norm[reach]
    # The gel's height change per pixel stepping into the region: negative where it falls.
    rise = slope[reach, 0] * into_col + slope[reach, 1] * into_row
    fall = np.maximum(-rise, 0.0)
    distance = outside[reach]
    near = distance <= WALL_BAND_PX
    if fall[near].sum() <= 0.0 or -rise[near].sum() < MIN_FALLING_SHARE * np.abs(rise[near]).sum():
        return None
    two_sided = (np.hypot(fall[near] @ into_col[near], fall[near] @ into_row[near])
                 / fall[near].sum() <= MAX_ONE_SIDEDNESS)
    wall_px = 0.0
    for _ in range(WALL_STEPS):
        within = distance <= min(max(2.0 * wall_px, WALL_BAND_PX), MAX_WALL_BAND_PX)
        wall_px = float(fall[within] @ distance[within] / fall[within].sum())
    if 2.0 * (float(inside.max()) + wall_px) < min_width_px:
        return None
    # Each wall where the fall across its rim is, stretch by stretch: the LEDs light the walls
    # of one gap differently, so their rims leave the flat gel at different distances.
    weight = np.zeros(region.shape, np.float32)
    weight[reach] = np.where(within, fall, 0.0)
    spread = cv2.GaussianBlur(weight, (0, 0), WALL_STRETCH_PX)
    local_px = (cv2.GaussianBlur(weight * outside, (0, 0), WALL_STRETCH_PX)
                / np.maximum(spread, 1e-12))
    # Far along a rim from any fall (a stretch the LEDs leave dark) the ratio is noise: the
    # region's mean place stands there.
    local_px = np.where(spread > 1e-3 * spread.max(), local_px, wall_px)
    gap = ((filled > 0) | (outside <= local_px)).astype(np.float32)
    # Its edge smoothed: a pixel-ragged edge would grow skeleton spurs, each measuring a width
    # of a few pixels (``tactile.reconstruction``).
    return cv2.GaussianBlur(gap, (0, 0), EDGE_SMOOTHING_PX) > 0.5, bool(two_sided)


def find_wide_gaps(image: np.ndarray, config: WideGapConfig,
              colour_per_gradient: np.ndarray | None = None,
              geometry: GelSightGeometry = GELSIGHT) -> WideGaps:
    """The wide gaps (``gap_region``) a tactile frame shows — uint8 RGB, the frame itself or its
    ``difference_image`` against the sensor's reference (the better read) — empty when
    ``config.enabled`` is false or none is there."""
    shape = image.shape[:2]
    mask, one_wall = np.zeros(shape, bool), np.zeros(shape, bool)
    if not config.enabled:
        return WideGaps(mask, one_wall)
    model = simulated_colour_per_gradient() if colour_per_gradient is None else colour_per_gradient
    picture = cv2.GaussianBlur(np.asarray(image, np.float32), (0, 0), NOISE_SIGMA_PX)
    markers = marker_pixels(picture)
    departed = np.abs(departure(picture)).sum(axis=2)
    departed[markers] = 0.0
    rims = departed > max(config.min_deviation, RIM_OVER_MEDIAN * float(np.median(departed)))
    flat = cv2.dilate(rims.astype(np.uint8), disc(SEAL_PX)) == 0
    count, labels, stats, _ = cv2.connectedComponentsWithStats(flat.astype(np.uint8),
                                                               connectivity=4)
    min_width_px = config.min_width_mm * 1e-3 / geometry.pixel_m
    # A region narrower than the gap less its two walls' bands is not one (and a region is at
    # least as large as the square its width spans). The bands of a shallow press: a deep one's
    # are wider, and the few gaps this leaves unread lie at the least width, where the network
    # reads them.
    min_side_px = max(min_width_px - 2 * WALL_BAND_PX, 1.0)
    slope = None
    # The band round a region and a pixel more each way for the distance transforms' edge.
    margin = int(MAX_WALL_BAND_PX) + 2
    for label in range(1, count):
        x, y, w, h, area = stats[label]
        if min(w, h) < min_side_px or area < min_side_px ** 2:
            continue
        if slope is None:
            slope = gel_slope(picture, flat & ~markers, model)
        # The region's box and its band round it: a crop keeps the distance transforms small.
        r0, r1 = max(y - margin, 0), min(y + h + margin, shape[0])
        c0, c1 = max(x - margin, 0), min(x + w + margin, shape[1])
        region = (labels[r0:r1, c0:c1] == label).astype(np.uint8)
        found = gap_region(region, rims[r0:r1, c0:c1], slope[r0:r1, c0:c1], min_width_px)
        if found is not None:
            (mask if found[1] else one_wall)[r0:r1, c0:c1] |= found[0]
    return WideGaps(mask, one_wall & ~mask)


def with_wide_gaps(network_mask: np.ndarray, gaps: np.ndarray) -> np.ndarray:
    """The network's crack mask with the wide ``gaps`` (``find_wide_gaps``). A gap the network
    already covers (``NETWORK_SEES_SHARE``: a gap near the top of its training widths) is added to
    its mask, which fills the holes it left where the flat gel looks like part and keeps its own
    edges; any other gap takes the place of what the network marked within ``REPLACE_NEAR_PX`` of
    it (its reading of the gap's rims as crack edges)."""
    network_mask = np.asarray(network_mask, bool)
    if not gaps.any():
        return network_mask
    count, labels = cv2.connectedComponents(gaps.astype(np.uint8), connectivity=8)
    replace = np.zeros_like(network_mask)
    for label in range(1, count):
        gap = labels == label
        if network_mask[gap].mean() < NETWORK_SEES_SHARE:
            replace |= gap
    near = cv2.dilate(replace.astype(np.uint8), disc(int(REPLACE_NEAR_PX))) > 0
    return (network_mask & ~near) | gaps
