"""The part's top face from the RGB-D depth: a rectangle in the world (metres).

The active method sends the pad along visual cracks; where a crack runs to the part's edge the
pad hangs over that edge, and the gel wrapping round it looks like a crack wall. The passive
raster knows the part it scans; the active method learns it from the camera: depth pixels are
lifted to the world through the believed camera pose, the top face is the level the visual
crack pixels' surroundings lie on (within ``planner.top_face_tolerance_mm`` of their top; the
crack pixels themselves, and round a wide gap some of their surroundings, see into the gap),
its connected region around them (cracks closed) is fitted with the minimum-area rectangle.
Parts are boxes here (``StructureSpec``); a non-rectangular top would need the region's
contour instead. The outline carries the hand-eye error of the camera (≈ 1–2 mm at the part),
which is why its users test bands, not lines. Pure functions.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.math import RigidTransform

from drake_crack.geometry import disc
from drake_crack.scenario import PlannerConfig


# The ring's top: a face a tenth of the ring sees is enough, and noise above it (the depth's σ
# is 0.4 mm at the camera's 0.3 m) stays well inside the tolerance band.
RING_TOP_PERCENTILE = 90.0


def lift_to_world(depth_m: np.ndarray, K: np.ndarray, X_WC: RigidTransform) -> np.ndarray:
    """(H, W, 3) world points of every depth pixel (NaN where the depth is missing)."""
    h, w = depth_m.shape
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    z = np.asarray(depth_m, float)
    p_C = np.stack([(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    return p_C @ R.T + p


def top_face_outline_W(crack_mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                       X_WC: RigidTransform, params: PlannerConfig | None = None
                       ) -> np.ndarray:
    """(4, 3) corners of the top face that carries ``crack_mask``'s pixels, in order round the
    rectangle; (0, 3) when the mask is empty or no depth supports it. The level band, closing and
    ring are the ``top_face_*``/``crack_ring_px`` settings of ``params``."""
    params = params or PlannerConfig()
    p_W = lift_to_world(depth_m, K, X_WC)
    valid = np.isfinite(p_W[..., 2])
    on_crack = np.asarray(crack_mask, bool) & valid
    if not on_crack.any():
        return np.zeros((0, 3))
    near, far = (cv2.dilate(on_crack.astype(np.uint8), disc(r)).astype(bool)
                 for r in params.crack_ring_px)
    ring = far & ~near & valid
    if not ring.any():
        return np.zeros((0, 3))
    ring_z = p_W[..., 2][ring]
    # Ring pixels that see down a gap are not the face (a mask along the middle of a gap wider
    # than the ring: most of its ring is the gap's floor): the face is the ring's top band.
    top = float(np.percentile(ring_z, RING_TOP_PERCENTILE))
    level = float(np.median(ring_z[ring_z >= top - params.top_face_tolerance_mm / 1000.0]))
    with np.errstate(invalid="ignore"):
        face = valid & (np.abs(p_W[..., 2] - level) <= params.top_face_tolerance_mm / 1000.0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.top_face_close_px,
                                                             params.top_face_close_px))
    face = cv2.morphologyEx((face | on_crack).astype(np.uint8), cv2.MORPH_CLOSE, kernel)
    count, labels = cv2.connectedComponents(face, connectivity=8)
    hits = np.bincount(labels[on_crack], minlength=count)
    hits[0] = 0
    region = (labels == int(np.argmax(hits))) & valid
    xy = p_W[region][:, :2].astype(np.float32)
    if len(xy) < 3:
        return np.zeros((0, 3))
    corners = cv2.boxPoints(cv2.minAreaRect(xy))
    return np.column_stack([corners, np.full(4, level)])


def distance_to_outline(points_W: np.ndarray, outline_W: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance (m) of each point to the nearest side of the outline polygon, and
    that side's unit direction (N, 2). Inside or outside alike: both are near the edge."""
    a = outline_W[:, :2]
    b = np.roll(a, -1, axis=0)
    d = b - a
    length2 = np.maximum(np.einsum("kj,kj->k", d, d), 1e-18)
    q = np.asarray(points_W, float)[:, None, :2]
    t = np.clip(np.einsum("nkj,kj->nk", q - a[None], d) / length2, 0.0, 1.0)
    gap = np.linalg.norm(q - (a[None] + t[..., None] * d[None]), axis=2)
    side = np.argmin(gap, axis=1)
    direction = d[side] / np.sqrt(length2[side])[:, None]
    return gap[np.arange(len(q)), side], direction


def inside_outline(points_W: np.ndarray, outline_W: np.ndarray) -> np.ndarray:
    """(N,) bool: whether each world point (N, 3) lies within the top face's outline (seen
    from above; the outline is convex, a rectangle). No outline: none does."""
    points_W = np.asarray(points_W, float).reshape(-1, 3)
    if len(outline_W) < 3:
        return np.zeros(len(points_W), bool)
    a = np.asarray(outline_W, float)[:, :2]
    d = np.roll(a, -1, axis=0) - a
    q = points_W[:, None, :2] - a[None]
    cross = d[None, :, 0] * q[..., 1] - d[None, :, 1] * q[..., 0]
    # Inside a convex polygon a point lies on the same side of every side.
    return (cross >= 0).all(axis=1) | (cross <= 0).all(axis=1)


def segment_leaves_outline(p_a_W: np.ndarray, p_b_W: np.ndarray, outline_W: np.ndarray) -> bool:
    """Whether the segment between two world points leaves the top face's outline (seen from
    above). The outline is convex (a rectangle), so the segment stays on the face exactly when
    both ends do. No outline (nothing to test against): False."""
    if len(outline_W) < 3:
        return False
    return not inside_outline(np.array([p_a_W, p_b_W], float), outline_W).all()
