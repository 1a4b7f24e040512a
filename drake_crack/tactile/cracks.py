"""Cracks as an inspector reads them: each crack with its verdict, centreline, length and width.

A crack is one connected piece of the planned skeleton (after fragments are joined,
``drake_crack.planning.skeleton.find_joins``): its edges, the contacts on them and the touches
made there. Its verdict: ``real`` when a touch on it felt a crack on an edge the rules kept,
``fake`` when every edge touched was rejected, ``unconfirmed`` when no touch reached it; the
evidence is the touches that felt it and the touches that found it flat.

Centreline and width, per edge, every ``profile_step_mm`` of its length: where touches reached, the
visual chain moved by the median offset of the tactile centreline points in that step (the chain
carries the camera's calibration error, the touches do not; steps no touch reached take the offset
interpolated from their neighbours) and the median width (``reconstruct_touch``: twice the distance
from the tactile mask's skeleton to its boundary, through the pinhole model of the pressed gel,
less half a gel pixel — see ``SKELETON_DISTANCE_BIAS_PX``) of the tactile centreline points within
``association_mm`` of the visual chain in that step; elsewhere the visual chain's point and the
visual mask's width there (twice its distance transform, less the same bias, times the pixel's
footprint on the surface), marked ``vision``. Length is along that centreline. A crack's width is
compared with the scenario's tolerable width for its exposure (ACI 224R-01 Table 4.1).

A branched crack's edges are profiled one by one: each tactile point counts for the edge nearest
it, skeleton points at a junction of the tactile mask (``reconstruction.junction_points``)
place the centreline but give no width, and neither do the steps of a branch inside the planned
skeleton's junction (``_junction_reach_m`` of a branch point) — such steps take the width of the
nearest measured steps. Where a chain ends (a crack's end, not a junction) and the touches
felt the crack go on past it — the visual mask often loses a crack's thin end — the crack is
carried on as far as they felt it (``_extension``). Where the touches felt an arm no chain
follows — two arms a millimetre or two apart, one crack to the camera — and two touches each
felt ``min_branch_mm`` of it, it is a branch of the crack, profiled from the tactile centreline
alone (``tactile_branches``). A stretch of crack two pieces follow for more than
``min_branch_mm`` — the camera's skeleton breaks a junction into short edges, which may run along
a branch that is a crack of its own — is cut from the end of one of them
(``drop_repeated_stretches``). Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from pydrake.math import RigidTransform
from scipy.ndimage import uniform_filter1d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from drake_crack.scenario import CracksConfig
from drake_crack.skeleton import KEY_BRANCH, KEY_END
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.tactile.reconstruction import JUNCTION_REACH

REAL, FAKE, UNCONFIRMED = "real", "fake", "unconfirmed"
TACTILE, VISION = "tactile", "vision"
# The visual chain is smoothed over this many skeleton pixels each way before it is measured:
# a one-pixel staircase is longer than the line it follows.
CHAIN_SMOOTHING_PX = 3
# Twice a skeleton pixel's distance to the nearest pixel outside a band of w pixels is w + 1
# (w odd: the skeleton is the middle pixel) or w (w even): half a pixel too wide on average.
SKELETON_DISTANCE_BIAS_PX = 0.5
# Past a chain's end the crack is followed along the chain's direction over its last this many
# metres, for as long as the tactile centreline goes on without a gap of EXTENSION_GAP_M (its
# points lie a gel pixel, 22 µm, apart).
EXTENSION_DIRECTION_M = 0.002
EXTENSION_GAP_M = 0.0005
# Steps of the dense resampling the tactile points are matched against (m).
DENSE_STEP_M = 0.0001
# A tactile centreline point runs along a chain when its direction is within this angle of the
# chain's there: a spur of the tactile skeleton, or another branch crossing near a junction, does
# not (their widths are the mask's corners and the other branch's).
ALONG_CHAIN_DEG = 35.0
# Tactile centreline points this close belong to one branch: a skeleton's points lie a gel
# pixel (22 µm) apart, the same crack seen by two touches a robot repeatability apart.
BRANCH_LINK_M = 0.0002
# A branch leaves its crack's centreline at most this far back from where its points leave the
# centreline's band: branch_offset_mm / sin(angle) for arms parting at 6° or more.
FORK_REACH_M = 0.005


@dataclass(frozen=True)
class WidthSample:
    s_mm: float                      # along the edge's centreline
    p_W: np.ndarray                  # (3,) world, metres
    width_mm: float
    source: str                      # TACTILE or VISION


@dataclass
class Crack:
    id: int
    verdict: str
    edges: list[int]
    felt: list[int] = field(default_factory=list)        # touch indices that felt it
    flat: list[int] = field(default_factory=list)        # touch indices that found it flat
    profiles: dict[int, list[WidthSample]] = field(default_factory=dict)   # per edge
    # Branches the touches felt and the camera did not see (``tactile_branches``).
    branches: list[list[WidthSample]] = field(default_factory=list)

    @property
    def touches(self) -> list[int]:
        return sorted(self.felt + self.flat)

    @property
    def pieces(self) -> list[tuple[int | None, list[WidthSample]]]:
        """The crack's centreline pieces in order: each edge's profile (its edge id), then the
        branches only touch found (``None``)."""
        return ([(e, self.profiles[e]) for e in self.edges if e in self.profiles]
                + [(None, b) for b in self.branches])

    @property
    def samples(self) -> list[WidthSample]:
        return [w for _, samples in self.pieces for w in samples]

    @property
    def length_mm(self) -> float:
        return 1e3 * sum(float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())
                         for c in self.centrelines_W())

    def widths_mm(self, source: str | None = None) -> np.ndarray:
        return np.array([w.width_mm for w in self.samples if source in (None, w.source)])

    @property
    def width_source(self) -> str:
        """The widths' source: tactile where any touch measured this crack."""
        return TACTILE if len(self.widths_mm(TACTILE)) else VISION

    @property
    def max_width_mm(self) -> float:
        w = self.widths_mm(self.width_source)
        return float(w.max()) if len(w) else float("nan")

    @property
    def mean_width_mm(self) -> float:
        w = self.widths_mm(self.width_source)
        return float(w.mean()) if len(w) else float("nan")

    def centrelines_W(self) -> list[np.ndarray]:
        return [np.array([w.p_W for w in samples]) for _, samples in self.pieces
                if len(samples) > 1]


