import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_crack.evaluation import metrics as M

GT = {
    "gap_regions": [{"exterior": [[-0.01, -0.0005], [0.01, -0.0005], [0.01, 0.0005],
                                  [-0.01, 0.0005], [-0.01, -0.0005]], "interiors": []}],
    "real_cracks": [{"centreline_m": [[-0.01, 0.0], [0.01, 0.0]]}],
    "fakes": [{"centreline_m": [[-0.01, 0.02], [0.01, 0.02]]}],
}


def test_distance_to_outline_counts_height():
    segments = M.outline_segments(GT)
    d = M.distances_to_outline(np.array([[0.0, 0.0005, 0.0], [0.0, 0.0015, 0.0],
                                         [0.0, 0.0005, 0.0003]]), segments)
    np.testing.assert_allclose(d, [0.0, 0.001, 0.0003], atol=1e-12)


def test_coverage_needs_points_along_the_whole_centreline():
    half = np.column_stack([np.linspace(-0.01, 0.0, 200), np.zeros(200), np.zeros(200)])
    assert M.coverage(half, GT) == pytest.approx(0.5 + 0.0005 / 0.02, abs=0.01)
    assert M.coverage(np.zeros((0, 3)), GT) == 0.0
    scores = M.reconstruction_scores(half, GT, RigidTransform())
    assert scores["mean_mm"] == pytest.approx(0.5, abs=0.05)


def test_edges_are_labelled_by_the_nearest_ground_truth_mark_in_the_image():
    real = np.zeros((100, 200), bool)
    real[40:44, 20:180] = True
    fake = np.zeros_like(real)
    fake[70:72, 20:180] = True
    cols = np.arange(30, 170)
    edges = {0: np.column_stack([np.full(len(cols), 45), cols]),      # beside the real gap
             1: np.column_stack([np.full(len(cols), 66), cols]),      # 4 px off the fake
             2: np.column_stack([np.full(len(cols), 95), cols]),      # 23 px from either
             3: np.column_stack([np.full(20, 42), np.arange(150, 170)])}
    labels = M.label_edges(edges, real, fake, match_px=10.0)
    assert labels == {0: "real", 1: "fake", 2: "spurious", 3: "real"}
    assert M.label_edges(edges, real, np.zeros_like(fake), match_px=10.0)[1] == "spurious"
    assert M.label_edges(edges, np.zeros_like(real), np.zeros_like(fake), 10.0)[0] == "spurious"
    counts = M.edge_counts(labels, rejected={1, 2})
    assert counts == {"real_total": 2, "real_kept": 2, "fake_total": 1, "fake_rejected": 1,
                      "spurious_total": 1, "spurious_rejected": 1}


def test_with_a_3mm_1deg_hand_eye_error_fakes_are_labelled_fake():
    """s06's painted fakes, where the camera saw them (their centrelines through the true pose):
    labelled fake in the image, though through the believed pose their world points lie more
    than the match distance off (the world-frame labelling called them spurious)."""
    from drake_crack.geometry import project_points
    from drake_crack.scenario import PoseErrorConfig, load_scenario
    from drake_crack.station.info import station_info
    from drake_crack.vision.labels import camera_labels

    scenario = load_scenario()
    scenario.camera.hand_eye_error = PoseErrorConfig(translation_m=0.003, rotation_deg=1.0)
    info = station_info(scenario)
    labels = camera_labels(info, (scenario.camera.height, scenario.camera.width))
    gt = info.structure.load_ground_truth()
    X_CS = info.X_WC_true.inverse() @ info.X_WS
    X_WC_error = info.X_WC_believed @ info.X_WC_true.inverse()
    edges, off_m = {}, []
    for k, fake in enumerate(gt["fakes"]):
        line_S = M.sample_polyline(np.column_stack([np.asarray(fake["centreline_m"])[:, :2],
                                                    np.zeros(len(fake["centreline_m"]))]))
        uv = project_points(X_CS.multiply(line_S.T).T, info.camera_K)
        edges[k] = np.unique(np.round(uv[:, ::-1]).astype(int), axis=0)
        believed_S = M.to_structure_frame(X_WC_error.multiply(
            info.X_WS.multiply(line_S.T)).T, info.X_WS)
        off_m.append(np.median(np.linalg.norm((believed_S - line_S)[:, :2], axis=1)))
    assert len(edges) >= 3
    assert min(off_m) > M.EDGE_MATCH_M
    labels_image = M.label_edges(edges, labels.real, labels.fake,
                                 M.edge_match_px(info.camera_K, X_CS))
    assert set(labels_image.values()) == {"fake"}


