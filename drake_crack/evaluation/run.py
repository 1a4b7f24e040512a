"""``drake-crack inspect``: one inspection run and its folder.

``--method active`` simulates the whole inspection Diagram (``drake_crack.pipeline``) and, from
the same capture, the two vision baselines (they cost no robot time); ``passive`` runs the raster
scan through the same touch controller and reconstructs from every touch; ``all`` does both;
``vision`` and ``aligned-vision`` capture once and segment (``capture_for_vision``: no Diagram is
simulated, nothing touches).

The run folder: ``metrics.json``, ``report.html``, ``meshcat.html``, ``contact_plan.png`` and
``contact_plan.json`` (the plan the touches followed: contacts, edges, the part's outline),
``cracks.json`` and ``cracks.geojson`` (the active method's cracks: verdict, evidence,
centreline, length, width profile, against the exposure's tolerable width —
``drake_crack.tactile.cracks``), ``touches/`` (every tactile image and its manifest, written as
captured; the passive scan's in ``passive/touches/``), and ``status.json`` saying whether the run finished or where it stopped.
"""

from __future__ import annotations

import contextlib
import gc
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from drake_crack.errors import InputError
from drake_crack.evaluation import metrics as M
from drake_crack.evaluation.baselines import (aligned_vision_reconstruction, on_part,
                                              vision_reconstruction)
from drake_crack.evaluation.report import (crack_map, crop_camera_pictures, edges_picture,
                                           ground_truth_overlay, part_box, top_view,
                                           width_profile_plot, write_report)
from drake_crack.evaluation.run_folder import RunStatus, prepare_run_folder
from drake_crack.motion.builder import MakeTouchDiagram
from drake_crack.motion.passive_scan import passive_targets
from drake_crack.motion.touch_log import TouchLog, timing_summary
from drake_crack.pipeline import MakeInspectionDiagram
from drake_crack.planning.contacts import spacing_m
from drake_crack.planning.picture import plan_overlay
from drake_crack.scenario import Scenario, scenario_with
from drake_crack.station.capture import capture_rgbd
from drake_crack.station.info import StationInfo, station_info
from drake_crack.station.station import MakeStation, connect_arm
from drake_crack.structures.spec import resolve_spec
from drake_crack.tactile.reconstruction import (Reconstruction, merge, reconstruct_touch,
                                                supported_share)
from drake_crack.tactile.cracks import crack_record, cracks_geojson, find_cracks
from drake_crack.tactile.rejection import RejectionParams
from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS, TactileSegmentation
from drake_crack.vision import metrics as pixel_metrics
from drake_crack.vision.labels import camera_labels
from drake_crack.vision.model import weights_digest
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS, VisualCrackSegmenter

METHODS = ("active", "passive", "vision", "aligned-vision", "all")
# The suffix of a vision baseline's extra Table III row scored on every mask pixel, not on its
# region's outline and centreline as every method's main row is.
ALL_PIXELS = "_all_pixels"
# After the sequencer is done, the tactile segmenter needs a tick to see the last touch.
SETTLE_S = 0.05
# The passive baseline keeps crack points this far inside the part's edge (the elastomer's blur
# lets an edge under a view's overhanging corner bleed about a millimetre onto the part).
PASSIVE_EDGE_MARGIN_M = 0.001


def _noise(scenario: Scenario) -> dict:
    """The error models of the run, for its metrics file. A real arm's wrench is measured, and
    its entry is what that controller's is expected to be off by."""
    return {"camera": scenario.camera.noise_summary(),
            "hand_eye_error": asdict(scenario.camera.hand_eye_error),
            "gelsight_mount_error": asdict(scenario.gelsight.mount_error),
            "wrench": asdict(scenario.arm.wrench_model),
            "wrench_simulated": scenario.arm.simulated,
            "repeatability_m": scenario.arm.repeatability_m}


@dataclass(frozen=True)
class MethodResult:
    """What one method reconstructed, ready to score: ``outline_W`` the crack points scored
    against the true outline, ``points_W`` everything it reconstructs (outline and centreline:
    what coverage is measured on), world frame, metres; ``log`` its touches (None: a vision
    baseline, which costs no robot time)."""

    name: str
    outline_W: np.ndarray
    points_W: np.ndarray
    log: TouchLog | None = None