def _resample(points: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step_m`` along a polyline, and their arclength (m)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    if s[-1] <= 0:
        return points[:1], s[:1]
    at = np.arange(0.0, s[-1], step_m)
    if s[-1] - at[-1] > 1e-9 * step_m:
        at = np.append(at, s[-1])
    return np.column_stack([np.interp(at, s, points[:, k]) for k in range(3)]), at


def vision_widths_m(pixels_rc: np.ndarray, points_W: np.ndarray, mask: np.ndarray,
                    K: np.ndarray, X_WC: RigidTransform) -> np.ndarray:
    """The visual mask's width (m) at skeleton pixels: twice the distance to the mask's
    boundary less ``SKELETON_DISTANCE_BIAS_PX``, times the pixel's footprint at the point's
    depth."""
    distance = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2,
                                     cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    z_C = (X_WC.inverse().multiply(points_W.T).T)[:, 2]
    px = np.maximum(2.0 * distance[pixels_rc[:, 0], pixels_rc[:, 1]]
                    - SKELETON_DISTANCE_BIAS_PX, 0.0)
    return px * z_C / K[0, 0]


def edge_profile(chain_W: np.ndarray, chain_width_m: np.ndarray, tactile_W: np.ndarray,
                 tactile_width_m: np.ndarray, config: CracksConfig,
                 tactile_tangent_W: np.ndarray | None = None,
                 junction_m: tuple[float, float] = (0.0, 0.0),
                 extend: tuple[bool, bool] = (False, False)) -> list[WidthSample]:
    """The width samples of one edge: its visual chain (world points in order, with the visual
    width at each) against the tactile centreline points near it (see the module); a tactile
    width of NaN is a point whose position counts and whose width does not (a junction's); with
    ``tactile_tangent_W`` (the points' directions) only points running along the chain
    (``ALONG_CHAIN_DEG``) count. ``junction_m``: how far from its start and from its end the
    chain is inside a junction, where no step measures a width (it takes the nearest measured
    step's). ``extend``: whether the chain's start / end is a crack's end, to be carried on as
    far as the touches felt the crack go on past it (``_extension``)."""
    keep = np.isfinite(chain_W).all(axis=1)
    chain_W, chain_width_m = chain_W[keep], chain_width_m[keep]
    if len(chain_W) < 2:
        return []
    smooth = uniform_filter1d(chain_W, 2 * CHAIN_SMOOTHING_PX + 1, axis=0, mode="nearest")
    smooth[0], smooth[-1] = chain_W[0], chain_W[-1]
    dense, s_dense = _resample(smooth, DENSE_STEP_M)
    s_chain = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(smooth, axis=0), axis=1))])
    step = config.profile_step_mm / 1e3
    bins = max(int(np.ceil(s_dense[-1] / step)), 1)
    which = np.zeros(0, int)
    offsets = np.zeros((0, 3))
    near_width_m = np.zeros(0)
    if len(tactile_W):
        distance, nearest = cKDTree(dense).query(tactile_W)
        # Points past the chain's ends are the view's overhang, not more of this chain.
        near = ((distance <= config.association_mm / 1e3) & (nearest > 0)
                & (nearest < len(dense) - 1))
        if tactile_tangent_W is not None:
            chain_tangent = np.gradient(dense, axis=0)
            chain_tangent /= np.maximum(np.linalg.norm(chain_tangent, axis=1, keepdims=True),
                                        1e-12)
            near &= (np.abs(np.sum(tactile_tangent_W * chain_tangent[nearest], axis=1))
                     >= np.cos(np.radians(ALONG_CHAIN_DEG)))
        near_width_m = tactile_width_m[near]
        offsets = tactile_W[near] - dense[nearest[near]]
        which = np.minimum((s_dense[nearest[near]] / step).astype(int), bins - 1)
    s_mid = np.minimum((np.arange(bins) + 0.5) * step, s_dense[-1])
    felt = np.array([(which == b).any() for b in range(bins)], bool)
    # A step measures when most of its points do (the few left beside a junction's points are
    # the mask's corners and spurs there); a felt step that does not takes the width of the
    # nearest measured steps along the chain.
    measured = np.array([np.isfinite(near_width_m[which == b]).mean() >= 0.5
                         if (which == b).any() else False for b in range(bins)], bool)
    measured &= (s_mid >= junction_m[0]) & (s_mid <= s_dense[-1] - junction_m[1])
    tactile_width = np.full(bins, np.nan)
    if measured.any():
        tactile_width[measured] = [np.nanmedian(near_width_m[which == b])
                                   for b in np.nonzero(measured)[0]]
        tactile_width[felt & ~measured] = np.interp(s_mid[felt & ~measured], s_mid[measured],
                                                    tactile_width[measured])
    felt &= np.isfinite(tactile_width)
    # The touches' centreline is where the crack is; the chain carries the camera's calibration
    # error. Each felt step's offset from the chain, interpolated across the steps not felt.
    offset = np.zeros((bins, 3))
    if felt.any():
        step_offset = np.array([np.median(offsets[which == b], axis=0)
                                for b in np.nonzero(felt)[0]])
        for k in range(3):
            offset[:, k] = np.interp(s_mid, s_mid[felt], step_offset[:, k])
    centre = np.column_stack([np.interp(s_mid, s_dense, dense[:, k]) for k in range(3)]) + offset
    centre = uniform_filter1d(centre, 3, axis=0, mode="nearest")
    samples = [WidthSample(0.0, smooth[0] + offset[0],
                           1e3 * float(tactile_width[0] if felt[0] else chain_width_m[0]),
                           TACTILE if felt[0] else VISION)]
    for b in range(bins):
        if felt[b]:
            width, source = float(tactile_width[b]), TACTILE
        else:
            width, source = float(np.interp(s_mid[b], s_chain, chain_width_m)), VISION
        samples.append(WidthSample(round(1e3 * s_mid[b], 3), centre[b], 1e3 * width, source))
    # The chain's far end, so the centreline's length runs end to end.
    samples.append(WidthSample(round(1e3 * s_dense[-1], 3), smooth[-1] + offset[-1],
                               samples[-1].width_mm, samples[-1].source))
    if tactile_tangent_W is not None and len(tactile_W):
        back = min(int(EXTENSION_DIRECTION_M / DENSE_STEP_M), len(dense) - 1)
        ends = [(samples[0].p_W, dense[0] - dense[back]) if extend[0] else None,
                (samples[-1].p_W, dense[-1] - dense[-1 - back]) if extend[1] else None]
        before, after = (_extension(end[0], end[1], tactile_W, tactile_width_m,
                                    tactile_tangent_W, config) if end is not None else []
                         for end in ends)
        shift = 1e3 * before[-1][0] if before else 0.0
        samples = ([WidthSample(round(shift - 1e3 * a, 3), p, 1e3 * w, TACTILE)
                    for a, p, w in reversed(before)]
                   + [WidthSample(round(w.s_mm + shift, 3), w.p_W, w.width_mm, w.source)
                      for w in samples]
                   + [WidthSample(round(shift + samples[-1].s_mm + 1e3 * a, 3), p, 1e3 * w,
                                  TACTILE) for a, p, w in after])
    return samples


