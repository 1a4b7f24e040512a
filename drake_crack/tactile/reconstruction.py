"""World-frame crack reconstruction from tactile masks (paper Sec. III-B).

Each crack pixel (u, v) of a touch's tactile mask is a point on the gel surface, modelled as a
plane in front of the webcam: P_C = Z · K⁻¹ [u, v, 1]. The paper takes Z = Z_c, the undeformed
gel; but a press pushes the gel in by δ, and the surface touched lies at Z_c − δ — with δ ≈ 0.3 mm
at 5–8 N that is the largest error of the flat-gel model (in depth, and a 1.5 % magnification
sideways). So δ is estimated from the press force at the capture and the gel's calibrated
stiffness (``GelSightGeometry.gel_stiffness_N_per_m``), for the share of the pad that rests on
the surface (``supported_share``: over a gap only the rims carry the force, and the gel goes
deeper — 0.2–0.5 mm more over a 5–8 mm gap, which put the walls that far below the top face),
and Z = Z_c − δ. It goes to the world
through the touch's measured flange pose and the believed webcam mounting:
P_W = X_WE · X_EC · P_C.

Per touch the mask gives its boundary (the crack outline; where the view's border cuts a crack,
the cut is not outline) and its skeleton (``drake_crack.regions``: the rule every method's
reconstruction follows) with the local width (twice the distance from the skeleton to the
boundary, in gel-plane pixels of 14 mm / 640; points near a junction are marked,
``junction_points``, and each has its direction, ``skeleton_tangents``). All touches are merged
into world points; ``crack_polylines`` orders an edge's centreline points along the planned
edge. A pad that hangs over the part's edge may show that edge as crack-like; given
the visual edges the touch was sent to check (``near_W``), crack regions with no pixel within
``association_m`` of them are left out, and so are regions lying along the part's outline as the
camera saw it (``lies_along_outline``; the outline is the plan's, from the depth image). Where
a crack runs off the part, its region and the network's marks along the edge's rim are one, so
the edge is also found where the touch felt it (``felt_part_edge``: the straight rim across the
view near that outline) and the mask is cut there (``clip_beyond_edge``). A
region felt by one touch that another touch pressed and did not feel is the network's, not the
structure's (``drop_contradicted_regions``). Flat gel beside one wall only
(``tactile.wide_gap``) is a gap wider than the view where it lies on the part away from that
outline (``one_wall_gaps``), the part's edge elsewhere; such a region gives its wall, and no
centreline or width (the gap's middle is out of view). Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from drake_crack.planning.part_outline import distance_to_outline, inside_outline
from drake_crack.regions import region_centreline, region_outline
from drake_crack.skeleton import skeleton_graph
from drake_crack.station.gelsight import GELSIGHT, GelSightGeometry, webcam_K
from drake_crack.tactile.rims import departure, line_pixels, same_line, straight_rims
from drake_crack.geometry import disc, project_points

# Crack regions smaller than this (pixels) in a tactile mask are speckle, not cracks.
MIN_REGION_PX = 30
# A rim the crack mask runs along for this share of its length is a crack's wall.
WALL_ALONG_SHARE = 0.5
# Skeleton points within this many times a junction's inscribed radius of a branch point measure
# the junction, not a branch: the circle there touches both branches' walls, and a branch's
# skeleton sees the other branch's body for about the two half-widths.
JUNCTION_REACH = 2.0
# A skeleton point's direction is the principal axis of the skeleton pixels in a window this
# many pixels each way (0.35 mm): long enough to see past a pixel staircase, short enough to
# follow a crack's bends.
TANGENT_WINDOW_PX = 8
# A touch's supported share is read off its crack mask, which marks the rims round a gap too;
# under this share (a view three-quarters over a gap) it says more of the mask than of the gel,
# and the depth is pushed no deeper.
MIN_SUPPORTED_SHARE = 0.25


@dataclass
class TouchReconstruction:
    """One touch, in the world frame (metres)."""

    outline_W: np.ndarray              # (N, 3) boundary points of the crack regions
    centreline_W: np.ndarray           # (M, 3) skeleton points
    width_m: np.ndarray                # (M,) local width at each skeleton point
    region_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # crack pixels
    corners_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # the view's
    at_junction: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (M,) see
    # ``junction_points``: their width is the junction's, not a branch's
    tangent_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (M, 3) unit,
    # the skeleton's direction at each point (``skeleton_tangents``; its sign is arbitrary)


@dataclass
class Reconstruction:
    outline_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    centreline_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    width_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    touches: int = 0
    centreline_touch: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (M,) index
    at_junction: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))      # (M,)
    tangent_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))         # (M, 3)


def pixels_to_webcam(pixels_rc: np.ndarray, geometry: GelSightGeometry = GELSIGHT,
                     depth_m: float = 0.0) -> np.ndarray:
    """(row, col) tactile pixels → points on the pressed gel surface, ``depth_m`` nearer than
    the undeformed gel plane, in the webcam frame (metres)."""
    K = webcam_K(geometry)
    uv1 = np.column_stack([pixels_rc[:, 1], pixels_rc[:, 0], np.ones(len(pixels_rc))])
    return (geometry.Z_c_m - depth_m) * (uv1 @ np.linalg.inv(K).T)


def lies_along_outline(region_W: np.ndarray, part_outline_W: np.ndarray, band_m: float,
                       parallel_deg: float) -> bool:
    """Whether a felt region (its world points) is the part's edge seen through an overhanging
    pad: its points lie (median) within ``band_m`` of the outline and its long axis runs within
    ``parallel_deg`` of the nearest side. A crack running towards the edge does not; one that
    reaches the band merges with it into one region, which goes or stays whole, as its points
    mostly lie."""
    if len(region_W) < 2 or len(part_outline_W) < 3:
        return False
    gap, side = distance_to_outline(region_W, part_outline_W)
    if np.median(gap) > band_m:
        return False
    xy = region_W[:, :2] - region_W[:, :2].mean(axis=0)
    axis = np.linalg.eigh(xy.T @ xy)[1][:, -1]
    along = np.median(np.abs(side @ axis))
    return bool(along >= np.cos(np.radians(parallel_deg)))


def felt_part_edge(image: np.ndarray | None, mask: np.ndarray, X_WC: RigidTransform,
                   part_outline_W: np.ndarray, band_m: float, parallel_deg: float,
                   min_deviation: float, min_votes_fraction: float, min_span: float,
                   wrap_px: float, geometry: GelSightGeometry = GELSIGHT
                   ) -> tuple[float, float, float] | None:
    """The part's edge as the touch felt it, or None. Returned as ``(cos θ, sin θ, ρ)`` with
    col·cos θ + row·sin θ − ρ > 0 on the part's side (pixels).

    Candidates are the straight rims of the tactile image (``tactile.rims.straight_rims``:
    where it departs from its own blur by more than ``min_deviation``) running across at least
    ``min_votes_fraction`` of the view's short side, lying (median) within ``band_m`` of the
    outline the camera saw and within ``parallel_deg`` of its nearest side. A crack's wall is
    such a rim too; the edge's runs across the whole view (rim on at least ``min_span`` of the
    line's length in view), a wall's only as far as the crack runs straight, and the crack mask runs along a wall (within
    ``wrap_px``) over ``WALL_ALONG_SHARE`` of its length or more. Of what is left, the rim
    farthest out is the edge: past the part's edge there is nothing to feel. The camera's
    outline is off by the hand-eye error and its own fit (2–4 mm measured at a part's far
    side); the felt rim is where the edge is, to a few gel pixels."""
    if image is None or len(part_outline_W) < 3:
        return None
    shape = mask.shape
    rims, lines = straight_rims(departure(image), min_deviation, min_votes_fraction)
    if not lines:
        return None
    K = webcam_K(geometry)
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    centre_C = X_WC.inverse().multiply(part_outline_W.mean(axis=0))
    centre_px = K @ centre_C / centre_C[2]
    near_crack = cv2.dilate(np.asarray(mask, np.uint8),
                            np.ones((2 * int(wrap_px) + 1,) * 2, np.uint8)).astype(bool)
    rims_found = []                   # (ρ, θ) of each rim near the outline, strongest first
    for rho, theta in lines:
        pixels = line_pixels(rho, theta, shape)
        if len(pixels) < 2:
            continue
        points_W = pixels_to_webcam(pixels, geometry) @ R.T + p
        gap, side = distance_to_outline(points_W, part_outline_W)
        direction = points_W[-1, :2] - points_W[0, :2]
        direction /= np.linalg.norm(direction)
        if (np.median(gap) > band_m or np.median(np.abs(side @ direction))
                < np.cos(np.radians(parallel_deg))):
            continue
        rims_found.append((float(rho), float(theta)))
    best, best_out = None, -np.inf
    for rho, theta in rims_found:
        # Rims of other sides of the part (a corner in view) are not this side's.
        if same_line(rho, theta, *rims_found[0], max_offset_px=np.inf) is None:
            continue
        c, s = np.cos(theta), np.sin(theta)
        rows, cols = np.round(line_pixels(rho, theta, shape)).astype(int).T
        if (rims[rows, cols].mean() < min_span
                or near_crack[rows, cols].mean() >= WALL_ALONG_SHARE):
            continue
        sign = 1.0 if centre_px[0] * c + centre_px[1] * s - rho >= 0 else -1.0
        # How far out this rim lies: its distance from the part's centre (pixels).
        out = sign * (centre_px[0] * c + centre_px[1] * s - rho)
        if out > best_out:
            best, best_out = (sign * c, sign * s, sign * rho), out
    return best


def clip_beyond_edge(mask: np.ndarray, edge: tuple[float, float, float], margin_px: float
                     ) -> np.ndarray:
    """The mask less what lies beyond the felt edge (``felt_part_edge``) or within
    ``margin_px`` inside it: the gel wrapping over the edge, which the network may mark where a
    crack reaches it."""
    c, s, rho = edge
    rows, cols = np.indices(mask.shape)
    return np.asarray(mask, bool) & (cols * c + rows * s - rho > margin_px)


def supported_share(mask: np.ndarray, one_wall: np.ndarray | None = None,
                    geometry: GelSightGeometry = GELSIGHT) -> float:
    """The share of the pad resting on the surface (``press_depth_m``), read off a touch's
    view as segmented: all but its crack ``mask`` and ``one_wall`` regions (the gel over a
    crack, a gap or past the part's edge; over a narrow crack the mask's rims rest on the part,
    so it reads a little low). The pad reaches ``pad_margin_m`` past the view on every side,
    unseen; there each border pixel of the view is carried straight on (a gap across the view
    goes on across the margins, the rims beside it rest on the part). At least
    ``MIN_SUPPORTED_SHARE``."""
    unsupported = np.asarray(mask, bool)
    if one_wall is not None:
        unsupported = unsupported | one_wall
    margin_px = int(round(geometry.pad_margin_m / geometry.pixel_m))
    share = 1.0 - float(np.pad(unsupported, margin_px, mode="edge").mean())
    return max(share, MIN_SUPPORTED_SHARE)


def one_wall_gaps(one_wall: np.ndarray, X_WC: RigidTransform, depth_m: float,
                  part_outline_W: np.ndarray, band_m: float,
                  geometry: GelSightGeometry = GELSIGHT) -> np.ndarray:
    """The regions of ``one_wall`` (flat gel the gel falls into from one side only,
    ``tactile.wide_gap.WideGaps.one_wall``) that are gaps: every point of the region on the part
    (inside ``part_outline_W``, the top face as the camera saw it) and farther than ``band_m``
    from its outline. The others are the gel hanging past the part's edge."""
    one_wall = np.asarray(one_wall, bool)
    kept = np.zeros_like(one_wall)
    if len(part_outline_W) < 3 or not one_wall.any():
        return kept
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    count, labels = cv2.connectedComponents(one_wall.astype(np.uint8), connectivity=8)
    for label in range(1, count):
        region = labels == label
        points_W = pixels_to_webcam(np.argwhere(region).astype(float), geometry, depth_m) @ R.T + p
        gap, _ = distance_to_outline(points_W, part_outline_W)
        if inside_outline(points_W, part_outline_W).all() and gap.min() > band_m:
            kept |= region
    return kept


