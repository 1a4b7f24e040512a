"""The whole inspection as one Drake Diagram (the design's shape):

camera → VisualCrackSegmenter → ContactPlanner → PlanTargets → TouchSequencer ⇄ TrajectorySource
(ruckig) → UR5 (station: simulated plant, or the RTDE port) with the ForceContactDetector →
GelSight → TactileCrackSegmenter → TactileReconstructor.

One ``Simulator`` drives it all: the segmenter captures at initialisation, the planner plans that
capture, the sequencer waits for the plan and touches, the tactile segmenter and the
reconstructor follow the touch log. Given a Meshcat, ``InspectionView`` draws the plan and the
verdicts in it as they come.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from drake_crack.motion.builder import AddTouchController
from drake_crack.motion.sequencer import TouchTargets
from drake_crack.planning.contacts import ContactPlan
from drake_crack.planning.system import ContactPlanner
from drake_crack.scenario import Scenario
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.station.info import station_info
from drake_crack.station.station import MakeStation
from drake_crack.tactile.meshcat_view import InspectionView
from drake_crack.tactile.reconstructor import TactileReconstructor
from drake_crack.tactile.segmenter import (DEFAULT_TACTILE_WEIGHTS, TactileCrackSegmenter,
                                           TactileSegmentation)
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS, VisualCrackSegmenter


# How often the Meshcat view looks for a new plan or verdict (simulated s): a touch takes ~1.5 s.
INSPECTION_VIEW_PERIOD_S = 0.25


class PlanTargets(LeafSystem):
    """Input ``contact_plan``; output ``targets``: its contacts as touch targets, ready once the
    plan comes from a capture."""

    def __init__(self):
        super().__init__()
        self._plan = self.DeclareAbstractInputPort("contact_plan",
                                                   AbstractValue.Make(ContactPlan()))
        self.DeclareAbstractOutputPort("targets", lambda: AbstractValue.Make(TouchTargets()),
                                       self._calc)
        self._converted: tuple[ContactPlan | None, TouchTargets] = (None, TouchTargets())

    def _calc(self, context, output) -> None:
        # Asked for after each planner poll (its state is rewritten, if unchanged): the targets
        # of the plan last converted are kept, a published plan is never changed.
        plan = self._plan.Eval(context)
        if self._converted[0] is not plan:
            self._converted = (plan, TouchTargets.from_plan(plan)
                               if np.isfinite(plan.capture_time_s) else TouchTargets())
        output.set_value(self._converted[1])


def MakeInspectionDiagram(scenario: Scenario, run_dir: str | Path | None = None,
                          meshcat: Meshcat | None = None,
                          vision_weights: str | Path = DEFAULT_VISION_WEIGHTS,
                          tactile_weights: str | Path = DEFAULT_TACTILE_WEIGHTS,
                          arm_driver=None) -> Diagram:
    """The active inspection Diagram (named ``inspection``). Exports ``segmentation``,
    ``contact_plan``, ``touch_log``, ``tactile_results``, ``tactile_report`` and ``done``.
    The station is ``MakeStation``'s: with ``arm: !RtdeUr5`` the real arm on ``arm_driver``
    (connected, ``connect_arm``)."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat, arm_driver))
    camera = scenario.camera
    segmenter = builder.AddNamedSystem("visual_crack_segmenter", VisualCrackSegmenter(
        camera.width, camera.height, weights_path=vision_weights,
        rendered=scenario.arm.sensors_rendered))
    builder.Connect(station.GetOutputPort("camera.rgb_image"), segmenter.get_input_port())
    planner = builder.AddNamedSystem("contact_planner", ContactPlanner(
        camera.width, camera.height, camera.K(), scenario.planner))
    builder.Connect(segmenter.GetOutputPort("segmentation"), planner.GetInputPort("segmentation"))
    builder.Connect(station.GetOutputPort("camera.depth_image"),
                    planner.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("camera.X_WC_believed"), planner.GetInputPort("X_WC"))
    targets = builder.AddNamedSystem("plan_targets", PlanTargets())
    builder.Connect(planner.GetOutputPort("contact_plan"), targets.get_input_port())
    # Touch records are written beside the loop (``run_active`` flushes them).
    sequencer, _ = AddTouchController(builder, station, scenario, run_dir, background_writes=True)
    builder.Connect(targets.get_output_port(), sequencer.GetInputPort("targets"))
    # Frames are segmented off the loop: an arm streaming from it must not stall, and in
    # simulation the network runs beside the physics.
    tactile = builder.AddNamedSystem("tactile_crack_segmenter", TactileCrackSegmenter(
        TactileSegmentation(tactile_weights, wide_gaps=scenario.wide_gaps),
        scenario.arm.control_period_s,
        (GELSIGHT.image_height_px, GELSIGHT.image_width_px, 3),
        background=True))
    builder.Connect(sequencer.GetOutputPort("touch_log"), tactile.GetInputPort("touch_log"))
    builder.Connect(station.GetOutputPort("gelsight.reference_image"),
                    tactile.GetInputPort("gelsight_reference"))
    reconstructor = builder.AddNamedSystem("tactile_reconstructor",
                                           TactileReconstructor())
    builder.Connect(planner.GetOutputPort("contact_plan"),
                    reconstructor.GetInputPort("contact_plan"))
    builder.Connect(sequencer.GetOutputPort("touch_log"), reconstructor.GetInputPort("touch_log"))
    builder.Connect(tactile.get_output_port(), reconstructor.GetInputPort("tactile_results"))
    builder.Connect(station.GetOutputPort("gelsight.X_EC_believed"),
                    reconstructor.GetInputPort("X_EC"))
    builder.Connect(segmenter.GetOutputPort("segmentation"),
                    reconstructor.GetInputPort("segmentation"))
    if meshcat is not None:
        view = builder.AddNamedSystem("inspection_view", InspectionView(
            meshcat, station_info(scenario).X_WS.translation(), INSPECTION_VIEW_PERIOD_S))
        builder.Connect(planner.GetOutputPort("contact_plan"), view.GetInputPort("contact_plan"))
        builder.Connect(sequencer.GetOutputPort("touch_log"), view.GetInputPort("touch_log"))
        builder.Connect(tactile.get_output_port(), view.GetInputPort("tactile_results"))
        builder.Connect(station.GetOutputPort("gelsight.X_EC_believed"),
                        view.GetInputPort("X_EC"))
    builder.ExportOutput(segmenter.GetOutputPort("segmentation"), "segmentation")
    builder.ExportOutput(planner.GetOutputPort("contact_plan"), "contact_plan")
    builder.ExportOutput(sequencer.GetOutputPort("touch_log"), "touch_log")
    builder.ExportOutput(tactile.get_output_port(), "tactile_results")
    builder.ExportOutput(reconstructor.get_output_port(), "tactile_report")
    builder.ExportOutput(sequencer.GetOutputPort("done"), "done")
    diagram = builder.Build()
    diagram.set_name("inspection")
    return diagram
