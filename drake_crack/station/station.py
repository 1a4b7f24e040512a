"""The station: the arm, the RGB-D camera and the GelSight as one Diagram, simulated or real.

``MakeStation`` reads the scenario's arm tag — the only place that does — and builds the
simulated station (``!SimUr5``, ``sim_station``) or the hardware one (``!RtdeUr5``,
``hardware_station``: a UR5 over RTDE with simulated or real sensors). Both export the same
ports, so whatever is wired to a station serves either; ``connect_arm`` opens what the arm
needs for a run (nothing for the simulated one; the RTDE driver, on an emulator if asked, for
the real one).

==============================  ======  ===========================================================
port                            dir     what flows (units, frame)
==============================  ======  ===========================================================
``ur5.position``                input   commanded joint angles q (6, rad)
``ur5.servo_hold``              output  ServoHold: the arm held, motion to be re-timed (hardware;
                                        never active in simulation, whose clock is the arm's)
``ur5.state_estimated``         output  [q (rad); v (rad/s)] (12)
``ur5.wrench_measured``         output  [τ (N·m); f (N)] applied to the tool, about its mount,
                                        world
``camera.rgb_image``            output  ImageRgba8U, 1280×720 by default
``camera.depth_image``          output  ImageDepth32F, metres, aligned to rgb, NaN = missing
``camera.X_WC_believed``        output  RigidTransform: the calibrated (not the true) camera pose
``gelsight.image``              output  numpy (480, 640, 3) uint8 RGB: the GelSight webcam's frame
``gelsight.reference_image``    output  numpy (480, 640, 3) uint8 RGB: its no-contact frame (the pad
                                        in the air; real: captured when the Diagram initialises)
``gelsight.contact_fraction``   output  (1): share of the pad in contact (simulated: indented;
                                        real: the frame changed from its reference)
``gelsight.X_EC_believed``      output  RigidTransform: webcam C in the flange E, as calibrated
``truth.wrench_W``              output  (6) the wrist wrench without the sensor's errors
``truth.camera.X_WC``           output  RigidTransform: the true camera pose
``truth.gelsight.height_map``   output  numpy (480, 640) float32, gel indentation in metres
``truth.query_object``          output  QueryObject of the simulated scene
``truth.body_poses``            output  list of RigidTransform, the plant's bodies in the world
``truth.contact_results``       output  ContactResults of the simulated scene
==============================  ======  ===========================================================

The ``truth.*`` ports are for evaluation and inspection only; nothing that acts reads them. Where
the world does not report a truth, its port holds a placeholder of the same type (NaN, empty):
``hardware_station`` says which.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram

from drake_crack.errors import InputError
from drake_crack.scenario import RtdeUr5, Scenario, SimUr5
from drake_crack.station import hardware_station, sim_station

CONTRACT_PORTS = ("ur5.servo_hold", "ur5.state_estimated", "ur5.wrench_measured",
                  "camera.rgb_image", "camera.depth_image", "camera.X_WC_believed",
                  "gelsight.image", "gelsight.reference_image", "gelsight.contact_fraction",
                  "gelsight.X_EC_believed")
TRUTH_PORTS = ("truth.wrench_W", "truth.camera.X_WC", "truth.gelsight.height_map",
               "truth.query_object", "truth.body_poses", "truth.contact_results")
# The emulator outlives any one hardware-in-the-loop inspection of a default structure.
EMULATOR_LIFETIME_S = 1800.0


def _sim_station(scenario: Scenario, meshcat: Meshcat | None, arm_driver) -> Diagram:
    if arm_driver is not None:
        raise InputError("arm: a simulated arm (!SimUr5) takes no arm driver")
    return sim_station.MakeSimStation(scenario, meshcat)


def _hardware_station(scenario: Scenario, meshcat: Meshcat | None, arm_driver) -> Diagram:
    if arm_driver is None:
        raise InputError("arm: !RtdeUr5 needs a connected arm driver (connect_arm)")
    return hardware_station.MakeHardwareStation(scenario, arm_driver, meshcat)


@contextlib.contextmanager
def _no_driver(scenario: Scenario, run_dir: Path):
    yield None


@contextlib.contextmanager
def _rtde_driver(scenario: Scenario, run_dir: Path):
    """The connected RTDE driver (its command log in ``arm_log.jsonl``), on a loopback emulator
    launched for the run when the scenario asks for one; stopped and closed after."""
    with contextlib.ExitStack() as stack:
        if scenario.arm.launch_emulator:
            stack.enter_context(hardware_station.launch_emulator_for(
                scenario, EMULATOR_LIFETIME_S, workdir=(run_dir / "emulator").resolve()))
        driver = hardware_station.driver_from_scenario(scenario,
                                                       log_path=run_dir / "arm_log.jsonl")
        driver.connect()
        stack.callback(driver.close)
        yield driver


# Per arm tag: the station builder and what a run opens for the arm.
_ARMS = {SimUr5: (_sim_station, _no_driver), RtdeUr5: (_hardware_station, _rtde_driver)}


def MakeStation(scenario: Scenario, meshcat: Meshcat | None = None,
                arm_driver=None) -> Diagram:
    """The station Diagram (named ``station``) for the scenario's arm: simulated, or the real
    one on ``arm_driver`` (connected: ``connect_arm``). Its ports are the table above."""
    build, _ = _ARMS[type(scenario.arm)]
    return build(scenario, meshcat, arm_driver)


def connect_arm(scenario: Scenario, run_dir: str | Path):
    """A context manager: what ``MakeStation`` needs as ``arm_driver`` for this scenario (None
    for a simulated arm), closed when the run ends however it ends."""
    _, connect = _ARMS[type(scenario.arm)]
    return connect(scenario, Path(run_dir))
