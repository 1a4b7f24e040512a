"""The TouchSequencer: a small explicit state machine that visits each touch target and presses.

Per target: ``prepare`` (IK for every pose the touch needs; an unreachable target is recorded and
skipped, never a crash) → ``move`` (a joint goal for the TrajectorySource: the standoff, or a
transit pose above a far target) → ``settle`` (until the arm stands still: a servo lags its
targets) → ``tare`` (the ForceContactDetector averages the wrench at standstill) → ``lower`` (a pad line down to the standoff, guarded by the force cap only) →
``press`` (a pad line along the normal at press speed until the detector latches) → ``dwell``
(until the arm has stood still for ``motion.dwell_s``; the force cap still applies) → capture the
GelSight frame → ``retract`` (a pad line back along the normal) → next target; at
the end a joint goal home → ``done``. Between near targets the arm goes standoff to standoff
without the transit height; and once a press has found the surface, the next near target is a
*hop*: the pad lifts to ``motion.hop_clearance_m`` above the surface it found, and the next press
starts that far above the next planned surface moved by the same offset (the camera's depth and
calibration errors change little between neighbouring contacts: on six seed-0 bench runs the
offset was 0.37–1.49 mm, its change between neighbours 0.09 mm median, 0.32 mm p95, 0.46 mm
at most over 104 pairs), so the slow guarded press covers about a millimetre instead of the
standoff and the camera's error. An offset larger than the standoff is not trusted (the next
touch starts from the standoff). A capture whose frame shows no contact (the detector
latched on force noise) ``backs off`` to the standoff and is pressed again from ``settle``, at
most ``contact_detector.max_repress`` times; then the touch is recorded ``no_contact``.

The sequencer decides; the TrajectorySource moves (one request at a time, each with a new id).
A touch's record is written to the run folder the moment it ends. Frames: W world, B arm base,
E flange (``tool0``), F pad face (z out of the pad). Poses the sequencer plans with use the
*believed* flange-to-pad transform; measured flange poses come from forward kinematics of the
measured joints (what the UR controller reports), blurred by the arm's repeatability.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from drake_crack.motion.contact_detector import (FORCE_CAP, GEL_SIGNAL, GUARD, GUARDING, LATCHED,
                                                 PRESS, SUCCESS_REASONS, DetectorCommand,
                                                 DetectorStatus)
from drake_crack.motion.touch_log import NO_CONTACT, TouchLog, TouchRecord, TouchWriter
from drake_crack.motion.trajectory import PadLine, flange_ik
from drake_crack.motion.trajectory_source import (Hold, JointGoal, LineRequest, LineSpeed,
                                                  MotionStatus)
from drake_crack.scenario import ContactDetectorConfig, MotionLimits
from drake_crack.station import ur5
from drake_crack.station.gelsight import GELSIGHT

WAIT, PREPARE, MOVE, SETTLE, TARE, LOWER, PRESSING, DWELL, BACKOFF, RETRACT, HOMING, DONE = (
    "wait", "prepare", "move", "settle", "tare", "lower", "press", "dwell", "backoff", "retract",
    "homing", "done")
ABORTED = "line_left_workspace"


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

    @staticmethod
    def from_plan(plan) -> "TouchTargets":
        """The contacts of a ContactPlan (``drake_crack.planning``) as targets; ready once the
        plan comes from a capture (or is given whole)."""
        targets = tuple(TouchTarget(c.X_WF, target_id=i, edge=c.edge, label=c.kind)
                        for i, c in enumerate(plan.contacts))
        return TouchTargets(ready=True, targets=targets)


@dataclass(frozen=True)
class _State:
    mode: str = WAIT
    order: tuple[int, ...] = ()
    step: int = 0                      # position in ``order``
    mode_start_s: float = 0.0
    request: object = Hold()
    lower_m: float = 0.0               # length of the lowering line of this touch
    press_from_m: float = 0.0          # the press starts this far above the planned surface
    hopped: bool = False               # ... at the hop's clearance (see the module)
    surface_m: float = float("nan")    # the last touch's surface offset (TouchRecord's)
    first_pose: RigidTransform | None = None
    X_WF: RigidTransform | None = None # the pad pose this touch aims for (target or half-turn)
    press_id: int = 0
    touch_start_s: float = 0.0
    touch_wall_start: float = 0.0
    contact_s: float = 0.0
    force_N: float = 0.0
    reason: str = ""
    presses: int = 0                   # presses of this touch so far
    slowed: bool = False               # this press has slowed for the gel's contact
    dwell_force_N: tuple[float, ...] = ()   # the tared press force at each still tick
    still_since_s: float = float("nan")     # when the arm last came to stand still
    log: TouchLog = field(default_factory=TouchLog)

    def __deepcopy__(self, memo) -> "_State":
        # Drake clones abstract state every tick; frozen, and nothing in it is ever mutated in
        # place, so a clone may share it.
        return self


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


def along(X: RigidTransform, distance: float) -> RigidTransform:
    """X moved by ``distance`` along its own z."""
    return RigidTransform(X.rotation(), X.translation() + distance * X.rotation().matrix()[:, 2])


class TouchSequencer(LeafSystem):
    """Inputs ``targets`` (TouchTargets), ``state_estimated`` (12), ``wrench_W`` (6),
    ``detector_status`` (DetectorStatus), ``motion_status`` (MotionStatus), ``tactile_image``
    (numpy RGB, the GelSight's frame), ``gel_contact_fraction`` (1: the share of the pad the
    GelSight shows in contact), and the station's truths: ``height_map`` (numpy, metres, the
    gel's indentation; empty where unknown) and ``true_wrench_W`` (6, the wrench without the
    sensor's errors; NaN where unknown). Outputs
    ``motion_request`` (for the TrajectorySource), ``detector_command`` (DetectorCommand),
    ``X_WF_measured`` (RigidTransform: the pad face from the measured joints), ``touch_log``
    (TouchLog), ``done`` (1: 1.0 once finished).

    ``motion`` and ``contact`` are the scenario's ``motion`` and ``contact_detector``;
    ``repeatability_m`` (3σ, m) blurs the measured flange poses, seeded by ``seed`` (the
    simulated arm's; 0 for a real one, whose poses carry their own)."""

    def __init__(self, q_home: np.ndarray, X_WB: RigidTransform, X_EF: RigidTransform,
                 motion: MotionLimits, contact: ContactDetectorConfig, period_s: float,
                 repeatability_m: float = 0.0, seed: int = 0, writer: TouchWriter | None = None):
        super().__init__()
        self._q_home = np.asarray(q_home, float)
        self._X_WB = X_WB
        self._X_EF = X_EF
        self._motion_limits = motion
        self._contact = contact
        self._repeatability_m = repeatability_m
        self._seed = seed
        self._writer = writer or TouchWriter(None)
        self._targets = self.DeclareAbstractInputPort("targets", AbstractValue.Make(TouchTargets()))
        self._x = self.DeclareVectorInputPort("state_estimated", 12)
        self._wrench = self.DeclareVectorInputPort("wrench_W", 6)
        self._detector = self.DeclareAbstractInputPort("detector_status",
                                                       AbstractValue.Make(DetectorStatus()))
        self._motion = self.DeclareAbstractInputPort("motion_status",
                                                     AbstractValue.Make(MotionStatus()))
        self._image = self.DeclareAbstractInputPort("tactile_image",
                                                    AbstractValue.Make(np.zeros((1, 1, 3),
                                                                                np.uint8)))
        self._height = self.DeclareAbstractInputPort("height_map",
                                                     AbstractValue.Make(np.zeros((1, 1))))
        self._gel_fraction = self.DeclareVectorInputPort("gel_contact_fraction", 1)
        self._true_wrench = self.DeclareVectorInputPort("true_wrench_W", 6)
        self._state = self.DeclareAbstractState(AbstractValue.Make(_State()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "motion_request", lambda: AbstractValue.Make(Hold()),
            lambda context, out: out.set_value(self._get(context).request),
            prerequisites_of_calc=ticket)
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

    def flush_writes(self) -> None:
        """Waits until every touch record is on disk (the writer may write in the background)."""
        self._writer.flush()

    def mode(self, context) -> str:
        """The state machine's mode in ``context`` (``prepare``, ``press``, ``dwell`` …)."""
        return self._get(context).mode

    def _X_WE_of(self, q: np.ndarray) -> RigidTransform:
        return self._X_WB @ ur5.X_0E(q)

    def _X_WF_of(self, q: np.ndarray) -> RigidTransform:
        return self._X_WE_of(q) @ self._X_EF

    def _q(self, context) -> np.ndarray:
        return np.array(self._x.Eval(context)[:6], float)

    def _target(self, context, s: _State) -> TouchTarget | None:
        targets = self._targets.Eval(context).targets
        return targets[s.order[s.step]] if s.step < len(s.order) else None

    def _calc_detector_command(self, context, out) -> None:
        s = self._get(context)
        target = self._target(context, s) if s.mode in (TARE, LOWER, PRESSING, DWELL) else None
        if target is None or s.press_id == 0:
            out.set_value(DetectorCommand())
            return
        out.set_value(DetectorCommand(press_id=s.press_id,
                                      phase=PRESS if s.mode in (PRESSING, DWELL) else GUARD,
                                      n_W=tuple(s.X_WF.rotation().matrix()[:, 2])))

    def _request(self, s: _State, request_type, *args) -> object:
        return request_type(s.request.request_id + 1, *args)

    def _is_far(self, X_WF_here: RigidTransform, target: TouchTarget) -> bool:
        standoff = along(target.X_WF, -self._motion_limits.standoff_m)
        return np.linalg.norm(X_WF_here.translation() - standoff.translation()) > \
            self._motion_limits.near_m

    def _motion_done(self, context, s: _State) -> MotionStatus | None:
        status: MotionStatus = self._motion.Eval(context)
        return status if status.request_id == s.request.request_id else None

    def _latched(self, context, s: _State) -> DetectorStatus | None:
        status: DetectorStatus = self._detector.Eval(context)
        return status if (status.press_id == s.press_id and status.mode == LATCHED) else None

    def _measured_X_WE(self, q: np.ndarray, index: int) -> RigidTransform:
        """Forward kinematics of the measured joints, off by the arm's repeatability: a seeded
        offset per touch, σ = repeatability / 3 per axis (±0.1 mm is the UR5's 3σ figure)."""
        X = self._X_WE_of(q)
        sigma = self._repeatability_m / 3.0
        if sigma > 0:
            offset = np.random.default_rng([self._seed, 0x5E9, index]).normal(0, sigma, 3)
            X = RigidTransform(X.rotation(), X.translation() + offset)
        return X

    def _record(self, context, s: _State, reason: str, capture: bool) -> _State:
        target = self._target(context, s)
        q = self._q(context)
        index = len(s.log.records)
        image = height = None
        wrench = np.array(self._wrench.Eval(context))
        press_force, fraction, true_force, still = 0.0, float("nan"), float("nan"), False
        X_WE = self._measured_X_WE(q, index)
        surface = float("nan")
        if capture:
            n = s.X_WF.rotation().matrix()[:, 2]
            # The dwell's mean: the arm stands still, so the estimate's lag has settled and its
            # noise averages out (a CB3's σ 3.5 N is 0.16 mm of gel in one sample).
            press_force = (float(np.mean(s.dwell_force_N)) if s.dwell_force_N
                           else self._press_force(context, s))
            still = bool(s.dwell_force_N)
            if reason != NO_CONTACT:
                # The whole pad's depth: the frame is not segmented yet. Over a wide gap the
                # gel goes deeper (``press_depth_m``'s supported share), so the surface found
                # reads up to that much too deep (0.28 mm at half the pad and 6 N) and the next
                # hop starts that much nearer it, inside ``hop_clearance_m``.
                surface = (float(n @ ((X_WE @ self._X_EF).translation() - s.X_WF.translation()))
                           - GELSIGHT.press_depth_m(press_force))
            fraction = self._contact_fraction(context)
            if self._true_wrench.HasValue(context):
                true_force = -float(np.asarray(self._true_wrench.Eval(context))[3:] @ n)
            image = np.array(self._image.Eval(context), dtype=np.uint8, copy=True)
            image.setflags(write=False)
            if self._height.HasValue(context) and self._height.Eval(context).size:
                height = np.array(self._height.Eval(context), dtype=np.float32, copy=True)
                height.setflags(write=False)
        record = TouchRecord(
            index=index, target_id=target.target_id, edge=target.edge, label=target.label,
            reason=reason, force_N=s.force_N, t_start_s=s.touch_start_s,
            t_contact_s=s.contact_s, t_end_s=context.get_time(),
            wall_s=time.perf_counter() - s.touch_wall_start if s.touch_wall_start else 0.0,
            q=q, X_WE=X_WE.GetAsMatrix4(),
            X_WF_target=(s.X_WF if s.X_WF is not None else target.X_WF).GetAsMatrix4(),
            wrench_W=wrench, image=image, height_map=height, press_force_N=press_force,
            contact_fraction=fraction, presses=s.presses, true_press_force_N=true_force,
            captured_still=still, surface_offset_m=surface, hopped=s.hopped)
        self._writer.write(record)
        return replace(s, log=s.log.appended(record), surface_m=surface)

    def _press_force(self, context, s: _State) -> float:
        """The tared force along −n now (the surface pushing the pad back), N."""
        tare = np.asarray(self._detector.Eval(context).tare_W)
        wrench = np.asarray(self._wrench.Eval(context))
        return -float((wrench[3:] - tare) @ s.X_WF.rotation().matrix()[:, 2])

    def _contact_fraction(self, context) -> float:
        return float(self._gel_fraction.Eval(context)[0])

    def _next_target(self, s: _State, t: float) -> _State:
        return replace(s, mode=PREPARE, step=s.step + 1, mode_start_s=t)

    # --- the state machine --------------------------------------------------------------------

    def _update(self, context, state) -> None:
        s = self._get(context)
        s = getattr(self, f"_on_{s.mode}")(context, s, context.get_time())
        state.get_mutable_abstract_state(self._state).set_value(s)

    def _on_wait(self, context, s: _State, t: float) -> _State:
        targets = self._targets.Eval(context)
        if not targets.ready:
            return s
        start = self._X_WF_of(self._q(context)).translation()
        return replace(s, mode=PREPARE, order=order_targets(targets.targets, start), step=0,
                       mode_start_s=t)

    def _on_prepare(self, context, s: _State, t: float) -> _State:
        target = self._target(context, s)
        if target is None:
            return replace(s, mode=HOMING, request=self._request(s, JointGoal,
                                                                 tuple(self._q_home)))
        p = self._motion_limits
        q_now = self._q(context)
        # The view is symmetric under a half turn about the pad normal: of the two equivalent
        # poses take the one nearer the pad's current yaw (else the wrist spins π per touch).
        X_here = self._X_WF_of(q_now)
        X_WF = target.X_WF
        if X_WF.rotation().matrix()[:, 0] @ X_here.rotation().matrix()[:, 0] < 0:
            X_WF = X_WF @ RigidTransform(RotationMatrix.MakeZRotation(np.pi))
        s = replace(s, X_WF=X_WF)
        far = self._is_far(X_here, target)
        hop = not far and self._surface_known(s)
        press_from = p.hop_clearance_m - s.surface_m if hop else p.standoff_m
        start = along(X_WF, -press_from)
        first_pose = along(X_WF, -p.transit_clearance_m) if far else start
        s = replace(s, touch_start_s=t, touch_wall_start=time.perf_counter(), force_N=0.0,
                    contact_s=0.0, reason="", presses=0, first_pose=first_pose,
                    press_from_m=press_from, hopped=hop,
                    lower_m=p.transit_clearance_m - press_from if far else 0.0)
        # Every pose of the touch must be reachable before the arm moves at all.
        solutions, q = [], q_now
        for X in (first_pose, start, along(X_WF, self._contact.travel_limit_m)):
            result = flange_ik(X, self._X_EF, self._X_WB, q)
            if result.q is None:
                return self._next_target(self._record(context, s, result.reason, False), t)
            solutions.append(result.q)
            q = result.q
        return replace(s, mode=MOVE, mode_start_s=t,
                       request=self._request(s, JointGoal, tuple(solutions[0])))

    def _on_move(self, context, s: _State, t: float) -> _State:
        status = self._motion_done(context, s)
        if status is None or not status.done:
            return s
        return replace(s, mode=SETTLE, mode_start_s=t)

    def _at_rest(self, context) -> bool:
        return bool(np.max(np.abs(self._x.Eval(context)[6:])) < self._motion_limits.rest_speed_rad_s)

    def _on_settle(self, context, s: _State, t: float) -> _State:
        if not self._at_rest(context) and t - s.mode_start_s < self._motion_limits.settle_timeout_s:
            return s
        # A new press for the detector to watch: it tares at this standstill.
        return replace(s, mode=TARE, press_id=s.press_id + 1, mode_start_s=t)

    def _on_tare(self, context, s: _State, t: float) -> _State:
        status: DetectorStatus = self._detector.Eval(context)
        if not (status.press_id == s.press_id and status.mode == GUARDING):
            return s
        p = self._motion_limits
        if s.lower_m <= 0:
            return self._start_press(context, s, t)
        line = PadLine(s.first_pose, s.first_pose.rotation().matrix()[:, 2], p.approach_speed_m_s)
        return replace(s, mode=LOWER, mode_start_s=t,
                       request=self._request(s, LineRequest, line, s.lower_m))

    def _on_lower(self, context, s: _State, t: float) -> _State:
        latched = self._latched(context, s)
        if latched is not None:                       # something in the way: the cap tripped
            s = replace(s, force_N=latched.press_force_N, contact_s=latched.time_s)
            return self._start_retract(context, self._record(context, s, latched.reason, False),
                                       t)
        status = self._motion_done(context, s)
        if status is not None and status.failed:
            return self._start_retract(context, self._record(context, s, ABORTED, False), t)
        if status is not None and status.done:
            return self._start_press(context, s, t)
        return s

    def _surface_known(self, s: _State) -> bool:
        """The last touch found the surface within the standoff of where it was planned."""
        return bool(abs(s.surface_m) <= self._motion_limits.standoff_m)

    def _start_press(self, context, s: _State, t: float) -> _State:
        start = along(s.X_WF, -s.press_from_m)
        line = PadLine(start, start.rotation().matrix()[:, 2], self._motion_limits.press_speed_m_s)
        return replace(s, mode=PRESSING, mode_start_s=t, presses=s.presses + 1, slowed=False,
                       request=self._request(s, LineRequest, line, np.inf))

    def _on_press(self, context, s: _State, t: float) -> _State:
        latched = self._latched(context, s)
        if latched is not None:
            s = replace(s, force_N=latched.press_force_N, contact_s=latched.time_s,
                        reason=latched.reason)
            if latched.reason in SUCCESS_REASONS:
                # Held where the arm is, not where its command got to: a servo lagging its
                # targets would otherwise press on by that lag (0.1 s at 6 mm/s: 0.6 mm, 13 N).
                return replace(s, mode=DWELL, mode_start_s=t, dwell_force_N=(),
                               still_since_s=float("nan"),
                               request=self._request(s, Hold, tuple(self._q(context))))
            return self._start_retract(context, self._record(context, s, latched.reason, False),
                                       t)
        status = self._motion_done(context, s)
        if status is not None and status.failed:
            return self._start_retract(context, self._record(context, s, ABORTED, False), t)
        detector: DetectorStatus = self._detector.Eval(context)
        if (self._contact.signal == GEL_SIGNAL and not s.slowed
                and detector.press_id == s.press_id
                and not np.isnan(detector.gel_contact_travel_m)):
            # The gel feels the surface: the rest of the press at the slower speed, so that a
            # frame's delay and the hold cost little depth (force).
            return replace(s, slowed=True, request=self._request(
                s, LineSpeed, self._contact.gel_press_speed_m_s))
        return s

    def _on_dwell(self, context, s: _State, t: float) -> _State:
        p = self._motion_limits
        capped = self._latched(context, s)
        if capped is not None and capped.reason == FORCE_CAP:     # pressed on after the latch
            s = replace(s, force_N=capped.press_force_N, reason=FORCE_CAP)
            return self._start_retract(context, self._record(context, s, FORCE_CAP, False), t)
        if not self._at_rest(context):
            s = replace(s, dwell_force_N=(), still_since_s=float("nan"))
        elif np.isnan(s.still_since_s):
            s = replace(s, still_since_s=t)
        settled = not np.isnan(s.still_since_s) and t - s.still_since_s >= p.dwell_s
        if not settled and t - s.mode_start_s < p.settle_timeout_s:
            if not np.isnan(s.still_since_s):
                s = replace(s, dwell_force_N=s.dwell_force_N + (self._press_force(context, s),))
            return s
        if self._contact_fraction(context) >= self._contact.capture_contact_fraction:
            return self._start_retract(context, self._record(context, s, s.reason, True), t)
        if s.presses <= self._contact.max_repress:
            return self._start_backoff(context, s, t)
        return self._start_retract(context, self._record(context, s, NO_CONTACT, True), t)

    def _start_backoff(self, context, s: _State, t: float) -> _State:
        """Back along the pad normal to where this touch's press started, to tare and press
        again."""
        X = self._X_WF_of(self._q(context))
        n = s.X_WF.rotation().matrix()[:, 2]
        depth = float((X.translation() - s.X_WF.translation()) @ n)
        line = PadLine(X, -n, self._motion_limits.retract_speed_m_s)
        return replace(s, mode=BACKOFF, mode_start_s=t, request=self._request(
            s, LineRequest, line, max(depth + s.press_from_m, 0.0)))

    def _on_backoff(self, context, s: _State, t: float) -> _State:
        status = self._motion_done(context, s)
        if status is not None and status.failed:
            return self._start_retract(context, self._record(context, s, ABORTED, False), t)
        if status is not None and status.done:
            return replace(s, mode=SETTLE, lower_m=0.0, mode_start_s=t)
        return s

    def _start_retract(self, context, s: _State, t: float) -> _State:
        """Back along the pad normal: to the transit height when the next target is far, so the
        joint move cannot skim the surface; to the hop's clearance above the surface this press
        found when it found one; else to this target's standoff."""
        p = self._motion_limits
        X = self._X_WF_of(self._q(context))
        n = s.X_WF.rotation().matrix()[:, 2]
        depth = float((X.translation() - s.X_WF.translation()) @ n)
        targets = self._targets.Eval(context).targets
        following = targets[s.order[s.step + 1]] if s.step + 1 < len(s.order) else None
        far = following is None or self._is_far(along(s.X_WF, -p.standoff_m), following)
        height = (p.transit_clearance_m if far else
                  p.hop_clearance_m - s.surface_m if self._surface_known(s) else p.standoff_m)
        line = PadLine(X, -n, p.retract_speed_m_s)
        return replace(s, mode=RETRACT, mode_start_s=t,
                       request=self._request(s, LineRequest, line, max(depth + height, 0.0)))

    def _on_retract(self, context, s: _State, t: float) -> _State:
        status = self._motion_done(context, s)
        if status is not None and (status.done or status.failed):
            return self._next_target(s, t)
        return s

    def _on_homing(self, context, s: _State, t: float) -> _State:
        status = self._motion_done(context, s)
        if status is not None and status.done:
            return replace(s, mode=DONE, mode_start_s=t)
        return s

    def _on_done(self, context, s: _State, t: float) -> _State:
        return s
