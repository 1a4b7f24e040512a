"""Contact points from the visual crack mask (paper Sec. III-A), and where this goes past it.

For every minimal edge E_ij of the skeleton graph the first contact is the key point p_i; then,
repeatedly, the next contact is the point p_k further along the edge that maximises the world
distance D(p_current, p_k) subject to D < d, with d = ``spacing_fraction`` × the GelSight view
length (the paper: 4/5). Unlike the paper's loop, the edge's other key point is always added, so
the whole edge is covered; key points shared by several edges carry one contact.

Orientation: the view's long side is turned parallel to the vector towards the nearest contact, as
in the paper — but only among contacts on the same edge(s), so a parallel crack nearby cannot turn
the sensor across its own crack. On a wide crack (``planner.wide_gap_share``) the view is turned
across the crack's direction over the view's short side instead, so that both walls fall inside it;
its contacts are spaced by the short side, with more where a wall would leave every view if the
calibration moved the plan by ``planner.wide_wall_margin_mm`` (``hold_both_walls``). The pad normal
is opposite the surface normal fitted to the top face's depth (all the depth where the plan has no
outline) over about the pad's size (``normal_window_px``), so tilted and curved surfaces are touched
perpendicularly (the paper's future work). A contact sits on the surface its position window fits,
unless that plane lies more than the inlier band off that pad-sized window's plane: the pad rests on
the surface across its face, and a small window over a wide gap the visual mask covers only in part
holds mostly the camera's depth down the gap (measured: 3 mm low over a 5 mm gap). The mask planned
on is the visual one with the open gaps the depth sees beside it (``planning.depth_gaps``): the
network misses most of an 8 mm crack.

Pure functions: no Drake systems here (``drake_crack.planning.system`` wraps them).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from drake_crack.planning.depth_gaps import face_pixels, find_depth_gaps
from drake_crack.planning.lifting import DepthError, lift_pixels
from drake_crack.planning.part_outline import segment_leaves_outline, top_face_outline_W
from drake_crack.planning.skeleton import find_joins, merge_close_branch_points, prune_spurs
from drake_crack.skeleton import KEY_END, skeleton_graph, thin
from drake_crack.scenario import PlannerConfig
from drake_crack.station.gelsight import GELSIGHT

EMPTY_MASK_MESSAGE = "empty crack mask: no crack candidate, nothing to touch"
# Directions a wide crack's wall points are moved in to check that the views hold them however
# the calibration moves the plan (``hold_both_walls``): 45° apart.
WALL_SHIFT_DIRECTIONS = 8


def spacing_m(params: PlannerConfig, wide: bool = False) -> float:
    """The largest distance between neighbouring contacts on an edge (m): a share of the view's
    side that lies along the crack (the short side on a wide crack, whose view is turned)."""
    side_m = GELSIGHT.view_height_m if wide else GELSIGHT.view_width_m
    return params.spacing_fraction * side_m


def is_wide(width_m: float, params: PlannerConfig) -> bool:
    """Whether a crack this wide is touched with the view turned across it."""
    return width_m > params.wide_gap_share * GELSIGHT.view_height_m


def mask_width_m(mask_distance_px: np.ndarray, edge_pixels: np.ndarray,
                 polyline_W: np.ndarray) -> float:
    """The median width of the mask along an edge (m): twice the distance from its skeleton
    pixels to the background, times the edge's world length per pixel step."""
    steps_px = np.linalg.norm(np.diff(edge_pixels, axis=0), axis=1).sum()
    if steps_px == 0:
        return 0.0
    pitch_m = _polyline_length(polyline_W) / steps_px
    return float(2.0 * np.median(mask_distance_px[edge_pixels[:, 0], edge_pixels[:, 1]])
                 * pitch_m)


@dataclass(frozen=True)
class Contact:
    """A planned touch. ``R_W`` columns: x along the view's long side, y, z the pad normal
    pointing into the surface; ``p_W`` on the surface (world, metres)."""

    p_W: np.ndarray
    R_W: np.ndarray
    edge: int
    edges: tuple[int, ...]
    pixel_rc: tuple[int, int]
    kind: str                      # "end", "branch", "loop" (key points) or "interior"

    @property
    def X_WF(self) -> RigidTransform:
        """The pad-face pose this contact asks for."""
        from pydrake.math import RotationMatrix

        return RigidTransform(RotationMatrix(self.R_W), self.p_W)


