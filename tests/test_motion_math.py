import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from drake_crack.motion.contact_detector import (ARMED, FORCE_CAP, FORCE_THRESHOLD, GEL_CONTACT,
                                                 GUARDING, LATCHED, PRESS, TARING, TIMEOUT,
                                                 TRAVEL_LIMIT, DetectorCommand, DetectorLogic,
                                                 ContactDetectorConfig)
from drake_crack.motion.ik import (UNREACHABLE, ik_branches, singularity_margin, solve_ik,
                                   solve_ik_all_branches)
from drake_crack.motion.trajectory import JointMove
from drake_crack.scenario import MotionLimits
from drake_crack.station.ur5 import X_0E


LIMITS = MotionLimits(max_velocity_rad_s=[1.0] * 6, max_acceleration_rad_s2=[2.0] * 6,
                      max_jerk_rad_s3=[10.0] * 6)


def test_every_random_configuration_is_among_its_ik_branches():
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 6)
        branches = ik_branches(X_0E(q))
        assert 1 <= len(branches) <= 8
        assert any(np.abs((b - q + np.pi) % (2 * np.pi) - np.pi).max() < 1e-6 for b in branches)
        for b in branches:
            X = X_0E(b)
            assert np.linalg.norm(X.translation() - X_0E(q).translation()) < 1e-6


def test_solve_ik_picks_the_branch_nearest_the_current_joints():
    q = np.array([2.9, -1.25, 2.3, -2.6, -1.57, -1.7])
    near = q + np.array([0.02, -0.01, 0.01, 0.02, -0.01, 0.03])
    result = solve_ik(X_0E(q), near)
    np.testing.assert_allclose(result.q, q, atol=1e-6)
    every = solve_ik_all_branches(X_0E(q), near)
    np.testing.assert_allclose(every.q, q, atol=1e-6)
    assert every.branches >= 2


def test_the_nearby_branch_path_gives_the_joints_of_every_branch_compared():
    """Lines of control ticks (0.4 mm, 0.1° a tick) from random configurations, and jumps: the
    fast path's joints equal those of solving every branch, within 1e-9 rad."""
    rng = np.random.default_rng(7)
    fast = 0
    for _ in range(60):
        q = rng.uniform(-np.pi, np.pi, 6)
        step = RigidTransform(RotationMatrix(RollPitchYaw(rng.normal(0, 0.002, 3))),
                              rng.normal(0, 0.0004, 3))
        X = X_0E(q)
        for _ in range(20):
            X = X @ step
            result, every = solve_ik(X, q), solve_ik_all_branches(X, q)
            assert (result.q is None) == (every.q is None) and result.reason == every.reason
            if result.q is None:
                break
            np.testing.assert_allclose(result.q, every.q, rtol=0, atol=1e-9)
            fast += result.branches == -1
            q = result.q
        far = X_0E(rng.uniform(-np.pi, np.pi, 6))            # a jump: another branch may win
        result, every = solve_ik(far, q), solve_ik_all_branches(far, q)
        if every.q is not None:
            np.testing.assert_allclose(result.q, every.q, rtol=0, atol=1e-9)
    assert fast > 600


def test_out_of_reach_pose_is_unreachable_not_an_exception():
    result = solve_ik(RigidTransform([1.5, 0.0, 0.1]), np.zeros(6))
    assert result.q is None and result.reason == UNREACHABLE


def test_wrist_singular_configuration_has_no_margin():
    q = np.array([0.3, -1.2, 1.5, -1.0, 0.0, 0.4])      # θ5 = 0: wrist singular
    assert singularity_margin(q) < 1.0


def test_joint_move_respects_limits_and_ends_at_the_goal():
    move = JointMove(np.zeros(6), np.array([0.8, -0.4, 0.2, 0.0, 0.1, -0.3]), LIMITS)
    times = np.linspace(0, move.duration_s, 400)
    q = np.array([move.at(t) for t in times])
    v = np.diff(q, axis=0) / np.diff(times)[:, None]
    assert np.abs(v).max() <= 1.0 + 1e-2
    np.testing.assert_allclose(move.at(move.duration_s + 1.0), [0.8, -0.4, 0.2, 0.0, 0.1, -0.3])
    assert move.duration_s > 0.8 / 1.0


