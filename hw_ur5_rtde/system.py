"""The real arm as a Drake system with the simulated UR5's ports.

==========================  ======  =====================================================
port                        dir     what flows (units, frame)
==========================  ======  =====================================================
``ur5.position``            input   commanded joint angles q (6, rad), as the trajectory source
                                    streams them
``ur5.state_estimated``     output  [q (rad); v (rad/s)] (12), as last measured over RTDE
``ur5.wrench_measured``     output  [τ (N·m); f (N)] on the tool about the TCP, world frame
                                    (the controller reports [f; τ] in its base frame B)
==========================  ======  =====================================================

Hardware I/O happens only in events: an initialisation event reads the arm, and a periodic
unrestricted update (the RTDE period) reads the latest sample, then streams the command as a
joint *velocity* (``speedJ``): the feed-forward of the commanded path plus a proportional pull
onto it, clamped to the scenario's speed limit. ``speedJ`` rather than ``servoJ`` because it
degrades gracefully when the Diagram runs slower than real time — the arm waits instead of
lunging at a stale target — and every UR controller generation implements it. A commanded q
farther than ``max_tracking_error_rad`` from the measured one (a diagram starting somewhere the arm
is not, or a stalled arm) stops the arm and raises ``TrackingError``; faults the driver reports
(protective stop, lost connection, stalled stream, …) stop the arm and propagate out of the
simulator, so the run folder's touches written so far are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem


class TrackingError(RuntimeError):
    """The commanded joints are too far from the measured ones to follow safely."""


@dataclass(frozen=True)
class StreamingLimits:
    """Joint speed and acceleration bounds (rad/s, rad/s², per joint), the proportional gain
    onto the commanded path (1/s) and the largest command-to-measurement gap tolerated (rad)."""

    max_velocity_rad_s: tuple[float, ...] = (1.0,) * 6
    max_acceleration_rad_s2: tuple[float, ...] = (2.0,) * 6
    gain_per_s: float = 5.0
    max_tracking_error_rad: float = 0.05


def joint_velocity_command(q_cmd: np.ndarray, q_cmd_previous: np.ndarray, q_measured: np.ndarray,
                           period_s: float, limits: StreamingLimits) -> np.ndarray:
    """The speedJ velocity (rad/s) that follows a streamed position command: feed-forward of
    the command's own motion plus ``gain_per_s`` × the gap, each joint clamped to its limit."""
    gap = np.asarray(q_cmd) - np.asarray(q_measured)
    if np.max(np.abs(gap)) > limits.max_tracking_error_rad:
        joint = int(np.argmax(np.abs(gap)))
        raise TrackingError(f"ur5.position: joint {joint} commanded {q_cmd[joint]:.4f} rad, "
                            f"measured {q_measured[joint]:.4f} rad (gap {gap[joint]:+.4f} rad > "
                            f"max_tracking_error_rad {limits.max_tracking_error_rad})")
    feed_forward = (np.asarray(q_cmd) - np.asarray(q_cmd_previous)) / period_s
    limit = np.asarray(limits.max_velocity_rad_s, float)
    return np.clip(feed_forward + limits.gain_per_s * gap, -limit, limit)


def wrench_W_from_base(wrench_B: np.ndarray, R_WB: np.ndarray) -> np.ndarray:
    """UR's [f; τ] in the base frame → the station's [τ; f] in the world frame."""
    f_B, tau_B = np.asarray(wrench_B[:3]), np.asarray(wrench_B[3:6])
    return np.concatenate([R_WB @ tau_B, R_WB @ f_B])


class RtdeUr5System(LeafSystem):
    """The UR5 behind an ``ArmDriver`` (connected by the caller), sampled every ``period_s``.
    ``R_WB``: the robot base's orientation in the world (3×3)."""

    def __init__(self, driver, period_s: float, limits: StreamingLimits = StreamingLimits(),
                 R_WB: np.ndarray = np.eye(3)):
        super().__init__()
        self._driver = driver
        self._period_s = float(period_s)
        self._limits = limits
        self._R_WB = np.asarray(R_WB, float)
        self._command = self.DeclareVectorInputPort("ur5.position", 6)
        # [q (6), v (6), τ f (6), previous command (6)]
        self._sample = self.DeclareDiscreteState(24)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period_s, 0.0, self._step)
        self.DeclareVectorOutputPort("ur5.state_estimated", 12, self._calc_state,
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("ur5.wrench_measured", 6, self._calc_wrench,
                                     {self.xd_ticket()})

    def _measure(self, previous_command: np.ndarray) -> np.ndarray:
        sample = self._driver.state()
        return np.concatenate([sample.q_rad, sample.qd_rad_s,
                               wrench_W_from_base(sample.wrench_N, self._R_WB), previous_command])

    def _initialise(self, context, state) -> EventStatus:
        q = np.asarray(self._driver.state().q_rad, float)
        state.get_mutable_discrete_state(self._sample).set_value(self._measure(q))
        return EventStatus.Succeeded()

    def _step(self, context, state) -> EventStatus:
        previous = context.get_discrete_state(self._sample).get_value()
        q_cmd = self._command.Eval(context) if self._command.HasValue(context) else previous[18:]
        measured = self._measure(q_cmd)
        try:
            velocity = joint_velocity_command(q_cmd, previous[18:], measured[:6],
                                              self._period_s, self._limits)
        except TrackingError:
            self._driver.stop()
            raise
        self._driver.speed_joints(velocity, float(np.max(self._limits.max_acceleration_rad_s2)),
                                  self._period_s)
        state.get_mutable_discrete_state(self._sample).set_value(measured)
        return EventStatus.Succeeded()

    def _calc_state(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._sample).get_value()[:12])

    def _calc_wrench(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._sample).get_value()[12:18])