def crack_regions(mask: np.ndarray, X_WE: RigidTransform, X_EC: RigidTransform,
                  geometry: GelSightGeometry = GELSIGHT, press_force_N: float = 0.0,
                  near_W: np.ndarray | None = None, association_m: float = 0.003,
                  part_outline_W: np.ndarray | None = None, edge_band_m: float = 0.004,
                  edge_parallel_deg: float = 20.0, supported_share: float = 1.0) -> np.ndarray:
    """The tactile mask's regions that are cracks: not speckle (``MIN_REGION_PX``), within
    ``association_m`` of ``near_W`` (N, 3; the visual edges the touch checks, None: any) and not
    lying along ``part_outline_W`` (K, 3; the part's top face as the camera saw it, None or
    empty: no test; ``lies_along_outline``). ``supported_share``: of the pad on the surface,
    for its depth (``supported_share``)."""
    mask = np.asarray(mask, bool)
    X_WC = X_WE @ X_EC
    depth = geometry.press_depth_m(press_force_N, supported_share)
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
    keep = np.zeros(count, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= MIN_REGION_PX
    tree = cKDTree(np.asarray(near_W, float)) if near_W is not None and len(near_W) else None
    has_outline = part_outline_W is not None and len(part_outline_W) >= 3
    if (tree is not None or has_outline) and keep.any():
        for label in np.nonzero(keep)[0]:
            pixels = np.argwhere(labels == label)[::4].astype(float)
            points_W = pixels_to_webcam(pixels, geometry, depth) @ R.T + p
            if tree is not None:
                keep[label] = tree.query(points_W)[0].min() <= association_m
            if keep[label] and has_outline:
                keep[label] = not lies_along_outline(points_W, part_outline_W, edge_band_m,
                                                     edge_parallel_deg)
    return keep[labels]


def _felt_share(p_W: np.ndarray, X_CW: RigidTransform, near_crack: np.ndarray, K: np.ndarray,
                margin_px: int, covered_fraction: float) -> float | None:
    """The share of world points ``p_W`` a touch (its webcam pose ``X_CW``, its crack pixels
    grown by the tolerance ``near_crack``) felt as crack; None when too few lie in its view."""
    h, w = near_crack.shape
    u, v = project_points(X_CW.multiply(p_W.T).T, K).T
    inside = (u >= margin_px) & (u < w - margin_px) & (v >= margin_px) & (v < h - margin_px)
    if inside.mean() < covered_fraction:
        return None
    return float(near_crack[np.round(v[inside]).astype(int), np.round(u[inside]).astype(int)].mean())


def drop_contradicted_regions(masks: list[np.ndarray], X_WC: list[RigidTransform],
                              depth_m: list[float], geometry: GelSightGeometry = GELSIGHT,
                              margin_px: int = 20, tolerance_px: int = 15,
                              covered_fraction: float = 0.5, felt_fraction: float = 0.2
                              ) -> list[np.ndarray]:
    """The touches' masks less the regions no other touch confirms and another contradicts.

    Touch j *covers* a region of touch i when at least ``covered_fraction`` of the region's
    points fall in j's view, ``margin_px`` in from its border; it *felt* the region when at
    least ``felt_fraction`` of those lie within ``tolerance_px`` of j's crack pixels. A region
    some covering touch did not feel and none felt is dropped. Touches overlap along an edge
    (the spacing is 4/5 of the view) and more round junctions, so most crack is pressed twice,
    while the network's false regions (a blob beside a junction, up to 3 mm off the crack) come
    from one image. Touches are registered through their measured flange poses and webcam
    frames ``X_WC`` (the same believed mounting for all), points on the gel pressed in by
    ``depth_m``: the relative error is the arm's repeatability, well inside ``tolerance_px``
    (0.33 mm). A region seen by a single touch, or covered by none, stays."""
    K = webcam_K(geometry)
    reach_m = np.hypot(geometry.view_width_m, geometry.view_height_m)  # farther: no overlap
    near_crack = [cv2.dilate(np.asarray(m, np.uint8), disc(tolerance_px)).astype(bool)
                  for m in masks]
    X_CW = [X.inverse() for X in X_WC]
    out = []
    for i, mask in enumerate(masks):
        mask = np.asarray(mask, bool)
        others = [j for j in range(len(masks)) if j != i and np.linalg.norm(
            X_WC[j].translation() - X_WC[i].translation()) < reach_m]
        if not mask.any() or not others:
            out.append(mask)
            continue
        count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
        keep = np.ones(count, bool)
        keep[0] = False
        for label in range(1, count):
            pixels = np.argwhere(labels == label)[::4].astype(float)
            p_W = X_WC[i].multiply(pixels_to_webcam(pixels, geometry, depth_m[i]).T).T
            shares = [_felt_share(p_W, X_CW[j], near_crack[j], K, margin_px, covered_fraction)
                      for j in others]
            shares = [f for f in shares if f is not None]
            keep[label] = not shares or max(shares) >= felt_fraction
        out.append(keep[labels])
    return out


def junction_points(skeleton: np.ndarray, distance_px: np.ndarray) -> np.ndarray:
    """The skeleton pixels near a branch point of the skeleton's graph
    (``drake_crack.skeleton.skeleton_graph``): within ``JUNCTION_REACH`` times the branch
    point's distance to the mask's boundary (``distance_px``, the distance transform) of it."""
    skeleton = np.asarray(skeleton, bool)
    graph = skeleton_graph(skeleton)
    near = np.zeros(skeleton.shape, np.uint8)
    for node in graph.branch_points:
        r, c = graph.nodes[node]
        cv2.circle(near, (int(c), int(r)), int(np.ceil(JUNCTION_REACH * distance_px[r, c])), 1,
                   -1)
    return skeleton & (near > 0)


def skeleton_tangents(skeleton: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The unit direction (d_row, d_col) of the skeleton at its pixels ``rows, cols``: the
    principal axis of the skeleton pixels within ``TANGENT_WINDOW_PX`` (box moments)."""
    image = np.asarray(skeleton, np.float64)
    r, c = np.mgrid[:image.shape[0], :image.shape[1]].astype(np.float64)
    size = (2 * TANGENT_WINDOW_PX + 1,) * 2

    def box(values):
        return cv2.boxFilter(values, -1, size, normalize=False,
                             borderType=cv2.BORDER_CONSTANT)[rows, cols]

    n = np.maximum(box(image), 1.0)
    mr, mc = box(image * r) / n, box(image * c) / n
    crr = box(image * r * r) / n - mr ** 2
    ccc = box(image * c * c) / n - mc ** 2
    crc = box(image * r * c) / n - mr * mc
    angle = 0.5 * np.arctan2(2.0 * crc, crr - ccc)
    return np.column_stack([np.cos(angle), np.sin(angle)])


def reconstruct_touch(mask: np.ndarray, X_WE: RigidTransform, X_EC: RigidTransform,
                      geometry: GelSightGeometry = GELSIGHT,
                      press_force_N: float = 0.0, near_W: np.ndarray | None = None,
                      association_m: float = 0.003, part_outline_W: np.ndarray | None = None,
                      edge_band_m: float = 0.004, edge_parallel_deg: float = 20.0,
                      one_wall: np.ndarray | None = None, supported_share: float = 1.0
                      ) -> TouchReconstruction:
    """One touch, from its ``crack_regions``; ``press_force_N`` = 0 is the paper's model
    (points on the undeformed gel), ``supported_share`` the share of the pad on the surface
    (``supported_share``). The mask's pixels in ``one_wall`` (``one_wall_gaps``: a gap one wall
    of which is out of view) give their wall but no centreline or width: the gap's middle is not
    in view."""
    mask = crack_regions(mask, X_WE, X_EC, geometry, press_force_N, near_W, association_m,
                         part_outline_W, edge_band_m, edge_parallel_deg, supported_share)
    measured = mask if one_wall is None else mask & ~np.asarray(one_wall, bool)
    X_WC = X_WE @ X_EC
    depth = geometry.press_depth_m(press_force_N, supported_share)
    R, p = X_WC.rotation().matrix(), X_WC.translation()
    to_world = lambda pc: pc @ R.T + p  # noqa: E731 - a two-line transform
    h, w = mask.shape
    corners = to_world(pixels_to_webcam(np.array([[-0.5, -0.5], [-0.5, w - 0.5],
                                                  [h - 0.5, w - 0.5], [h - 0.5, -0.5]]),
                                        geometry, depth))
    if not mask.any():
        empty = np.zeros((0, 3))
        return TouchReconstruction(empty, empty, np.zeros(0), empty, corners, np.zeros(0, bool),
                                   empty)
    boundary = np.argwhere(region_outline(mask)).astype(float)   # (row, col)
    # Outside the view counts as crack here too: a crack crossing the view's border is not
    # narrower there.
    distance = cv2.distanceTransform(np.pad(measured, 1, constant_values=1).astype(np.uint8),
                                     cv2.DIST_L2, 5)[1:-1, 1:-1]
    skeleton = region_centreline(measured)
    rows, cols = np.nonzero(skeleton)
    pixel_m = geometry.pixel_m * (1 - depth / geometry.Z_c_m)
    width = 2.0 * distance[rows, cols] * pixel_m
    at_junction = junction_points(skeleton, distance)[rows, cols]
    # (row, col) steps are (y, x) in the webcam frame (``pixels_to_webcam``).
    tangent = skeleton_tangents(skeleton, rows, cols)
    tangent_W = np.column_stack([tangent[:, 1], tangent[:, 0], np.zeros(len(rows))]) @ R.T
    # Every other crack pixel each way is plenty to paint camera pixels 16× larger.
    region = np.argwhere(mask[::2, ::2]).astype(float) * 2
    return TouchReconstruction(
        outline_W=to_world(pixels_to_webcam(boundary, geometry, depth)),
        centreline_W=to_world(pixels_to_webcam(np.column_stack([rows, cols]).astype(float),
                                               geometry, depth)),
        width_m=width, region_W=to_world(pixels_to_webcam(region, geometry, depth)),
        corners_W=corners, at_junction=at_junction, tangent_W=tangent_W)


def merge(touches: list[TouchReconstruction], indices: list[int] | None = None
          ) -> Reconstruction:
    """All touches' points as one reconstruction; ``indices`` (the touches' log indices) label
    each centreline point with the touch it came from (−1 without)."""
    if not touches:
        return Reconstruction()
    indices = indices if indices is not None else [-1] * len(touches)
    return Reconstruction(outline_W=np.concatenate([t.outline_W for t in touches]),
                          centreline_W=np.concatenate([t.centreline_W for t in touches]),
                          width_m=np.concatenate([t.width_m for t in touches]),
                          touches=len(touches),
                          centreline_touch=np.concatenate([
                              np.full(len(t.centreline_W), i, int)
                              for t, i in zip(touches, indices)]),
                          at_junction=np.concatenate([t.at_junction for t in touches]),
                          tangent_W=np.concatenate([t.tangent_W for t in touches]))