def _press(params, forces, travel_per_tick=0.0, gel=None, dt=0.008):
    logic = DetectorLogic(params)
    command = DetectorCommand(press_id=1, phase=PRESS, n_W=(0.0, 0.0, -1.0))
    statuses = []
    for k, f_up in enumerate(forces):
        # The surface pushes the pad up (+z): the environment's force on the tool is +z.
        status = logic.step(command, k * dt, np.array([0.0, 0.0, f_up]),
                            np.array([0.0, 0.0, -travel_per_tick * k]),
                            None if gel is None else gel[k])
        statuses.append(status)
    return statuses


def test_detector_tares_then_latches_on_the_filtered_press_force():
    params = ContactDetectorConfig(threshold_N=5.0, tare_samples=5, filter_samples=3)
    bias = 7.0                                   # a constant offset the tare removes
    forces = [bias] * 5 + [bias + 0.8 * k for k in range(20)]
    statuses = _press(params, forces)
    assert statuses[0].mode == TARING and statuses[4].mode == GUARDING
    assert statuses[5].mode == ARMED
    latched = next(s for s in statuses if s.mode == LATCHED)
    assert latched.reason == FORCE_THRESHOLD and 5.0 <= latched.press_force_N < 6.0


def test_detector_stops_on_force_cap_travel_limit_timeout_and_gel():
    cap = _press(ContactDetectorConfig(force_cap_N=25.0), [0.0] * 5 + [0.0, 30.0])
    assert cap[-1].reason == FORCE_CAP
    travel = _press(ContactDetectorConfig(travel_limit_m=0.01), [0.0] * 40, travel_per_tick=0.001)
    assert next(s for s in travel if s.mode == LATCHED).reason == TRAVEL_LIMIT
    timeout = _press(ContactDetectorConfig(timeout_s=0.1), [0.0] * 40)
    assert next(s for s in timeout if s.mode == LATCHED).reason == TIMEOUT
    # The gel signal: contact at tick 8, then 0.25 mm further (0.1 mm a tick) with the force
    # confirming: latched at tick 11, not before (no hold here; held, the contact must also
    # last gel_hold_s).
    gel_params = ContactDetectorConfig(signal="gel", gel_press_depth_m=0.00025,
                                       confirm_force_N=1.0, gel_hold_s=0.0)
    gel = _press(gel_params, [0.0] * 5 + [2.0] * 15, travel_per_tick=0.0001,
                 gel=[0.0] * 8 + [0.5] * 12)
    latched = [k for k, s in enumerate(gel) if s.mode == LATCHED]
    assert latched[0] == 8 + 3 and gel[latched[0]].reason == GEL_CONTACT
    held = _press(dataclasses.replace(gel_params, gel_hold_s=0.05), [0.0] * 5 + [2.0] * 15,
                  travel_per_tick=0.0001, gel=[0.0] * 8 + [0.5] * 12)
    assert [k for k, s in enumerate(held) if s.mode == LATCHED][0] == 8 + 7   # 7 ticks ≥ 0.05 s
    unconfirmed = _press(gel_params, [0.0] * 25, travel_per_tick=0.0001,
                         gel=[0.0] * 8 + [0.5] * 17)
    assert all(s.mode != LATCHED for s in unconfirmed)      # no force behind the gel's view
    ignored = _press(ContactDetectorConfig(signal="force", timeout_s=1.0), [0.0] * 12,
                     gel=[0.0] * 8 + [0.5] * 4)
    assert all(s.mode != LATCHED for s in ignored)


def test_guard_phase_trips_only_on_the_force_cap():
    logic = DetectorLogic(ContactDetectorConfig(threshold_N=5.0, force_cap_N=25.0))
    guard = DetectorCommand(press_id=1, n_W=(0.0, 0.0, -1.0))
    for k in range(5):
        logic.step(guard, 0.008 * k, np.zeros(3), np.zeros(3))
    status = logic.step(guard, 0.05, np.array([0.0, 0.0, 12.0]), np.zeros(3))
    assert status.mode == GUARDING                       # above the threshold: no latch
    status = logic.step(guard, 0.06, np.array([0.0, 0.0, 26.0]), np.zeros(3))
    assert status.mode == LATCHED and status.reason == FORCE_CAP


