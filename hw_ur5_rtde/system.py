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
joint *target* (``servoJ``, to be reached in one period). A target rather than a velocity
(``speedJ``) because the controller repeats the last streamed command until the next: when the
Diagram pauses (a segmentation, a slow render) a velocity would keep the arm moving, a target
holds it. A commanded q farther than ``max_tracking_error_rad`` from the measured one (a Diagram
starting somewhere the arm is not, or a stalled arm) stops the arm and raises ``TrackingError``;
faults the driver reports (protective stop, lost connection, stalled stream, …) stop the arm and
propagate out of the simulator, so the run folder's touches written so far are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem


class TrackingError(RuntimeError):
    """The commanded joints are too far from the measured ones to follow safely."""


@dataclass(frozen=True)
class StreamingLimits:
    """The largest command-to-measurement gap tolerated (rad), and servoJ's lookahead time (s)
    and gain (UR's ranges 0.03–0.2 s, 100–2000)."""

    max_tracking_error_rad: float = 0.1
    lookahead_s: float = 0.1
    gain: float = 300.0


def check_tracking(q_cmd: np.ndarray, q_measured: np.ndarray, max_error_rad: float) -> None:
    """Raise ``TrackingError`` naming the joint when the command is too far from the arm."""
    gap = np.asarray(q_cmd, float) - np.asarray(q_measured, float)
    if np.max(np.abs(gap)) > max_error_rad:
        joint = int(np.argmax(np.abs(gap)))
        raise TrackingError(f"ur5.position: joint {joint} commanded {q_cmd[joint]:.4f} rad, "
                            f"measured {q_measured[joint]:.4f} rad (gap {gap[joint]:+.4f} rad > "
                            f"max_tracking_error_rad {max_error_rad})")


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
        # [q (6), v (6), τ f (6)]
        self._sample = self.DeclareDiscreteState(18)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialise)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period_s, 0.0, self._step)
        self.DeclareVectorOutputPort("ur5.state_estimated", 12, self._calc_state,
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("ur5.wrench_measured", 6, self._calc_wrench,
                                     {self.xd_ticket()})

    def _measure(self) -> np.ndarray:
        sample = self._driver.state()
        return np.concatenate([sample.q_rad, sample.qd_rad_s,
                               wrench_W_from_base(sample.wrench_N, self._R_WB)])

    def _initialise(self, context, state) -> EventStatus:
        state.get_mutable_discrete_state(self._sample).set_value(self._measure())
        return EventStatus.Succeeded()

    def _step(self, context, state) -> EventStatus:
        measured = self._measure()
        if self._command.HasValue(context):
            q_cmd = np.asarray(self._command.Eval(context), float)
            try:
                check_tracking(q_cmd, measured[:6], self._limits.max_tracking_error_rad)
            except TrackingError:
                self._driver.stop()
                raise
            self._driver.servo_joints(q_cmd, self._period_s, self._limits.lookahead_s,
                                      self._limits.gain)
        state.get_mutable_discrete_state(self._sample).set_value(measured)
        return EventStatus.Succeeded()

    def _calc_state(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._sample).get_value()[:12])

    def _calc_wrench(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._sample).get_value()[12:18])