def test_on_part_keeps_points_inside_the_inset_top_face():
    from pydrake.math import RigidTransform, RotationMatrix

    from drake_crack.evaluation.baselines import on_part

    X_WS = RigidTransform(RotationMatrix.MakeZRotation(0.5), [0.45, 0.0, 0.01])
    p_S = np.array([[0.0, 0.0, 0.0], [0.0735, 0.0, 0.0], [0.0745, 0.0, 0.0],
                    [0.0, -0.0495, 0.0], [0.0, -0.0485, 0.0], [0.08, 0.0, 0.0]])
    kept = on_part(X_WS.multiply(p_S.T).T, X_WS, (0.15, 0.10), edge_margin_m=0.001)
    np.testing.assert_allclose(X_WS.inverse().multiply(kept.T).T, p_S[[0, 1, 4]], atol=1e-12)
    assert on_part(np.zeros((0, 3)), X_WS, (0.15, 0.10), 0.001).shape == (0, 3)


def test_one_score_for_every_method():
    """Coverage is measured on all a method reconstructs, distances on its outline; a touching
    method's robot time runs from its first touch's start to its last one's end (touches that
    took no time left out), a vision baseline's is zero."""
    from types import SimpleNamespace

    from drake_crack.evaluation.run import MethodResult, score
    from drake_crack.motion.touch_log import TouchLog

    line = np.column_stack([np.linspace(-0.01, 0.01, 400), np.zeros(400), np.zeros(400)])
    touches = TouchLog(records=(SimpleNamespace(t_start_s=2.0, t_end_s=3.5),
                                SimpleNamespace(t_start_s=9.0, t_end_s=9.0),
                                SimpleNamespace(t_start_s=4.0, t_end_s=6.25)))
    touched = score(MethodResult("active_tactile", line, line, touches), GT, RigidTransform())
    assert touched["coverage"] == pytest.approx(1.0, abs=0.01)
    assert touched["robot_time_s"] == 4.25
    assert touched["mean_mm"] == pytest.approx(0.5, abs=0.05)
    seen = score(MethodResult("vision", line[:200], line[:200]), GT, RigidTransform())
    assert seen["coverage"] == pytest.approx(0.5 + 0.0005 / 0.02, abs=0.01)
    assert seen["robot_time_s"] == 0.0
    outline_only = score(MethodResult("active_tactile", line[:200], line, touches), GT,
                         RigidTransform())
    assert outline_only["points"] == 200 and outline_only["coverage"] == touched["coverage"]


def test_ideal_touches_count_both_ends_and_the_spacing_between():
    from drake_crack.evaluation.metrics import ideal_touches

    gt = {"real_cracks": [{"centreline_m": [[0.0, 0.0], [0.03, 0.0], [0.03, 0.0125]]}],
          "fakes": [{"centreline_m": [[0.0, 0.05], [0.01, 0.05]]}]}
    # 42.5 mm at 11.2 mm: 4 steps + 1; 10 mm: 1 step + 1.
    assert ideal_touches(gt, 0.0112) == 5 + 2


