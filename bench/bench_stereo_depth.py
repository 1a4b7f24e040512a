"""The ``!Stereo`` depth model: capture speed in the station, and its figures against the D435's.

    .venv/bin/python bench/bench_stereo_depth.py [--repeats 5]

Speed: the default station (s06) captures its 1280×720 depth ``--repeats`` times (fresh noise
each, so every capture renders both IR imagers and matches them); the median is printed, and the
share spent rendering. Fidelity, on the exactly ray-cast scenes of ``tests/stereo_scenes.py``:
flat plate at 0.30 m (depth RMS, bias, disparity RMS unquantised against Intel's 0.08 px), 10°
incline (normal error over the planner's 41-colour-px window, also with SGBM's own subpixel
alone), 10 and 30 mm steps (transition width, invalid pixels beside the edge against the
geometric shadow), a 1.5 mm gap and a 20 mm slot at 0.33 m (share of floor pixels measured to
within 1 mm of the floor). The station's s06 capture
against the exact render: median error on the flat top, share of crack-floor pixels seen. Prints
JSON.
"""

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

# The scenes are the fidelity tests' own, so the bench and the tests measure the same thing.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from stereo_scenes import Scene, capture, world_x  # noqa: E402

from drake_crack.scenario import Stereo, load_scenario  # noqa: E402
from drake_crack.station.capture import capture_rgbd  # noqa: E402
from drake_crack.station.station import MakeStation  # noqa: E402
from drake_crack.vision.labels import camera_labels  # noqa: E402


def _speed(repeats: int) -> dict:
    scenario = load_scenario()
    diagram = MakeStation(scenario)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("ur5.position").FixValue(context, scenario.arm.initial_q_rad)
    station = diagram
    imager = station.GetSubsystemByName("camera.ir_left")
    imager_context = imager.GetMyContextFromRoot(context)
    totals, renders = [], []
    for k in range(repeats):
        context.SetTime(0.1 * (k + 1))
        start = time.perf_counter()
        imager.color_image_output_port().Eval(imager_context)
        imager.depth_image_32F_output_port().Eval(imager_context)
        renders.append(time.perf_counter() - start)
        context.SetTime(0.1 * (k + 1) + 0.05)
        start = time.perf_counter()
        diagram.GetOutputPort("camera.depth_image").Eval(context)
        totals.append(time.perf_counter() - start)
    return {"capture_s_median": round(float(np.median(totals)), 3),
            "one_imager_render_s_median": round(float(np.median(renders)), 3),
            "repeats": repeats}


def _incline_errors(st: Stereo, band: slice) -> list[float]:
    """Normal errors (deg) of plane fits over the planner's window (31 IR px) on a 10° incline."""
    slope = np.tan(np.radians(10.0))
    depth, _, _, _ = capture(Scene("incline", 0.33, slope=slope), st, seed=1)
    K = st.ir_K()
    u, v = np.meshgrid(np.arange(st.ir_width), np.arange(st.ir_height))
    X, Y = (u - K[0, 2]) / K[0, 0] * depth, (v - K[1, 2]) / K[1, 1] * depth
    normal = np.array([slope, 0.0, 1.0]) / np.hypot(slope, 1.0)
    errors = []
    for r in range(30, st.ir_height - 30, 31):
        for c in range(band.start + 15, st.ir_width - 30, 31):
            w = (slice(r - 15, r + 16), slice(c - 15, c + 16))
            P = np.stack([X[w].ravel(), Y[w].ravel(), depth[w].ravel()], 1)
            P = P[np.isfinite(P).all(1)]
            coef, *_ = np.linalg.lstsq(np.c_[P[:, :2], np.ones(len(P))], P[:, 2], rcond=None)
            n = np.array([-coef[0], -coef[1], 1.0])
            errors.append(np.degrees(np.arccos(min(1.0, abs(n @ normal) / np.linalg.norm(n)))))
    return errors


