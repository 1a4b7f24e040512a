"""The TrajectorySource system: turns motion requests into joint commands every control tick.

Requests (from the TouchSequencer): ``JointGoal`` — ruckig's time-optimal, jerk-limited motion
from the current command to a configuration, with the scenario's velocity, acceleration and jerk
limits; ``PadLine`` — the pad face along a straight line at constant speed (the guarded descent,
the retract), each tick's joints from the analytic IK branch nearest the last command; ``Hold``.
A request with a new ``request_id`` replaces the running one, starting from wherever the command
is. The status reports the running request, whether it is done, and why it failed if it did.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_crack.motion.trajectory import JointLimits, JointMove, PadLine, flange_ik


@dataclass(frozen=True)
class JointGoal:
    request_id: int
    q_goal: tuple[float, ...]


@dataclass(frozen=True)
class LineRequest:
    request_id: int
    line: PadLine
    length_m: float                    # inf: until replaced


@dataclass(frozen=True)
class Hold:
    request_id: int = 0


@dataclass(frozen=True)
class MotionStatus:
    request_id: int = 0
    done: bool = False
    failed: str = ""                   # e.g. "unreachable" when a line leaves the workspace


@dataclass(frozen=True)
class _Running:
    request: object = Hold()
    start_s: float = 0.0
    q_start: tuple[float, ...] = ()
    status: MotionStatus = MotionStatus()

    def __deepcopy__(self, memo) -> "_Running":
        return self           # immutable (frozen, holding frozen requests)


class TrajectorySource(LeafSystem):
    """Input ``request`` (JointGoal | LineRequest | Hold). Outputs ``position_command`` (6, rad)
    and ``status`` (MotionStatus), both from state, updated every ``period_s``."""

    def __init__(self, q_initial: np.ndarray, X_WB: RigidTransform, X_EF: RigidTransform,
                 limits: JointLimits, period_s: float):
        super().__init__()
        self._X_WB, self._X_EF, self._limits = X_WB, X_EF, limits
        self._move_cache: dict = {}
        self._request = self.DeclareAbstractInputPort("request", AbstractValue.Make(Hold()))
        self._q_cmd = self.DeclareDiscreteState(BasicVector(np.asarray(q_initial, float)))
        self._running = self.DeclareAbstractState(AbstractValue.Make(_Running()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self.DeclareStateOutputPort("position_command", self._q_cmd)
        self.DeclareAbstractOutputPort(
            "status", lambda: AbstractValue.Make(MotionStatus()),
            lambda context, out: out.set_value(
                context.get_abstract_state(self._running).get_value().status),
            prerequisites_of_calc={self.abstract_state_ticket(self._running)})

    def _joint_move(self, q_from: tuple, q_to: tuple) -> JointMove:
        """Memoised: the same move is sampled every tick."""
        key = (q_from, q_to)
        if self._move_cache.get("key") != key:
            self._move_cache.update(key=key, move=JointMove(np.array(q_from), np.array(q_to),
                                                            self._limits))
        return self._move_cache["move"]

    def _update(self, context, state) -> None:
        t = context.get_time()
        q_cmd = np.array(context.get_discrete_state(self._q_cmd).get_value())
        running: _Running = context.get_abstract_state(self._running).get_value()
        request = self._request.Eval(context)
        if request.request_id != running.request.request_id:
            running = _Running(request, t, tuple(q_cmd), MotionStatus(request.request_id))
        elapsed = t - running.start_s
        status = running.status
        if isinstance(request, JointGoal):
            move = self._joint_move(running.q_start, tuple(request.q_goal))
            q_cmd = move.at(elapsed)
            status = replace(status, done=elapsed >= move.duration_s)
        elif isinstance(request, LineRequest) and not status.failed and not status.done:
            travelled = request.line.speed_m_s * elapsed
            done = travelled >= request.length_m
            pose = request.line.pose(request.length_m / request.line.speed_m_s if done
                                     else elapsed)
            result = flange_ik(pose, self._X_EF, self._X_WB, q_cmd)
            if result.q is None:
                status = replace(status, failed=result.reason)
            else:
                q_cmd = result.q
                status = replace(status, done=done)
        elif isinstance(request, Hold):
            status = replace(status, done=True)
        state.get_mutable_discrete_state(self._q_cmd).SetFromVector(q_cmd)
        state.get_mutable_abstract_state(self._running).set_value(replace(running, status=status))