def _extension(end_W: np.ndarray, outward_W: np.ndarray, points_W: np.ndarray,
               widths_m: np.ndarray, tangents_W: np.ndarray, config: CracksConfig
               ) -> list[tuple[float, np.ndarray, float]]:
    """How the crack goes on past a chain's end (``end_W``, leaving along ``outward_W``) where
    the touches felt it: the tactile centreline points ahead of the end, within
    ``association_mm`` of its line and running along it, taken out from the end as long as
    they follow on without a gap of ``EXTENSION_GAP_M``. Per ``profile_step_mm`` of it: the
    distance out (m), the points' median position and width (m), and last the farthest point;
    steps whose points are mostly junction points (NaN widths) take the last measured
    width."""
    t = outward_W / max(float(np.linalg.norm(outward_W)), 1e-12)
    relative = points_W - end_W
    along = relative @ t
    lateral = np.linalg.norm(relative - along[:, None] * t, axis=1)
    ahead = ((along > 0) & (lateral <= config.association_mm / 1e3)
             & (np.abs(tangents_W @ t) >= np.cos(np.radians(ALONG_CHAIN_DEG))))
    order = np.argsort(along[ahead])
    distances = along[ahead][order]
    gaps = np.diff(np.concatenate([[0.0], distances]))
    reach = distances[:int(np.argmax(gaps > EXTENSION_GAP_M))] if (gaps > EXTENSION_GAP_M).any() \
        else distances
    if not len(reach):
        return []
    step = config.profile_step_mm / 1e3
    chosen = np.nonzero(ahead)[0][order][:len(reach)]
    which = (reach / step).astype(int)
    out, width = [], float("nan")
    for b in np.unique(which):
        mine = chosen[which == b]
        if np.isfinite(widths_m[mine]).mean() >= 0.5:
            width = float(np.nanmedian(widths_m[mine]))
        if np.isfinite(width):
            out.append((float(np.median(reach[which == b])), np.median(points_W[mine], axis=0),
                        width))
    if out:
        # The farthest point felt, so the crack's length runs to it.
        out.append((float(reach[-1]), points_W[chosen[-1]], out[-1][2]))
    return out


