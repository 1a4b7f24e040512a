"""The skeleton's graph (``drake_crack.skeleton``) splits a skeleton into the same minimal edges,
in the same order and direction, with the same key points, as skan (the reference it replaces:
skan compiles with numba on its first call, ~4 s in every process)."""

import cv2
import numpy as np
import pytest

from drake_crack.skeleton import skeleton_graph, thin

skan = pytest.importorskip("skan")


def _skan_edges(skeleton):
    reference = skan.Skeleton(skeleton)
    coordinates = np.round(reference.coordinates).astype(int)
    edges = []
    for i in range(reference.n_paths):
        path = reference.path(i)
        if len(path) < 2:
            continue
        kinds = ["end" if reference.degrees[j] < 2 else "branch" if reference.degrees[j] > 2
                 else "loop" for j in (path[0], path[-1])]
        edges.append((coordinates[path].tolist(), (int(path[0]), int(path[-1])), kinds))
    return edges


def _our_edges(skeleton):
    graph = skeleton_graph(skeleton)
    return [(pixels.tolist(), nodes, [graph.node_kind[nodes[0]], graph.node_kind[nodes[1]]])
            for pixels, nodes in zip(graph.edges, graph.edge_nodes)]


def _random_masks(n: int, seed: int = 0):
    """Lines of 1-5 px, crossing and branching, and rings (closed loops with no key point)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        mask = np.zeros((200, 300), np.uint8)
        for _ in range(rng.integers(1, 6)):
            x0, y0, x1, y1 = (int(v) for v in rng.integers(0, 300, 4))
            cv2.line(mask, (x0, y0 % 200), (x1, y1 % 200), 1, int(rng.integers(1, 6)))
        if rng.random() < 0.3:
            cv2.circle(mask, (150, 100), int(rng.integers(10, 60)), 1, int(rng.integers(1, 4)))
        yield mask > 0


def test_the_skeleton_graph_is_skans():
    for mask in _random_masks(60):
        skeleton = thin(mask)
        assert _our_edges(skeleton) == _skan_edges(skeleton)


def test_an_empty_skeleton_has_no_graph():
    graph = skeleton_graph(np.zeros((5, 5), bool))
    assert graph.edges == [] and graph.nodes == {}