def score(method: MethodResult, gt: dict, X_WS: RigidTransform) -> dict:
    """One method's reconstruction scores: distances to the true outline (mm), coverage of the
    true centrelines, robot time (s)."""
    return {**M.reconstruction_scores(method.outline_W, gt, X_WS),
            "coverage": round(M.coverage(M.to_structure_frame(method.points_W, X_WS), gt), 4),
            "robot_time_s": (round(M.robot_time_s(method.log.records), 3)
                             if method.log is not None else 0.0)}


def pixel_scores(mask: np.ndarray, labels) -> dict:
    """Pixel accuracy on the part and IoU of a crack mask against the real cracks' labels."""
    return {"pix_acc": round(pixel_metrics.pixel_accuracy(mask, labels.real, labels.part), 4),
            "iou": round(pixel_metrics.iou(mask, labels.real), 4)}


# How often the end of a run looks for frames still being segmented (simulated s).
SEGMENTATION_POLL_S = 0.05


@contextlib.contextmanager
def _control_loop():
    """While the Diagram streams to an arm, its event loop is the arm's control loop, and a long
    event stalls the stream. Two settings keep the stalls short: the networks run on one thread
    (with two, a busy CPU stretched one tactile inference from 0.09 s to 1.6 s: a parallel
    region waits for its slowest thread), and everything built so far is frozen out of the
    garbage collector's full passes (one took 0.44 s on busy cores)."""
    threads = torch.get_num_threads()
    gc.collect()
    gc.freeze()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        gc.unfreeze()


def _simulate_until_done(diagram, context, n_targets_of, limit_s: float, label: str,
                         streams_to_an_arm: bool = False, on_start=None) -> float:
    """Advances until the ``done`` output is set; returns wall seconds. A progress bar follows the
    touch log. As fast as it can, on a real arm too: the arm port paces itself to the arm
    (``hw_ur5_rtde.system``), and a Simulator pacing to real time would burst after a stall.
    Initialisation (the capture, the visual inference, the networks' warm-up) comes first; with
    ``streams_to_an_arm`` it and the rest run as a control loop (``_control_loop``);
    ``on_start(context)`` is called once it is done, before the first step."""
    simulator = Simulator(diagram, context)
    with _control_loop() if streams_to_an_arm else contextlib.nullcontext():
        # Initialised inside the control loop's settings: the networks' warm-up must run on the
        # thread count the loop uses (a first inference after a change of thread count builds
        # its kernels again: 0.4 s on busy cores, a stall).
        simulator.Initialize()
        if on_start is not None:
            on_start(context)
        return _advance_until_done(simulator, diagram, context, n_targets_of, limit_s, label)


def _advance_until_done(simulator, diagram, context, n_targets_of, limit_s: float,
                        label: str) -> float:
    start = time.perf_counter()
    with tqdm(desc=label, unit="touch") as bar:
        while diagram.GetOutputPort("done").Eval(context)[0] < 1.0:
            if context.get_time() > limit_s:
                raise RuntimeError(f"{label}: not done after {limit_s:g} simulated seconds")
            simulator.AdvanceTo(context.get_time() + 0.25)
            bar.total = n_targets_of(context) or None
            bar.n = len(diagram.GetOutputPort("touch_log").Eval(context).records)
            bar.refresh()
        simulator.AdvanceTo(context.get_time() + SETTLE_S)
        # Frames still being segmented off the loop (an arm streaming) land in the results.
        segmenter = (diagram.GetSubsystemByName("tactile_crack_segmenter")
                     if diagram.HasSubsystemNamed("tactile_crack_segmenter") else None)
        while segmenter is not None and segmenter.busy():
            if context.get_time() > limit_s:
                raise RuntimeError(f"{label}: tactile frames still being segmented after "
                                   f"{limit_s:g} simulated seconds")
            simulator.AdvanceTo(context.get_time() + SEGMENTATION_POLL_S)
    return time.perf_counter() - start


