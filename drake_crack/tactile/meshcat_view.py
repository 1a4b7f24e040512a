"""The inspection drawn in Meshcat, not only the robot: the view framed on the structure, the
planned contacts' footprints and the visual edges once planned; as each touch is segmented, its
footprint turns green (it felt a crack) or red (flat) and the crack points it felt appear; when
the inspection is done, every judged edge in its verdict's colour (kept green, rejected red,
``draw_verdicts``, called once the Diagram has stopped) — live, and in the run's recording
(``meshcat.html``: what is drawn during the run is hidden until the time it was drawn). A
touch's felt points are every ``FELT_POINT_STEP_PX``-th pixel of its own mask (before the
report's filters) through the pressed-gel pinhole model — a few milliseconds, where a full
reconstruction would stall a streaming arm on busy cores; the report, which reconstructs every
touch again, is never evaluated inside the loop.

A visualiser, like Drake's ``MeshcatVisualizer``: it keeps what it has drawn in the system
itself, not in the Context, and never feeds back into the Diagram.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Meshcat, Rgba
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem

from drake_crack.motion.touch_log import TouchLog
from drake_crack.planning.contacts import ContactPlan
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.tactile.reconstruction import pixels_to_webcam, supported_share
from drake_crack.tactile.reconstructor import TactileReport
from drake_crack.tactile.rejection import RejectionParams
from drake_crack.tactile.segmenter import TactileResults

ROOT = "/inspection"
SEEN = Rgba(0.55, 0.55, 0.55, 1.0)
REAL = Rgba(0.0, 0.7, 0.0, 1.0)
FAKE = Rgba(0.9, 0.0, 0.0, 1.0)
FOOTPRINT = Rgba(1.0, 0.8, 0.0, 0.35)
FELT = Rgba(0.0, 0.7, 0.0, 0.45)
FLAT = Rgba(0.9, 0.0, 0.0, 0.45)
# Lines a little above the surface so the part does not hide them (m).
LIFT_M = 0.0005
FOOTPRINT_THICKNESS_M = 0.0003
# Every this many tactile pixels each way is a felt point drawn (the gel pixel is 22 µm).
FELT_POINT_STEP_PX = 4
# Where the view looks from, relative to the structure's centre (m): above and in front.
VIEW_OFFSET_M = (0.0, -0.22, 0.26)


class InspectionView(LeafSystem):
    """Inputs ``contact_plan`` (ContactPlan), ``touch_log`` (TouchLog), ``tactile_results``
    (TactileResults) and ``X_EC`` (RigidTransform, the webcam on the flange as calibrated);
    draws them under ``/inspection`` every ``period_s``. ``p_W_structure``: the structure's
    centre (world, m), which the view is framed on."""

    def __init__(self, meshcat: Meshcat, p_W_structure: np.ndarray, period_s: float,
                 params: RejectionParams = RejectionParams()):
        super().__init__()
        self._meshcat = meshcat
        self._params = params
        self._plan_in = self.DeclareAbstractInputPort("contact_plan",
                                                      AbstractValue.Make(ContactPlan()))
        self._log_in = self.DeclareAbstractInputPort("touch_log", AbstractValue.Make(TouchLog()))
        self._results_in = self.DeclareAbstractInputPort("tactile_results",
                                                         AbstractValue.Make(TactileResults()))
        self._X_EC_in = self.DeclareAbstractInputPort("X_EC",
                                                      AbstractValue.Make(RigidTransform()))
        target = np.asarray(p_W_structure, float)
        meshcat.SetCameraPose(target + np.asarray(VIEW_OFFSET_M), target)
        meshcat.Delete(ROOT)
        self._plan_time = None
        self._touches_drawn: set[int] = set()
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _show_from(self, path: str, time_s: float) -> None:
        """In the recording, ``path`` is hidden until ``time_s``."""
        recording = self._meshcat.get_mutable_recording()
        recording.SetProperty(0, path, "visible", False)
        recording.SetProperty(recording.frame(time_s), path, "visible", True)

    def _line(self, path: str, points_W: np.ndarray, rgba: Rgba) -> None:
        points = points_W[np.isfinite(points_W).all(axis=1)] + [0.0, 0.0, LIFT_M]
        if len(points) > 1:
            self._meshcat.SetLine(path, points.T, 3.0, rgba)

    def _draw_plan(self, plan: ContactPlan, time_s: float) -> None:
        box = Box(GELSIGHT.view_width_m, GELSIGHT.view_height_m, FOOTPRINT_THICKNESS_M)
        for k, contact in enumerate(plan.contacts):
            path = f"{ROOT}/contacts/{k}"
            self._meshcat.SetObject(path, box, FOOTPRINT)
            self._meshcat.SetTransform(path, contact.X_WF @ RigidTransform(
                [0.0, 0.0, -FOOTPRINT_THICKNESS_M]))
        for edge, points in plan.edges.items():
            self._line(f"{ROOT}/edges/{edge}/seen", points, SEEN)
        self._show_from(f"{ROOT}/contacts", time_s)
        self._show_from(f"{ROOT}/edges", time_s)

    def _draw_touches(self, plan: ContactPlan, context, time_s: float) -> None:
        results = self._results_in.Eval(context).by_index()
        new = [r for r in self._log_in.Eval(context).records
               if r.index in results and r.index not in self._touches_drawn]
        X_EC = self._X_EC_in.Eval(context)
        for record in new:
            self._touches_drawn.add(record.index)
            result = results[record.index]
            felt = result.crack_fraction >= self._params.min_area_fraction
            if record.target_id < len(plan.contacts):
                path = f"{ROOT}/contacts/{record.target_id}"
                self._meshcat.SetObject(path, Box(GELSIGHT.view_width_m, GELSIGHT.view_height_m,
                                                  FOOTPRINT_THICKNESS_M), FELT if felt else FLAT)
            if not felt:
                continue
            step = FELT_POINT_STEP_PX
            pixels = np.argwhere(result.mask[::step, ::step]).astype(float) * step
            X_WC = RigidTransform(record.X_WE) @ X_EC
            points = X_WC.multiply(pixels_to_webcam(
                pixels, depth_m=GELSIGHT.press_depth_m(
                    record.press_force_N, supported_share(result.mask, result.one_wall))).T).T
            if len(points):
                cloud = PointCloud(len(points))
                cloud.mutable_xyzs()[:] = (points + [0.0, 0.0, LIFT_M]).T
                path = f"{ROOT}/felt/{record.index}"
                self._meshcat.SetObject(path, cloud, 0.0004, REAL)
                self._show_from(path, time_s)

    def draw_verdicts(self, plan: ContactPlan, report: TactileReport, time_s: float) -> None:
        """Every edge touch judged, in its verdict's colour, shown from ``time_s`` on."""
        for edge, verdict in report.verdicts.items():
            if verdict.touches and edge in plan.edges:
                path = f"{ROOT}/edges/{edge}/verdict"
                self._line(path, plan.edges[edge], FAKE if verdict.rejected else REAL)
                self._show_from(path, time_s)

    def _publish(self, context) -> None:
        plan = self._plan_in.Eval(context)
        if not np.isfinite(plan.capture_time_s):
            return
        time_s = context.get_time()
        if self._plan_time != plan.capture_time_s:
            self._plan_time = plan.capture_time_s
            self._draw_plan(plan, time_s)
        self._draw_touches(plan, context, time_s)
