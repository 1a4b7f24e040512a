"""The hardware arm system on a stand-in driver: ports, streaming law, safety stop."""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from hw_ur5_rtde.system import (RtdeUr5System, StreamingLimits, TrackingError,
                                joint_velocity_command, wrench_W_from_base)


class StandInDriver:
    """Integrates the commanded joint velocity; its wrist feels [f; τ] = [0, 0, 7, 0.1, 0, 0]."""

    def __init__(self, q0):
        self.q = np.array(q0, float)
        self.qd = np.zeros(6)
        self.commands, self.stopped = [], False

    def state(self):
        return SimpleNamespace(q_rad=self.q.copy(), qd_rad_s=self.qd.copy(),
                               wrench_N=np.array([0, 0, 7.0, 0.1, 0, 0]))

    def speed_joints(self, qd, accel, time_s):
        self.commands.append(np.array(qd))
        self.qd = np.array(qd)
        self.q = self.q + self.qd * time_s

    def stop(self):
        self.stopped = True
        return True


def test_velocity_command_follows_and_clamps():
    limits = StreamingLimits(max_velocity_rad_s=(1.0,) * 6, gain_per_s=5.0)
    v = joint_velocity_command(np.full(6, 0.01), np.zeros(6), np.zeros(6), 0.01, limits)
    np.testing.assert_allclose(v, 1.0)                        # 1.0 + 0.05 → clamped to 1
    v = joint_velocity_command(np.full(6, 0.001), np.zeros(6), np.full(6, 0.0005), 0.01, limits)
    np.testing.assert_allclose(v, 0.1 + 5.0 * 0.0005)
    with pytest.raises(TrackingError, match="joint 2"):
        joint_velocity_command(np.array([0, 0, 0.2, 0, 0, 0]), np.zeros(6), np.zeros(6), 0.01,
                               limits)


def test_wrench_goes_to_the_station_convention():
    R_WB = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])      # base yawed 90°
    np.testing.assert_allclose(wrench_W_from_base([1, 0, 5, 0, 0.2, 0], R_WB),
                               [-0.2, 0, 0, 0, 1, 5])


def test_system_streams_a_ramp_and_exports_measurements():
    driver = StandInDriver(np.zeros(6))
    system = RtdeUr5System(driver, period_s=0.008)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    port = system.GetInputPort("ur5.position")
    port.FixValue(context, np.zeros(6))
    simulator.Initialize()
    for k in range(1, 60):
        port.FixValue(context, np.full(6, 0.2 * k * 0.008))   # 0.2 rad/s ramp
        simulator.AdvanceTo(k * 0.008)
    q = system.GetOutputPort("ur5.state_estimated").Eval(context)[:6]
    np.testing.assert_allclose(q, 0.2 * 58 * 0.008, atol=2e-3)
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
    assert driver.stopped and not driver.commands