def test_trajectory_source_follows_joint_goals_and_pad_lines():
    from pydrake.systems.analysis import Simulator

    from drake_crack.motion.trajectory import PadLine
    from drake_crack.motion.trajectory_source import JointGoal, LineRequest, TrajectorySource
    from drake_crack.station.gelsight import GELSIGHT

    q0 = np.array([np.pi, -1.2, 1.8, -2.17, -1.57, 0.0])
    source = TrajectorySource(q0, RigidTransform(), GELSIGHT.X_GF, LIMITS, 0.008)
    context = source.CreateDefaultContext()
    q1 = q0 + np.array([0.1, -0.05, 0.05, 0.0, 0.0, 0.2])
    source.GetInputPort("request").FixValue(context, JointGoal(1, tuple(q1)))
    simulator = Simulator(source, context)
    simulator.AdvanceTo(3.0)
    np.testing.assert_allclose(source.GetOutputPort("position_command").Eval(context), q1,
                               atol=1e-9)
    assert source.GetOutputPort("status").Eval(context).done
    # A pad line: the pad moves along −z of the world at 10 mm/s for 5 mm, then stops.
    X_WF0 = X_0E(q1) @ GELSIGHT.X_GF
    line = PadLine(X_WF0, np.array([0.0, 0.0, -1.0]), 0.01)
    source.GetInputPort("request").FixValue(context, LineRequest(2, line, 0.005))
    simulator.AdvanceTo(3.25)
    q = source.GetOutputPort("position_command").Eval(context)
    p = (X_0E(q) @ GELSIGHT.X_GF).translation()
    assert not source.GetOutputPort("status").Eval(context).done
    assert 0.0015 < X_WF0.translation()[2] - p[2] < 0.0030
    simulator.AdvanceTo(4.0)
    q = source.GetOutputPort("position_command").Eval(context)
    p = (X_0E(q) @ GELSIGHT.X_GF).translation()
    np.testing.assert_allclose(X_WF0.translation() - p, [0, 0, 0.005], atol=1e-7)
    assert source.GetOutputPort("status").Eval(context).done


def _held_source():
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    from drake_crack.motion.trajectory_source import TrajectorySource
    from drake_crack.station.gelsight import GELSIGHT

    q0 = np.array([np.pi, -1.2, 1.8, -2.17, -1.57, 0.0])
    source = TrajectorySource(q0, RigidTransform(), GELSIGHT.X_GF, LIMITS, 0.008)
    context = source.CreateDefaultContext()
    return q0, source, context, Simulator(source, context)


def _commands(source, context, simulator, until_s):
    """The position command at every tick up to ``until_s``."""
    out = []
    while context.get_time() < until_s - 1e-9:
        simulator.AdvanceTo(context.get_time() + 0.008)
        out.append(np.array(source.GetOutputPort("position_command").Eval(context)))
    return np.array(out)


def test_a_held_joint_goal_resumes_from_the_held_joints_at_rest():
    from drake_crack.motion.trajectory_source import JointGoal
    from hw_ur5_rtde.streaming import ServoHold

    q0, source, context, simulator = _held_source()
    q1 = q0 + np.array([0.6, -0.3, 0.3, 0.0, 0.0, 0.5])
    source.GetInputPort("request").FixValue(context, JointGoal(1, tuple(q1)))
    hold = source.GetInputPort("servo_hold")
    hold.FixValue(context, ServoHold())
    before = _commands(source, context, simulator, 0.5)
    assert np.max(np.abs(np.diff(before, axis=0))) > 0.005          # moving at speed
    q_held = before[-3]                                             # what the arm port sent
    hold.FixValue(context, ServoHold(True, tuple(q_held), "stall"))
    held = _commands(source, context, simulator, 0.7)
    np.testing.assert_array_equal(held, np.tile(q_held, (len(held), 1)))
    assert not source.GetOutputPort("status").Eval(context).done
    hold.FixValue(context, ServoHold(False, tuple(q_held)))
    after = _commands(source, context, simulator, 4.0)
    steps = np.max(np.abs(np.diff(np.vstack([q_held, after]), axis=0)), axis=1)
    # From rest, jerk-limited: the first step is ≤ j·P³/6 per joint; never more than v·P.
    assert steps[0] <= 10.0 * 0.008 ** 3 / 6 + 1e-12
    assert np.all(steps <= 1.0 * 0.008 + 1e-9)
    np.testing.assert_allclose(after[-1], q1, atol=1e-9)
    assert source.GetOutputPort("status").Eval(context).done