def test_every_method_is_scored_on_its_regions_outline_by_one_rule():
    """A straight 1 mm gap, 8 mm long, seen by a view looking straight down at the top face
    (the GelSight webcam's intrinsics, the face at its gel plane): its exact outline scores mean
    0 under every method's row; the filled region, reduced by each method's own path (the
    vision baselines' ``*_reconstruction``, the tactile ``reconstruct_touch``, merged as the
    active and passive methods merge), scores the same mean for all four — half a pixel, the
    outline running through the outermost crack pixels — while the all-pixel reading of the same
    region scores about a quarter of the width."""
    from pydrake.math import RollPitchYaw

    from drake_crack.evaluation.baselines import (aligned_vision_reconstruction,
                                                  vision_reconstruction)
    from drake_crack.evaluation.run import MethodResult, passive_reconstruction, score
    from drake_crack.geometry import polygon_mask
    from drake_crack.station.gelsight import GELSIGHT, webcam_K
    from drake_crack.tactile.reconstruction import merge, reconstruct_touch

    half_w, half_l = 0.0005, 0.004
    ring = [[-half_l, -half_w], [half_l, -half_w], [half_l, half_w], [-half_l, half_w]]
    gt = {"gap_regions": [{"exterior": ring + ring[:1], "interiors": []}],
          "real_cracks": [{"centreline_m": [[-half_l, 0.0], [half_l, 0.0]]}], "fakes": []}
    X_WS = RigidTransform()
    X_WC = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0005, -0.0003, GELSIGHT.Z_c_m])
    K = webcam_K(GELSIGHT)
    shape = (GELSIGHT.image_height_px, GELSIGHT.image_width_px)
    mask = polygon_mask(gt["gap_regions"], X_WC.inverse() @ X_WS, K, shape)
    depth_m = np.full(shape, GELSIGHT.Z_c_m, np.float32)

    corners = np.array(ring + ring[:1])
    exact = np.concatenate([np.column_stack([np.linspace(a[0], b[0], 200),
                                             np.linspace(a[1], b[1], 200), np.zeros(200)])
                            for a, b in zip(corners[:-1], corners[1:])])
    names = ("vision", "aligned_vision", "passive_tactile", "active_tactile")
    for name in names:
        assert score(MethodResult(name, exact, exact), gt, X_WS)["mean_mm"] == 0.0

    touch = reconstruct_touch(mask, X_WC, RigidTransform())
    active = merge([touch])
    passive = passive_reconstruction([touch], X_WS, (0.05, 0.05))
    results = {"vision": vision_reconstruction(mask, depth_m, K, X_WC),
               "aligned_vision": aligned_vision_reconstruction(mask, depth_m, K, X_WC),
               "passive_tactile": passive, "active_tactile": active}
    means = {name: score(MethodResult(name, r.outline_W, np.concatenate(
        [r.outline_W, r.centreline_W])), gt, X_WS)["mean_mm"] for name, r in results.items()}
    pixel_mm = 1e3 * GELSIGHT.pixel_m
    assert all(abs(m - means["vision"]) < 1e-3 for m in means.values()), means
    assert 0.3 * pixel_mm < means["vision"] < 0.7 * pixel_mm, means
    all_pixels = results["vision"].all_pixels_W
    spread = score(MethodResult("vision_all_pixels", all_pixels, all_pixels), gt, X_WS)
    assert spread["mean_mm"] == pytest.approx(1e3 * half_w / 2, rel=0.15)


def test_polyline_mask_draws_connected_pixels_along_the_line():
    from drake_crack.geometry import polyline_mask

    K = np.array([[1000.0, 0.0, 320.0], [0.0, 1000.0, 240.0], [0.0, 0.0, 1.0]])
    X_CS = RigidTransform([0.0, 0.0, 0.5])          # the top face 0.5 m ahead, 0.5 mm a pixel
    line_S = [[-0.02, -0.01], [0.0, 0.0], [0.03, 0.002]]
    mask = polyline_mask([line_S], X_CS, K, (480, 640))
    count, _ = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    assert count - 1 == 1
    rows, cols = np.nonzero(mask)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (280, 380, 220, 244)
    assert mask.sum() == (40 + 1) + 60                # one pixel per column, the joint once
    assert not polyline_mask([[[2.0, 0.0], [3.0, 0.0]]], X_CS, K, (480, 640)).any()
    out_of_view = polyline_mask([[[0.0, 0.0], [1.0, 0.0]]], X_CS, K, (480, 640))
    assert np.array_equal(np.argwhere(out_of_view), [[240, c] for c in range(320, 640)])
    point = polyline_mask([[[0.0, 0.0]]], X_CS, K, (480, 640))
    assert np.array_equal(np.argwhere(point), [[240, 320]])
    behind = RigidTransform([0.0, 0.0, -0.1])
    assert not polyline_mask([line_S, [[0.0, 0.0]]], behind, K, (480, 640)).any()


