"""Labelled crack photos as parts of a structure: reading and checking a photo and its label mask,
the mask's crack regions as polygons, and its centrelines and widths as ground truth.

A photo is *placed* on the top face as a rectangle (centre and size in the structure frame S,
metres). Pixel-edge coordinates (column c, row r; the pixel (r, c) spans [c, c + 1] × [r, r + 1])
map to ``x = cx - w/2 + c·w/W``, ``y = cy + h/2 - r·h/H`` (rows run down, y up).

A label mask is read as crack where its value is above half (255 = crack, 0 = background, the
CrackForest convention) and cleaned before use: pixels that touch only at a corner are joined
through one of the two pixels beside them (a crack one pixel wide running diagonally is one gap,
not a chain of squares touching at their corners), and crack regions smaller than a stated area
are dropped (label noise: specks no inspector calls a crack), with their areas reported.

Simplified: the gap follows the mask's pixel outline with its staircase smoothed by
``OUTLINE_SMOOTHING_ROUNDS`` rounds of corner cutting (Chaikin: each edge keeps its middle half),
since a real crack's wall is not stepped at the label's pixel pitch (the GelSight, at 22 µm a
pixel, would show the steps); a step corner moves by at most a quarter pixel, so every pixel
keeps its centre on its own side. The centrelines are the mask's Zhang–Suen skeleton at the
photo's resolution, so ground truth is as fine as the label (0.3 mm a pixel for CrackForest at the paper's part size), not finer.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import shapely
import shapely.affinity
from scipy import ndimage
from shapely.geometry import MultiPolygon, Polygon

from drake_crack.errors import InputError
from drake_crack.skeleton import KEY_BRANCH, KEY_END, skeleton_graph, thin

# After smoothing, outline vertices closer than this to a straight line are dropped (pixels).
OUTLINE_SIMPLIFY_PX = 0.05
# Skeleton spurs (an end point to a branch point) shorter than this many local crack widths are
# the thinning's response to a blob in the label, not a crack branch: not ground-truth centreline.
SPUR_WIDTHS = 1.5
# Rounds of corner cutting that smooth the pixel staircase (see the module docstring).
OUTLINE_SMOOTHING_ROUNDS = 2


class PhotoError(InputError):
    """A photo or mask that cannot be used; the message names the field."""


def _fail(where: str, message: str) -> None:
    raise PhotoError(f"{where}: {message}")


def _read(path: Path, where: str, flags: int) -> np.ndarray:
    if not path.exists():
        _fail(where, f"file not found: {path}")
    if not path.is_file():
        _fail(where, f"{path} is a folder, not an image")
    image = cv2.imread(str(path), flags)
    if image is None:
        _fail(where, f"{path} is not an image OpenCV can read")
    return image


def read_image(path: Path, where: str) -> np.ndarray:
    """The RGB uint8 image at ``path``; ``PhotoError`` naming ``where`` when it is missing or not
    an image."""
    return cv2.cvtColor(_read(path, where, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def read_mask(path: Path, where: str, shape: tuple[int, int], image_where: str) -> np.ndarray:
    """The boolean label mask at ``path`` (crack where above half of full scale); it must have
    the photo's ``shape`` (rows, columns)."""
    mask = _read(path, where, cv2.IMREAD_UNCHANGED)
    if mask.ndim == 3:
        # The colour channels only: an alpha channel is opacity, not label.
        mask = mask[..., :3].max(axis=2)
    if mask.shape != tuple(shape):
        _fail(where, f"is {mask.shape[1]}×{mask.shape[0]} px, but {image_where} is "
                     f"{shape[1]}×{shape[0]} px")
    full_scale = 65535 if mask.dtype == np.uint16 else 255
    return mask > full_scale / 2


def join_corners(mask: np.ndarray) -> np.ndarray:
    """Pixels that touch only diagonally are joined through the pixel beside them (see the
    module docstring)."""
    m = np.asarray(mask, bool).copy()
    # Pixels are only ever added, so this ends.
    while True:
        a, b, c, d = m[:-1, :-1], m[:-1, 1:], m[1:, :-1], m[1:, 1:]
        falling = a & d & ~b & ~c
        rising = b & c & ~a & ~d
        if not (falling.any() or rising.any()):
            break
        m[:-1, 1:] |= falling
        m[:-1, :-1] |= rising
    return m


