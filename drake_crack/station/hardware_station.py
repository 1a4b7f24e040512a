"""The station with the real arm: a UR5 over RTDE (``hw_ur5_rtde``) in place of the simulated
plant, exporting the simulated station's ports (``drake_crack.station.station`` lists them).

With ``arm.sensors: simulated`` (hardware-in-the-loop) the RGB-D camera and the GelSight are the
simulation's, rendered with the simulated arm *following the real one*: the measured joints are
the simulated arm's position command, so the simulated pad meets the simulated structure where
the real arm puts it, and the tactile image and height map come from that contact. The force the
contact detector sees is the real arm's (or the emulator's) wrist wrench. With ``arm.sensors:
real`` the camera and GelSight ports come from ``hw_ur5_rtde.realsense`` and
``hw_ur5_rtde.gelsight_webcam``, the calibrated poses from the scenario (``camera`` is the
hand-eye result; ``gelsight.calibration_*`` the webcam's mount calibration); the GelSight's
``gelsight.contact_fraction`` is its frame's change from the reference frame.

Truths the real world does not report are placeholders of the same types: NaN for the wrench
(with simulated sensors too: the follower's contact is not the real arm's) and the camera pose's
translation, an empty height map, empty scene queries (the world body alone). With simulated sensors the other truths
are the follower simulation's.

``launch_emulator_for`` starts the loopback controller emulator for a scenario whose arm is on
127.0.0.1, its virtual plate where the pad meets the structure's top face with the flange
pointing down.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, MatrixGain

from drake_crack.errors import InputError
from drake_crack.scenario import RtdeUr5, Scenario, SimUr5
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.station.info import station_info
from drake_crack.station.sim_station import MakeSimStation
from hw_ur5_rtde.arm import DriverLimits
from hw_ur5_rtde.driver import RtdeUr5Driver
from hw_ur5_rtde.system import RtdeUr5System

# Ports of the follower simulation the hardware-in-the-loop station passes through unchanged.
_SENSOR_PORTS = ("camera.rgb_image", "camera.depth_image", "camera.X_WC_believed",
                 "gelsight.image", "gelsight.reference_image", "gelsight.contact_fraction",
                 "gelsight.X_EC_believed",
                 "truth.camera.X_WC", "truth.gelsight.height_map", "truth.query_object",
                 "truth.body_poses", "truth.contact_results")


def _arm(scenario: Scenario) -> RtdeUr5:
    if scenario.arm.simulated:
        raise InputError("arm: the real arm's commands need arm: !RtdeUr5, the scenario has a "
                         "simulated one")
    return scenario.arm


def driver_from_scenario(scenario: Scenario, log_path: str | Path | None = None,
                         host: str | None = None) -> RtdeUr5Driver:
    """The RTDE driver, its limits no looser than the scenario's motion limits (not connected),
    for the arm at ``host`` (default the scenario's; either must be in ``arm.allowed_hosts``)."""
    arm, motion = _arm(scenario), scenario.motion
    limits = DriverLimits(
        joint_speed_rad_s=float(np.max(motion.max_velocity_rad_s)),
        joint_accel_rad_s2=float(np.max(motion.max_acceleration_rad_s2)),
        tcp_speed_m_s=max(motion.approach_speed_m_s, motion.retract_speed_m_s),
        press_speed_max_m_s=motion.press_speed_m_s,
        force_cap_max_N=scenario.contact_detector.force_cap_N,
        press_travel_max_m=scenario.contact_detector.travel_limit_m)
    return RtdeUr5Driver(host or arm.host, arm.allowed_hosts, arm.controller, arm.frequency_hz, limits,
                         log_path=log_path, watchdog_hz=arm.watchdog_hz,
                         idle_watchdog_hz=arm.idle_watchdog_hz,
                         stream_stall_limit_s=arm.streaming.stall_limit_s)


def plate_height_m(scenario: Scenario) -> float:
    """Height in the robot base frame of the flange when the undeformed gel face touches the
    structure's top face, flange pointing down: the emulator's virtual plate for a TCP at the
    flange."""
    info = station_info(scenario)
    top_W = info.X_WS.translation()[2]
    face_below_flange_m = info.X_EG_true.translation()[2] + GELSIGHT.length_m
    return float(top_W + face_below_flange_m - _arm(scenario).base_position_m[2])


def launch_emulator_for(scenario: Scenario, lifetime_s: float, workdir: str | Path | None = None):
    """The emulator (a context manager) for this scenario's arm, controller and structure."""
    from hw_ur5_rtde.emulator import launch

    arm = _arm(scenario)
    return launch(controller=arm.controller, z_plate_m=plate_height_m(scenario),
                  lifetime_s=lifetime_s, initial_q_rad=arm.initial_q_rad,
                  stiffness_N_per_m=GELSIGHT.gel_stiffness_N_per_m, seed=scenario.random_seed,
                  servo_lag_s=arm.emulated_servo_lag_s, faults=arm.emulator_faults,
                  workdir=workdir)


def _follower_scenario(scenario: Scenario) -> Scenario:
    arm = _arm(scenario)
    return dataclasses.replace(scenario, arm=SimUr5(
        initial_q_rad=list(arm.initial_q_rad), base_position_m=list(arm.base_position_m),
        control_period_s=arm.control_period_s))


def _add_arm(builder: DiagramBuilder, scenario: Scenario, driver) -> RtdeUr5System:
    arm = _arm(scenario)
    real = builder.AddNamedSystem("ur5_rtde", RtdeUr5System(driver, arm.control_period_s,
                                                            arm.streaming))
    builder.ExportInput(real.GetInputPort("ur5.position"), "ur5.position")
    for name in ("ur5.state_estimated", "ur5.wrench_measured", "ur5.servo_hold"):
        builder.ExportOutput(real.GetOutputPort(name), name)
    return real


def _world_only_body_poses() -> AbstractValue:
    """A plant's body poses with no body but the world: the real world's placeholder, of the
    type a plant's port has (its value type exists once a plant made one)."""
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    return plant.get_body_poses_output_port().Allocate()


def _export_constant(builder: DiagramBuilder, name: str, value: AbstractValue) -> None:
    source = builder.AddNamedSystem(name, ConstantValueSource(value))
    builder.ExportOutput(source.get_output_port(), name)


def _add_real_sensors(builder: DiagramBuilder, scenario: Scenario) -> None:
    from hw_ur5_rtde.gelsight_webcam import GelSightWebcam, GelSightWebcamSystem, WebcamSettings
    from hw_ur5_rtde.realsense import RealSenseD435i, RealSenseSettings, RealSenseSystem

    arm, camera = _arm(scenario), scenario.camera
    device = int(arm.gelsight_device) if arm.gelsight_device.isdigit() else arm.gelsight_device
    gel = builder.AddNamedSystem("gelsight.webcam", GelSightWebcamSystem(GelSightWebcam(
        WebcamSettings(device=device, width=GELSIGHT.image_width_px,
                       height=GELSIGHT.image_height_px, exposure=arm.gelsight_exposure))))
    for name in ("gelsight.image", "gelsight.reference_image", "gelsight.contact_fraction"):
        builder.ExportOutput(gel.GetOutputPort(name), name)
    rgbd = builder.AddNamedSystem("camera.realsense", RealSenseSystem(RealSenseD435i(
        RealSenseSettings(serial=arm.realsense_serial, width=camera.width,
                          height=camera.height))))
    for name in ("camera.rgb_image", "camera.depth_image"):
        builder.ExportOutput(rgbd.GetOutputPort(name), name)
    X_EC = scenario.gelsight.X_EC_believed(GELSIGHT.X_GC)
    _export_constant(builder, "camera.X_WC_believed", AbstractValue.Make(camera.X_WC()))
    _export_constant(builder, "gelsight.X_EC_believed", AbstractValue.Make(X_EC))
    _export_constant(builder, "truth.camera.X_WC",
                     AbstractValue.Make(RigidTransform([np.nan] * 3)))
    _export_constant(builder, "truth.gelsight.height_map",
                     AbstractValue.Make(np.zeros((0, 0), np.float32)))
    _export_constant(builder, "truth.query_object", AbstractValue.Make(QueryObject()))
    _export_constant(builder, "truth.body_poses", _world_only_body_poses())
    _export_constant(builder, "truth.contact_results", AbstractValue.Make(ContactResults()))


def _export_unknown_wrench(builder: DiagramBuilder) -> None:
    unknown = builder.AddNamedSystem("truth.wrench_W", ConstantVectorSource(np.full(6, np.nan)))
    builder.ExportOutput(unknown.get_output_port(), "truth.wrench_W")


def MakeHardwareStation(scenario: Scenario, driver, meshcat: Meshcat | None = None) -> Diagram:
    """The station (named ``station``) with ``driver`` (connected by the caller) as the arm, and
    the simulation's sensors following it (``arm.sensors: simulated``) or the real ones."""
    builder = DiagramBuilder()
    real = _add_arm(builder, scenario, driver)
    _export_unknown_wrench(builder)
    if _arm(scenario).sensors == "real":
        _add_real_sensors(builder, scenario)
        diagram = builder.Build()
        diagram.set_name("station")
        return diagram
    follower = builder.AddNamedSystem("simulation", MakeSimStation(
        _follower_scenario(scenario), meshcat))
    measured_q = builder.AddNamedSystem("measured_q", MatrixGain(np.hstack([np.eye(6),
                                                                            np.zeros((6, 6))])))
    builder.Connect(real.GetOutputPort("ur5.state_estimated"), measured_q.get_input_port())
    builder.Connect(measured_q.get_output_port(), follower.GetInputPort("ur5.position"))
    for name in _SENSOR_PORTS:
        builder.ExportOutput(follower.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram
