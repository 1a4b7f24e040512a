"""The touch controller on the simulated station: presses, skips and stops."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from drake_crack.motion.builder import MakeTouchDiagram
from drake_crack.motion.contact_detector import (FORCE_CAP, FORCE_THRESHOLD, GEL_CONTACT,
                                                 TRAVEL_LIMIT)
from drake_crack.motion.ik import UNREACHABLE
from drake_crack.motion.passive_scan import PassiveScanParams, passive_targets
from drake_crack.motion.sequencer import TouchTarget, TouchTargets
from drake_crack.motion.touch_log import load_touches
from drake_crack.scenario import PoseErrorConfig, WideGapConfig, load_scenario
from drake_crack.station.info import station_info
from drake_crack.station.station import MakeStation
from drake_crack.tactile.reconstruction import reconstruct_touch, supported_share
# The network's modules are imported before any simulation runs: torchvision imported after a
# Drake simulator has run in the same process crashes it.
from drake_crack.tactile.segmenter import TactileSegmentation

DOWN = RotationMatrix.MakeXRotation(np.pi)


def _target(info, p_S, target_id, label, planned_height_m=0.0):
    """A target on the structure's top face, planned ``planned_height_m`` above the truth."""
    p_W = info.X_WS.multiply(np.array([p_S[0], p_S[1], planned_height_m]))
    return TouchTarget(RigidTransform(DOWN, p_W), target_id, label=label)


ROOT = Path(__file__).resolve().parents[1]


def _run_touches(scenario, run_dir):
    """The flat, near, unreachable, into-nothing and obstacle targets on ``scenario``'s arm."""
    info = station_info(scenario)
    targets = TouchTargets(True, (
        _target(info, (-0.045, -0.04), 0, "flat"),
        _target(info, (-0.034, -0.04), 1, "flat, near the first"),
        TouchTarget(RigidTransform(DOWN, [1.4, 0.0, 0.05]), 2, label="out of reach"),
        _target(info, (0.03, -0.035), 3, "into nothing", planned_height_m=0.02),
        _target(info, (0.045, 0.03), 4, "obstacle", planned_height_m=-0.01),
        # The camera's plan 1.5 mm too deep (the true surface higher), on two neighbours.
        _target(info, (-0.045, 0.0), 5, "planned deep", planned_height_m=-0.0015),
        _target(info, (-0.034, 0.0), 6, "planned deep, near", planned_height_m=-0.0015),
    ))
    diagram = MakeTouchDiagram(MakeStation(scenario), scenario, targets, run_dir=run_dir)
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    station = diagram.GetSubsystemByName("station")
    wrench = station.GetOutputPort("truth.wrench_W")          # the peak the structure felt
    station_context = station.GetMyContextFromRoot(context)
    peak_up_N = 0.0
    while diagram.GetOutputPort("done").Eval(context)[0] < 1.0 and context.get_time() < 40.0:
        simulator.AdvanceTo(context.get_time() + 0.008)
        peak_up_N = max(peak_up_N, wrench.Eval(station_context)[5])
    log = diagram.GetOutputPort("touch_log").Eval(context)
    return {r.label: r for r in log.records}, run_dir, peak_up_N, context.get_time()


@pytest.fixture(scope="module")
def touch_run(tmp_path_factory):
    """An arm with a flange F/T sensor (the default scenario: contact by force)."""
    return _run_touches(load_scenario(), tmp_path_factory.mktemp("touch_run"))


@pytest.fixture(scope="module")
def cb3_touch_run(tmp_path_factory):
    """A CB3 (diagrams/sim_cb3.yaml): its force estimated from joint currents, contact by the
    GelSight, the force confirming and capping."""
    return _run_touches(load_scenario(ROOT / "diagrams" / "sim_cb3.yaml"),
                        tmp_path_factory.mktemp("cb3_touch_run"))


def test_press_latches_just_above_the_threshold_and_keeps_the_gel_shallow(touch_run):
    records, _, _, _ = touch_run
    for label in ("flat", "flat, near the first"):
        r = records[label]
        assert r.reason == FORCE_THRESHOLD and r.captured and r.presses == 1
        assert 5.0 <= r.force_N <= 7.0
        assert 3.0 <= r.true_press_force_N <= 12.0
        assert 0.0 < r.height_map.max() <= 0.0015
        assert (r.height_map > 0).mean() > 0.95 and r.contact_fraction > 0.95