def drop_specks(mask: np.ndarray, min_area_px: float) -> tuple[np.ndarray, tuple[int, ...]]:
    """The mask without its 4-connected crack regions smaller than ``min_area_px``, and the
    areas (pixels) of those dropped."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    areas = stats[1:, cv2.CC_STAT_AREA]
    small = np.flatnonzero(areas < min_area_px) + 1
    if len(small) == 0:
        return mask, ()
    return mask & ~np.isin(labels, small), tuple(int(areas[k - 1]) for k in small)


def _cut_corners(ring: np.ndarray, rounds: int) -> np.ndarray:
    """A closed ring (first point repeated last) after ``rounds`` of Chaikin corner cutting."""
    points = ring[:-1]
    for _ in range(rounds):
        following = np.roll(points, -1, axis=0)
        points = np.stack([0.75 * points + 0.25 * following,
                           0.25 * points + 0.75 * following], axis=1).reshape(-1, 2)
    return np.vstack([points, points[:1]])


def _smooth(polygon: Polygon) -> list[Polygon]:
    smooth = Polygon(_cut_corners(np.asarray(polygon.exterior.coords), OUTLINE_SMOOTHING_ROUNDS),
                     [_cut_corners(np.asarray(r.coords), OUTLINE_SMOOTHING_ROUNDS)
                      for r in polygon.interiors])
    if not smooth.is_valid:
        smooth = shapely.make_valid(smooth)
    smooth = smooth.simplify(OUTLINE_SIMPLIFY_PX, preserve_topology=True)
    parts = list(smooth.geoms) if hasattr(smooth, "geoms") else [smooth]
    return [p for p in parts if isinstance(p, Polygon) and not p.is_empty]


def pixel_polygons(mask: np.ndarray) -> list[Polygon]:
    """The outline of the mask's pixels in pixel-edge coordinates (column, row), smoothed (see
    the module docstring): one polygon (holes kept) per 4-connected region."""
    padded = np.pad(np.asarray(mask, bool), ((0, 0), (1, 1)))
    step = np.diff(padded.astype(np.int8), axis=1)
    # Runs come in row-major order, so the k-th start of a row pairs with its k-th end.
    rows, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)
    if len(rows) == 0:
        return []
    boxes = shapely.box(starts, rows, ends, rows + 1)
    union = shapely.union_all(boxes)
    polygons = list(union.geoms) if isinstance(union, MultiPolygon) else [union]
    return [smooth for p in polygons if isinstance(p, Polygon) and not p.is_empty
            for smooth in _smooth(p)]


@dataclass(frozen=True, eq=False)
class PhotoLayer:
    """A labelled photo placed on the top face: the rectangle it covers (S, metres), its pixels
    and its cleaned crack mask."""

    image_path: Path
    mask_path: Path
    center_m: tuple[float, float]
    size_m: tuple[float, float]
    image: np.ndarray                 # (H, W, 3) RGB uint8
    mask: np.ndarray                  # (H, W) bool, cleaned
    min_area_m2: float                # crack regions smaller than this were dropped …
    dropped_px: tuple[int, ...]       # … and these were their areas (pixels)

    @property
    def shape_px(self) -> tuple[int, int]:
        return self.mask.shape

    @property
    def m_per_px(self) -> tuple[float, float]:
        """Metres per pixel along x (columns) and y (rows)."""
        return self.size_m[0] / self.shape_px[1], self.size_m[1] / self.shape_px[0]

    @property
    def pixel_area_m2(self) -> float:
        return self.m_per_px[0] * self.m_per_px[1]

    def edge_to_S(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Pixel-edge coordinates → (N, 2) points in S."""
        sx, sy = self.m_per_px
        x = self.center_m[0] - self.size_m[0] / 2 + np.asarray(cols, float) * sx
        y = self.center_m[1] + self.size_m[1] / 2 - np.asarray(rows, float) * sy
        return np.stack([x, y], axis=-1)

    def centre_to_S(self, pixels_rc: np.ndarray) -> np.ndarray:
        """Pixel (row, col) centres → (N, 2) points in S."""
        pixels_rc = np.asarray(pixels_rc, float).reshape(-1, 2)
        return self.edge_to_S(pixels_rc[:, 1] + 0.5, pixels_rc[:, 0] + 0.5)

    def _to_S(self, polygon: Polygon) -> Polygon:
        sx, sy = self.m_per_px
        x0 = self.center_m[0] - self.size_m[0] / 2
        y0 = self.center_m[1] + self.size_m[1] / 2
        # Flipping y reverses every ring's direction; orient() restores counter-clockwise shells.
        placed = shapely.affinity.affine_transform(polygon, [sx, 0.0, 0.0, -sy, x0, y0])
        return shapely.geometry.polygon.orient(placed)

    @cached_property
    def regions(self) -> tuple[Polygon, ...]:
        """The crack regions as polygons in S, holes kept."""
        return tuple(self._to_S(p) for p in pixel_polygons(self.mask))

    @cached_property
    def sha256(self) -> str:
        digest = hashlib.sha256()
        for path in (self.image_path, self.mask_path):
            digest.update(path.read_bytes())
        return digest.hexdigest()

    def notes(self, where: str) -> list[str]:
        """One line on the specks dropped from the label, if any (``where``: the spec field)."""
        if not self.dropped_px:
            return []
        area_mm2 = np.array(self.dropped_px) * self.pixel_area_m2 * 1e6
        return [f"{where}.mask: dropped {len(self.dropped_px)} speck(s) smaller than "
                f"{self.min_area_m2 * 1e6:g} mm² (largest {area_mm2.max():.2f} mm², "
                f"{area_mm2.sum():.2f} mm² in all)"]

    def crack_color(self) -> tuple[float, float, float]:
        """The mean colour (RGB 0..1) of the photo's crack pixels."""
        return tuple(round(float(v), 3) for v in self.image[self.mask].mean(axis=0) / 255.0)

    def background_color(self) -> tuple[float, float, float]:
        """The median colour (RGB 0..1) of the photo's pixels off the cracks."""
        return tuple(round(float(v), 3) for v in np.median(self.image[~self.mask], axis=0)
                     / 255.0)

    def centrelines(self) -> list[dict]:
        """Ground truth of the mask's cracks, one record per minimal edge of its skeleton:
        ``centreline_m`` (pixel centres in S), ``widths_m`` (twice the distance to the nearest
        background pixel centre less one pixel, the label's width there), ``length_m`` and
        ``outline`` (polygons in S of the crack pixels nearest to that edge, so the edges'
        outlines tile the regions)."""
        mask = self.mask
        graph = skeleton_graph(thin(mask))
        inside = ndimage.distance_transform_edt(mask)
        m_per_px = float(np.mean(self.m_per_px))

        def width_px(pixels: np.ndarray) -> np.ndarray:
            return np.maximum(2.0 * inside[pixels[:, 0], pixels[:, 1]] - 1.0, 1.0)

        keep = []
        for pixels, (a, b) in zip(graph.edges, graph.edge_nodes):
            kinds = {graph.node_kind[a], graph.node_kind[b]}
            length_px = float(np.linalg.norm(np.diff(pixels, axis=0), axis=1).sum())
            if (a != b and kinds == {KEY_END, KEY_BRANCH}
                    and length_px < SPUR_WIDTHS * width_px(pixels).max()):
                continue
            keep.append(pixels)
        # A region whose skeleton is a single pixel (a small blob) still gets its centre.
        n_regions, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
        covered = {int(labels[p[0][0], p[0][1]]) for p in keep}
        for region in range(1, n_regions):
            if region not in covered:
                rc = np.argwhere(labels == region)
                centre = rc[np.argmin(((rc - rc.mean(axis=0)) ** 2).sum(axis=1))]
                keep.append(centre[None, :])
        owner = np.full(mask.shape, -1, np.int32)
        for i, pixels in enumerate(keep):
            free = owner[pixels[:, 0], pixels[:, 1]] < 0
            owner[pixels[free, 0], pixels[free, 1]] = i
        _, (near_r, near_c) = ndimage.distance_transform_edt(owner < 0, return_indices=True)
        nearest = owner[near_r, near_c]
        records = []
        for i, pixels in enumerate(keep):
            points = self.centre_to_S(pixels)
            outline = [self._to_S(p) for p in pixel_polygons(mask & (nearest == i))]
            records.append({
                "centreline_m": points,
                "widths_m": width_px(pixels) * m_per_px,
                "length_m": float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()),
                "outline": outline})
        return records
