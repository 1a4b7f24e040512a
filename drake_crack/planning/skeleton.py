"""The crack skeleton as a graph (paper Sec. III-A, "Contact Points Generation").

The mask is thinned with Zhang–Suen (skimage ``skeletonize``), and skan splits the skeleton into
*minimal edges*: pixel paths between key points through ordinary points only. Key points are end
points (fewer than two neighbours) and branch points (more than two). A closed loop with no key
point is one edge that starts and ends at the same pixel. Pure functions of pixel arrays; no Drake.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from skimage.morphology import skeletonize

KEY_END = "end"
KEY_BRANCH = "branch"
# The anchor of a closed loop with no key point on it: its pixel has two neighbours, so it is
# neither an end nor a branch point, but the loop's edge needs a first pixel.
KEY_LOOP = "loop"


@dataclass
class SkeletonGraph:
    """Edges are (N, 2) int arrays of (row, col) pixels, ordered from ``edge_nodes[i][0]`` to
    ``edge_nodes[i][1]``; nodes are key points (row, col) with their kind."""

    edges: list[np.ndarray] = field(default_factory=list)
    edge_nodes: list[tuple[int, int]] = field(default_factory=list)
    nodes: dict[int, tuple[int, int]] = field(default_factory=dict)
    node_kind: dict[int, str] = field(default_factory=dict)

    @property
    def end_points(self) -> list[int]:
        return [n for n, k in self.node_kind.items() if k == KEY_END]

    @property
    def branch_points(self) -> list[int]:
        return [n for n, k in self.node_kind.items() if k == KEY_BRANCH]

    def is_loop(self, edge: int) -> bool:
        a, b = self.edge_nodes[edge]
        return a == b


def thin(mask: np.ndarray) -> np.ndarray:
    """Zhang–Suen thinning of a boolean mask."""
    return skeletonize(np.asarray(mask, bool))


def skeleton_graph(skeleton: np.ndarray) -> SkeletonGraph:
    """The key points and minimal edges of a one-pixel-wide skeleton."""
    graph = SkeletonGraph()
    if not skeleton.any():
        return graph
    from skan import Skeleton

    sk = Skeleton(skeleton)
    coordinates = np.round(sk.coordinates).astype(int)
    for i in range(sk.n_paths):
        path = sk.path(i)
        pixels = coordinates[path]
        if len(pixels) < 2:
            continue
        ends = []
        for index in (path[0], path[-1]):
            node = int(index)
            graph.nodes[node] = tuple(coordinates[index])
            degree = int(sk.degrees[index])
            graph.node_kind[node] = (KEY_END if degree < 2 else
                                     KEY_BRANCH if degree > 2 else KEY_LOOP)
            ends.append(node)
        graph.edges.append(pixels)
        graph.edge_nodes.append((ends[0], ends[1]))
    return graph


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
    parent = {n: n for n in graph.nodes}

    def root(n: int) -> int:
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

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
