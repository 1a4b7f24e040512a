"""Wiring the touch controller to a station's ports.

``AddTouchController`` adds the sequencer, the TrajectorySource (ruckig) and the detector, and
connects them to the station's ports (``drake_crack.station.station`` lists them), which the
simulated and the hardware station both export, so the same wiring serves either.
``MakeTouchDiagram`` is a station + the controller + a fixed list of touch targets: the passive
scan, or any hand-made set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from drake_crack.motion.contact_detector import ForceContactDetector
from drake_crack.motion.sequencer import TouchSequencer, TouchTargets
from drake_crack.motion.touch_log import TouchWriter
from drake_crack.motion.trajectory_source import TrajectorySource
from drake_crack.scenario import Scenario
from drake_crack.station.gelsight import GELSIGHT


def AddTouchController(builder: DiagramBuilder, station: Diagram, scenario: Scenario,
                       run_dir: str | Path | None = None, background_writes: bool | None = None
                       ) -> tuple[TouchSequencer, ForceContactDetector]:
    """Adds the sequencer, the trajectory source and the detector, and connects them to the
    station. The sequencer's ``targets`` input is left for the caller. ``background_writes``:
    the touch records written on a worker thread (``TouchWriter``; the caller flushes them,
    ``TouchSequencer.flush_writes``), by default with an arm streaming from the loop."""
    arm = scenario.arm
    period = arm.control_period_s
    q_home = np.asarray(arm.initial_q_rad)
    X_WB = RigidTransform(arm.base_position_m)
    sequencer = builder.AddNamedSystem("touch_sequencer", TouchSequencer(
        q_home, X_WB, GELSIGHT.X_GF, scenario.motion, scenario.contact_detector, period,
        repeatability_m=arm.repeatability_m, seed=scenario.random_seed,
        writer=TouchWriter(Path(run_dir) if run_dir is not None else None,
                           background=(not scenario.arm.simulated
                                       if background_writes is None else background_writes))))
    source = builder.AddNamedSystem("trajectory_source", TrajectorySource(
        q_home, X_WB, GELSIGHT.X_GF, scenario.motion, period))
    detector = builder.AddNamedSystem("force_contact_detector", ForceContactDetector(
        scenario.contact_detector, period))
    builder.Connect(sequencer.GetOutputPort("motion_request"), source.GetInputPort("request"))
    builder.Connect(source.GetOutputPort("position_command"),
                    station.GetInputPort("ur5.position"))
    builder.Connect(source.GetOutputPort("status"), sequencer.GetInputPort("motion_status"))
    builder.Connect(station.GetOutputPort("ur5.servo_hold"), source.GetInputPort("servo_hold"))
    for station_port, sequencer_port in (
            ("ur5.state_estimated", "state_estimated"), ("ur5.wrench_measured", "wrench_W"),
            ("gelsight.image", "tactile_image"), ("gelsight.contact_fraction",
                                                   "gel_contact_fraction"),
            ("truth.gelsight.height_map", "height_map"), ("truth.wrench_W", "true_wrench_W")):
        builder.Connect(station.GetOutputPort(station_port),
                        sequencer.GetInputPort(sequencer_port))
    builder.Connect(detector.GetOutputPort("status"), sequencer.GetInputPort("detector_status"))
    builder.Connect(sequencer.GetOutputPort("detector_command"), detector.GetInputPort("command"))
    builder.Connect(sequencer.GetOutputPort("X_WF_measured"), detector.GetInputPort("X_WF"))
    builder.Connect(station.GetOutputPort("ur5.wrench_measured"),
                    detector.GetInputPort("wrench_W"))
    builder.Connect(station.GetOutputPort("gelsight.contact_fraction"),
                    detector.GetInputPort("gel_contact_fraction"))
    return sequencer, detector


def MakeTouchDiagram(station: Diagram, scenario: Scenario, targets: TouchTargets,
                     run_dir: str | Path | None = None) -> Diagram:
    """``station`` (``drake_crack.station.station.MakeStation``) + touch controller visiting a
    fixed list of targets."""
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station)
    sequencer, _ = AddTouchController(builder, station, scenario, run_dir)
    source = builder.AddNamedSystem("touch_targets",
                                    ConstantValueSource(AbstractValue.Make(targets)))
    builder.Connect(source.get_output_port(), sequencer.GetInputPort("targets"))
    builder.ExportOutput(sequencer.GetOutputPort("touch_log"), "touch_log")
    builder.ExportOutput(sequencer.GetOutputPort("done"), "done")
    diagram = builder.Build()
    diagram.set_name("touch_diagram")
    return diagram
