"""Pruning the crack skeleton's graph for planning (paper Sec. III-A, "Contact Points
Generation"); the graph itself is ``drake_crack.skeleton``. Pure functions of pixel arrays; no
Drake.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from drake_crack.skeleton import KEY_BRANCH, KEY_END, SkeletonGraph, skeleton_graph, thin


def _union_find(nodes) -> tuple[dict[int, int], Callable[[int], int]]:
    """Sets of nodes: each node's parent (joining two sets: ``parent[root(b)] = root(a)``) and
    the function giving a node's set (its root)."""
    parent = {n: n for n in nodes}

    def root(n: int) -> int:
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    return parent, root


def prune_spurs(skeleton: np.ndarray, edge_length: Callable[[np.ndarray], float],
                min_length: float, max_rounds: int = 5) -> tuple[np.ndarray, SkeletonGraph]:
    """Removes spurs — edges from an end point to a branch point — shorter than ``min_length``
    (measured by ``edge_length``, e.g. in world millimetres), repeating until none is left (a
    removal can turn a branch point into an ordinary one and expose a new spur). Returns the
    pruned skeleton and its graph."""
    skeleton = np.asarray(skeleton, bool).copy()
    graph = skeleton_graph(skeleton)
    for _ in range(max_rounds):
        removed = False
        for pixels, (a, b) in zip(graph.edges, graph.edge_nodes):
            kinds = {graph.node_kind[a], graph.node_kind[b]}
            if a != b and kinds == {KEY_END, KEY_BRANCH} and edge_length(pixels) < min_length:
                branch = graph.nodes[a] if graph.node_kind[a] == KEY_BRANCH else graph.nodes[b]
                keep = np.all(pixels == branch, axis=1)
                skeleton[pixels[~keep, 0], pixels[~keep, 1]] = False
                removed = True
        if not removed:
            break
        skeleton = thin(skeleton)
        graph = skeleton_graph(skeleton)
    return skeleton, graph


def merge_close_branch_points(graph: SkeletonGraph, edge_length: Callable[[np.ndarray], float],
                              min_length: float) -> SkeletonGraph:
    """Contracts edges shorter than ``min_length`` between two branch points into one branch
    point. Thinning turns a crossing (an X) into two branch points joined by a few pixels; an
    inspector sees one crossing."""
    parent, root = _union_find(graph.nodes)
    short = set()
    for i, (a, b) in enumerate(graph.edge_nodes):
        if (a != b and graph.node_kind[a] == KEY_BRANCH and graph.node_kind[b] == KEY_BRANCH
                and edge_length(graph.edges[i]) < min_length):
            parent[root(b)] = root(a)
            short.add(i)
    if not short:
        return graph
    merged = SkeletonGraph()
    for i, (pixels, (a, b)) in enumerate(zip(graph.edges, graph.edge_nodes)):
        if i in short:
            continue
        ra, rb = root(a), root(b)
        # The edge now starts and ends at its nodes' representative pixels.
        start, end = np.array(graph.nodes[ra]), np.array(graph.nodes[rb])
        path = pixels
        if ra != a:
            path = np.vstack([start, path])
        if rb != b:
            path = np.vstack([path, end])
        merged.edges.append(path)
        merged.edge_nodes.append((ra, rb))
        for node in (ra, rb):
            merged.nodes[node] = graph.nodes[node]
            merged.node_kind[node] = graph.node_kind[node]
    return merged


def _end_direction(pixels: np.ndarray, at_start: bool, p_img: np.ndarray,
                   reach_m: float) -> np.ndarray | None:
    """The unit direction (world) in which an edge leaves through one of its ends: from the
    edge's point ``reach_m`` back along it (or its far end) to the end."""
    path = pixels if at_start else pixels[::-1]
    points = p_img[path[:, 0], path[:, 1]]
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) < 2:
        return None
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    back = int(np.searchsorted(np.cumsum(steps), reach_m))
    direction = points[0] - points[min(back + 1, len(points) - 1)]
    norm = np.linalg.norm(direction)
    return direction / norm if norm > 0 else None


def _continues(gap: np.ndarray, da: np.ndarray, db: np.ndarray, cos_max: float,
               max_offset_m: float) -> bool:
    """Whether fragments leaving their ends in directions ``da`` and ``db`` (unit) continue one
    another across ``gap`` (from a's end to b's): each end ahead of the other, each end off the
    other fragment's line by at most the larger of ``max_offset_m`` and what the angle (its
    cosine ``cos_max``) allows over the gap — a short gap between fragments a mask cut slightly
    askew is mostly sideways — and the directions within twice the angle of opposite (each may
    be off the gap by the angle)."""
    distance = float(np.linalg.norm(gap))
    if distance == 0:
        return True
    if da @ -db < 2.0 * cos_max ** 2 - 1.0 or da @ gap < 0 or db @ -gap < 0:
        return False
    allowed = max(max_offset_m, distance * np.sqrt(1.0 - cos_max ** 2))
    return all(np.linalg.norm(gap - (gap @ d) * d) <= allowed for d in (da, db))


def find_joins(graph: SkeletonGraph, p_img: np.ndarray, max_gap_m: float, max_angle_deg: float,
               reach_m: float, crosses_edge: Callable[[np.ndarray, np.ndarray], bool],
               max_offset_m: float = 0.0) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Pairs of end points (pixels) whose fragments continue one another: the end points of two
    different skeleton components at most ``max_gap_m`` apart (world), each fragment leaving its
    end (directions over ``reach_m`` of the fragment) towards the other's — within
    ``max_angle_deg``, or passing within ``max_offset_m`` of it (``_continues``) — and the gap not crossing the part's edge (``crosses_edge(p_a_W,
    p_b_W)``). Closest pairs first; each end joins once, and joins never close a loop.
    ``p_img`` (H, W, 3) holds the world point of every skeleton pixel."""
    component, root = _union_find(graph.nodes)
    for a, b in graph.edge_nodes:
        component[root(b)] = root(a)
    ends = []
    for pixels, (a, b) in zip(graph.edges, graph.edge_nodes):
        if a == b:
            continue
        for node, at_start in ((a, True), (b, False)):
            if graph.node_kind[node] != KEY_END:
                continue
            direction = _end_direction(pixels, at_start, p_img, reach_m)
            r, c = graph.nodes[node]
            if direction is not None and np.isfinite(p_img[r, c]).all():
                ends.append((node, p_img[r, c], direction))
    cos_max = np.cos(np.radians(max_angle_deg))
    candidates = []
    for i in range(len(ends)):
        for j in range(i + 1, len(ends)):
            (na, pa, da), (nb, pb, db) = ends[i], ends[j]
            gap = pb - pa
            distance = float(np.linalg.norm(gap))
            if root(na) == root(nb) or distance > max_gap_m:
                continue
            if not _continues(gap, da, db, cos_max, max_offset_m):
                continue
            candidates.append((distance, na, nb, pa, pb))
    joins, used = [], set()
    for _, na, nb, pa, pb in sorted(candidates, key=lambda c: c[0]):
        if na in used or nb in used or root(na) == root(nb) or crosses_edge(pa, pb):
            continue
        used |= {na, nb}
        component[root(nb)] = root(na)
        joins.append((graph.nodes[na], graph.nodes[nb]))
    return joins