def tactile_branches(points_W: np.ndarray, widths_m: np.ndarray, touch: np.ndarray,
                     pieces: list[list[WidthSample]], config: CracksConfig
                     ) -> list[list[WidthSample]]:
    """Branches of a crack the touches felt and no centreline follows (the camera saw two arms a
    millimetre or two apart as one crack): the tactile centreline points outside every
    centreline piece (``pieces``: of every crack — a view also sees the cracks beside the one it
    was planned for) by more than ``branch_offset_mm`` or half the piece's width there
    (skeleton points inside a wide crack are not another branch), linked into pieces (points within
    ``BRANCH_LINK_M``), of which at least ``branch_touches`` touches (``touch``: each point's)
    each felt ``min_branch_mm`` or more along the piece. Each is profiled every
    ``profile_step_mm`` along its points' geodesic order (the median position and width of the
    step's points; junction points, NaN widths, give none) and starts at its fork (``_fork``:
    of its two ends, the one carried back the shorter way to a centreline), or else at the
    centreline point nearest its near end when that end is within ``branch_offset_mm`` +
    2 ``BRANCH_LINK_M`` of it."""
    pieces = [p for p in pieces if len(p) > 1]
    if not len(points_W) or not pieces:
        return []
    dense, half_width_m = [], []
    for piece in pieces:
        line, s_m = _resample(np.array([w.p_W for w in piece]), DENSE_STEP_M)
        dense.append(line)
        half_width_m.append(np.interp(1e3 * s_m, [w.s_mm - piece[0].s_mm for w in piece],
                                      [w.width_mm / 2e3 for w in piece]))
    dense, half_width_m = np.concatenate(dense), np.concatenate(half_width_m)
    tree = cKDTree(dense)
    offset = config.branch_offset_mm / 1e3
    distance, nearest = tree.query(points_W)
    far = np.nonzero(distance > np.maximum(offset, half_width_m[nearest]))[0]
    if len(far) < 2:
        return []
    pairs = cKDTree(points_W[far]).query_pairs(BRANCH_LINK_M, output_type="ndarray")
    length = np.linalg.norm(points_W[far][pairs[:, 0]] - points_W[far][pairs[:, 1]], axis=1)
    graph = coo_matrix((np.maximum(length, 1e-9), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(far), len(far))).tocsr()
    count, label = connected_components(graph, directed=False)
    step = config.profile_step_mm / 1e3
    branches = []
    for c in range(count):
        members = np.nonzero(label == c)[0]
        if len(members) < 2:
            continue
        # The geodesic order from one extreme: from any member the farthest is an extreme.
        reach = dijkstra(graph, directed=False, indices=members[0])
        start = members[np.argmax(reach[members])]
        s_m = dijkstra(graph, directed=False, indices=start)[members]
        p, w, by = points_W[far][members], widths_m[far][members], touch[far][members]
        # How much of the piece each touch felt, along it: where two arms part, the view over
        # the fork may see them merged and the next one apart, so no share of the piece is asked
        # of every touch; the network's false piece near a junction is shorter than this in all
        # views but one.
        felt_m = sorted((_felt_length_m(s_m[by == t]) for t in np.unique(by)), reverse=True)
        if (len(felt_m) < config.branch_touches
                or felt_m[config.branch_touches - 1] < config.min_branch_mm / 1e3):
            continue
        which = (s_m / step).astype(int)
        steps = [(np.median(p[which == b], axis=0),
                  np.nanmedian(w[which == b]) if np.isfinite(w[which == b]).mean() >= 0.5
                  else np.nan) for b in np.unique(which)]
        ends = [p[np.argmin(s_m)], p[np.argmax(s_m)]]
        positions = [ends[0]] + [q for q, _ in steps] + [ends[1]]
        widths = np.array([steps[0][1]] + [x for _, x in steps] + [steps[-1][1]])
        if not np.isfinite(widths).any():
            continue
        finite = np.nonzero(np.isfinite(widths))[0]
        widths = widths[finite[np.abs(np.arange(len(widths))[:, None] - finite).argmin(axis=1)]]
        positions = np.array(positions)
        forks = [_fork(positions, tree, dense), _fork(positions[::-1], tree, dense)]
        if forks[1] is not None and (forks[0] is None or forks[1][1] < forks[0][1]):
            positions, widths, forks = positions[::-1], widths[::-1], forks[::-1]
        fork = forks[0][0] if forks[0] is not None else None
        gap, nearest = tree.query(np.array([positions[0], positions[-1]]))
        if fork is None and gap[1] < gap[0]:
            positions, widths, gap, nearest = positions[::-1], widths[::-1], gap[::-1], \
                nearest[::-1]
        if fork is None and gap[0] <= offset + 2 * BRANCH_LINK_M:
            fork = dense[nearest[0]]
        if fork is not None:
            positions, widths = np.vstack([fork, positions]), np.r_[widths[0], widths]
        s_mm = 1e3 * np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0),
                                                                     axis=1))])
        branches.append([WidthSample(round(float(a), 3), q, 1e3 * float(x), TACTILE)
                         for a, q, x in zip(s_mm, positions, widths)])
    return branches