def test_a_held_pad_line_continues_from_the_held_pose_with_a_ramp():
    from drake_crack.motion.trajectory import PadLine
    from drake_crack.motion.trajectory_source import LineRequest
    from drake_crack.station.gelsight import GELSIGHT
    from hw_ur5_rtde.streaming import ServoHold

    q0, source, context, simulator = _held_source()
    hold = source.GetInputPort("servo_hold")
    hold.FixValue(context, ServoHold())
    X_WF0 = X_0E(q0) @ GELSIGHT.X_GF
    line = PadLine(X_WF0, np.array([0.0, 0.0, -1.0]), 0.05)
    source.GetInputPort("request").FixValue(context, LineRequest(1, line, 0.02))
    before = _commands(source, context, simulator, 0.2)

    def depth(q):
        return X_WF0.translation()[2] - (X_0E(q) @ GELSIGHT.X_GF).translation()[2]

    q_held = before[-2]
    hold.FixValue(context, ServoHold(True, tuple(q_held), "stall"))
    _commands(source, context, simulator, 0.3)
    hold.FixValue(context, ServoHold(False, tuple(q_held)))
    after = _commands(source, context, simulator, 1.5)
    depths = np.array([depth(q_held)] + [depth(q) for q in after])
    steps = np.diff(depths)
    assert np.all(steps >= -1e-9)                                   # never backwards
    # Continues from the held pose, its speed rising from rest (0.05 m/s is 0.4 mm a tick).
    assert steps[0] < 0.05 * 0.008 / 20 and steps[28] == pytest.approx(0.05 * 0.008, rel=1e-3)
    assert depths[-1] == pytest.approx(0.02, abs=1e-7)
    assert source.GetOutputPort("status").Eval(context).done


def test_ramped_distance_rises_from_rest_to_the_line_speed():
    from drake_crack.motion.trajectory import ramped_distance_m

    assert ramped_distance_m(0.0, 0.05, 0.5, 5.0) == 0.0
    # The ramp lasts v/a + a/j = 0.2 s here; after it, distance grows at the line speed.
    d1, d2 = ramped_distance_m(0.3, 0.05, 0.5, 5.0), ramped_distance_m(0.4, 0.05, 0.5, 5.0)
    assert d2 - d1 == pytest.approx(0.005)
    assert ramped_distance_m(0.3, 0.05, 0.5, 5.0) == pytest.approx(0.05 * 0.3 - 0.05 * 0.1)


def test_timing_summary_counts_captured_touches():
    from drake_crack.motion.touch_log import TouchRecord, timing_summary

    def record(i, captured, start, end, wall):
        return TouchRecord(i, i, 0, "", "force_threshold" if captured else "unreachable", 5.0,
                           start, start, end, wall, np.zeros(6), np.eye(4), np.eye(4),
                           np.zeros(6), np.zeros((2, 2, 3), np.uint8) if captured else None)

    summary = timing_summary([record(0, True, 0.0, 1.5, 1.0), record(1, False, 1.5, 1.5, 0.0),
                              record(2, True, 1.5, 3.5, 2.0)], 4.0, 3.2)
    assert summary["touches"] == 3 and summary["captured"] == 2
    assert summary["robot_s_per_touch_median"] == pytest.approx(1.75)
    assert summary["real_time_factor"] == pytest.approx(1.25)


def test_a_process_that_moved_the_arm_exits_without_leak_reports():
    """ruckig's nanobind types report every instance still alive at exit; the trajectory source
    (kept alive by its Diagram) must hold none."""
    import subprocess
    import sys

    script = ("import numpy as np\n"
              "from pydrake.systems.analysis import Simulator\n"
              "from drake_crack.motion.builder import MakeTouchDiagram\n"
              "from drake_crack.motion.sequencer import TouchTargets\n"
              "from drake_crack.scenario import load_scenario\n"
              "from drake_crack.station.station import MakeStation\n"
              "scenario = load_scenario()\n"
              "diagram = MakeTouchDiagram(MakeStation(scenario), scenario, "
              "TouchTargets(True, ()))\n"
              "simulator = Simulator(diagram)\n"
              "simulator.AdvanceTo(0.3)\n"
              "print('homing', diagram.GetOutputPort('done').Eval(simulator.get_context()))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "homing" in done.stdout
    assert "nanobind: leaked" not in done.stderr, done.stderr[-2000:]
