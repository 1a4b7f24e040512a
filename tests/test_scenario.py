import numpy as np
import pytest

from drake_crack.paths import DIAGRAMS_DIR
from drake_crack.scenario import (Gaussian, RtdeUr5, Scenario, ScenarioError, SimUr5, Stereo,
                                  load_scenario)


def test_default_and_hardware_scenarios_load_with_their_driver_tags():
    sim = load_scenario(DIAGRAMS_DIR / "sim_default.yaml")
    hw = load_scenario(DIAGRAMS_DIR / "hardware_ur5.yaml")
    assert isinstance(sim.arm, SimUr5) and isinstance(hw.arm, RtdeUr5)
    assert hw.arm.host in hw.arm.allowed_hosts
    assert sim.structure.spec == "s06"
    assert sim.plant_config.discrete_contact_approximation == "sap"
    assert isinstance(sim.camera.depth_model, Stereo) and sim.camera.depth_model == Stereo()
    gaussian = load_scenario(DIAGRAMS_DIR / "sim_gaussian_depth.yaml")
    assert gaussian.camera.depth_model == Gaussian()


def test_yaml_values_override_defaults():
    scenario = load_scenario(data="random_seed: 7\ncamera:\n  color_sigma: 4.5\n")
    assert scenario.random_seed == 7 and scenario.camera.color_sigma == 4.5
    assert scenario.camera.width == Scenario().camera.width


@pytest.mark.parametrize("text, message", [
    ("random_sed: 3", "random_sed: unknown key"),
    ("camera:\n  colr_sigma: 1", "camera.colr_sigma: unknown key"),
    ("camera:\n  depth_model: !Lidar {}",
     "camera.depth_model: needs one of the tags !Stereo, !Gaussian, got !Lidar"),
    ("camera:\n  depth_model: !Stereo {block_sise: 7}",
     "camera.depth_model.block_sise: unknown key"),
    ("camera:\n  depth_model: !Stereo {block_size: 8}",
     "camera.depth_model.block_size: must be odd and >= 3, got 8"),
    ("camera:\n  depth_model: !Stereo {num_disparities: 100}",
     "camera.depth_model.num_disparities: must be a positive multiple of 16, got 100"),
    ("camera:\n  depth_model: !Stereo {num_disparities: 64}",
     "camera.depth_model.num_disparities: min_disparity + num_disparities = 64 px reaches only"),
    ("camera:\n  depth_model: !Stereo {baseline_m: -0.05}",
     "camera.depth_model.baseline_m: must be > 0, got -0.05"),
    ("camera:\n  depth_model: !Stereo {p2_per_px: 4}",
     "camera.depth_model.p2_per_px: must be above p1_per_px"),
    ("camera:\n  depth_model: !Gaussian {depth_unit_m: 0}",
     "camera.depth_model.depth_unit_m: must be > 0, got 0"),
    ("camera:\n  width: wide", "camera.width: must be int"),
    ("contact_detector:\n  threshold_N: [5]", "contact_detector.threshold_N: must be float"),
    ("camera:\n  lights:\n  - {intensity: bright}", "camera.lights[0].intensity: must be float"),
    ("plant_config:\n  time_stp: 0.001", "plant_config.time_stp: unknown key"),
    ("arm: !Ur10 {}", "arm: needs one of the tags !SimUr5, !RtdeUr5, got !Ur10"),
    ("arm:\n  initial_q_rad: [0, 0, 0, 0, 0, 0]", "arm: needs one of the tags"),
    ("arm: !SimUr5\n  initial_q_rad: [0, 0]", "arm.initial_q_rad: needs 6 numbers"),
    ("arm: !RtdeUr5\n  host: 10.0.0.5", "arm.host: '10.0.0.5' is not in arm.allowed_hosts"),
    ("camera:\n  look_at_m: [0.5, 0.0, 0.33]", "camera.look_at_m: equals camera.position_m"),
    ("contact_detector:\n  threshold_N: 30.0", "contact_detector: needs 0 < threshold_N"),
    ("camera: [1, 2", "not valid YAML"),
    ("planner:\n  depth_inlier_mm: 0.0", "planner.depth_inlier_mm: must be > 0, got 0.0"),
    ("planner:\n  join_gap_mm: -1.0", "planner.join_gap_mm: must be > 0, got -1.0"),
    ("planner:\n  join_angle_deg: 120.0", "planner.join_angle_deg: must be in (0, 90), got 120.0"),
    ("planner:\n  wide_gap_share: 1.5", "planner.wide_gap_share: must be in (0, 1], got 1.5"),
    ("planner:\n  wide_wall_margin_mm: -1.0",
     "planner.wide_wall_margin_mm: must be >= 0, got -1.0"),
    ("planner:\n  join_offset_mm: -0.5", "planner.join_offset_mm: must be > 0, got -0.5"),
    ("planner:\n  depth_gap_mm: 0.0", "planner.depth_gap_mm: must be > 0, got 0.0"),
    ("planner:\n  depth_gaps: 2", "planner.depth_gaps: must be bool, got 2"),
    ("motion:\n  hop_clearance_m: 0.004",
     "motion.hop_clearance_m: must be in (0, standoff_m = 0.003], got 0.004"),
    ("cracks:\n  exposure: moon", "cracks.exposure: must be one of ['de_icing_chemicals',"),
    ("cracks:\n  tolerable_width_mm: {dry_air: 0.0}",
     "cracks.tolerable_width_mm.dry_air: must be > 0, got 0.0"),
    ("cracks:\n  profile_step_mm: 0", "cracks.profile_step_mm: must be > 0"),
    ("cracks:\n  branch_touches: 0", "cracks.branch_touches: must be an integer >= 1, got 0"),
    ("cracks:\n  min_branch_mm: -1.0", "cracks.min_branch_mm: must be > 0, got -1.0"),
    ("plant_config:\n  time_step: 0.016",
     "plant_config.time_step: must be in (0, arm.control_period_s = 0.008], got 0.016"),
])
def test_bad_scenarios_fail_naming_the_key(text, message):
    with pytest.raises(ScenarioError) as error:
        load_scenario(data=text)
    assert message in str(error.value)


def test_missing_scenario_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_camera_pose_looks_at_its_target_with_the_requested_image_up():
    camera = Scenario().camera
    X_WC = camera.X_WC()
    R = X_WC.rotation().matrix()
    to_target = np.asarray(camera.look_at_m) - np.asarray(camera.position_m)
    np.testing.assert_allclose(R[:, 2], to_target / np.linalg.norm(to_target), atol=1e-12)
    # Image rows grow downwards: −y_C leans towards image_up_W.
    assert -R[:, 1] @ np.asarray(camera.image_up_W) > 0.9
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_gelsight_mount_calibration_moves_the_believed_webcam_pose():
    from drake_crack.station.gelsight import GELSIGHT
    from drake_crack.station.info import station_info

    scenario = load_scenario()
    base = station_info(scenario).X_EC_believed
    np.testing.assert_allclose(base.GetAsMatrix4(), GELSIGHT.X_GC.GetAsMatrix4())
    scenario.gelsight.calibration_xyz_m = [0.0002, 0.0, 0.0]
    scenario.gelsight.calibration_rpy_deg = [0.0, 0.0, 90.0]
    moved = station_info(scenario).X_EC_believed
    np.testing.assert_allclose(moved.translation(), [0.0002, 0.0, GELSIGHT.X_GC.translation()[2]],
                               atol=1e-12)
    np.testing.assert_allclose(moved.rotation().matrix()[:2, 0], [0.0, 1.0], atol=1e-12)
