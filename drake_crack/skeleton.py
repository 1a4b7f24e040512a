"""A one-pixel-wide skeleton as a graph: key points and the minimal edges between them.

The mask is thinned with Zhang–Suen (skimage ``skeletonize``), and the skeleton is split into
*minimal edges*: pixel paths between key points through ordinary points only (the same split
skan makes, in plain NumPy/SciPy: skan compiles with numba on its first call, ~4 s a process). Key points are end
points (fewer than two neighbours) and branch points (more than two). A closed loop with no key
point is one edge that starts and ends at the same pixel. Pure functions of pixel arrays; no Drake.
Shared by the planner (the visual mask's skeleton) and the structure builder (a photo label
mask's centrelines).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse.csgraph import minimum_spanning_tree
from skimage.graph import pixel_graph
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


def _pixel_graph(skeleton: np.ndarray):
    """The skeleton's pixels (row-major order) as a sparse graph of 8-neighbours weighted by
    their distance, with every cluster of adjacent junction pixels (three or more neighbours)
    reduced to its minimum spanning tree — else a blob of junction pixels would join itself
    by many one-step edges. Returns the graph (CSR, neighbours in pixel order) and the
    pixels' (row, col)."""
    graph, indices = pixel_graph(skeleton, mask=skeleton, connectivity=2)
    junction = np.asarray((graph != 0).sum(axis=0)).ravel() >= 3
    among = graph.multiply(junction[:, None]).multiply(junction[None, :]).tocsr()
    among.eliminate_zeros()
    among.sort_indices()
    tree = minimum_spanning_tree(among)
    graph = (graph - (among - (tree + tree.T))).tocsr()
    graph.eliminate_zeros()
    return graph, np.column_stack(np.unravel_index(indices, skeleton.shape))


def _paths(graph) -> list[list[int]]:
    """The minimal paths of the pixel graph: from each key pixel (not two neighbours) along
    each of its unwalked links until the next key pixel, in pixel order; then each closed loop
    left, from its first pixel."""
    degree = np.diff(graph.indptr)
    neighbours = [graph.indices[graph.indptr[i]:graph.indptr[i + 1]] for i in range(len(degree))]
    walked: set[tuple[int, int]] = set()

    def walk(node: int, neighbour: int) -> list[int]:
        path, start = [node], node
        while (node, neighbour) not in walked:
            walked.update({(node, neighbour), (neighbour, node)})
            path.append(neighbour)
            if degree[neighbour] != 2 or neighbour == start:
                break
            a, b = neighbours[neighbour]
            node, neighbour = neighbour, (a if a != node else b)
        return path

    paths = [walk(node, int(n)) for node in range(len(degree)) if degree[node] not in (0, 2)
             for n in neighbours[node] if (node, int(n)) not in walked]
    paths += [walk(node, int(neighbours[node][0])) for node in range(len(degree))
              if degree[node] > 0 and (node, int(neighbours[node][0])) not in walked]
    return paths


def skeleton_graph(skeleton: np.ndarray) -> SkeletonGraph:
    """The key points and minimal edges of a one-pixel-wide skeleton."""
    graph = SkeletonGraph()
    skeleton = np.asarray(skeleton, bool)
    if not skeleton.any():
        return graph
    pixels, coordinates = _pixel_graph(skeleton)
    degree = np.diff(pixels.indptr)
    for path in _paths(pixels):
        if len(path) < 2:
            continue
        ends = []
        for index in (path[0], path[-1]):
            graph.nodes[index] = tuple(int(v) for v in coordinates[index])
            graph.node_kind[index] = (KEY_END if degree[index] < 2 else
                                      KEY_BRANCH if degree[index] > 2 else KEY_LOOP)
            ends.append(index)
        graph.edges.append(coordinates[path])
        graph.edge_nodes.append((ends[0], ends[1]))
    return graph