def run_active(scenario: Scenario, out: Path, meshcat: Meshcat, vision_weights,
               tactile_weights, limit_s: float, arm_driver=None) -> dict:
    """The inspection Diagram simulated to the end; what it produced, and its capture."""
    diagram = MakeInspectionDiagram(scenario, out, meshcat, vision_weights, tactile_weights,
                                    arm_driver)
    context = diagram.CreateDefaultContext()
    plan_port = diagram.GetOutputPort("contact_plan")
    station = diagram.GetSubsystemByName("station")
    capture = {}

    def keep_the_capture(context) -> None:
        # The images the plan was made from (the capture at initialisation), for the vision
        # baselines: the same as ``capture_for_vision`` gives.
        station_context = station.GetMyContextFromRoot(context)
        capture["rgb"] = station.GetOutputPort("camera.rgb_image").Eval(
            station_context).data.copy()
        capture["depth"] = station.GetOutputPort("camera.depth_image").Eval(
            station_context).data[..., 0].copy()

    meshcat.StartRecording()
    try:
        try:
            wall = _simulate_until_done(diagram, context,
                                        lambda c: len(plan_port.Eval(c).contacts), limit_s,
                                        "active touches", streams_to_an_arm=arm_driver is not None,
                                        on_start=keep_the_capture)
        finally:
            if arm_driver is not None:
                # The Diagram has stopped ticking, however it ended: end the servo stream now
                # rather than after the replay is published, when it would count as stalled.
                arm_driver.stop()
            diagram.GetSubsystemByName("touch_sequencer").flush_writes()
        if diagram.HasSubsystemNamed("inspection_view"):
            diagram.GetSubsystemByName("inspection_view").draw_verdicts(
                plan_port.Eval(context), diagram.GetOutputPort("tactile_report").Eval(context),
                context.get_time())
    finally:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    streaming = None
    if arm_driver is not None:
        arm = station.GetSubsystemByName("ur5_rtde")
        guard = arm.guard(arm.GetMyContextFromRoot(context))
        streaming = {"holds": dict(guard.holds_by_reason),
                     "largest_send_gap_s": round(guard.largest_gap_s, 4),
                     "smallest_send_gap_s": round(guard.smallest_gap_s, 4)}
    return {"wall_s": wall, "robot_s": context.get_time(), "streaming": streaming,
            "segmentation": diagram.GetOutputPort("segmentation").Eval(context),
            "plan": plan_port.Eval(context),
            "log": diagram.GetOutputPort("touch_log").Eval(context),
            "report": diagram.GetOutputPort("tactile_report").Eval(context), **capture}


def capture_for_vision(scenario: Scenario, vision_weights) -> dict:
    """What the vision baselines need and nothing more: one capture of the station at
    initialisation (the arm at its initial joints, as the active run captures) and its visual
    segmentation — no Diagram is simulated, nothing touches."""
    capture = capture_rgbd(scenario)
    segmenter = VisualCrackSegmenter(scenario.camera.width, scenario.camera.height,
                                     weights_path=vision_weights,
                                     rendered=scenario.arm.sensors_rendered)
    return {"segmentation": segmenter.segment(capture.rgb, 0.0), "rgb": capture.rgb,
            "depth": capture.depth_m}


def run_passive(scenario: Scenario, out: Path, tactile_weights, limit_s: float) -> dict:
    """The passive raster scan through the touch controller, and its reconstruction."""
    info = station_info(scenario)
    spec = resolve_spec(scenario.structure.spec)
    targets = passive_targets(spec.size_m, info.X_WS)
    diagram = MakeTouchDiagram(MakeStation(scenario), scenario, targets,
                               run_dir=out / "passive")
    context = diagram.CreateDefaultContext()
    wall = _simulate_until_done(diagram, context, lambda c: len(targets.targets), limit_s,
                                "passive touches")
    log = diagram.GetOutputPort("touch_log").Eval(context)
    station = diagram.GetSubsystemByName("station")
    reference = station.GetOutputPort("gelsight.reference_image").Eval(
        station.GetMyContextFromRoot(context))
    segmentation = TactileSegmentation(tactile_weights, wide_gaps=scenario.wide_gaps)
    threshold = RejectionParams().min_area_fraction
    touches = []
    for record in (r for r in log.records if r.captured):
        mask, one_wall = segmentation.segment_with_one_wall(record.image, reference)
        if mask.mean() >= threshold:           # a touch that felt no crack adds nothing
            touches.append(reconstruct_touch(mask, RigidTransform(record.X_WE),
                                             info.X_EC_believed,
                                             press_force_N=record.press_force_N,
                                             supported_share=supported_share(mask, one_wall)))
    return {"wall_s": wall, "robot_s": context.get_time(), "log": log,
            "reconstruction": passive_reconstruction(touches, info.X_WS, spec.size_m)}