def test_a_cb3_press_ends_on_the_gels_contact_confirmed_by_the_force(cb3_touch_run):
    records, _, _, _ = cb3_touch_run
    for label in ("flat", "flat, near the first"):
        r = records[label]
        assert r.reason == GEL_CONTACT and r.captured and r.presses == 1
        assert 3.0 <= r.true_press_force_N <= 12.0
        assert r.contact_fraction > 0.9 and 0.0 < r.height_map.max() <= 0.0015


def test_the_force_cap_still_trips_on_an_obstacle_with_the_gel_signal(cb3_touch_run):
    records, _, peak_up_N, _ = cb3_touch_run
    r = records["obstacle"]
    assert r.reason == FORCE_CAP and not r.captured
    assert r.force_N >= 20.0                             # sim_cb3.yaml's cap
    # The estimate lags the true force (30 ms): the true peak overshoots the cap, boundedly.
    assert peak_up_N < 60.0


def test_near_touch_takes_less_than_two_and_a_half_robot_seconds(touch_run):
    records, _, _, _ = touch_run
    near = records["flat, near the first"]
    assert near.robot_s <= 2.5
    assert near.wall_s > 0


def test_a_near_touch_after_a_found_surface_hops_from_that_surface(touch_run):
    """The second of two neighbours starts its press ``hop_clearance_m`` above the surface the
    first found, carried over (here the plan's 1.5 mm error): no collision, a short press."""
    records, _, _, _ = touch_run
    for pair in (("flat", "flat, near the first"), ("planned deep", "planned deep, near")):
        first, second = sorted((records[label] for label in pair), key=lambda r: r.index)
        assert second.index == first.index + 1
        assert not first.hopped and second.hopped
        for r in (first, second):
            assert r.reason == FORCE_THRESHOLD and r.captured and r.presses == 1
            assert 3.0 <= r.true_press_force_N <= 12.0
    deep = [records["planned deep"], records["planned deep, near"]]
    for r in deep:
        # The surface 1.5 mm above the plan (the repeatability and the gel model: ±0.3 mm).
        assert r.surface_offset_m == pytest.approx(-0.0015, abs=0.0003)
    # 1 mm at the press speed instead of 3 + 1.5 mm: the hop reaches contact sooner.
    first, second = sorted(deep, key=lambda r: r.index)
    assert second.t_contact_s - second.t_start_s < 0.95
    assert np.isnan(records["out of reach"].surface_offset_m)


def test_unreachable_target_is_skipped_with_its_reason(touch_run):
    records, _, _, _ = touch_run
    r = records["out of reach"]
    assert r.reason == UNREACHABLE and not r.captured and r.robot_s == 0.0


@pytest.mark.parametrize("arm_run", ["touch_run", "cb3_touch_run"])
def test_press_into_nothing_stops_at_the_travel_limit(arm_run, request):
    """With the force signal and with the gel signal (a CB3) alike."""
    records, _, _, _ = request.getfixturevalue(arm_run)
    r = records["into nothing"]
    assert r.reason == TRAVEL_LIMIT and not r.captured


def test_hitting_an_obstacle_at_approach_speed_trips_the_force_cap(touch_run):
    records, _, peak_up_N, _ = touch_run
    r = records["obstacle"]
    assert r.reason == FORCE_CAP and not r.captured
    # The cap trips on the unfiltered force within one control tick of passing 25 N; the arm
    # then needs a tick to turn round, so the peak is somewhat higher.
    assert 25.0 <= r.force_N < 25.0 + 5.0
    assert peak_up_N < 60.0


def test_every_touch_is_on_disk_as_it_happened(touch_run):
    records, run_dir, _, _ = touch_run
    on_disk = {r.label: r for r in load_touches(run_dir)}
    assert set(on_disk) == set(records)
    np.testing.assert_array_equal(on_disk["flat"].height_map, records["flat"].height_map)
    np.testing.assert_array_equal(on_disk["flat"].image, records["flat"].image)
    assert records["flat"].image.shape == (480, 640, 3)
    assert (run_dir / "touches" / f"touch_{records['flat'].index:03d}.png").exists()
    np.testing.assert_allclose(on_disk["flat"].X_WE, records["flat"].X_WE)


