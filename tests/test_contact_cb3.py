"""Contact detection on a CB3's force estimate: the estimate's model, seeded presses on a flat
plate through the detector logic, and the touch controller re-pressing a capture that shows no
contact."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from drake_crack.motion.contact_detector import (FORCE_CAP, FORCE_THRESHOLD, GEL_CONTACT,
                                                 LATCHED, PRESS, DetectorCommand, DetectorLogic,
                                                 next_frame_time)
from drake_crack.scenario import (WRENCH_PRESET_MODELS, ContactDetectorConfig, MotionLimits,
                                  load_scenario)
from drake_crack.station.gelsight import GEL_CONTACT_M, GELSIGHT
from drake_crack.station.wrist_wrench import NOISE_BLOCK_TICKS, EstimateErrors, TickNoise, lag_step

ROOT = Path(__file__).resolve().parents[1]
CB3 = WRENCH_PRESET_MODELS["cb3_estimated"]
PERIOD_S = 0.008
PRESS_SPEED_M_S = 0.006
STANDOFF_M = 0.003
SETTLE_TIMEOUT_S = MotionLimits().settle_timeout_s
# The odds that a frame in the air shows the pad "in contact" (a reflection, a flicker).
BLIP_PROBABILITY = 0.02


def _flat_plate_press(params: ContactDetectorConfig, seed: int) -> dict:
    """A guarded press from the standoff onto a flat plate, through the CB3 estimate's model
    (noise, pose offset, drift, lag; tared at standstill first) and a GelSight read at its own
    frame rate, which in the air now and then shows a frame of false contact; the press slows
    to ``gel_press_speed_m_s`` once the detector's gel contact begins, as the sequencer does:
    when the detector latched, why, and the true force then."""
    rng = np.random.default_rng([seed, 7])
    errors = EstimateErrors(CB3, seed)
    q = rng.uniform(-np.pi, np.pi, 6)                       # the touch's pose sets the offset
    t0 = 2.0 + rng.uniform(0.0, 30.0)                       # somewhere in the run: the drift
    press_start = params.tare_samples * PERIOD_S
    logic = DetectorLogic(params)
    command = DetectorCommand(press_id=1, phase=PRESS, n_W=(0.0, 0.0, -1.0))
    lagged = np.zeros(3)
    # The webcam's frames come on their own schedule, in no step with the press.
    frame_t, frame = -rng.uniform(0.0, 1.0 / params.gel_frame_rate_hz), 0.0
    travel, speed = 0.0, PRESS_SPEED_M_S
    for k in range(int(4.0 / PERIOD_S)):
        t = k * PERIOD_S
        if t > press_start:
            travel += speed * PERIOD_S
        depth = max(travel - STANDOFF_M, 0.0)
        true_N = GELSIGHT.gel_stiffness_N_per_m * depth
        lagged = lag_step(lagged, np.array([0.0, 0.0, true_N]), PERIOD_S, CB3.lag_s)
        measured = (lagged + errors.pose_offset_N(q) + errors.drift_N(t0 + t)
                    + rng.normal(0.0, CB3.force_sigma_N, 3))
        due = next_frame_time(t, frame_t, params.gel_frame_rate_hz)
        if due is not None:
            frame_t = due
            in_contact = depth > GEL_CONTACT_M or rng.random() < BLIP_PROBABILITY
            frame = 1.0 if in_contact else 0.0
        status = logic.step(command, t, measured, np.array([0.0, 0.0, -travel]), frame)
        if not np.isnan(status.gel_contact_travel_m):
            speed = params.gel_press_speed_m_s
        if status.mode == LATCHED:
            return {"reason": status.reason, "before_contact": depth <= 0.0, "true_N": true_N}
    return {"reason": "", "before_contact": False, "true_N": 0.0}


def test_the_cb3_estimate_has_noise_a_pose_offset_a_drift_and_a_lag():
    errors = EstimateErrors(CB3, seed=3)
    poses = np.random.default_rng(0).uniform(-np.pi, np.pi, (400, 6))
    offsets = np.array([errors.pose_offset_N(q) for q in poses])
    assert 2.5 < offsets.std() < 8.0                        # σ 5 N over the workspace
    near = errors.pose_offset_N(poses[0] + 0.002) - errors.pose_offset_N(poses[0])
    assert np.abs(near).max() < 0.1                          # smooth: a press barely moves it
    drift = np.array([errors.drift_N(t) for t in np.arange(0.0, 600.0, 0.5)])
    # It wanders by about a newton, but a press (half a second after its tare) sees little of it.
    assert 0.4 < drift.std() < 2.0 and np.abs(np.diff(drift, axis=0)).max() < 0.4
    step = np.zeros(3)
    for _ in range(int(CB3.lag_s / PERIOD_S)):                # 3 ticks: 0.8 of the lag
        step = lag_step(step, np.array([0.0, 0.0, 10.0]), PERIOD_S, CB3.lag_s)
    assert step[2] == pytest.approx(10.0 * (1.0 - np.exp(-3 * PERIOD_S / CB3.lag_s)))
    ft = WRENCH_PRESET_MODELS["ft_sensor"]
    assert (ft.lag_s, ft.pose_offset_sigma_N, ft.drift_sigma_N) == (0.0, 0.0, 0.0)


def test_presses_with_cb3_noise_latch_on_contact_not_before():
    """100 seeded presses on a flat plate with the CB3 settings (diagrams/sim_cb3.yaml): the
    gel's contact, confirmed by the force, ends at least 99 of them — never before the pad
    touches — each at a true force a capture needs."""
    params = load_scenario(ROOT / "diagrams" / "sim_cb3.yaml").contact_detector
    trials = [_flat_plate_press(params, seed) for seed in range(100)]
    on_contact = [t for t in trials if t["reason"] == GEL_CONTACT and not t["before_contact"]]
    assert len(on_contact) >= 99
    forces = np.array([t["true_N"] for t in on_contact])
    low, high = GELSIGHT.press_force_range_N
    assert forces.min() >= low and forces.max() <= high, (forces.min(), forces.max())


def test_without_the_hold_a_false_frame_ends_presses_in_the_air():
    """The odd frame of false contact is real enough to matter: with no hold, it plus a lucky
    force sample latches some presses before the pad touches."""
    params = load_scenario(ROOT / "diagrams" / "sim_cb3.yaml").contact_detector
    params = dataclasses.replace(params, gel_hold_s=0.0, gel_press_depth_m=1e-6,
                                 confirm_force_N=0.0)
    trials = [_flat_plate_press(params, seed) for seed in range(100)]
    assert sum(t["before_contact"] for t in trials) >= 10


def test_frames_keep_their_own_schedule_and_the_gel_contact_resets():
    assert next_frame_time(0.05, 0.0, 30.0) == pytest.approx(1 / 30)
    assert next_frame_time(0.07, 0.0, 30.0) == pytest.approx(2 / 30)
    assert next_frame_time(0.02, 0.0, 30.0) is None
    params = ContactDetectorConfig(signal="gel", gel_hold_s=0.05, gel_press_depth_m=0.0002)
    logic = DetectorLogic(params)
    first = DetectorCommand(press_id=1, phase=PRESS, n_W=(0.0, 0.0, -1.0))
    statuses = [logic.step(first, 0.008 * k, np.zeros(3), np.array([0.0, 0.0, -1e-4 * k]),
                           1.0 if k >= 8 else 0.0) for k in range(12)]
    assert not np.isnan(statuses[-1].gel_contact_travel_m)
    # A dropped frame before the hold is over starts it again …
    dropped = logic.step(first, 0.1, np.zeros(3), np.array([0.0, 0.0, -1.3e-3]), 0.0)
    assert np.isnan(dropped.gel_contact_travel_m)
    # … and a new press starts with no contact behind it.
    second = DetectorCommand(press_id=2, phase=PRESS, n_W=(0.0, 0.0, -1.0))
    fresh = logic.step(second, 0.2, np.zeros(3), np.zeros(3), 0.0)
    assert np.isnan(fresh.gel_contact_travel_m) and fresh.press_id == 2


def test_the_robot_and_its_simulation_use_the_same_cb3_settings():
    """hardware_ur5.yaml (a CB3) and sim_cb3.yaml: one detector, but for the hold, which must
    outlast one of the webcam's captures (a simulated frame; a real averaged capture, 0.1 s),
    and the reading rate: a simulated gel renders a 30 Hz webcam's frames, a real one's port
    holds its latest frame and is read at every control tick."""
    hardware = load_scenario(ROOT / "diagrams" / "hardware_ur5.yaml")
    real = dataclasses.asdict(hardware.contact_detector)
    sim = dataclasses.asdict(load_scenario(ROOT / "diagrams" / "sim_cb3.yaml").contact_detector)
    assert {k for k in real if real[k] != sim[k]} == {"gel_hold_s", "gel_frame_rate_hz"}
    assert real["gel_hold_s"] > 0.1 > sim["gel_hold_s"] > 1.0 / sim["gel_frame_rate_hz"]
    assert real["gel_frame_rate_hz"] * hardware.arm.control_period_s >= 1.0


def test_the_force_threshold_alone_latches_on_cb3_noise():
    """Why a CB3 needs the gel: the e-Series rule (5 N on the averaged force) ends many presses
    in the air, or far too hard once the lagging estimate catches up."""
    params = ContactDetectorConfig(signal="force", threshold_N=5.0, filter_samples=3)
    trials = [_flat_plate_press(params, seed) for seed in range(100)]
    assert all(t["reason"] == FORCE_THRESHOLD for t in trials)
    early = [t for t in trials if t["before_contact"]]
    assert len(early) >= 10


def test_an_unknown_contact_signal_is_refused():
    with pytest.raises(Exception, match="contact_detector.signal"):
        load_scenario(data="contact_detector: {signal: sound}\n")


def test_the_force_cap_still_applies_after_a_successful_latch():
    logic = DetectorLogic(ContactDetectorConfig(threshold_N=5.0, force_cap_N=20.0,
                                                tare_samples=1, filter_samples=1))
    command = DetectorCommand(press_id=1, phase=PRESS, n_W=(0.0, 0.0, -1.0))
    logic.step(command, 0.0, np.zeros(3), np.zeros(3))
    assert logic.step(command, 0.008, np.array([0.0, 0.0, 6.0]), np.zeros(3)).reason == \
        FORCE_THRESHOLD
    assert logic.step(command, 0.016, np.array([0.0, 0.0, 12.0]), np.zeros(3)).reason == \
        FORCE_THRESHOLD
    assert logic.step(command, 0.024, np.array([0.0, 0.0, 21.0]), np.zeros(3)).reason == \
        FORCE_CAP


def _drive_sequencer(fractions: list[float], max_repress: int = 2, backoff_fails: bool = False,
                     never_still: bool = False):
    """The touch sequencer alone, its world faked: every motion finishes at once (a back-off
    fails with ``backoff_fails``), every press latches on "force", the arm stands still (never,
    with ``never_still``), and the k-th capture's frame shows ``fractions[k]`` of the pad in
    contact. Returns the touch log and how many presses were commanded."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.systems.analysis import Simulator

    from drake_crack.motion.contact_detector import DetectorStatus
    from drake_crack.motion.sequencer import BACKOFF, TouchSequencer, TouchTarget, TouchTargets
    from drake_crack.motion.trajectory_source import MotionStatus
    from drake_crack.station import ur5
    from drake_crack.station.gelsight import GELSIGHT

    q = np.array([np.pi, -1.2, 1.8, -2.17, -1.57, 0.0])
    X_WF = ur5.X_0E(q) @ GELSIGHT.X_GF
    target = TouchTarget(RigidTransform(RotationMatrix(X_WF.rotation()),
                                        X_WF.translation() + X_WF.rotation().matrix()[:, 2]
                                        * 0.003), 0, label="flat")
    sequencer = TouchSequencer(q, RigidTransform(), GELSIGHT.X_GF, MotionLimits(),
                               ContactDetectorConfig(max_repress=max_repress,
                                                     capture_contact_fraction=0.2), PERIOD_S)
    context = sequencer.CreateDefaultContext()
    fix = {name: sequencer.GetInputPort(name) for name in (
        "targets", "state_estimated", "wrench_W", "detector_status", "motion_status",
        "tactile_image", "gel_contact_fraction")}
    fix["targets"].FixValue(context, TouchTargets(True, (target,)))
    fix["state_estimated"].FixValue(context, np.concatenate([q, np.full(6, 0.01 if never_still
                                                                         else 0.0)]))
    fix["wrench_W"].FixValue(context, np.zeros(6))
    fix["tactile_image"].FixValue(context, np.zeros((4, 4, 3), np.uint8))
    simulator = Simulator(sequencer, context)
    presses = set()
    for _ in range(2000):
        request = sequencer.GetOutputPort("motion_request").Eval(context)
        failing = backoff_fails and sequencer.mode(context) == BACKOFF
        fix["motion_status"].FixValue(context, MotionStatus(
            request.request_id, done=not failing, failed="unreachable" if failing else ""))
        command = sequencer.GetOutputPort("detector_command").Eval(context)
        mode = "latched" if command.phase == PRESS else "guarding"
        fix["detector_status"].FixValue(context, DetectorStatus(
            press_id=command.press_id, mode=mode,
            reason="force_threshold" if mode == "latched" else ""))
        if command.phase == PRESS:
            presses.add(command.press_id)
        fix["gel_contact_fraction"].FixValue(
            context, [fractions[min(len(presses), len(fractions)) - 1] if presses else 0.0])
        simulator.AdvanceTo(context.get_time() + PERIOD_S)
        if sequencer.GetOutputPort("done").Eval(context)[0] >= 1.0:
            break
    assert sequencer.GetOutputPort("done").Eval(context)[0] >= 1.0
    return sequencer.GetOutputPort("touch_log").Eval(context).records, len(presses)