def passive_reconstruction(touches, X_WS: RigidTransform, size_m) -> Reconstruction:
    """The passive scan's touches merged, less what lies off the part (``on_part``)."""
    merged = merge(touches)
    return Reconstruction(
        outline_W=on_part(merged.outline_W, X_WS, size_m, PASSIVE_EDGE_MARGIN_M),
        centreline_W=on_part(merged.centreline_W, X_WS, size_m, PASSIVE_EDGE_MARGIN_M),
        touches=merged.touches)


def run_inspection(scenario_path: str | None = None, structure: str | None = None,
                   method: str = "active", seed: int | None = None,
                   out_dir: str | Path = "runs/inspect", serve_meshcat: bool = False,
                   vision_weights=DEFAULT_VISION_WEIGHTS, tactile_weights=DEFAULT_TACTILE_WEIGHTS,
                   limit_s: float = 3600.0, overwrite: bool = False) -> dict:
    """One inspection into the run folder ``out_dir`` (new or empty; a previous run there is
    replaced only with ``overwrite``). Bad input raises ``InputError`` before anything is written
    in the folder; after that, however the run ends, ``status.json`` says how and where."""
    if method not in METHODS:
        raise InputError(f"method: must be one of {METHODS}, got {method!r}")
    scenario = scenario_with(scenario_path, structure, seed)
    if not scenario.arm.simulated and method not in ("active", "vision", "aligned-vision"):
        raise InputError(f"method: {method!r} on the real arm is not supported (the passive "
                         f"scan is a simulation baseline); use active")
    spec = resolve_spec(scenario.structure.spec)
    tactile_digest, vision_digest = weights_digest(tactile_weights), weights_digest(vision_weights)
    out = prepare_run_folder(out_dir, overwrite)
    status = RunStatus(out, method)
    result: dict = {"scenario": str(scenario_path or "diagrams/sim_default.yaml"),
                    "tactile_weights": str(tactile_weights), "vision_weights": str(vision_weights),
                    "tactile_weights_sha256": tactile_digest,
                    "vision_weights_sha256": vision_digest,
                    "seed": scenario.random_seed, "noise": _noise(scenario), "detection": {},
                    "edges": {}, "reconstruction": {}, "touches": {},
                    "structure_notes": spec.notes()}
    try:
        return _inspect(scenario, method, out, status, result, serve_meshcat, vision_weights,
                        tactile_weights, limit_s)
    except BaseException as e:
        status.stopped(e)
        (out / "metrics_partial.json").write_text(json.dumps(result, indent=1, default=str))
        raise


def _vision_baselines(active: dict, info: StationInfo, labels, result: dict,
                      pictures: dict) -> list[MethodResult]:
    """The two vision baselines from the active run's capture (no robot time), each also as
    its all-pixel row."""
    mask = active["segmentation"].mask
    K, X_WC = info.camera_K, info.X_WC_believed
    result["detection"]["vision"] = pixel_scores(mask, labels)
    pictures["colour image, ground truth (green real, red fake)"] = ground_truth_overlay(
        active["rgb"], labels)
    pictures["vision mask"] = _mask_picture(active["rgb"], mask)
    methods = []
    for name, reconstruct in (("vision", vision_reconstruction),
                              ("aligned_vision", aligned_vision_reconstruction)):
        recon = reconstruct(mask, active["depth"], K, X_WC)
        methods += [MethodResult(name, recon.outline_W,
                                 np.concatenate([recon.outline_W, recon.centreline_W])),
                    MethodResult(f"{name}{ALL_PIXELS}", recon.all_pixels_W, recon.all_pixels_W)]
    return methods


