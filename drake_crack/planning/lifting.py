"""Lifting image pixels to world points on the structure's surface through the depth image.

A crack pixel's own depth is useless (the camera sees into the gap, or has a hole there), so each
pixel is lifted onto a plane fitted to the valid, non-crack depth around it. The depth is fitted
as a plane z(u, v) over a square window by least squares from box-filtered moments (constant time
per pixel); where the window holds too few valid points, or only a strip of them along a hole, the
pixels fall back to explicit 3-D plane fits over windows that double in size, and at last to the
plane of all valid depth. An explicit fit is the window's consensus plane: a window reaching over a
part's edge holds the floor beyond it too, ten millimetres down, and a least-squares plane through
both tilts by tens of degrees (trimming its outliers afterwards keeps the tilt, since every
residual is large); of planes through three of the window's points, each refitted to the points
within ``inlier_m`` of it, the one its points' depth lies closest to (squared differences, capped
at ``inlier_m``) does not, and is refitted twice more the same way. Box fits whose depth strays
from their plane by more than half that band (RMS) take the explicit fits. The same plane gives the
surface normal, which orients the sensor (the paper's future work: tilted and curved surfaces
touched perpendicularly). All distances the planner uses are world-frame distances between lifted
points, as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from drake_crack.scenario import PlannerConfig


# Below this many pixels explicit per-pixel fits are cheaper than image-wide window sums.
EXPLICIT_FIT_MAX_PIXELS = 400
# Candidate planes per window for the consensus fit: with a quarter of a window on another
# surface, the chance that none of 32 triples lies wholly on the main one is 0.58³² ≈ 3e-8.
CONSENSUS_CANDIDATES = 32


class DepthError(ValueError):
    """Depth that cannot support lifting (all missing, wrong shape)."""


@dataclass(frozen=True)
class LiftedPoints:
    p_W: np.ndarray                # (N, 3) metres, world
    n_W: np.ndarray                # (N, 3) outward surface normal (towards the camera side)


def _rays(pixels_rc: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Unit-depth rays (z = 1) in the camera frame for (row, col) pixels."""
    u, v = pixels_rc[:, 1].astype(float), pixels_rc[:, 0].astype(float)
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=1)


def lift_pixels(pixels_rc: np.ndarray, depth_m: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                exclude: np.ndarray | None = None, params: PlannerConfig | None = None,
                window_px: int | None = None) -> LiftedPoints:
    """World points and normals for (row, col) pixels, from planes fitted over a square window
    (``params.depth_window_px`` unless given; the windows and inlier band of ``params``, the
    scenario's ``planner``). ``exclude`` (bool image) marks depth not to fit to (the crack mask).
    Missing depth is NaN (or ≤ 0)."""
    params = params or PlannerConfig()
    inlier_m = params.depth_inlier_mm / 1000.0
    depth = np.asarray(depth_m, float)
    valid = np.isfinite(depth) & (depth > 0)
    if exclude is not None:
        if exclude.shape != depth.shape:
            raise DepthError(f"depth_m: shape {depth.shape} differs from the mask's "
                             f"{exclude.shape}")
        valid &= ~np.asarray(exclude, bool)
    if not valid.any():
        raise DepthError("depth_m: no valid depth outside the crack mask (all missing)")
    pixels_rc = np.asarray(pixels_rc, int).reshape(-1, 2)
    p_C = np.zeros((len(pixels_rc), 3))
    n_C = np.zeros((len(pixels_rc), 3))
    if len(pixels_rc) == 0:
        return LiftedPoints(p_W=p_C, n_W=n_C)
    half = (window_px or params.depth_window_px) // 2
    if len(pixels_rc) >= EXPLICIT_FIT_MAX_PIXELS:
        # Many pixels: least-squares depth planes z(u, v) from window sums, O(1) per pixel.
        z, dz_du, dz_dv, ok, rms = _box_plane_fits(pixels_rc, depth, valid, half,
                                                   params.min_window_points)
        # Depth spread wider than the inlier band is another surface in the window (a part's
        # edge): those pixels take the consensus fits below.
        ok &= rms <= inlier_m / 2
        rays = _rays(pixels_rc[ok], K)
        p_C[ok] = rays * z[ok, None]
        n_C[ok] = _normals_from_depth_plane(rays, z[ok], dz_du[ok], dz_dv[ok], K)
        todo = np.nonzero(~ok)[0]
        half *= 2
    else:
        todo = np.arange(len(pixels_rc))
    # Few pixels, or holes in the depth around them: explicit fits over growing windows.
    while len(todo):
        if 2 * half + 1 > params.max_depth_window_px:
            # Too little depth anywhere near: fall back to the plane of all valid depth.
            normal, offset = _global_plane(depth, valid, K)
            rays = _rays(pixels_rc[todo], K)
            p_C[todo] = rays * (-offset / (rays @ normal))[:, None]
            n_C[todo] = normal
            break
        planes, fitted = _fit_planes(pixels_rc[todo], depth, valid, K, half,
                                     params.min_window_points, inlier_m)
        half *= 2
        done = todo[fitted]
        normal, offset = planes[fitted, :3], planes[fitted, 3]
        rays = _rays(pixels_rc[done], K)
        p_C[done] = rays * (-offset / np.einsum("ij,ij->i", normal, rays))[:, None]
        n_C[done] = normal
        todo = todo[~fitted]
    R = X_WC.rotation().matrix()
    return LiftedPoints(p_W=p_C @ R.T + X_WC.translation(), n_W=n_C @ R.T)


