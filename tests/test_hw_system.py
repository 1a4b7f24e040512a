"""The hardware arm system on a stand-in driver: ports, streaming, safety stop."""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from hw_ur5_rtde.system import RtdeUr5System, TrackingError, check_tracking, wrench_W_from_base


class StandInDriver:
    """Reaches each streamed target; its wrist feels [f; τ] = [0, 0, 7, 0.1, 0, 0] (base)."""

    def __init__(self, q0):
        self.q = np.array(q0, float)
        self.targets, self.stopped = [], False

    def state(self):
        return SimpleNamespace(q_rad=self.q.copy(), qd_rad_s=np.zeros(6),
                               wrench_N=np.array([0, 0, 7.0, 0.1, 0, 0]))

    def servo_joints(self, q, time_s, lookahead_s, gain):
        self.targets.append(np.array(q))
        self.q = np.array(q)

    def stop(self):
        self.stopped = True
        return True


def test_tracking_check_names_the_joint():
    check_tracking(np.full(6, 0.01), np.zeros(6), 0.05)
    with pytest.raises(TrackingError, match="joint 2"):
        check_tracking(np.array([0, 0, 0.2, 0, 0, 0]), np.zeros(6), 0.05)


def test_wrench_goes_to_the_station_convention():
    R_WB = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])      # base yawed 90°
    np.testing.assert_allclose(wrench_W_from_base([1, 0, 5, 0, 0.2, 0], R_WB),
                               [-0.2, 0, 0, 0, 1, 5])


def test_system_streams_targets_in_events_and_exports_measurements():
    driver = StandInDriver(np.zeros(6))
    system = RtdeUr5System(driver, period_s=0.008)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    port = system.GetInputPort("ur5.position")
    port.FixValue(context, np.zeros(6))
    simulator.Initialize()
    for k in range(1, 60):
        port.FixValue(context, np.full(6, 0.2 * k * 0.008))   # a 0.2 rad/s ramp
        simulator.AdvanceTo(k * 0.008)
    # One send per period (t = 0 … 58·0.008: an event at the end time runs on the next step),
    # each carrying the command present at that event.
    assert len(driver.targets) == 59
    np.testing.assert_allclose(np.diff([t[0] for t in driver.targets]), 0.2 * 0.008)
    q = system.GetOutputPort("ur5.state_estimated").Eval(context)[:6]
    np.testing.assert_allclose(q, driver.targets[-2], atol=1e-12)   # measured before the last
    np.testing.assert_allclose(system.GetOutputPort("ur5.wrench_measured").Eval(context),
                               [0.1, 0, 0, 0, 0, 7.0])
    assert not driver.stopped


def test_a_command_far_from_the_arm_stops_it():
    driver = StandInDriver(np.zeros(6))
    system = RtdeUr5System(driver, period_s=0.008)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("ur5.position").FixValue(context, np.array([0.5, 0, 0, 0, 0, 0]))
    simulator.Initialize()
    with pytest.raises(Exception, match="max_tracking_error_rad"):
        simulator.AdvanceTo(0.02)
    assert driver.stopped and not driver.targets