def _felt_length_m(s_m: np.ndarray) -> float:
    """The length along a branch that points at arclengths ``s_m`` cover: the steps between
    neighbours up to ``BRANCH_LINK_M`` apart (a gap is not felt)."""
    steps = np.diff(np.sort(s_m))
    return float(steps[steps <= BRANCH_LINK_M].sum())


def _fork(branch_W: np.ndarray, tree: cKDTree, dense_W: np.ndarray
          ) -> tuple[np.ndarray, float] | None:
    """Where a branch (points in order) left the centreline at its first end: its first
    ``EXTENSION_DIRECTION_M`` carried back up to ``FORK_REACH_M``, to the centreline point it
    comes closest to in the first stretch within ``BRANCH_LINK_M`` of it, and how far back that
    is (m); None if it comes within none."""
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(branch_W, axis=0), axis=1))])
    back_W = branch_W[0] - branch_W[min(int(np.searchsorted(along, EXTENSION_DIRECTION_M)),
                                        len(branch_W) - 1)]
    if np.linalg.norm(back_W) <= 0:
        return None
    back_m = np.arange(0.0, FORK_REACH_M, DENSE_STEP_M)
    distance, nearest = tree.query(branch_W[0] + np.outer(back_m, back_W / np.linalg.norm(back_W)))
    hit = np.nonzero(distance <= BRANCH_LINK_M)[0]
    if not len(hit):
        return None
    # The closest approach while it stays within reach: where arms parting at a small angle
    # meet.
    run = hit[:int(np.argmax(np.diff(np.r_[hit, -1]) != 1)) + 1]
    i = int(run[np.argmin(distance[run])])
    return dense_W[nearest[i]], float(back_m[i])


