"""Pruning the crack skeleton's graph for planning (paper Sec. III-A, "Contact Points
Generation"); the graph itself is ``drake_crack.skeleton``. Pure functions of pixel arrays; no
Drake.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from drake_crack.skeleton import KEY_BRANCH, KEY_END, SkeletonGraph, skeleton_graph, thin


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