def test_a_capture_without_contact_is_pressed_again():
    (record,), presses = _drive_sequencer([0.0, 0.9])
    assert presses == 2 and record.presses == 2
    assert record.captured and record.reason == "force_threshold"
    assert record.contact_fraction == pytest.approx(0.9)


def test_a_touch_still_empty_after_the_represses_is_no_contact_not_flat():
    from drake_crack.motion.touch_log import NO_CONTACT

    (record,), presses = _drive_sequencer([0.0, 0.05, 0.1], max_repress=2)
    assert presses == 3 and record.presses == 3
    assert record.reason == NO_CONTACT and not record.captured
    assert record.image is not None                  # its frame is kept, as evidence of nothing


def test_a_back_off_that_cannot_be_made_ends_the_touch_aborted():
    from drake_crack.motion.sequencer import ABORTED

    (record,), presses = _drive_sequencer([0.0, 0.9], backoff_fails=True)
    assert presses == 1 and record.reason == ABORTED and not record.captured


def test_an_arm_that_never_stands_still_is_captured_after_the_settle_timeout():
    (record,), _ = _drive_sequencer([0.9], never_still=True)
    assert record.captured and not record.captured_still
    assert record.t_end_s - record.t_start_s >= 2 * SETTLE_TIMEOUT_S   # settle, then the dwell


def test_the_white_noise_of_a_tick_is_the_same_whatever_order_ticks_are_asked_in():
    ticks = np.arange(3 * NOISE_BLOCK_TICKS)
    in_order, noise = [], TickNoise(5, 3, 6)
    for k in ticks:
        in_order.append(noise.at(k).copy())
    in_order = np.array(in_order)
    shuffled, noise = {}, TickNoise(5, 3, 6)
    for k in np.random.default_rng(0).permutation(ticks):
        shuffled[int(k)] = noise.at(k).copy()
    np.testing.assert_array_equal(in_order, np.array([shuffled[int(k)] for k in ticks]))
    assert abs(in_order.std() - 1.0) < 0.03 and abs(in_order.mean()) < 0.03
    # Neighbouring ticks, and blocks, are independent draws; another seed is another sequence.
    assert abs(np.corrcoef(in_order[:-1, 3], in_order[1:, 3])[0, 1]) < 0.05
    assert not np.allclose(in_order[:NOISE_BLOCK_TICKS],
                           in_order[NOISE_BLOCK_TICKS:2 * NOISE_BLOCK_TICKS])
    assert not np.allclose(TickNoise(6, 3, 6).at(10), in_order[10])
