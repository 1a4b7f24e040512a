"""A one-pixel-wide skeleton as a graph: key points and the minimal edges between them.

The mask is thinned with Zhang–Suen (skimage ``skeletonize``), and skan splits the skeleton into
*minimal edges*: pixel paths between key points through ordinary points only. Key points are end
points (fewer than two neighbours) and branch points (more than two). A closed loop with no key
point is one edge that starts and ends at the same pixel. Pure functions of pixel arrays; no Drake.
Shared by the planner (the visual mask's skeleton) and the structure builder (a photo label
mask's centrelines).
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
