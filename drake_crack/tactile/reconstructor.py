"""The TactileReconstructor system: touch → verdicts on the visual edges and the crack in the world.

Inputs ``contact_plan`` (ContactPlan), ``touch_log`` (TouchLog), ``tactile_results``
(TactileResults), ``X_EC`` (RigidTransform: the webcam on the flange, as calibrated), ``X_WC``
(the RGB-D camera, as calibrated) and ``segmentation`` (the visual VisualSegmentation). Output ``tactile_report`` (TactileReport): the
verdict on every planned edge under both rejection rules, the visual mask refined by touch
(``refinement``: rejected edges removed, touched footprints repainted from the aligned tactile
masks), and the world-frame reconstruction from the touches' tactile masks through each touch's
measured flange pose. It is a pure function of its inputs, which change only when a touch ends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from drake_crack.motion.touch_log import TouchLog
from drake_crack.planning.contacts import ContactPlan
from drake_crack.tactile.reconstruction import Reconstruction, merge, reconstruct_touch
from drake_crack.tactile.refinement import Footprint, refine_with_touch
from drake_crack.tactile.rejection import (EdgeVerdict, RejectionParams, edge_crack_fractions,
                                           judge_edges, refine_mask)
from drake_crack.tactile.segmenter import TactileResults
from drake_crack.vision.segmenter import VisualSegmentation


@dataclass
class TactileReport:
    verdicts: dict[int, EdgeVerdict] = field(default_factory=dict)
    refined_mask: np.ndarray | None = None
    refined_mask_paper: np.ndarray | None = None
    reconstruction: Reconstruction = field(default_factory=Reconstruction)
    alignment_shift_px: np.ndarray = field(default_factory=lambda: np.zeros(2))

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


def make_report(plan: ContactPlan, log: TouchLog, results: TactileResults, X_EC: RigidTransform,
                visual_mask: np.ndarray | None, K: np.ndarray | None = None,
                X_WC: RigidTransform | None = None,
                params: RejectionParams = RejectionParams()) -> TactileReport:
    """``K`` and ``X_WC`` (the camera's, believed) let touch repaint the mask where it touched."""
    by_index = results.by_index()
    verdicts = judge_edges(edge_crack_fractions(plan, log.records, by_index), params)
    report = TactileReport(verdicts=verdicts)
    touches = {r.index: reconstruct_touch(by_index[r.index].mask, RigidTransform(r.X_WE), X_EC,
                                          press_force_N=r.press_force_N)
               for r in log.records if r.index in by_index}
    report.reconstruction = merge([
        touches[r.index] for r in log.records if r.index in touches and _supports_a_crack(
            r, by_index[r.index], plan, report.rejected, params)])
    if visual_mask is not None:
        report.refined_mask_paper = refine_mask(visual_mask, plan, report.rejected_paper)
        report.refined_mask = refine_mask(visual_mask, plan, report.rejected)
        if K is not None and X_WC is not None:
            footprints = [Footprint(t.corners_W, t.region_W, t.centreline_W)
                          for t in touches.values()]
            report.refined_mask, report.alignment_shift_px = refine_with_touch(
                report.refined_mask, visual_mask, footprints, K, X_WC)
    return report


class TactileReconstructor(LeafSystem):
    def __init__(self, camera_K: np.ndarray, params: RejectionParams = RejectionParams()):
        super().__init__()
        self._params = params
        self._K = np.asarray(camera_K, float)
        self._plan = self.DeclareAbstractInputPort("contact_plan",
                                                   AbstractValue.Make(ContactPlan()))
        self._log = self.DeclareAbstractInputPort("touch_log", AbstractValue.Make(TouchLog()))
        self._results = self.DeclareAbstractInputPort("tactile_results",
                                                      AbstractValue.Make(TactileResults()))
        self._X_EC = self.DeclareAbstractInputPort("X_EC", AbstractValue.Make(RigidTransform()))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._segmentation = self.DeclareAbstractInputPort(
            "segmentation", AbstractValue.Make(VisualSegmentation(np.zeros((1, 1), np.float32),
                                                                  np.zeros((1, 1), bool), 0.0)))
        self.DeclareAbstractOutputPort("tactile_report", lambda: AbstractValue.Make(TactileReport()),
                                       self._calc_report)

    def _calc_report(self, context, output) -> None:
        output.set_value(make_report(self._plan.Eval(context), self._log.Eval(context),
                                     self._results.Eval(context), self._X_EC.Eval(context),
                                     self._segmentation.Eval(context).mask, self._K,
                                     self._X_WC.Eval(context), self._params))
