"""The TouchSequencer: a small explicit state machine that visits each touch target and presses.

Per target: ``prepare`` (IK for every pose the touch needs; an unreachable target is recorded and
skipped, never a crash) → ``move`` (ruckig joint motion to the standoff, or to a transit pose
above a far target) → ``tare`` (the detector averages the wrench at standstill) → ``lower``
(Cartesian, down to the standoff, guarded by the force cap only) → ``press`` (the pad along its
normal at press speed until the ForceContactDetector latches) → ``dwell`` → capture the GelSight
frame → ``retract`` (Cartesian, back along the normal) → next target; at the end a joint move
home → ``done``.

Every control tick (``period_s``, the UR's servo rate) runs one unrestricted update: commands are
joint angles for ``ur5.position``; Cartesian segments use the analytic IK branch nearest the
previous command. A touch's record is written to the run folder the moment it ends.

Frames: W world, B arm base, E flange (``tool0``), F pad face (z out of the pad). The sequencer
uses the *believed* flange-to-pad transform; measured flange poses come from forward kinematics of
the measured joints (what the UR controller reports), blurred by the arm's repeatability.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_crack.motion.contact_detector import (GUARD, GUARDING, LATCHED, PRESS,
                                                 SUCCESS_REASONS, DetectorCommand,
                                                 DetectorStatus)
from drake_crack.motion.touch_log import TouchLog, TouchRecord, TouchWriter
from drake_crack.motion.trajectory import JointLimits, JointMove, PadLine, flange_ik
from drake_crack.station import ur5

WAIT, PREPARE, MOVE, LOWER, TARE, PRESS, DWELL, RETRACT, DONE = (
    "wait", "prepare", "move", "lower", "tare", "press", "dwell", "retract", "done")
ABORTED = "ik_failed_on_line"


@dataclass(frozen=True)
class TouchTarget:
    X_WF: RigidTransform           # the pad-face pose asked for: on the surface, z into it
    target_id: int
    edge: int = -1
    label: str = ""


@dataclass(frozen=True)
class TouchTargets:
    ready: bool = False
    targets: tuple[TouchTarget, ...] = ()


@dataclass(frozen=True)
class SequencerParams:
    standoff_m: float = 0.003          # start of the guarded press above the planned surface
    transit_clearance_m: float = 0.03  # height of moves between far targets
    near_m: float = 0.025              # targets closer than this are reached without transit
    press_speed_m_s: float = 0.006
    approach_speed_m_s: float = 0.05   # lowering to the standoff, no contact expected
    retract_speed_m_s: float = 0.05
    dwell_s: float = 0.1
    travel_limit_m: float = 0.015      # the press's deepest IK pose is checked before starting
    repeatability_m: float = 0.0       # σ-scale of the measured-pose noise (simulation only)
    seed: int = 0


@dataclass(frozen=True)
class _State:
    mode: str = WAIT
    order: tuple[int, ...] = ()
    step: int = 0                      # position in ``order``
    mode_start_s: float = 0.0
    q_cmd: np.ndarray = field(default_factory=lambda: np.zeros(6))
    move_from: np.ndarray | None = None
    move_to: np.ndarray | None = None
    line: PadLine | None = None
    line_length_m: float = 0.0
    next_mode: str = ""
    press_id: int = 0
    touch_start_s: float = 0.0
    touch_wall_start: float = 0.0
    contact_s: float = 0.0
    force_N: float = 0.0
    reason: str = ""
    log: TouchLog = field(default_factory=TouchLog)

    def __deepcopy__(self, memo):
        # Everything here is immutable or replaced, never mutated: a shallow copy is a copy.
        return copy.copy(self)


def order_targets(targets: tuple[TouchTarget, ...], p_start_W: np.ndarray) -> tuple[int, ...]:
    """Greedy nearest-neighbour tour from ``p_start_W``."""
    remaining = list(range(len(targets)))
    order, p = [], np.asarray(p_start_W, float)
    while remaining:
        k = min(remaining, key=lambda i: np.linalg.norm(targets[i].X_WF.translation() - p))
        order.append(k)
        remaining.remove(k)
        p = targets[k].X_WF.translation()
    return tuple(order)


def _along(X: RigidTransform, distance: float) -> RigidTransform:
    """X moved by ``distance`` along its own z."""
    return RigidTransform(X.rotation(), X.translation() + distance * X.rotation().matrix()[:, 2])


class TouchSequencer(LeafSystem):
    """Inputs ``targets`` (TouchTargets), ``state_estimated`` (12), ``wrench_W`` (6),
    ``detector_status`` (DetectorStatus), ``height_map`` (numpy, the GelSight's).
    Outputs ``position_command`` (6, rad), ``detector_command`` (DetectorCommand),
    ``X_WF_measured`` (RigidTransform: the pad face from the measured joints), ``touch_log``
    (TouchLog), ``done`` (1: 1.0 once finished)."""

    def __init__(self, q_home: np.ndarray, X_WB: RigidTransform, X_EF: RigidTransform,
                 limits: JointLimits, params: SequencerParams, period_s: float,
                 writer: TouchWriter | None = None):
        super().__init__()
        self._q_home = np.asarray(q_home, float)
        self._X_WB = X_WB
        self._X_EF = X_EF
        self._limits = limits
        self._params = params
        self._writer = writer or TouchWriter(None)
        self._move_cache: dict = {}
        self._targets = self.DeclareAbstractInputPort("targets", AbstractValue.Make(TouchTargets()))
        self._x = self.DeclareVectorInputPort("state_estimated", 12)
        self._wrench = self.DeclareVectorInputPort("wrench_W", 6)
        self._status = self.DeclareAbstractInputPort("detector_status",
                                                     AbstractValue.Make(DetectorStatus()))
        self._height = self.DeclareAbstractInputPort("height_map",
                                                     AbstractValue.Make(np.zeros((1, 1))))
        self._q_cmd = self.DeclareDiscreteState(BasicVector(self._q_home))
        self._state = self.DeclareAbstractState(AbstractValue.Make(_State(q_cmd=self._q_home)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        self.DeclareStateOutputPort("position_command", self._q_cmd)
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "detector_command", lambda: AbstractValue.Make(DetectorCommand()),
            self._calc_detector_command, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "X_WF_measured", lambda: AbstractValue.Make(RigidTransform()),
            lambda context, out: out.set_value(self._X_WF_of(self._x.Eval(context)[:6])),
            prerequisites_of_calc={self._x.ticket()})
        self.DeclareAbstractOutputPort(
            "touch_log", lambda: AbstractValue.Make(TouchLog()),
            lambda context, out: out.set_value(self._get(context).log),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "done", 1, lambda context, out: out.SetFromVector(
                [1.0 if self._get(context).mode == DONE else 0.0]),
            prerequisites_of_calc=ticket)

    # --- helpers ------------------------------------------------------------------------------

    def _get(self, context) -> _State:
        return context.get_abstract_state(self._state).get_value()

    def _X_WE_of(self, q: np.ndarray) -> RigidTransform:
        return self._X_WB @ ur5.X_0E(q)

    def _X_WF_of(self, q: np.ndarray) -> RigidTransform:
        return self._X_WE_of(q) @ self._X_EF

    def _calc_detector_command(self, context, out) -> None:
        s = self._get(context)
        watching = s.mode in (TARE, LOWER, PRESS, DWELL) and s.press_id > 0
        target = self._current_target(context, s) if watching else None
        if target is None:
            out.set_value(DetectorCommand())
            return
        out.set_value(DetectorCommand(press_id=s.press_id,
                                      phase=PRESS if s.mode in (PRESS, DWELL) else GUARD,
                                      n_W=tuple(target.X_WF.rotation().matrix()[:, 2])))

    def _current_target(self, context, s: _State) -> TouchTarget | None:
        targets = self._targets.Eval(context).targets
        if s.step >= len(s.order):
            return None
        return targets[s.order[s.step]]

    def _ik(self, X_WF: RigidTransform, q_near: np.ndarray):
        return flange_ik(X_WF, self._X_EF, self._X_WB, q_near)

    def _measured_X_WE(self, q: np.ndarray, index: int) -> RigidTransform:
        """Forward kinematics of the measured joints, off by the arm's repeatability: a seeded
        offset per touch, σ = repeatability / 3 per axis (±0.1 mm is the UR5's 3σ figure)."""
        X = self._X_WE_of(q)
        sigma = self._params.repeatability_m / 3.0
        if sigma > 0:
            offset = np.random.default_rng([self._params.seed, 0x5E9, index]).normal(0, sigma, 3)
            X = RigidTransform(X.rotation(), X.translation() + offset)
        return X

    def _record(self, context, s: _State, target: TouchTarget, reason: str,
                capture: bool) -> _State:
        q = np.array(self._x.Eval(context)[:6], float)
        index = len(s.log.records)
        height = None
        if capture:
            height = np.array(self._height.Eval(context), dtype=np.float32, copy=True)
            height.setflags(write=False)
        now = context.get_time()
        record = TouchRecord(
            index=index, target_id=target.target_id, edge=target.edge, label=target.label,
            reason=reason, force_N=s.force_N, t_start_s=s.touch_start_s,
            t_contact_s=s.contact_s, t_end_s=now,
            wall_s=time.perf_counter() - s.touch_wall_start if s.touch_wall_start else 0.0,
            q=q, X_WE=self._measured_X_WE(q, index).GetAsMatrix4(),
            X_WF_target=target.X_WF.GetAsMatrix4(), wrench_W=np.array(self._wrench.Eval(context)),
            height_map=height)
        self._writer.write(record)
        return replace(s, log=s.log.appended(record))

    # --- the state machine --------------------------------------------------------------------

    def _update(self, context, state) -> None:
        s = self._get(context)
        t = context.get_time()
        handler = getattr(self, f"_on_{s.mode}")
        s = handler(context, s, t)
        state.get_mutable_abstract_state(self._state).set_value(s)
        state.get_mutable_discrete_state(self._q_cmd).SetFromVector(s.q_cmd)

    def _on_wait(self, context, s: _State, t: float) -> _State:
        targets = self._targets.Eval(context)
        if not targets.ready:
            return s
        start = self._X_WF_of(s.q_cmd).translation()
        return replace(s, mode=PREPARE, order=order_targets(targets.targets, start), step=0,
                       mode_start_s=t)

    def _on_prepare(self, context, s: _State, t: float) -> _State:
        target = self._current_target(context, s)
        if target is None:
            return self._start_move(s, self._q_home, t, DONE)
        p = self._params
        standoff = _along(target.X_WF, -p.standoff_m)
        far = self._is_far(self._X_WF_of(s.q_cmd), target)
        first_pose = _along(target.X_WF, -p.transit_clearance_m) if far else standoff
        s = replace(s, touch_start_s=t, touch_wall_start=time.perf_counter(), force_N=0.0,
                    contact_s=0.0, reason="")
        # Every pose of the touch must be reachable before the arm moves at all.
        solutions, q = [], s.q_cmd
        for X in (first_pose, standoff, _along(target.X_WF, p.travel_limit_m)):
            result = self._ik(X, q)
            if result.q is None:
                s = self._record(context, s, target, result.reason, capture=False)
                return replace(s, step=s.step + 1, mode=PREPARE, mode_start_s=t)
            solutions.append(result.q)
            q = result.q
        line = PadLine(first_pose, first_pose.rotation().matrix()[:, 2], p.approach_speed_m_s)
        s = replace(s, line=line,
                    line_length_m=p.transit_clearance_m - p.standoff_m if far else 0.0)
        return self._start_move(s, solutions[0], t, TARE)

    def _is_far(self, X_WF_here: RigidTransform, target: TouchTarget) -> bool:
        standoff = _along(target.X_WF, -self._params.standoff_m)
        return np.linalg.norm(X_WF_here.translation() - standoff.translation()) > \
            self._params.near_m

    def _start_move(self, s: _State, q_goal: np.ndarray, t: float, then: str) -> _State:
        return replace(s, mode=MOVE, move_from=s.q_cmd.copy(), move_to=np.asarray(q_goal),
                       next_mode=then, mode_start_s=t)

    def _joint_move(self, q_from: np.ndarray, q_to: np.ndarray) -> JointMove:
        """The move between two configurations; memoised, as it is asked for every tick."""
        key = (q_from.tobytes(), q_to.tobytes())
        if self._move_cache.get("key") != key:
            self._move_cache.update(key=key, move=JointMove(q_from, q_to, self._limits))
        return self._move_cache["move"]

    def _on_move(self, context, s: _State, t: float) -> _State:
        move = self._joint_move(s.move_from, s.move_to)
        q = move.at(t - s.mode_start_s)
        if t - s.mode_start_s >= move.duration_s:
            # Entering the tare starts a new touch for the detector to watch.
            press_id = s.press_id + 1 if s.next_mode == TARE else s.press_id
            return replace(s, q_cmd=q, mode=s.next_mode, mode_start_s=t, press_id=press_id)
        return replace(s, q_cmd=q)

    def _follow_line(self, context, s: _State, t: float) -> tuple[_State, bool]:
        """Commands the pad along ``s.line``; True when ``s.line_length_m`` is covered."""
        elapsed = t - s.mode_start_s
        length = s.line.speed_m_s * elapsed
        finished = length >= s.line_length_m
        X = s.line.pose(min(elapsed, s.line_length_m / s.line.speed_m_s) if finished else elapsed)
        result = self._ik(X, s.q_cmd)
        if result.q is None:
            target = self._current_target(context, s)
            s = self._record(context, s, target, ABORTED, capture=False)
            return replace(s, mode=PREPARE, step=s.step + 1, mode_start_s=t), True
        return replace(s, q_cmd=result.q), finished

    def _on_tare(self, context, s: _State, t: float) -> _State:
        status: DetectorStatus = self._status.Eval(context)
        if status.press_id == s.press_id and status.mode == GUARDING:
            return replace(s, mode=LOWER, mode_start_s=t)
        return s

    def _on_lower(self, context, s: _State, t: float) -> _State:
        status: DetectorStatus = self._status.Eval(context)
        if status.press_id == s.press_id and status.mode == LATCHED:
            # Something in the way before the standoff: the cap tripped.
            s = replace(s, force_N=status.press_force_N, contact_s=status.time_s)
            s = self._record(context, s, self._current_target(context, s), status.reason,
                             capture=False)
            return self._start_retract(context, s, t)
        s, finished = self._follow_line(context, s, t)
        if s.mode != LOWER or not finished:
            return s
        target = self._current_target(context, s)
        standoff = _along(target.X_WF, -self._params.standoff_m)
        line = PadLine(standoff, standoff.rotation().matrix()[:, 2], self._params.press_speed_m_s)
        return replace(s, mode=PRESS, line=line, line_length_m=np.inf, mode_start_s=t)

    def _on_press(self, context, s: _State, t: float) -> _State:
        status: DetectorStatus = self._status.Eval(context)
        if status.press_id == s.press_id and status.mode == LATCHED:
            s = replace(s, force_N=status.press_force_N, contact_s=status.time_s,
                        reason=status.reason)
            if status.reason in SUCCESS_REASONS:
                return replace(s, mode=DWELL, mode_start_s=t)
            target = self._current_target(context, s)
            s = self._record(context, s, target, status.reason, capture=False)
            return self._start_retract(context, s, t)
        s, _ = self._follow_line(context, s, t)
        return s

    def _on_dwell(self, context, s: _State, t: float) -> _State:
        if t - s.mode_start_s < self._params.dwell_s:
            return s
        s = self._record(context, s, self._current_target(context, s), s.reason, capture=True)
        return self._start_retract(context, s, t)

    def _start_retract(self, context, s: _State, t: float) -> _State:
        """Back along the pad normal to the standoff of this target — or to the transit height
        when the next target is far, so the joint move cannot skim the surface."""
        p = self._params
        X = self._X_WF_of(s.q_cmd)
        target = self._current_target(context, s)
        n = target.X_WF.rotation().matrix()[:, 2]
        depth = float((X.translation() - target.X_WF.translation()) @ n)
        targets = self._targets.Eval(context).targets
        following = (targets[s.order[s.step + 1]] if s.step + 1 < len(s.order) else None)
        far = following is None or self._is_far(_along(target.X_WF, -p.standoff_m), following)
        height = p.transit_clearance_m if far else p.standoff_m
        line = PadLine(X, -n, p.retract_speed_m_s)
        return replace(s, mode=RETRACT, line=line, line_length_m=max(depth + height, 0.0),
                       mode_start_s=t)

    def _on_retract(self, context, s: _State, t: float) -> _State:
        s, finished = self._follow_line(context, s, t)
        if s.mode != RETRACT:
            return s
        if finished:
            return replace(s, mode=PREPARE, step=s.step + 1, mode_start_s=t)
        return s

    def _on_done(self, context, s: _State, t: float) -> _State:
        return s