def _fidelity() -> dict:
    st = Stereo()
    band = slice(st.min_disparity + st.num_disparities + st.block_size, -st.block_size)
    roi = (slice(st.block_size, -st.block_size), band)
    depth, truth, _, _ = capture(Scene("plate", 0.30), st)
    error = (depth - truth)[roi]
    fine = dataclasses.replace(st, depth_unit_m=1e-6)
    fdepth, ftruth, _, _ = capture(Scene("plate", 0.305), fine, seed=1)
    fB = st.ir_focal_px * st.baseline_m
    disparity_error = (fB / fdepth - fB / ftruth)[roi]
    out = {"plate_0.30m": {"rms_mm": round(float(np.sqrt(np.nanmean(error ** 2))) * 1e3, 3),
                           "bias_mm": round(float(np.nanmean(error)) * 1e3, 3),
                           "valid": round(float(np.isfinite(error).mean()), 3),
                           "disparity_rms_px_unquantised": round(float(np.sqrt(np.nanmean(
                               disparity_error ** 2))), 3),
                           "intel_subpixel_px": 0.08}}
    for name, model in (("incline_10deg_normal_error_deg", st),
                        ("incline_10deg_normal_error_deg_sgbm_subpixel_only",
                         dataclasses.replace(st, refine_iterations=0, depth_unit_m=1e-6))):
        errors = _incline_errors(model, band)
        out[name] = {"median": round(float(np.median(errors)), 2),
                     "p90": round(float(np.percentile(errors, 90)), 2)}
    for name, up_m in (("step_10mm", 0.01), ("step_30mm", 0.03)):
        depth, truth, _, _ = capture(Scene("step", 0.33, step_up_m=up_m), st, seed=3)
        x = world_x(truth, st)
        smear, lost = [], []
        for r in range(st.ir_height // 2 - 60, st.ir_height // 2 + 60):
            edge = int(np.argmax(x[r] >= 0.0))
            d = depth[r, edge - 4 * st.block_size: edge + 4 * st.block_size]
            low = np.where(np.abs(d - 0.33) < 0.001)[0]
            high = np.where(np.abs(d - (0.33 - up_m)) < 0.001)[0]
            smear.append(high.min() - low.max() - 1 if len(low) and len(high) else -1)
            lost.append(int(np.isnan(depth[r, edge - 3 * st.block_size: edge + 1]).sum()))
        out[name] = {"transition_px_median": float(np.median(smear)),
                     "invalid_px_median": float(np.median(lost)),
                     "shadow_px_geometric": round(st.ir_focal_px * st.baseline_m * (
                         1 / (0.33 - up_m) - 1 / 0.33), 1)}
    for name, scene, margin in (
            ("gap_1.5mm", Scene("slot", 0.33, step_x_m=0.003, slot_width_m=0.0015,
                                slot_depth_m=0.01), None),
            ("slot_20mm", Scene("slot", 0.33, slot_width_m=0.020, slot_depth_m=0.01), 0.003)):
        depth, truth, _, _ = capture(scene, st, seed=2)
        floor = np.isclose(truth, 0.34)
        if margin:
            floor &= np.abs(world_x(truth, st)) < scene.slot_width_m / 2 - margin
        out[f"{name}_floor_seen"] = round(float((np.abs(depth[floor] - 0.34) < 0.001).mean()), 3)
    return out


def _station_s06() -> dict:
    stereo = capture_rgbd(load_scenario())
    exact = capture_rgbd(load_scenario(data=(
        "camera:\n  depth_model: !Gaussian {depth_sigma_per_m2: 0.0, depth_unit_m: 1.0e-6, "
        "edge_dropout: 0.0, random_dropout: 0.0}\n")))
    labels = camera_labels(stereo.info, stereo.rgb.shape[:2])
    cracks = (labels.real | labels.fake).astype(np.uint8)
    flat = ((cv2.erode(labels.part.astype(np.uint8), np.ones((31, 31), np.uint8)) > 0)
            & ~(cv2.dilate(cracks, np.ones((31, 31), np.uint8)) > 0))
    error = np.abs(stereo.depth_m - exact.depth_m)[flat]
    surface = cv2.erode(cv2.medianBlur(np.nan_to_num(exact.depth_m).astype(np.float32), 5),
                        np.ones((15, 15), np.uint8))
    floor = labels.real & (exact.depth_m > surface + 0.002)
    seen = np.abs(stereo.depth_m - exact.depth_m)[floor] < 0.001
    return {"flat_top_error_mm": {"median": round(float(np.nanmedian(error)) * 1e3, 3),
                                  "p95": round(float(np.nanpercentile(error, 95)) * 1e3, 3),
                                  "valid": round(float(np.isfinite(error).mean()), 3)},
            "crack_floor_pixels": int(floor.sum()),
            "crack_floor_seen": round(float(seen.mean()), 3),
            "crack_floor_no_depth": round(float(np.isnan(stereo.depth_m[floor]).mean()), 3)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(json.dumps({"speed": _speed(args.repeats), "fidelity": _fidelity(),
                      "station_s06": _station_s06()}, indent=1))


if __name__ == "__main__":
    main()