def _active_method(active: dict, info: StationInfo, gt: dict, labels, out: Path, result: dict,
                   pictures: dict) -> MethodResult:
    """The active method's detection, edge and touch figures, its pictures and plan files."""
    plan, report, log = active["plan"], active["report"], active["log"]
    mask = active["segmentation"].mask
    refined = report.refined_mask if report.refined_mask is not None else mask
    result["detection"]["vision_tactile"] = pixel_scores(refined, labels)
    if report.refined_mask_paper is not None:
        result["detection"]["vision_tactile_paper_rule"] = pixel_scores(
            report.refined_mask_paper, labels)
    edge_labels = M.label_edges(plan.edge_pixels, labels.real, labels.fake, M.edge_match_px(
        info.camera_K, info.X_WC_true.inverse() @ info.X_WS))
    result["edges"] = M.edge_counts(edge_labels, report.rejected)
    result["edges_paper_rule"] = M.edge_counts(edge_labels, report.rejected_paper)
    result["touches"]["active"] = sum(1 for r in log.records if r.captured)
    result["touches"]["active_presses"] = M.press_summary(log.records)
    result["timing"] = {"active": timing_summary(log.records, active["robot_s"],
                                                 active["wall_s"])}
    if active["streaming"] is not None:
        result["streaming"] = active["streaming"]
    K, X_WC = info.camera_K, info.X_WC_believed
    pictures["contact plan"] = plan_overlay(active["rgb"], mask, plan, K, X_WC)
    pictures["edges: kept green, rejected red (ground-truth label)"] = edges_picture(
        active["rgb"], plan, report.rejected, edge_labels)
    cv2.imwrite(str(out / "contact_plan.png"), pictures["contact plan"])
    (out / "contact_plan.json").write_text(json.dumps(plan.to_json(), indent=1))
    recon = report.reconstruction
    return MethodResult("active_tactile", recon.outline_W,
                        np.concatenate([recon.outline_W, recon.centreline_W]), log)


def _write_cracks(active: dict, info: StationInfo, gt: dict, scenario: Scenario, out: Path,
                  result: dict, pictures: dict) -> list[dict]:
    """``cracks.json`` and ``cracks.geojson`` in the run folder, the cracks' scores, their map
    and each real crack's width profile; returns the records."""
    cracks = find_cracks(active["plan"], active["report"], active["log"],
                         active["segmentation"].mask, info.camera_K, info.X_WC_believed,
                         scenario.cracks, RejectionParams().min_area_fraction)
    records = [crack_record(c, info.X_WS, scenario.cracks) for c in cracks]
    (out / "cracks.json").write_text(json.dumps({
        "frames": "W world; S the structure (centre of its top face); metres",
        "exposure": scenario.cracks.exposure,
        "tolerable_width_mm": scenario.cracks.tolerable_width_mm[scenario.cracks.exposure],
        "cracks": records}, indent=1))
    (out / "cracks.geojson").write_text(json.dumps(cracks_geojson(records), indent=1))
    result["cracks"] = M.crack_scores(cracks, gt, info.X_WS)
    result["touches"]["ideal"] = M.ideal_touches(gt, spacing_m(scenario.planner))
    pictures["cracks: reported centrelines and ids over the ground truth"] = crack_map(gt, records)
    for crack, record in zip(cracks, records):
        if crack.verdict == "real" and crack.samples:
            truth = M.true_widths_mm(M.to_structure_frame(
                np.array([w.p_W for w in crack.samples]), info.X_WS), gt)
            pictures[f"crack #{crack.id}: width profile"] = width_profile_plot(record, truth)
    return records


def _passive_method(passive: dict, result: dict) -> MethodResult:
    log, recon = passive["log"], passive["reconstruction"]
    result["touches"]["passive"] = sum(1 for r in log.records if r.captured)
    result.setdefault("timing", {})["passive"] = timing_summary(
        log.records, passive["robot_s"], passive["wall_s"])
    return MethodResult("passive_tactile", recon.outline_W,
                        np.concatenate([recon.outline_W, recon.centreline_W]), log)


