"""False-positive rejection: deleting visual crack edges that touch found to be flat.

The paper's rule: an edge is a false positive when *more than two* of its tactile images have a
predicted crack area below 1/50 of the image. It can never reject an edge touched once or twice,
and short fakes get one or two touches; so edges with at most ``max_empty_touches`` touches are
decided by the share of empty touches instead (rejected when at least ``min_empty_share`` of them
are empty). Both decisions are reported. Pure functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RejectionParams:
    min_area_fraction: float = 1.0 / 50.0      # a tactile mask below this is "no crack"
    max_empty_touches: int = 2                 # the paper: reject on *more than* this many
    max_empty_share: float = 0.5               # our rule for edges with few touches
    # A felt crack region with no pixel this near (m) the visual edge the touch was sent to check
    # is something else: a part edge under an overhanging pad. Hand-eye error is ~2 mm.
    association_m: float = 0.003
    # A felt region lying along the part outline the camera saw (median within this band, its
    # long axis within this angle of the side) is that edge: the band covers the hand-eye error
    # and the gel's wrap round the edge (≈ 2 mm each), and the stereo matcher's fattening of the
    # part's top over the table beside it (2–4 mm at 0.33 m on the side a D435 does not shadow).
    edge_band_m: float = 0.006
    edge_parallel_deg: float = 20.0
    # The edge as the touch felt it (``felt_part_edge``): a straight rim of the tactile image
    # departing from its blur by this much (8-bit levels over the channels), with votes of at
    # least this share of the view's short side, present along this share of its length in
    # view, within this band of the outline (m; the outline is measured 2–4 mm off at a part's
    # far side); crack pixels past it, or this near it (m: the gel's wrap and the rim's width),
    # are the edge's, not a crack's.
    edge_line_deviation: float = 12.0
    edge_line_votes_fraction: float = 0.5
    edge_line_span: float = 0.8
    edge_line_band_m: float = 0.006
    edge_wrap_m: float = 0.0005
    # A felt region another touch pressed (this share of it inside that view, this far in from
    # its border) and did not feel (under this share within the tolerance of its crack), and no
    # touch felt, is the network's (``drop_contradicted_regions``).
    confirm_covered_fraction: float = 0.5
    confirm_margin_px: int = 20
    confirm_tolerance_px: int = 15
    confirm_felt_fraction: float = 0.2


@dataclass(frozen=True)
class EdgeVerdict:
    edge: int
    touches: int
    empty_touches: int
    rejected_paper: bool               # the paper's rule alone
    rejected: bool                     # the paper's rule, plus ours for edges with few touches
    rule: str                          # which rule decided ``rejected``


def judge_edges(crack_fractions: dict[int, list[float]],
                params: RejectionParams = RejectionParams()) -> dict[int, EdgeVerdict]:
    """``crack_fractions``: per edge, the predicted crack-area fraction of each of its captured
    tactile images."""
    verdicts = {}
    for edge, fractions in crack_fractions.items():
        empty = sum(1 for f in fractions if f < params.min_area_fraction)
        paper = empty > params.max_empty_touches
        if not fractions:
            rejected, rule = False, "untouched"      # nothing felt: keep what vision saw
        elif len(fractions) <= params.max_empty_touches:
            rejected, rule = empty / len(fractions) > params.max_empty_share, "empty_share"
        else:
            rejected, rule = paper, "paper"
        verdicts[edge] = EdgeVerdict(edge, len(fractions), empty, paper, rejected, rule)
    return verdicts


def edge_crack_fractions(plan, records, results) -> dict[int, list[float]]:
    """Per plan edge, the predicted crack fractions of the captured touches at its contacts
    (a contact shared by edges counts for each). ``records``: TouchRecords whose ``target_id``
    is the contact's index in ``plan.contacts``; ``results``: index → TactileResult."""
    fractions: dict[int, list[float]] = {edge: [] for edge in plan.edges}
    for record in records:
        result = results.get(record.index)
        if result is None or not record.captured:
            continue
        for edge in plan.contacts[record.target_id].edges:
            fractions.setdefault(edge, []).append(result.crack_fraction)
    return fractions


def refine_mask(mask: np.ndarray, plan, rejected: set[int]) -> np.ndarray:
    """The visual mask less the pixels of rejected edges: each mask pixel belongs to the edge
    whose skeleton pixel is nearest to it."""
    mask = np.asarray(mask, bool)
    if not rejected or not plan.edge_pixels:
        return mask.copy()
    edge_of = np.zeros(mask.shape, np.int32)
    for edge, pixels in plan.edge_pixels.items():
        edge_of[pixels[:, 0], pixels[:, 1]] = edge + 1
    seeds = (edge_of == 0).astype(np.uint8)
    _, labels = cv2.distanceTransformWithLabels(seeds, cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    # Labels number the seed (zero) pixels; map each label back to that pixel's edge.
    rows, cols = np.nonzero(seeds == 0)
    label_to_edge = np.zeros(labels.max() + 1, np.int32)
    label_to_edge[labels[rows, cols]] = edge_of[rows, cols] - 1
    nearest_edge = label_to_edge[labels]
    return mask & ~np.isin(nearest_edge, list(rejected))