def _box_plane_fits(pixels_rc: np.ndarray, depth: np.ndarray, valid: np.ndarray, half: int,
                    min_points: int):
    """Per pixel, the least-squares plane z = a + b·du + c·dv over the valid depth in a
    (2·half + 1)² window, from box filters of the moments (computed on the pixels' bounding box
    only). Returns a (depth at the pixel), b, c, which pixels had enough, well spread points, and
    the depth's RMS residual about each plane."""
    import cv2

    h, w = depth.shape
    r0, c0 = max(pixels_rc[:, 0].min() - half, 0), max(pixels_rc[:, 1].min() - half, 0)
    r1, c1 = min(pixels_rc[:, 0].max() + half + 1, h), min(pixels_rc[:, 1].max() + half + 1, w)
    box = valid[r0:r1, c0:c1]
    m = box.astype(np.float32)
    # Depth about its mean keeps the squared residual, a difference of large sums, exact enough.
    z0 = float(depth[r0:r1, c0:c1][box].mean()) if box.any() else 0.0
    z = np.where(box, depth[r0:r1, c0:c1] - z0, 0.0).astype(np.float32)
    row_mean, col_mean = pixels_rc[:, 0].mean(), pixels_rc[:, 1].mean()
    rows = (np.arange(r0, r1, dtype=np.float32) - np.float32(row_mean))[:, None]
    cols = (np.arange(c0, c1, dtype=np.float32) - np.float32(col_mean))[None, :]
    pr, pc = pixels_rc[:, 0] - r0, pixels_rc[:, 1] - c0
    # Window sums from integral images (accumulated in float64), read only at the pixels.
    top, bottom = np.clip(pr - half, 0, r1 - r0), np.clip(pr + half + 1, 0, r1 - r0)
    left, right = np.clip(pc - half, 0, c1 - c0), np.clip(pc + half + 1, 0, c1 - c0)

    def window_sum(image):
        ii = cv2.integral(np.ascontiguousarray(image), sdepth=cv2.CV_64F)
        return ii[bottom, right] - ii[top, right] - ii[bottom, left] + ii[top, left]

    mu, mv = m * cols, m * rows
    zu, zv = z * cols, z * rows
    S = {"1": window_sum(m), "u": window_sum(mu), "v": window_sum(mv),
         "uu": window_sum(mu * cols), "uv": window_sum(mu * rows), "vv": window_sum(mv * rows),
         "z": window_sum(z), "zu": window_sum(zu), "zv": window_sum(zv), "zz": window_sum(z * z)}
    u0, v0 = pixels_rc[:, 1] - col_mean, pixels_rc[:, 0] - row_mean
    n = S["1"]
    # Moments about the pixel itself: du = u − u0, dv = v − v0.
    su, sv = S["u"] - u0 * n, S["v"] - v0 * n
    suu = S["uu"] - 2 * u0 * S["u"] + u0**2 * n
    svv = S["vv"] - 2 * v0 * S["v"] + v0**2 * n
    suv = S["uv"] - u0 * S["v"] - v0 * S["u"] + u0 * v0 * n
    szu, szv = S["zu"] - u0 * S["z"], S["zv"] - v0 * S["z"]
    A = np.stack([np.stack([n, su, sv], -1), np.stack([su, suu, suv], -1),
                  np.stack([sv, suv, svv], -1)], -2)
    rhs = np.stack([S["z"], szu, szv], -1)
    safe = np.maximum(n, 1)
    cov = np.stack([np.stack([suu / safe - (su / safe) ** 2, suv / safe - su * sv / safe**2], -1),
                    np.stack([suv / safe - su * sv / safe**2, svv / safe - (sv / safe) ** 2], -1)],
                   -2)
    spread = np.linalg.eigvalsh(cov)[:, 0]
    ok = (n >= min_points) & (spread >= 0.2 * (2 * half + 1) ** 2 / 12.0)
    solution = np.zeros((len(pixels_rc), 3))
    if ok.any():
        solution[ok] = np.linalg.solve(A[ok], rhs[ok][..., None])[..., 0]
    rms = np.sqrt(np.maximum(S["zz"] - np.einsum("ni,ni->n", solution, rhs), 0.0) / safe)
    return solution[:, 0] + z0, solution[:, 1], solution[:, 2], ok, rms