def _inspect(scenario: Scenario, method: str, out: Path, status: RunStatus, result: dict,
             serve_meshcat: bool, vision_weights, tactile_weights, limit_s: float) -> dict:
    started = time.perf_counter()
    status.at("building the station")
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    if serve_meshcat:
        print(f"Meshcat: {meshcat.web_url()}")
    info = station_info(scenario)
    gt = info.structure.load_ground_truth()
    result["structure"] = info.structure.name
    methods: list[MethodResult] = []
    pictures: dict[str, np.ndarray] = {}
    crack_records: list[dict] = []
    # The vision baselines come from the active run's capture; alone, from one capture.
    if method in ("vision", "aligned-vision"):
        status.at("capture")
        active = capture_for_vision(scenario, vision_weights)
    elif method in ("active", "all"):
        status.at("active inspection" if scenario.arm.simulated
                  else "active inspection on the RTDE arm")
        with connect_arm(scenario, out) as arm_driver:
            active = run_active(scenario, out, meshcat, vision_weights, tactile_weights,
                                limit_s, arm_driver)
    if method in ("active", "all", "vision", "aligned-vision"):
        status.at("vision baselines")
        labels = camera_labels(info, active["segmentation"].mask.shape)
        methods += _vision_baselines(active, info, labels, result, pictures)
        if method in ("active", "all"):
            status.at("active metrics")
            methods.append(_active_method(active, info, gt, labels, out, result, pictures))
            crack_records = _write_cracks(active, info, gt, scenario, out, result, pictures)
    if method in ("passive", "all"):
        status.at("passive scan")
        methods.append(_passive_method(run_passive(scenario, out, tactile_weights, limit_s),
                                       result))
    reported = {"vision": ("vision", f"vision{ALL_PIXELS}"),
                "aligned-vision": ("aligned_vision", f"aligned_vision{ALL_PIXELS}")}.get(method)
    result["reconstruction"] = {m.name: score(m, gt, info.X_WS) for m in methods
                                if reported is None or m.name in reported}
    status.at("report")
    pictures["top view: reconstruction against ground truth"] = top_view(
        gt, info.X_WS, {m.name: m.points_W for m in methods if not m.name.endswith(ALL_PIXELS)})
    result["wall_s"] = round(time.perf_counter() - started, 2)
    # The scored points themselves, so a figure can be checked or re-scored later.
    np.savez_compressed(out / "reconstruction.npz",
                        **{f"{m.name}_{kind}_W": getattr(m, f"{kind}_W") for m in methods
                           for kind in ("outline", "points")})
    (out / "metrics.json").write_text(json.dumps(result, indent=1))
    part = camera_labels(info, (scenario.camera.height, scenario.camera.width)).part
    pictures = crop_camera_pictures(pictures, part.shape, part_box(part))
    write_report(out / "report.html", result, pictures, crack_records)
    (out / "meshcat.html").write_text(meshcat.StaticHtml())
    status.finished(result["wall_s"])
    return result


def _mask_picture(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    image = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2BGR)
    image[mask] = (255, 120, 0)
    return image


def format_metrics(result: dict) -> str:
    lines = [f"structure {result['structure']}, seed {result['seed']}"]
    lines += [f"  note: {note}" for note in result.get("structure_notes", [])]
    for modality, d in result.get("detection", {}).items():
        lines.append(f"  detection {modality:26s} pixAcc {d['pix_acc']:.3f}  IoU {d['iou']:.3f}")
    e = result.get("edges")
    if e:
        lines.append(f"  edges: real kept {e['real_kept']}/{e['real_total']}, fake rejected "
                     f"{e['fake_rejected']}/{e['fake_total']}, spurious rejected "
                     f"{e['spurious_rejected']}/{e['spurious_total']}")
    c = result.get("cracks")
    if c:
        width = c["width_error_mm"] or {"mean": float("nan"), "max": float("nan")}
        length = c["length_error_pct"] or {"mean": float("nan"), "max": float("nan")}
        lines.append(f"  cracks: matched {c['matched']}/{c['true_real']}, missed {c['missed']}, "
                     f"spurious {c['spurious']}, fakes reported fake {c['fakes_reported_fake']}/"
                     f"{c['true_fakes']}; width error mean {width['mean']:.3f} max "
                     f"{width['max']:.3f} mm, length error mean {length['mean']:.1f} max "
                     f"{length['max']:.1f} %")
    rows = result.get("reconstruction", {})
    width = max([len("reconstruction")] + [len(m) for m in rows])
    lines.append(f"  {'reconstruction':{width}s}  mean mm   SD mm  max mm  coverage  robot s")
    for method, r in rows.items():
        if r.get("mean_mm") is None:
            lines.append(f"  {method:{width}s}  (nothing reconstructed)")
            continue
        lines.append(f"  {method:{width}s}  {r['mean_mm']:7.3f}  {r['sd_mm']:6.3f}  "
                     f"{r['max_mm']:6.3f}  {r['coverage']:8.3f}  {r['robot_time_s']:7.1f}")
    lines.append(f"  touches {result.get('touches')}, wall {result.get('wall_s')} s")
    return "\n".join(lines)