def _nearest_edge(points_W: np.ndarray, chains_W: list[np.ndarray]) -> np.ndarray:
    """Per point, the index of the chain nearest it: near a junction a tactile point is its own
    branch's, not every branch's within reach."""
    distance = np.full((len(chains_W), len(points_W)), np.inf)
    for k, chain in enumerate(chains_W):
        chain = chain[np.isfinite(chain).all(axis=1)]
        if len(points_W) and len(chain):
            distance[k] = cKDTree(chain).query(points_W)[0]
    return distance.argmin(axis=0) if len(points_W) else np.zeros(0, int)


def _junction_reach_m(tactile_width_m: np.ndarray, edge_of_point: np.ndarray,
                      edges: int) -> float:
    """How far along a branch from a junction the junction's body lies: ``JUNCTION_REACH``
    times its inscribed radius, which is at least half the widest branch's width (each
    branch's width the median of its tactile points')."""
    medians = [np.nanmedian(tactile_width_m[edge_of_point == k]) for k in range(edges)
               if np.isfinite(tactile_width_m[edge_of_point == k]).any()]
    return JUNCTION_REACH * max(medians) / 2.0 if medians else 0.0


def _verdict(edges: list[int], verdicts: dict) -> str:
    touched = [verdicts[e] for e in edges if e in verdicts and verdicts[e].touches > 0]
    if not touched:
        return UNCONFIRMED
    return FAKE if all(v.rejected for v in touched) else REAL