@dataclass
class ContactPlan:
    contacts: list[Contact] = field(default_factory=list)
    edges: dict[int, np.ndarray] = field(default_factory=dict)          # world polylines (N, 3)
    edge_pixels: dict[int, np.ndarray] = field(default_factory=dict)    # (N, 2) row, col
    key_points: list[tuple[tuple[int, int], str]] = field(default_factory=list)
    skeleton: np.ndarray | None = None
    part_outline_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # top face
    message: str = ""
    capture_time_s: float = float("nan")     # of the capture it was planned from (the system's)
    joins: int = 0                           # fragments joined across gaps (``find_joins``)
    wide_edges: set[int] = field(default_factory=set)   # touched with the view turned across
    # Contacts lifted onto the pad-sized window's plane, their position window's lying off it
    lifted_over_view: set[int] = field(default_factory=set)
    # Pixels planned on that the visual mask left out: open gaps the depth sees (``depth_gaps``)
    depth_gaps: np.ndarray | None = None

    def __deepcopy__(self, memo) -> "ContactPlan":
        # A published plan is never changed; Drake clones the planner's state on every poll, and
        # copying the skeleton image each time would cost more than the planning itself.
        return self

    def to_json(self) -> dict:
        """A JSON-ready summary (metres, world frame)."""
        return {
            "message": self.message,
            "contacts": [{"p_W": np.round(c.p_W, 6).tolist(), "R_W": np.round(c.R_W, 6).tolist(),
                          "edge": c.edge, "edges": list(c.edges), "pixel_rc": list(c.pixel_rc),
                          "kind": c.kind} for c in self.contacts],
            "edges": {str(k): np.round(v, 6).tolist() for k, v in self.edges.items()},
            "part_outline_W": np.round(self.part_outline_W, 6).tolist(),
            "key_points": [{"pixel_rc": list(map(int, p)), "kind": k}
                           for p, k in self.key_points],
            "wide_edges": sorted(self.wide_edges),
            "lifted_over_view": sorted(self.lifted_over_view)}

    def contacts_on(self, edge: int) -> list[Contact]:
        """The contacts covering an edge, in order along it."""
        on = [c for c in self.contacts if edge in c.edges]
        pixels = self.edge_pixels[edge]
        order = {tuple(p): i for i, p in enumerate(pixels)}
        return sorted(on, key=lambda c: order.get(c.pixel_rc, 0))


def select_along(points_W: np.ndarray, spacing_m: float) -> list[int]:
    """Indices of the contacts along one ordered polyline: first point, then the paper's rule,
    then the last point."""
    n = len(points_W)
    chosen = [0]
    current = 0
    while current < n - 1:
        distance = np.linalg.norm(points_W[current + 1:] - points_W[current], axis=1)
        beyond = np.nonzero(distance >= spacing_m)[0]
        if len(beyond) == 0:
            break
        if beyond[0] == 0:          # the next pixel is already d away: take it
            current += 1
        else:
            current = current + 1 + int(np.argmax(distance[: beyond[0]]))
        chosen.append(current)
    if chosen[-1] != n - 1:
        chosen.append(n - 1)
    return chosen


def wall_pixels(edges_px: list[np.ndarray], mask: np.ndarray) -> list[np.ndarray]:
    """The mask's boundary pixels (row, col) per edge: each to the edge with the nearest
    skeleton pixel in its own connected part of the mask (a fragment the plan left out gives
    none)."""
    # Every pixel with any background neighbour, not ``regions.region_outline``'s 4-neighbour
    # outline: fewer wall points there let 8 mm seed 0 lose more (coverage 0.963 against 0.968).
    boundary = np.argwhere(mask & ~cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8))
                           .astype(bool))
    if not edges_px or not len(boundary):
        return [np.zeros((0, 2), int) for _ in edges_px]
    _, part = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    skeleton_px = np.concatenate(edges_px)
    owner = np.concatenate([np.full(len(p), k) for k, p in enumerate(edges_px)])
    nearest = cKDTree(skeleton_px).query(boundary)[1]
    same_part = (part[boundary[:, 0], boundary[:, 1]]
                 == part[skeleton_px[nearest, 0], skeleton_px[nearest, 1]])
    return [boundary[same_part & (owner[nearest] == k)] for k in range(len(edges_px))]


