"""The TactileReconstructor system: touch → verdicts on the visual edges and the crack in the world.

Inputs ``contact_plan`` (ContactPlan), ``touch_log`` (TouchLog), ``tactile_results``
(TactileResults), ``X_EC`` (RigidTransform: the webcam on the flange, as calibrated) and
``segmentation`` (the visual VisualSegmentation). Output ``tactile_report`` (TactileReport): the
verdict on every planned edge under both rejection rules, the visual mask refined by touch (the
paper's: the rejected edges' pixels removed, under each rule), and the world-frame reconstruction
from the touches' tactile masks through each touch's measured flange pose, each touch keeping
only the crack regions near the visual edges it was sent to check, not lying along the part's
outline (the plan's ``part_outline_W``, from the camera's depth) and not contradicted by another
touch that pressed the same place (``drop_contradicted_regions``) — the last two do not count as
crack in the rejection rules either — with the flat gel beside one wall that lies on the part
(``one_wall_gaps``), which does; each touch's depth is read for the share of its pad on the
surface (``supported_share``). It is a pure function of its
inputs, which change only when a touch ends.

Repainting touched footprints of the visual mask from the tactile masks was tried and left out:
the tactile crack lands in the camera image through the *believed* camera pose, and the hand-eye
error (1 mm / 0.3°, several pixels) misplaces it by more than the crack's width. Aligning it to
the visual mask's skeleton does not help — that skeleton sits a pixel to the side of the true
gap (the camera sees one wall). Measured on s06: rejection alone IoU 0.63; repainting 0.45,
with alignment 0.37; with the true camera pose it would be 0.72.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from drake_crack.motion.touch_log import TouchLog
from drake_crack.planning.contacts import ContactPlan
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.tactile.reconstruction import (Reconstruction, clip_beyond_edge, crack_regions,
                                                drop_contradicted_regions, felt_part_edge,
                                                merge, one_wall_gaps, reconstruct_touch,
                                                supported_share)
from drake_crack.tactile.rejection import (EdgeVerdict, RejectionParams, edge_crack_fractions,
                                           judge_edges, refine_mask)
from drake_crack.tactile.segmenter import TactileResult, TactileResults
from drake_crack.tactile.wide_gap import with_wide_gaps
from drake_crack.vision.segmenter import VisualSegmentation


@dataclass
class TactileReport:
    verdicts: dict[int, EdgeVerdict] = field(default_factory=dict)
    refined_mask: np.ndarray | None = None
    refined_mask_paper: np.ndarray | None = None
    reconstruction: Reconstruction = field(default_factory=Reconstruction)
    # Per captured touch (log index): the crack share of its mask after the part's edge and
    # contradicted regions are taken out — what the rules judged.
    crack_fraction_by_touch: dict[int, float] = field(default_factory=dict)

    @property
    def rejected(self) -> set[int]:
        return {e for e, v in self.verdicts.items() if v.rejected}

    @property
    def rejected_paper(self) -> set[int]:
        return {e for e, v in self.verdicts.items() if v.rejected_paper}


def _supports_a_crack(record, result, plan: ContactPlan, rejected: set[int],
                      params: RejectionParams) -> bool:
    """Only touches that felt a crack, on an edge touch did not reject, reconstruct: the few
    pixels a flat touch may show are noise, as the rejection rule itself says."""
    edges = set(plan.contacts[record.target_id].edges) if record.target_id < len(
        plan.contacts) else set()
    return result.crack_fraction >= params.min_area_fraction and not edges <= rejected


def _checked_edges_W(record, plan: ContactPlan) -> np.ndarray | None:
    """The world points of the visual edges a touch was planned on."""
    if record.target_id >= len(plan.contacts):
        return None
    edges = [plan.edges[e] for e in plan.contacts[record.target_id].edges if e in plan.edges]
    return np.concatenate(edges) if edges else None


def _off_the_outline(record, result: TactileResult, plan: ContactPlan, X_EC: RigidTransform,
                     params: RejectionParams, share: float) -> TactileResult:
    """The result less the regions lying along the part's outline — a touch that felt only the
    part's edge (a visual edge ending there, the pad hanging over) felt no crack — and less
    what lies past the edge where the touch felt it (a crack running off the part); with the
    flat gel beside one wall that lies on the part, away from its outline (``one_wall_gaps``:
    a gap one wall of which is out of view), added as a wide gap (``with_wide_gaps``) and kept
    as ``one_wall``."""
    if len(plan.part_outline_W) < 3:
        return dataclasses.replace(result, one_wall=None)
    X_WE = RigidTransform(record.X_WE)
    X_WC = X_WE @ X_EC
    mask = crack_regions(result.mask, X_WE, X_EC, press_force_N=record.press_force_N,
                         part_outline_W=plan.part_outline_W, edge_band_m=params.edge_band_m,
                         edge_parallel_deg=params.edge_parallel_deg, supported_share=share)
    if mask.any():
        wrap_px = params.edge_wrap_m / GELSIGHT.pixel_m
        edge = felt_part_edge(record.image, mask, X_WC, plan.part_outline_W,
                              params.edge_line_band_m, params.edge_parallel_deg,
                              params.edge_line_deviation, params.edge_line_votes_fraction,
                              params.edge_line_span, wrap_px)
        if edge is not None:
            mask = clip_beyond_edge(mask, edge, wrap_px)
    one_wall = None
    if result.one_wall is not None:
        one_wall = one_wall_gaps(result.one_wall, X_WC,
                                 GELSIGHT.press_depth_m(record.press_force_N, share),
                                 plan.part_outline_W, params.edge_band_m)
        # As a gap found with both walls: what the network marked along its wall is its
        # reading of the wall's rim.
        mask = with_wide_gaps(mask, one_wall)
    return TactileResult(result.index, mask, float(mask.mean()),
                         one_wall if one_wall is not None and one_wall.any() else None)


def _confirmed(records, by_index: dict[int, TactileResult], X_EC: RigidTransform,
               params: RejectionParams, shares: dict[int, float]) -> dict[int, TactileResult]:
    """The results less the regions other touches contradict (``drop_contradicted_regions``)."""
    records = [r for r in records if r.index in by_index]
    masks = drop_contradicted_regions(
        [by_index[r.index].mask for r in records], [RigidTransform(r.X_WE) @ X_EC for r in records],
        [GELSIGHT.press_depth_m(r.press_force_N, shares[r.index]) for r in records],
        margin_px=params.confirm_margin_px, tolerance_px=params.confirm_tolerance_px,
        covered_fraction=params.confirm_covered_fraction,
        felt_fraction=params.confirm_felt_fraction)
    confirmed = {}
    for r, m in zip(records, masks):
        one_wall = by_index[r.index].one_wall
        one_wall = None if one_wall is None or not (one_wall & m).any() else one_wall & m
        confirmed[r.index] = TactileResult(r.index, m, float(m.mean()), one_wall)
    return confirmed


def make_report(plan: ContactPlan, log: TouchLog, results: TactileResults, X_EC: RigidTransform,
                visual_mask: np.ndarray | None,
                params: RejectionParams = RejectionParams()) -> TactileReport:
    raw = results.by_index()
    # As segmented, before any region goes as the part's edge: past it the gel hangs free too.
    shares = {i: supported_share(result.mask, result.one_wall) for i, result in raw.items()}
    # Masks less the part's edge and what other touches contradict, once per touch; the
    # rejection rules and the reconstruction below start from them.
    off_outline = {r.index: _off_the_outline(r, raw[r.index], plan, X_EC, params,
                                             shares[r.index])
                   for r in log.records if r.index in raw}
    by_index = _confirmed(log.records, off_outline, X_EC, params, shares)
    verdicts = judge_edges(edge_crack_fractions(plan, log.records, by_index), params)
    report = TactileReport(verdicts=verdicts, crack_fraction_by_touch={
        i: result.crack_fraction for i, result in by_index.items()})
    supporting = [r for r in log.records if r.index in by_index and _supports_a_crack(
        r, by_index[r.index], plan, report.rejected, params)]
    report.reconstruction = merge([
        reconstruct_touch(by_index[r.index].mask, RigidTransform(r.X_WE), X_EC,
                          press_force_N=r.press_force_N, near_W=_checked_edges_W(r, plan),
                          association_m=params.association_m,
                          one_wall=by_index[r.index].one_wall, supported_share=shares[r.index])
        for r in supporting], [r.index for r in supporting])
    if visual_mask is not None:
        report.refined_mask_paper = refine_mask(visual_mask, plan, report.rejected_paper)
        report.refined_mask = refine_mask(visual_mask, plan, report.rejected)
    return report


class TactileReconstructor(LeafSystem):
    def __init__(self, params: RejectionParams = RejectionParams()):
        super().__init__()
        self._params = params
        self._plan = self.DeclareAbstractInputPort("contact_plan",
                                                   AbstractValue.Make(ContactPlan()))
        self._log = self.DeclareAbstractInputPort("touch_log", AbstractValue.Make(TouchLog()))
        self._results = self.DeclareAbstractInputPort("tactile_results",
                                                      AbstractValue.Make(TactileResults()))
        self._X_EC = self.DeclareAbstractInputPort("X_EC", AbstractValue.Make(RigidTransform()))
        self._segmentation = self.DeclareAbstractInputPort(
            "segmentation", AbstractValue.Make(VisualSegmentation(np.zeros((1, 1), np.float32),
                                                                  np.zeros((1, 1), bool), 0.0)))
        self.DeclareAbstractOutputPort("tactile_report", lambda: AbstractValue.Make(TactileReport()),
                                       self._calc_report)

    def _calc_report(self, context, output) -> None:
        output.set_value(make_report(self._plan.Eval(context), self._log.Eval(context),
                                     self._results.Eval(context), self._X_EC.Eval(context),
                                     self._segmentation.Eval(context).mask, self._params))