def test_a_hairline_narrower_than_a_camera_pixel_is_labelled_as_a_connected_line(tmp_path):
    """A 0.1 mm crack (under a third of the camera's 0.35 mm pixel on the part): its outline
    covers few pixel centres, so its label is its centreline's pixels as well — one connected
    line end to end."""
    import yaml

    from drake_crack.geometry import polygon_mask, project_points
    from drake_crack.scenario import scenario_with
    from drake_crack.station.info import station_info
    from drake_crack.vision.labels import camera_labels
    from small_structure import SMALL

    spec = dict(SMALL, name="hairline", fakes=[],
                cracks=[{"points": [[-0.025, -0.008], [0.02, 0.006]], "width": 0.0001,
                         "depth": 0.002}])
    path = tmp_path / "hairline.yaml"
    path.write_text(yaml.safe_dump(spec))
    scenario = scenario_with(structure=str(path))
    info = station_info(scenario)
    shape = (scenario.camera.height, scenario.camera.width)
    labels = camera_labels(info, shape)
    count, _ = cv2.connectedComponents(labels.real.astype(np.uint8), connectivity=8)
    assert count - 1 == 1
    X_CS = info.X_WC_true.inverse() @ info.X_WS
    ends = np.column_stack([spec["cracks"][0]["points"], np.zeros(2)])
    uv = project_points(X_CS.multiply(ends.T).T, info.camera_K)
    rows, cols = np.nonzero(labels.real)
    assert cols.max() - cols.min() >= abs(uv[1, 0] - uv[0, 0]) - 2
    gt = info.structure.load_ground_truth()
    outline_only = polygon_mask([p for r in gt["real_cracks"] for p in r["outline_m"]], X_CS,
                                info.camera_K, shape)
    assert outline_only.sum() < 0.5 * labels.real.sum()


def test_a_crack_crossing_the_views_border_has_its_centreline_run_on_to_the_border():
    """A 275 px strip crossing a 640×480 view from top to bottom, its edges a little ragged (as a
    mask's are): the centreline is one pixel per row, down the strip's middle, not forked into
    spurs to the four corners where the border cuts it; a crack inside the view is thinned as
    before."""
    from drake_crack.regions import region_centreline
    from drake_crack.skeleton import thin

    mask = np.zeros((480, 640), bool)
    mask[:, 182:457] = True
    mask[::37, 457] = True
    centreline = region_centreline(mask)
    rows, cols = np.nonzero(centreline)
    assert len(rows) == 480 and len(np.unique(rows)) == 480
    assert np.all(np.abs(cols - 319) <= 2)
    assert thin(mask).sum() != 480                      # plain thinning forks at the border
    inside = np.zeros((480, 640), bool)
    inside[100:380, 200:240] = True
    np.testing.assert_array_equal(region_centreline(inside), thin(inside))


def test_the_passive_scan_runs_at_the_first_seed_unless_other_seeds_are_named():
    from drake_crack.evaluation.bench import bench_methods

    assert bench_methods(["a", "b"], (4, 5), {"b"}) == [
        ("a", 4, "active"), ("a", 5, "active"), ("b", 4, "all"), ("b", 5, "active")]
    assert [m for _, _, m in bench_methods(["b"], (4, 5, 6), {"b"}, (5, 6))] == [
        "active", "all", "all"]


def test_a_kept_bench_run_without_the_passive_scan_asked_for_is_run_again(monkeypatch, tmp_path):
    """A run finished as ``active`` is kept for ``active`` but done again for ``all`` (the
    passive scan now asked at its seed), and a run with the scan is not kept for ``active``."""
    from drake_crack.evaluation import bench
    from drake_crack.vision.model import weights_digest

    weights = tmp_path / "w.safetensors"
    weights.write_bytes(b"weights")
    done = []

    def inspection(scenario_path, structure, method, seed, out_dir, overwrite, tactile_weights,
                   vision_weights):
        done.append(method)
        recon = {"active_tactile": {}} | ({"passive_tactile": {}} if method == "all" else {})
        metrics = {"scenario": "sc.yaml", "tactile_weights_sha256": weights_digest(weights),
                   "vision_weights_sha256": weights_digest(weights), "reconstruction": recon}
        (Path(out_dir) / "metrics.json").write_text(json.dumps(metrics))
        return metrics

    monkeypatch.setattr(bench, "run_inspection", inspection)
    folder = tmp_path / "run"
    folder.mkdir()
    for method in ("active", "active", "all", "all", "active"):
        bench.bench_job(None, "sc.yaml", "s01", 0, method, str(folder), str(weights),
                        str(weights))
    assert done == ["active", "all", "active"]