def find_cracks(plan, report, log, visual_mask: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                config: CracksConfig, min_area_fraction: float) -> list[Crack]:
    """The cracks of an active inspection: ``plan`` (ContactPlan), ``report`` (TactileReport),
    ``log`` (TouchLog), the visual mask and the believed camera it was lifted with;
    ``min_area_fraction`` is the rejection rule's threshold for a touch that felt a crack."""
    if plan.skeleton is None or not plan.edges:
        return []
    count, labels = cv2.connectedComponents(plan.skeleton.astype(np.uint8), connectivity=8)
    component = {e: int(labels[tuple(pix[len(pix) // 2])]) for e, pix in plan.edge_pixels.items()}
    recon = report.reconstruction
    branches = {tuple(map(int, p)) for p, kind in plan.key_points if kind == KEY_BRANCH}
    crack_ends = {tuple(map(int, p)) for p, kind in plan.key_points if kind == KEY_END}
    cracks, found = [], []
    for label in sorted(set(component.values())):
        edges = sorted(e for e, c in component.items() if c == label)
        crack = Crack(id=len(cracks), verdict=_verdict(edges, report.verdicts), edges=edges)
        for record in log.records:
            if record.target_id >= len(plan.contacts) or not record.captured:
                continue
            if set(plan.contacts[record.target_id].edges) & set(edges):
                fraction = report.crack_fraction_by_touch.get(record.index, 0.0)
                (crack.felt if fraction >= min_area_fraction else crack.flat).append(record.index)
        mine = np.isin(recon.centreline_touch, crack.felt) if crack.verdict == REAL else \
            np.zeros(len(recon.centreline_W), bool)
        tactile_W, tangent_W = recon.centreline_W[mine], recon.tangent_W[mine]
        tactile_width = np.where(
            recon.at_junction[mine], np.nan,
            np.maximum(recon.width_m[mine] - SKELETON_DISTANCE_BIAS_PX * GELSIGHT.pixel_m, 0.0))
        edge_of_point = _nearest_edge(tactile_W, [plan.edges[e] for e in edges])
        junction_m = _junction_reach_m(tactile_width, edge_of_point, len(edges))
        for k, e in enumerate(edges):
            chain = plan.edges[e]
            widths = vision_widths_m(plan.edge_pixels[e], np.nan_to_num(chain), visual_mask, K,
                                     X_WC)
            ours = edge_of_point == k
            pixels = plan.edge_pixels[e]
            at_branch = tuple(junction_m if tuple(map(int, pixels[i])) in branches else 0.0
                              for i in (0, -1))
            at_end = tuple(tuple(map(int, pixels[i])) in crack_ends for i in (0, -1))
            crack.profiles[e] = edge_profile(chain, widths, tactile_W[ours], tactile_width[ours],
                                             config, tangent_W[ours], at_branch, at_end)
        cracks.append(crack)
        found.append((tactile_W, tactile_width, recon.centreline_touch[mine]))
    explained = [samples for crack in cracks for _, samples in crack.pieces]
    drop_repeated_stretches(cracks, config.branch_offset_mm / 1e3, config.min_branch_mm / 1e3)
    for crack, (tactile_W, tactile_width, touch) in zip(cracks, found):
        crack.branches = tactile_branches(tactile_W, tactile_width, touch, explained, config)
    return cracks


def drop_repeated_stretches(cracks: list[Crack], on_m: float, min_m: float) -> None:
    """A stretch two pieces follow, in one of them only (in place). The pieces of the real
    cracks, then the others', longest first: each piece's end that lies within ``on_m`` of a
    piece kept before it for more than ``min_m`` along it is cut back to its last sample that
    near (which stays, so the piece still reaches within ``on_m`` of the one it runs into); a
    shorter run is where an edge leaves a junction, not a repeat. A piece lying on kept ones from
    end to end is dropped, unless it is its crack's last (a crack keeps a centreline: its
    verdict and touches are reported with it, so that stretch counts twice). Only ends are cut:
    a crack crossing another is near it over a millimetre or so, and keeps it. Samples keep
    their ``s_mm``, the distance along the planned edge."""
    order = sorted(((crack, e) for crack in cracks for e, samples in crack.profiles.items()
                    if len(samples) > 1),
                   key=lambda ce: (ce[0].verdict != REAL, -_length_m(ce[0].profiles[ce[1]])))
    kept: list[np.ndarray] = []
    for crack, e in order:
        samples = crack.profiles[e]
        if kept:
            distance, _ = cKDTree(np.concatenate(kept)).query([w.p_W for w in samples])
            apart = np.nonzero(distance > on_m)[0]
            if not len(apart):
                if len([p for p in crack.profiles.values() if len(p) > 1]) > 1:
                    del crack.profiles[e]
                    continue
            else:
                first, last = max(apart[0] - 1, 0), min(apart[-1] + 1, len(samples) - 1)
                if _length_m(samples[:first + 1]) <= min_m:
                    first = 0
                if _length_m(samples[last:]) <= min_m:
                    last = len(samples) - 1
                samples = samples[first:last + 1]
                crack.profiles[e] = samples
        kept.append(_resample(np.array([w.p_W for w in samples]), DENSE_STEP_M)[0])


def _length_m(samples: list[WidthSample]) -> float:
    """A piece's centreline length (m)."""
    p = np.array([w.p_W for w in samples])
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def crack_record(crack: Crack, X_WS: RigidTransform, config: CracksConfig) -> dict:
    """One crack as ``cracks.json`` writes it (world and structure frames, metres; widths and
    lengths in mm)."""
    X_SW = X_WS.inverse()
    tolerable = config.tolerable_width_mm[config.exposure]
    record = {
        "id": crack.id, "verdict": crack.verdict,
        "evidence": {"felt": crack.felt, "flat": crack.flat},
        "edges": crack.edges, "touches": crack.touches,
        "centreline_W_m": [np.round(c, 6).tolist() for c in crack.centrelines_W()],
        "centreline_S_m": [np.round(X_SW.multiply(c.T).T, 6).tolist()
                           for c in crack.centrelines_W()],
        "length_mm": round(crack.length_mm, 2),
        "width_source": crack.width_source,
        "max_width_mm": round(crack.max_width_mm, 3),
        "mean_width_mm": round(crack.mean_width_mm, 3),
        "width_profile": [{"piece": k, "edge": e, "s_mm": w.s_mm,
                           "width_mm": round(w.width_mm, 3), "source": w.source}
                          for k, (e, samples) in enumerate(crack.pieces) for w in samples],
        "exposure": config.exposure, "tolerable_width_mm": tolerable,
    }
    if crack.verdict == REAL:
        record["exceeds_tolerable"] = bool(crack.max_width_mm > tolerable)
    return record


def cracks_geojson(records: list[dict]) -> dict:
    """A GeoJSON FeatureCollection of the cracks: each crack's centreline in the structure frame
    (x, y in mm; one LineString, or a MultiLineString for a branched crack) with its record's
    figures as properties."""
    features = []
    for r in records:
        lines = [[[round(1e3 * x, 3), round(1e3 * y, 3)] for x, y, _ in line]
                 for line in r["centreline_S_m"]]
        geometry = ({"type": "LineString", "coordinates": lines[0]} if len(lines) == 1 else
                    {"type": "MultiLineString", "coordinates": lines})
        properties = {k: v for k, v in r.items() if k not in ("centreline_W_m", "centreline_S_m")}
        features.append({"type": "Feature", "id": r["id"], "geometry": geometry,
                         "properties": properties})
    return {"type": "FeatureCollection", "name": "cracks",
            "crs_note": "structure frame S (centre of the top face), millimetres",
            "features": features}