def _normals_from_depth_plane(rays: np.ndarray, z: np.ndarray, dz_du: np.ndarray,
                              dz_dv: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Unit normals (towards the camera) of the surface P(u, v) = z(u, v)·K⁻¹[u, v, 1]."""
    P_u = dz_du[:, None] * rays + z[:, None] * np.array([1.0 / K[0, 0], 0.0, 0.0])
    P_v = dz_dv[:, None] * rays + z[:, None] * np.array([0.0, 1.0 / K[1, 1], 0.0])
    normal = np.cross(P_u, P_v)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return normal * np.where(normal[:, 2] > 0, -1.0, 1.0)[:, None]


def _fit_planes(pixels_rc: np.ndarray, depth: np.ndarray, valid: np.ndarray, K: np.ndarray,
                half: int, min_points: int, inlier_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Consensus planes (n, d) with n·p + d = 0, n towards the camera, fitted around each pixel;
    and which pixels had at least ``min_points`` valid points."""
    h, w = depth.shape
    offsets = np.arange(-half, half + 1)
    step = max(1, round((2 * half + 1) / 15))  # windows are subsampled to about 15×15 points
    offsets = offsets[::step]
    dr, dc = np.meshgrid(offsets, offsets, indexing="ij")
    rows = np.clip(pixels_rc[:, :1] + dr.ravel()[None], 0, h - 1)
    cols = np.clip(pixels_rc[:, 1:] + dc.ravel()[None], 0, w - 1)
    z = depth[rows, cols]
    good = valid[rows, cols]
    counts = good.sum(axis=1)
    # Enough points, and spread over the window in both directions: a strip of points along a
    # hole's edge would let the plane roll about it.
    g = good.astype(float)
    n = np.maximum(counts, 1)
    off = np.stack([np.broadcast_to(dr.ravel(), g.shape), np.broadcast_to(dc.ravel(), g.shape)],
                   axis=2).astype(float)
    mean = (off * g[..., None]).sum(axis=1) / n[:, None]
    centred = (off - mean[:, None]) * np.sqrt(g)[..., None]
    spread = np.linalg.eigvalsh(np.einsum("nki,nkj->nij", centred, centred) / n[:, None, None])
    uniform_variance = (2 * half + 1) ** 2 / 12.0
    ok = (counts >= min_points) & (spread[:, 0] >= 0.2 * uniform_variance)
    planes = np.zeros((len(pixels_rc), 4))
    if not ok.any():
        return planes, ok
    u, v = cols[ok].astype(float), rows[ok].astype(float)
    zz, gg = np.where(good[ok], z[ok], 0.0), good[ok].astype(float)
    pts = np.stack([(u - K[0, 2]) / K[0, 0] * zz, (v - K[1, 2]) / K[1, 1] * zz, zz], axis=2)
    normal, offset = _consensus_planes(pts, gg > 0, inlier_m)
    planes[ok, :3], planes[ok, 3] = normal, offset
    return planes, ok


def _consensus_planes(pts: np.ndarray, good: np.ndarray, inlier_m: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Per window of ``pts`` (N, P, 3, camera frame; ``good`` (N, P) marks the valid ones, at
    least three), the best of planes through three valid points, each first refitted by least
    squares to its points within ``inlier_m`` of it in depth; the best refitted twice more the
    same way. Residuals are in depth, where the camera's noise is: measured square to the plane,
    a steep ramp from the top face down to the floor passes within millimetres of both. Best is
    the least truncated squared residual, Σ min(r², inlier_m²), not the most inliers: a ramp can
    hold as many points within the band as the top face alone, but spread across it, where the
    top face's lie close. Candidates are compared refitted: a plane through three points of
    1 mm-quantised depth is itself a few degrees off its surface, and with the floor past a
    part's edge in two fifths of the window such a triple on the top face cost more than a ramp
    through both (29° off, in ``tests/test_planning.py``'s view over an edge). Triples are drawn
    with a fixed seed: the same depth gives the same planes."""
    rng = np.random.default_rng(0)
    keys = rng.random((len(pts), CONSENSUS_CANDIDATES, pts.shape[1]))
    keys[~np.broadcast_to(good[:, None, :], keys.shape)] = np.inf
    triples = np.take_along_axis(pts[:, None], np.argpartition(keys, 2, axis=2)[..., :3, None],
                                 axis=2)                                   # (N, C, 3, 3)
    normal = np.cross(triples[:, :, 1] - triples[:, :, 0], triples[:, :, 2] - triples[:, :, 0])
    length = np.linalg.norm(normal, axis=2, keepdims=True)
    normal = normal / np.maximum(length, 1e-18)
    offset = -np.einsum("nci,nci->nc", normal, triples[:, :, 0])
    inliers = good[:, None, :] & (_depth_residual(pts[:, None], normal, offset) <= inlier_m)
    normal, offset = _weighted_planes(pts, inliers)
    residual = _depth_residual(pts[:, None], normal, offset)               # (N, C, P)
    cost = np.sum(good[:, None, :] * np.minimum(residual, inlier_m) ** 2, axis=2)
    cost[length[..., 0] < 1e-12] = np.inf              # collinear triples are no plane
    best = np.argmin(cost, axis=1)
    inliers = good & (residual[np.arange(len(pts)), best] <= inlier_m)
    for _ in range(2):
        normal, offset = _weighted_plane(pts, inliers.astype(float))
        inliers = good & (_depth_residual(pts, normal, offset) <= inlier_m)
    return normal, offset


def _weighted_planes(pts: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares planes (N, C, 3) normals and (N, C) offsets, normals towards the camera (the
    camera looks along +z_C; the visible side faces −z_C), through each window's ``pts``
    (N, P, 3) weighted by each of its C ``weights`` (N, C, P; a candidate's inliers), from their
    moments (the windows' points are not copied per weighting)."""
    # About the window's mean used point, so that the moments' difference keeps its digits.
    used = (weights > 0).any(axis=1)[..., None]
    origin = (pts * used).sum(axis=1, keepdims=True) / np.maximum(used.sum(axis=1), 1)[:, None]
    local = pts - origin
    weight = weights.astype(float)
    count = np.maximum(weight.sum(axis=2), 1e-12)[..., None]
    centroid = weight @ local / count                                      # (N, C, 3)
    outer = (local[..., :, None] * local[..., None, :]).reshape(*local.shape[:2], 9)
    cov = ((weight @ outer) / count).reshape(*weight.shape[:2], 3, 3) \
        - centroid[..., :, None] * centroid[..., None, :]
    _, vectors = np.linalg.eigh(cov)
    normal = vectors[..., 0]
    normal *= np.where(normal[..., 2] > 0, -1.0, 1.0)[..., None]
    offset = -np.einsum("nci,nci->nc", normal, centroid + origin)
    return normal, offset


def _depth_residual(pts: np.ndarray, normal: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """|Depth of each point − depth of the plane there| along the camera's z, (…, P); a plane
    seen edge-on has a huge one everywhere."""
    n_z = np.maximum(np.abs(normal[..., 2]), 1e-9)
    return np.abs(np.einsum("...pi,...i->...p", pts, normal) + offset[..., None]) / n_z[..., None]


def _global_plane(depth: np.ndarray, valid: np.ndarray, K: np.ndarray,
                  max_points: int = 20000) -> tuple[np.ndarray, float]:
    rows, cols = np.nonzero(valid)
    pick = np.linspace(0, len(rows) - 1, min(len(rows), max_points)).astype(int)
    rows, cols = rows[pick], cols[pick]
    z = depth[rows, cols]
    pts = np.stack([(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z, z], axis=1)
    if len(pts) < 3:
        raise DepthError(f"depth_m: only {len(pts)} valid depth pixels, a plane needs 3")
    normal, offset = _weighted_plane(pts[None], np.ones((1, len(pts))))
    return normal[0], float(offset[0])


def _weighted_plane(pts: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares plane of each window's ``pts`` (N, P, 3) under ``weights`` (N, P)."""
    normal, offset = _weighted_planes(pts, weights[:, None, :])
    return normal[:, 0], offset[:, 0]
