"""Jerk-limited joint motion (ruckig) and straight Cartesian lines of the pad, as pure functions.

``JointMove`` is ruckig's time-optimal, jerk-limited trajectory between two joint configurations
at rest, sampled at any time. ``PadLine`` moves the pad face along a fixed direction at a constant
speed (the guarded descent and the retract), with the joint angles from the analytic IK branch
nearest the previous tick's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from ruckig import InputParameter, Result, Ruckig, Trajectory

from drake_crack.motion.ik import IkResult, solve_ik


@dataclass(frozen=True)
class JointLimits:
    velocity_rad_s: tuple[float, ...]
    acceleration_rad_s2: tuple[float, ...]
    jerk_rad_s3: tuple[float, ...]


class JointMove:
    """Time-optimal jerk-limited motion from ``q_start`` to ``q_goal``, starting and ending at
    rest."""

    def __init__(self, q_start: np.ndarray, q_goal: np.ndarray, limits: JointLimits):
        self.q_start = np.asarray(q_start, float)
        self.q_goal = np.asarray(q_goal, float)
        inp = InputParameter(6)
        inp.current_position = self.q_start.tolist()
        inp.target_position = self.q_goal.tolist()
        inp.max_velocity = list(limits.velocity_rad_s)
        inp.max_acceleration = list(limits.acceleration_rad_s2)
        inp.max_jerk = list(limits.jerk_rad_s3)
        self._trajectory = Trajectory(6)
        result = Ruckig(6).calculate(inp, self._trajectory)
        if result not in (Result.Working, Result.Finished):
            raise ValueError(f"ruckig could not plan the move ({result})")
        self.duration_s = float(self._trajectory.duration)

    def at(self, t: float) -> np.ndarray:
        if t >= self.duration_s:
            return self.q_goal.copy()
        position, _, _ = self._trajectory.at_time(max(t, 0.0))
        return np.asarray(position)


@dataclass(frozen=True)
class PadLine:
    """The pad face moving from ``X_WF_start`` along unit ``direction_W`` at ``speed_m_s``."""

    X_WF_start: RigidTransform
    direction_W: np.ndarray
    speed_m_s: float

    def pose(self, t: float) -> RigidTransform:
        return RigidTransform(self.X_WF_start.rotation(),
                              self.X_WF_start.translation()
                              + self.direction_W * self.speed_m_s * max(t, 0.0))


def flange_ik(X_WF: RigidTransform, X_EF: RigidTransform, X_WB: RigidTransform,
              q_near: np.ndarray) -> IkResult:
    """IK for a pad-face pose: the flange must be at X_WF·X_EF⁻¹, expressed in the arm base B."""
    return solve_ik(X_WB.inverse() @ X_WF @ X_EF.inverse(), q_near)