def test_measured_flange_pose_is_off_by_about_the_repeatability(touch_run):
    records, _, _, _ = touch_run
    from drake_crack.station import ur5

    r = records["flat"]
    error = np.linalg.norm(r.X_WE[:3, 3] - ur5.X_0E(r.q).translation())
    assert 0.0 < error < 0.0003


def test_passive_raster_covers_the_part_with_several_rotations():
    info = station_info(load_scenario())
    size = (0.15, 0.10, 0.01)
    targets = passive_targets(size, info.X_WS, PassiveScanParams(yaw_deg=(0.0, 60.0, 120.0)))
    points = np.array([t.X_WF.translation() for t in targets.targets])
    local = np.array([info.X_WS.inverse().multiply(p) for p in points])
    assert len(targets.targets) % 3 == 0 and len(targets.targets) >= 300
    assert np.all(np.abs(local[:, 0]) <= 0.075 - 0.007 + 1e-9)
    assert np.all(np.abs(local[:, 1]) <= 0.05 - 0.007 + 1e-9)
    np.testing.assert_allclose(local[:, 2], 0.0, atol=1e-12)
    xs = np.unique(np.round(local[:, 0], 6))
    assert np.diff(xs).max() <= 0.014 * 0.8 + 1e-9




WIDE_GAP = {
    "name": "wide_gap", "size": [0.12, 0.08, 0.01], "color": [0.75, 0.73, 0.70],
    "cracks": [{"points": [[-0.05, 0.0], [0.05, 0.0]], "width": 0.006, "depth": 0.01}],
}


def _wide_gap_scenario(spec_path: Path, calibration_errors: bool):
    """The default scenario on the wide gap's part; without ``calibration_errors`` the GelSight
    mount is known exactly and the arm repeats exactly."""
    scenario = load_scenario()
    scenario.structure.spec = str(spec_path)
    if not calibration_errors:
        scenario.gelsight.mount_error = PoseErrorConfig(translation_m=0.0, rotation_deg=0.0)
        scenario.arm.repeatability_m = 0.0
    return scenario


@pytest.fixture(scope="module", params=[True, False], ids=["calibration errors", "calibrated"])
def wide_gap_run(tmp_path_factory, request):
    """Presses centred on a 6 mm gap cut through a part (issue 25), the gap along the view's
    long side and across it, with the scenario's mount and arm errors and without: the touches
    by label, the GelSight's no-contact frame, the scenario and whether it has the errors."""
    import yaml

    folder = tmp_path_factory.mktemp("wide_gap")
    spec_path = folder / "wide_gap.yaml"
    spec_path.write_text(yaml.safe_dump(WIDE_GAP))
    scenario = _wide_gap_scenario(spec_path, request.param)
    info = station_info(scenario)
    across = RotationMatrix.MakeZRotation(np.pi / 2)
    targets = TouchTargets(True, (
        _target(info, (-0.02, 0.0), 0, "gap along the long side"),
        TouchTarget(RigidTransform(DOWN @ across, info.X_WS.multiply(np.array([0.02, 0.0, 0.0]))),
                    1, label="gap across the long side"),
    ))
    station = MakeStation(scenario)
    diagram = MakeTouchDiagram(station, scenario, targets, run_dir=folder / "run")
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    while diagram.GetOutputPort("done").Eval(context)[0] < 1.0 and context.get_time() < 20.0:
        simulator.AdvanceTo(context.get_time() + 0.008)
    log = diagram.GetOutputPort("touch_log").Eval(context)
    reference = station.GetOutputPort("gelsight.reference_image").Eval(
        station.GetMyContextFromRoot(context))
    return {r.label: r for r in log.records}, reference, scenario, request.param