def _directions(polyline_W: np.ndarray, reach_m: float, normal_W: np.ndarray) -> np.ndarray:
    """Unit directions along an ordered polyline at each point, on the surface of normal
    ``normal_W`` (unit): the chord between its points ``reach_m`` of length before and after
    (clipped at the ends); a polyline of one point gets any direction on the surface."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(polyline_W, axis=0), axis=1))]
    before = np.searchsorted(s, s - reach_m)
    after = np.minimum(np.searchsorted(s, s + reach_m, side="right") - 1, len(s) - 1)
    chord = polyline_W[after] - polyline_W[before]
    chord -= np.outer(chord @ normal_W, normal_W)
    length = np.linalg.norm(chord, axis=1, keepdims=True)
    return np.where(length > 0, chord / np.where(length > 0, length, 1.0),
                    _surface_axes(normal_W)[0])


def _surface_axes(normal_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit directions on a surface of normal ``normal_W`` (unit), square to each other."""
    e1 = np.cross(normal_W, [1.0, 0.0, 0.0] if abs(normal_W[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal_W, e1)


def view_margins_m(points_W: np.ndarray, centre_W: np.ndarray, along_W: np.ndarray,
                   normal_W: np.ndarray) -> np.ndarray:
    """How far points (…, 3) lie inside a wide crack's view (m; negative: outside): the view
    centred at ``centre_W``, turned across the crack — its short side along ``along_W`` (unit) —
    on a surface of normal ``normal_W``."""
    across_W = np.cross(normal_W, along_W)
    across_W /= np.linalg.norm(across_W)
    d = points_W - centre_W
    return np.minimum(GELSIGHT.view_height_m / 2 - np.abs(d @ along_W),
                      GELSIGHT.view_width_m / 2 - np.abs(d @ across_W))


def hold_both_walls(chosen: list[int], polyline_W: np.ndarray, along_W: np.ndarray,
                    walls_W: np.ndarray, normal_W: np.ndarray, margin_m: float) -> list[int]:
    """A wide edge's contacts (indices along ``polyline_W``, whose views' short sides lie along
    ``along_W``) with more where the views of ``chosen`` do not hold a wall point moved by
    ``margin_m`` in some direction on the surface (``normal_W``; ``WALL_SHIFT_DIRECTIONS``): at
    the edge's point nearest that wall point, where a view there holds it ``margin_m`` inside.
    The calibration (hand-eye) error moves every view over the part at once; spaced by the
    short side alone, the views hold the outer wall of an 8 mm crack's 30–60° bend by
    0.1–0.6 mm. A wall point the view at its nearest edge point cannot hold so (a crack's end
    beyond the last contact, a gap wider than the view's long side less twice the margin) adds
    nothing."""
    if len(walls_W) == 0:
        return chosen
    e1, e2 = _surface_axes(normal_W)
    angles = np.linspace(0.0, 2 * np.pi, WALL_SHIFT_DIRECTIONS, endpoint=False)
    moved_W = walls_W[:, None, :] + margin_m * (np.outer(np.cos(angles), e1)
                                                + np.outer(np.sin(angles), e2))

    def held(k: int) -> np.ndarray:
        return view_margins_m(moved_W, polyline_W[k], along_W[k], normal_W) >= 0.0

    held_moved = np.any([held(k) for k in chosen], axis=0)
    nearest = cKDTree(polyline_W).query(walls_W)[1]
    chosen = set(chosen)
    for i in np.flatnonzero(~held_moved.all(axis=1)):
        k = int(nearest[i])
        if (not held_moved[i].all() and k not in chosen
                and view_margins_m(walls_W[i], polyline_W[k], along_W[k], normal_W) >= margin_m):
            chosen.add(k)
            held_moved |= held(k)
    return sorted(chosen)


def _mean_normal(normals_W: np.ndarray, X_WC: RigidTransform) -> np.ndarray:
    """The mean of an edge's surface normals (unit; pixels joined across a gap have none), or
    the camera's axis where it has none."""
    normals_W = normals_W[np.isfinite(normals_W).all(axis=1)]
    mean = normals_W.sum(axis=0) if len(normals_W) else np.zeros(3)
    if np.linalg.norm(mean) == 0:
        mean = X_WC.rotation().matrix()[:, 2]
    return mean / np.linalg.norm(mean)


def _polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _frame(normal_W: np.ndarray, towards_W: np.ndarray) -> np.ndarray:
    z = -normal_W / np.linalg.norm(normal_W)
    x = towards_W - towards_W.dot(z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _joined(skeleton: np.ndarray, joins, p_img: np.ndarray, lift) -> tuple[np.ndarray, object]:
    """The skeleton with a straight pixel line across every join, thinned again (a line meets
    its fragment's end at a corner), and its graph; ``p_img`` gains the new pixels' world points
    (``lift``: (N, 2) pixels → (N, 3))."""

    drawn = skeleton.astype(np.uint8)
    for (ra, ca), (rb, cb) in joins:
        cv2.line(drawn, (int(ca), int(ra)), (int(cb), int(rb)), 1, 1, lineType=cv2.LINE_8)
    joined = thin(drawn.astype(bool))
    new = np.argwhere(joined & ~np.isfinite(p_img[..., 0]))
    if len(new):
        p_img[new[:, 0], new[:, 1]] = lift(new)
    return joined, skeleton_graph(joined)


def plan_contacts(mask: np.ndarray, depth_m: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                  params: PlannerConfig | None = None) -> ContactPlan:
    """Contacts covering the skeleton of ``mask`` (bool image), lifted through ``depth_m``
    (metres, NaN = missing, same shape), the camera intrinsics ``K`` and the believed camera
    pose ``X_WC``, with the scenario's ``planner`` settings. An empty mask gives an empty plan
    with a message."""
    params = params or PlannerConfig()
    mask = np.asarray(mask, bool)
    if depth_m.shape != mask.shape:
        raise DepthError(f"depth_m: shape {depth_m.shape} differs from the mask's {mask.shape}")
    if not mask.any():
        return ContactPlan(message=EMPTY_MASK_MESSAGE)
    outline_W = top_face_outline_W(mask, depth_m, K, X_WC, params)
    seen_in_depth = find_depth_gaps(mask, depth_m, K, X_WC, outline_W, params)
    mask = mask | seen_in_depth.added
    # Depth down a gap is not the surface the pad rests on, in the mask or not.
    off_surface = mask | seen_in_depth.off_face
    skeleton = thin(mask)
    pixels = np.argwhere(skeleton)
    lifted = lift_pixels(pixels, depth_m, K, X_WC, exclude=off_surface, params=params)
    p_img = np.full((*mask.shape, 3), np.nan)
    p_img[pixels[:, 0], pixels[:, 1]] = lifted.p_W
    n_img = np.full((*mask.shape, 3), np.nan)
    n_img[pixels[:, 0], pixels[:, 1]] = lifted.n_W

    def world_length_mm(edge_pixels: np.ndarray) -> float:
        return 1e3 * _polyline_length(p_img[edge_pixels[:, 0], edge_pixels[:, 1]])

    skeleton, graph = prune_spurs(skeleton, world_length_mm, params.spur_prune_mm)
    joins = find_joins(graph, p_img, params.join_gap_mm / 1e3, params.join_angle_deg,
                       params.join_reach_mm / 1e3,
                       lambda a, b: segment_leaves_outline(a, b, outline_W),
                       params.join_offset_mm / 1e3)
    if joins:
        skeleton, graph = _joined(skeleton, joins, p_img, lambda new: lift_pixels(
            new, depth_m, K, X_WC, exclude=off_surface, params=params).p_W)
    graph = merge_close_branch_points(graph, world_length_mm, params.branch_merge_mm)
    plan = ContactPlan(skeleton=skeleton, part_outline_W=outline_W, joins=len(joins),
                       depth_gaps=seen_in_depth.added)
    keep = [i for i, (a, b) in enumerate(graph.edge_nodes)
            if not (graph.node_kind[a] == KEY_END and graph.node_kind[b] == KEY_END
                    and world_length_mm(graph.edges[i]) < params.min_isolated_edge_mm)]
    used_nodes = {n for i in keep for n in graph.edge_nodes[i]}
    plan.key_points = [(graph.nodes[n], graph.node_kind[n]) for n in sorted(used_nodes)
                       if graph.node_kind[n] in ("end", "branch")]

    # Contacts per edge; key points are keyed by node so edges meeting there share one contact.
    slots: dict[tuple, dict] = {}
    distance_px = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    walls_px = wall_pixels([graph.edges[i] for i in keep], mask)
    for edge_id, i in enumerate(keep):
        pix = graph.edges[i]
        polyline = p_img[pix[:, 0], pix[:, 1]]
        plan.edges[edge_id] = polyline
        plan.edge_pixels[edge_id] = pix
        wide = is_wide(mask_width_m(distance_px, pix, polyline), params)
        a, b = graph.edge_nodes[i]
        chosen = select_along(polyline, spacing_m(params, wide))
        along_W = None
        if wide:
            plan.wide_edges.add(edge_id)
            normal_W = _mean_normal(n_img[pix[:, 0], pix[:, 1]], X_WC)
            along_W = _directions(polyline, GELSIGHT.view_height_m / 2, normal_W)
            # A view at a key point another wide edge shares is turned by that edge.
            for k, node in ((0, a), (len(pix) - 1, b)):
                along_W[k] = slots.get(("node", node), {}).get("along_W", along_W[k])
            walls_W = lift_pixels(walls_px[edge_id], depth_m, K, X_WC, exclude=off_surface,
                                  params=params).p_W
            chosen = hold_both_walls(chosen, polyline, along_W, walls_W, normal_W,
                                     params.wide_wall_margin_mm / 1e3)
        for k in chosen:
            if k == 0 or k == len(pix) - 1:
                node = a if k == 0 else b
                key, kind = ("node", node), graph.node_kind[node]
            else:
                key, kind = ("edge", edge_id, k), "interior"
            slot = slots.setdefault(key, {"pixel": tuple(int(v) for v in pix[k]), "kind": kind,
                                          "edges": [], "neighbours": set()})
            if along_W is not None:
                slot.setdefault("along_W", along_W[k])
            if edge_id not in slot["edges"]:
                slot["edges"].append(edge_id)
        keys = [("node", a) if k == 0 else ("node", b) if k == len(pix) - 1 else
                ("edge", edge_id, k) for k in chosen]
        for u, v in zip(keys[:-1], keys[1:]):
            if u != v:
                slots[u]["neighbours"].add(v)
                slots[v]["neighbours"].add(u)

    # The sensor is oriented by the surface over about its own size, not the position window,
    # and by the top face alone: near the part's edge that window holds the floor past it as
    # well, which the pad does not rest on — fitted to the floor, the check below would move a
    # contact 5 mm inside the edge onto it, 10 mm low. Without an outline (or no depth on it)
    # the windows hold whatever depth there is.
    slot_pixels = np.array([slot["pixel"] for slot in slots.values()]).reshape(-1, 2)
    on_face, _ = face_pixels(mask.shape, K, X_WC, outline_W, 0.0)
    beyond_face = ~on_face
    if not (on_face & ~off_surface & np.isfinite(depth_m) & (depth_m > 0)).any():
        beyond_face = np.zeros_like(on_face)
    view = lift_pixels(slot_pixels, depth_m, K, X_WC, exclude=off_surface | beyond_face,
                       params=params, window_px=params.normal_window_px)
    inlier_m = params.depth_inlier_mm / 1e3
    for (key, slot), n, p_view in zip(slots.items(), view.n_W, view.p_W):
        r, c = slot["pixel"]
        p = p_img[r, c]
        # The pad rests on the surface across its view. A position window whose plane lies
        # off that surface by more than the inlier band fitted another one: beside a wide
        # gap the visual mask leaves out, the camera's depth down the gap fills most of it.
        if abs((p - p_view) @ n) > inlier_m:
            p = p_view
            plan.lifted_over_view.add(len(plan.contacts))
        if "along_W" in slot:
            towards = slot["along_W"]
        elif slot["neighbours"]:
            nearest = min(slot["neighbours"], key=lambda o: np.linalg.norm(
                p_img[slots[o]["pixel"]] - p))
            towards = p_img[slots[nearest]["pixel"]] - p
        else:
            edge_pixels = plan.edge_pixels[slot["edges"][0]]
            ends = p_img[edge_pixels[[0, -1], 0], edge_pixels[[0, -1], 1]]
            towards = ends[1] - ends[0]
        R_W = _frame(n, towards)
        if any(e in plan.wide_edges for e in slot["edges"]):
            R_W = np.column_stack([R_W[:, 1], -R_W[:, 0], R_W[:, 2]])
        plan.contacts.append(Contact(p_W=p.copy(), R_W=R_W, edge=slot["edges"][0],
                                     edges=tuple(slot["edges"]), pixel_rc=(r, c),
                                     kind=slot["kind"]))
    plan.message = (f"{len(plan.contacts)} contacts on {len(plan.edges)} edges "
                    f"({plan.joins} gaps joined) "
                    f"({sum(1 for _, k in plan.key_points if k == 'end')} end points, "
                    f"{sum(1 for _, k in plan.key_points if k == 'branch')} branch points)")
    return plan


def footprint_coverage(plan: ContactPlan) -> float:
    """Share of the edges' world length inside at least one contact's sensor footprint (the
    view rectangle on the contact's tangent plane)."""
    total, covered = 0.0, 0.0
    for polyline in plan.edges.values():
        if len(polyline) < 2:
            continue
        mids = 0.5 * (polyline[1:] + polyline[:-1])
        lengths = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
        inside = np.zeros(len(mids), bool)
        for c in plan.contacts:
            local = (mids - c.p_W) @ c.R_W
            inside |= ((np.abs(local[:, 0]) <= GELSIGHT.view_width_m / 2)
                       & (np.abs(local[:, 1]) <= GELSIGHT.view_height_m / 2))
        total += lengths.sum()
        covered += lengths[inside].sum()
    return 1.0 if total == 0 else covered / total
