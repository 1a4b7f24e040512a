"""The ``!Stereo`` depth model against the published D435 figures (``../shared/GUIDE.md``, "Depth
like a real D435", and the figures quoted in ``drake_crack/station/stereo_depth.py``), on exactly
ray-cast scenes (``stereo_scenes``), and the ``!Gaussian`` model against today's images."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U
from stereo_scenes import Scene, capture, cast, world_x

from drake_crack.scenario import Gaussian, Stereo, load_scenario
from drake_crack.station.rgbd_noise import ColorNoise, GaussianDepth
from drake_crack.station.stereo_depth import StereoDepth, align_to_color

ST = Stereo()
# Intel's subpixel figure for the D400 matcher on good texture (px RMS).
INTEL_SUBPIXEL_RMS_PX = 0.08


def _matched_columns(st: Stereo = ST) -> slice:
    """Columns right of the left band the right imager cannot see, with room for the window."""
    return slice(st.min_disparity + st.num_disparities + st.block_size, -st.block_size)


def test_flat_plate_at_0_30_m_is_within_the_datasheet_and_not_better_than_the_sensor():
    depth, truth, _, _ = capture(Scene("plate", 0.30), ST)
    roi = (slice(ST.block_size, -ST.block_size), _matched_columns())
    error = (depth - truth)[roi]
    assert np.isfinite(error).mean() > 0.95
    rms_m = np.sqrt(np.nanmean(error ** 2))
    assert rms_m <= 0.02 * 0.30                       # datasheet: <= 2 % at the range
    assert abs(np.nanmean(error)) < 0.001             # bias under 1 mm
    # Not flattering: unquantised, the disparity noise is Intel's subpixel figure within 2x.
    fine = dataclasses.replace(ST, depth_unit_m=1e-6)
    depth, truth, _, _ = capture(Scene("plate", 0.305), fine, seed=1)
    fB = ST.ir_focal_px * ST.baseline_m
    disparity_error = (fB / depth - fB / truth)[roi]
    rms_px = np.sqrt(np.nanmean(disparity_error ** 2))
    assert INTEL_SUBPIXEL_RMS_PX / 2 <= rms_px <= 2 * INTEL_SUBPIXEL_RMS_PX


def test_the_left_band_the_right_imager_cannot_see_has_no_depth():
    depth, _, _, _ = capture(Scene("plate", 0.30), ST)
    band = int(ST.ir_focal_px * ST.baseline_m / 0.30)          # f·B/z px
    assert np.isnan(depth[:, : band - ST.block_size]).all()
    assert np.isfinite(depth[:, _matched_columns()]).mean() > 0.95


def _edge_columns(truth: np.ndarray, r: int, x_m: float) -> int:
    return int(np.argmax(world_x(truth, ST)[r] >= x_m))


ROWS = range(ST.ir_height // 2 - 60, ST.ir_height // 2 + 60)


def test_a_step_edge_is_smeared_over_about_the_window():
    scene = Scene("step", 0.33, step_x_m=0.0, step_up_m=0.01)
    depth, truth, _, _ = capture(scene, ST, seed=3)
    widths = []
    for r in ROWS:
        edge = _edge_columns(truth, r, scene.step_x_m)
        d = depth[r, edge - 4 * ST.block_size: edge + 4 * ST.block_size]
        low = np.where(np.abs(d - 0.33) < 0.001)[0]
        high = np.where(np.abs(d - 0.32) < 0.001)[0]
        widths.append(high.min() - low.max() - 1)
    assert ST.block_size / 2 <= np.median(widths) <= 3 * ST.block_size


def test_an_occluding_edge_casts_an_invalid_shadow_to_its_left():
    """A 30 mm step: the raised side hides the floor left of it from the right imager over the
    disparity difference f·B·(1/z_high − 1/z_low) ≈ 10 px; that band has no depth."""
    scene = Scene("step", 0.33, step_x_m=0.0, step_up_m=0.03)
    depth, truth, _, _ = capture(scene, ST, seed=3)
    shadow_px = ST.ir_focal_px * ST.baseline_m * (1 / 0.30 - 1 / 0.33)
    lost = [np.isnan(depth[r, _edge_columns(truth, r, 0.0) - 3 * ST.block_size:
                           _edge_columns(truth, r, 0.0) + 1]).sum() for r in ROWS]
    assert shadow_px / 2 <= np.median(lost) <= 2 * shadow_px


def test_a_1_5_mm_gap_at_0_33_m_is_not_seen_to_its_floor_and_a_20_mm_slot_is():
    floor_m = 0.33 + 0.01
    narrow = Scene("slot", 0.33, step_x_m=0.003, slot_width_m=0.0015, slot_depth_m=0.01)
    depth, truth, _, _ = capture(narrow, ST, seed=2)
    on_floor = np.isclose(truth, floor_m)
    assert on_floor.sum() > 500
    assert (np.abs(depth[on_floor] - floor_m) < 0.001).mean() < 0.5
    wide = Scene("slot", 0.33, step_x_m=0.0, slot_width_m=0.020, slot_depth_m=0.01)
    depth, truth, _, _ = capture(wide, ST, seed=2)
    # The floor away from its walls by more than the window (and the wall's shadow).
    inner = np.isclose(truth, floor_m) & (np.abs(world_x(truth, ST)) < 0.010 - 0.003)
    assert inner.sum() > 5000
    assert (np.abs(depth[inner] - floor_m) < 0.001).mean() > 0.8


def _plane_tilt_errors_deg(depth: np.ndarray, normal_C: np.ndarray, window_px: int,
                           columns: slice) -> np.ndarray:
    K = ST.ir_K()
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    X, Y = (u - K[0, 2]) / K[0, 0] * depth, (v - K[1, 2]) / K[1, 1] * depth
    half = window_px // 2
    errors = []
    for r in range(2 * half, h - 2 * half, window_px):
        for c in range(columns.start + half, w - 2 * half, window_px):
            win = (slice(r - half, r + half + 1), slice(c - half, c + half + 1))
            P = np.stack([X[win].ravel(), Y[win].ravel(), depth[win].ravel()], 1)
            P = P[np.isfinite(P).all(1)]
            coef, *_ = np.linalg.lstsq(np.c_[P[:, :2], np.ones(len(P))], P[:, 2], rcond=None)
            n = np.array([-coef[0], -coef[1], 1.0])
            errors.append(np.degrees(np.arccos(min(1.0, abs(n @ normal_C) / np.linalg.norm(n)))))
    return np.array(errors)


def test_an_inclined_plate_gives_the_planner_true_normals():
    """The planner fits normals over a window about the sensor's view (41 colour px, 30 IR px):
    a matcher whose subpixel disparity locks to whole pixels tilts them by degrees."""
    slope = np.tan(np.radians(10.0))
    depth, _, _, _ = capture(Scene("incline", 0.33, slope=slope), ST, seed=1)
    normal_C = np.array([slope, 0.0, 1.0]) / np.hypot(slope, 1.0)
    errors = _plane_tilt_errors_deg(depth, normal_C, 31, _matched_columns())
    assert len(errors) > 400
    assert np.median(errors) < 1.0 and np.percentile(errors, 90) < 2.0


def test_captures_are_seeded_and_the_pattern_is_the_hardwares():
    scene = Scene("plate", 0.31)
    first, _, left, _ = capture(scene, ST, seed=4)
    again, _, left_again, _ = capture(scene, ST, seed=4)
    other, _, left_other, _ = capture(scene, ST, seed=5)
    assert np.array_equal(first, again, equal_nan=True)
    assert not np.array_equal(left, left_other)
    # The noise differs between captures; the dots do not move.
    correlation = np.corrcoef(left.ravel().astype(float), left_other.ravel().astype(float))[0, 1]
    assert correlation > 0.9
    moved = dataclasses.replace(ST, pattern_seed=ST.pattern_seed + 1)
    _, _, left_moved, _ = capture(scene, moved, seed=4)
    assert np.corrcoef(left.ravel().astype(float), left_moved.ravel().astype(float))[0, 1] < 0.5


def test_alignment_gives_each_colour_pixel_the_depth_on_its_ray():
    camera = load_scenario().camera
    K_ir, K_c = ST.ir_K(), camera.K()
    # Depth that encodes the IR pixel: ray angles recovered from the aligned image must match.
    u_ir = np.arange(ST.ir_width, dtype=np.float32)[None, :]
    depth_ir = np.broadcast_to(0.3 + 1e-4 * u_ir, (ST.ir_height, ST.ir_width)).copy()
    depth_ir[:, :10] = np.nan
    aligned = align_to_color(depth_ir, K_ir, K_c, (camera.width, camera.height))
    assert aligned.shape == (camera.height, camera.width)
    u_back = (aligned - 0.3) / 1e-4
    tan_ir = (u_back - K_ir[0, 2]) / K_ir[0, 0]
    tan_c = (np.arange(camera.width)[None, :] - K_c[0, 2]) / K_c[0, 0]
    # Within half an IR pixel: the nearest IR pixel on the ray, never a blend across an edge.
    assert np.nanmax(np.abs(tan_ir - tan_c)) <= 0.5 / K_ir[0, 0] + 1e-6
    assert np.isfinite(aligned).all()


def _ir_inputs(system: StereoDepth, context, scene: Scene) -> None:
    for side, x in (("left", 0.0), ("right", ST.baseline_m)):
        depth, reflectance = cast(scene, x, ST)
        color = ImageRgba8U(ST.ir_width, ST.ir_height)
        color.mutable_data[..., :3] = np.round(reflectance * 255).astype(np.uint8)[..., None]
        color.mutable_data[..., 3] = 255
        image = ImageDepth32F(ST.ir_width, ST.ir_height)
        image.mutable_data[:, :, 0] = depth
        system.GetInputPort(f"{side}_color_image").FixValue(context, color)
        system.GetInputPort(f"{side}_depth_image").FixValue(context, image)


def test_the_stereo_system_gives_colour_aligned_depth_fresh_per_capture():
    camera = load_scenario().camera
    system = StereoDepth(ST, camera.K(), (camera.width, camera.height), seed=7)
    context = system.CreateDefaultContext()
    _ir_inputs(system, context, Scene("plate", 0.32))
    depth = system.GetOutputPort("depth_image").Eval(context).data[:, :, 0].copy()
    assert depth.shape == (camera.height, camera.width)
    centre = depth[200:520, 500:1100]
    assert np.isfinite(centre).mean() > 0.95
    assert np.nanmedian(centre) == pytest.approx(0.32, abs=0.001)
    assert np.array_equal(depth, system.GetOutputPort("depth_image").Eval(context).data[:, :, 0],
                          equal_nan=True)
    context.SetTime(1.0)
    assert not np.array_equal(
        system.GetOutputPort("depth_image").Eval(context).data[:, :, 0], depth, equal_nan=True)


def test_gaussian_depth_reproduces_the_images_of_the_model_before_stereo():
    """Hashes of the colour and depth images the former ``RgbdNoise`` gave for this input, seed
    and time (commit 8d3fbd3)."""
    w, h = 96, 64
    color = ImageRgba8U(w, h)
    color.mutable_data[:] = np.random.default_rng(5).integers(0, 256, (h, w, 4), dtype=np.uint8)
    depth = ImageDepth32F(w, h)
    d = np.full((h, w), 0.33, np.float32)
    d[:, 40:] = 0.36
    d[:5] = np.inf
    depth.mutable_data[:, :, 0] = d
    hashes = []
    for system, port, image, out in (
            (ColorNoise(w, h, 2.0, seed=11), "color_image_true", color, "rgb_image"),
            (GaussianDepth(w, h, Gaussian(), seed=11), "depth_image_true", depth, "depth_image")):
        context = system.CreateDefaultContext()
        context.SetTime(1.25)
        system.GetInputPort(port).FixValue(context, image)
        data = np.nan_to_num(system.GetOutputPort(out).Eval(context).data, nan=-1)
        hashes.append(hashlib.sha256(data.tobytes()).hexdigest()[:16])
    assert hashes == ["fe8fc616d98f0bab", "13480534af0a304d"]


def test_the_station_camera_sees_the_part_but_not_down_its_cracks():
    """The default station (``!Stereo``) against the exact render (``!Gaussian`` without noise):
    the part's top within a millimetre where it is flat, the gap floors not seen."""
    import cv2

    from drake_crack.station.capture import capture_rgbd
    from drake_crack.vision.labels import camera_labels

    stereo = capture_rgbd(load_scenario())
    exact = capture_rgbd(load_scenario(data=(
        "camera:\n  depth_model: !Gaussian {depth_sigma_per_m2: 0.0, depth_unit_m: 1.0e-6, "
        "edge_dropout: 0.0, random_dropout: 0.0}\n")))
    assert np.array_equal(stereo.rgb, exact.rgb)
    labels = camera_labels(stereo.info, stereo.rgb.shape[:2])
    cracks = (labels.real | labels.fake).astype(np.uint8)
    near_crack = cv2.dilate(cracks, np.ones((31, 31), np.uint8)) > 0
    flat = (cv2.erode(labels.part.astype(np.uint8), np.ones((31, 31), np.uint8)) > 0) & ~near_crack
    error = np.abs(stereo.depth_m - exact.depth_m)[flat]
    assert np.isfinite(error).mean() > 0.9
    assert np.nanmedian(error) < 0.0005 and np.nanpercentile(error, 95) < 0.0015
    surface = cv2.medianBlur(np.nan_to_num(exact.depth_m).astype(np.float32), 5)
    floor = labels.real & (exact.depth_m > cv2.erode(surface, np.ones((15, 15), np.uint8)) + 0.002)
    assert floor.sum() > 100
    assert (np.abs(stereo.depth_m - exact.depth_m)[floor] < 0.001).mean() < 0.5