@pytest.mark.parametrize("label", ["gap along the long side", "gap across the long side"])
def test_a_pressed_pad_over_a_wide_gap_latches_on_the_rims(wide_gap_run, label):
    """The pad bridges the gap: the press stops on the two rims at the top face's height (the
    surface it finds is the planned one, not the gap's floor 10 mm down), and the gel touches
    the rims on both sides of an untouched strip the gap's width."""
    from drake_crack.station.gelsight import GELSIGHT

    r = wide_gap_run[0][label]
    assert r.reason == FORCE_THRESHOLD and r.captured
    assert abs(r.surface_offset_m) < 0.0005
    touched = r.height_map > 0
    # Pixel columns (gap across the long side) or rows (along it) that the gel reaches.
    profile = touched.mean(axis=0 if label.endswith("across the long side") else 1)
    untouched_mm = (profile < 0.05).sum() * GELSIGHT.view_width_m / GELSIGHT.image_width_px * 1e3
    assert 5.0 < untouched_mm < 7.0
    assert profile[0] > 0.9 and profile[-1] > 0.9


@pytest.mark.parametrize("label", ["gap along the long side", "gap across the long side"])
def test_a_wide_gap_reconstructs_to_both_walls(wide_gap_run, label):
    """The network misses most of a 6 mm gap (its training widths end at 3 mm); the gap found
    between the rims (``tactile.wide_gap``) reconstructs to both walls along the whole view and
    a width within 0.2 mm of 6 mm, through the touch's measured flange pose and the believed
    mount. Calibrated, each wall lies within 0.2 mm of the true one (the finder's own error is
    0.03–0.05 mm); with the scenario's mount (0.1 mm, 0.1°) and arm (±0.1 mm) errors the view
    moves as a whole by up to their sum, 0.3 mm at the gel, and each wall lies within that and
    the 0.2 mm (the errors' draw here moves it 0.17 mm). Over the gap the rims alone carry
    the press, so the gel goes deeper than a whole-pad press of that force: with the depth
    read for the share of the pad on the part (``supported_share``) the walls lie at the top
    face's height (within 0.05 mm calibrated; the mount's and arm's errors move it by up to
    their 0.2 mm and the 0.1 mm more), not 0.13–0.18 mm below it."""
    from drake_crack.station.gelsight import GELSIGHT

    records, reference, scenario, calibration_errors = wide_gap_run
    r = records[label]
    info = station_info(scenario)
    network_only = TactileSegmentation(wide_gaps=WideGapConfig(enabled=False))
    mask = TactileSegmentation().segment(r.image, reference)
    # The network alone misses most of the gap; the finder's walls are what reconstruct.
    assert network_only.segment(r.image, reference).mean() < 0.5 * mask.mean()
    share = supported_share(mask)
    touch = reconstruct_touch(mask, RigidTransform(r.X_WE), info.X_EC_believed,
                              press_force_N=r.press_force_N, supported_share=share)
    p_S = np.array([info.X_WS.inverse().multiply(p) for p in touch.outline_W])
    # Over the gap the rims carry the press: read as a whole-pad press its depth is too
    # shallow, and the walls land below the top face by the difference.
    whole_pad = reconstruct_touch(mask, RigidTransform(r.X_WE), info.X_EC_believed,
                                  press_force_N=r.press_force_N)
    below_m = (GELSIGHT.press_depth_m(r.press_force_N, share)
               - GELSIGHT.press_depth_m(r.press_force_N))
    assert below_m > 0.0001
    height_m = np.median(p_S[:, 2])
    assert abs(height_m) < (0.0003 if calibration_errors else 0.00005)
    whole_pad_m = np.median([info.X_WS.inverse().multiply(p)[2] for p in whole_pad.outline_W])
    assert whole_pad_m == pytest.approx(height_m - below_m, abs=3e-5)
    half_width_m = WIDE_GAP["cracks"][0]["width"] / 2
    tolerance_m = 0.0005 if calibration_errors else 0.0002
    assert np.all(np.abs(np.abs(p_S[:, 1]) - half_width_m) < tolerance_m)
    view_along_m = GELSIGHT.view_height_m if label.endswith("across the long side") else \
        GELSIGHT.view_width_m
    walls = (p_S[p_S[:, 1] > 0], p_S[p_S[:, 1] < 0])
    for wall in walls:
        assert np.ptp(wall[:, 0]) > 0.9 * view_along_m
    assert abs(np.median(walls[0][:, 1]) - np.median(walls[1][:, 1]) - 2 * half_width_m) < 0.0002
    assert abs(np.median(touch.width_m) - 2 * half_width_m) < 0.0002
