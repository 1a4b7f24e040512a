"""``drake-crack snapshot``: build the station, hold the arm at home for a moment, and save what
the sensors see — the first thing a newcomer runs (``make demo`` at this stage).

Writes into the run folder: ``rgb.png``, ``depth.png`` (colour-mapped, missing depth black),
``depth_m.npy``, ``ground_truth_overlay.png`` (real cracks green, painted fakes red, as the
camera's true pose projects them), ``diagram.svg``, ``meshcat.html`` (self-contained replay) and
``snapshot.json`` (noise settings, timings, joint drift, wrench)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from drake_crack.evaluation.report import ground_truth_overlay
from drake_crack.scenario import scenario_with
from drake_crack.station.info import station_info
from drake_crack.station.station import MakeStation
from drake_crack.vision.labels import camera_labels


def depth_colormap(depth_m: np.ndarray) -> np.ndarray:
    """BGR picture of a depth image: near warm, far cool, missing black."""
    valid = np.isfinite(depth_m)
    out = np.zeros((*depth_m.shape, 3), np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth_m[valid], [1, 99])
        scaled = np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1)
        colored = cv2.applyColorMap((255 * (1 - np.nan_to_num(scaled))).astype(np.uint8),
                                    cv2.COLORMAP_TURBO)
        out[valid] = colored[valid]
    return out


def write_diagram_svg(diagram, path: Path, max_depth: int = 1) -> bool:
    """Renders the Diagram graph with graphviz; returns False (and says why) without ``dot``."""
    import pydot

    graphs = pydot.graph_from_dot_data(diagram.GetGraphvizString(max_depth=max_depth))
    try:
        graphs[0].write_svg(str(path))
    except FileNotFoundError:
        print("  (no diagram.svg: graphviz's 'dot' is not installed; `make` installs it)")
        return False
    return True


def run_snapshot(scenario_path: str | None = None, structure: str | None = None,
                 out_dir: str | Path = "runs/snapshot", seed: int | None = None,
                 serve_meshcat: bool = False, duration_s: float = 1.0) -> dict:
    scenario = scenario_with(scenario_path, structure, seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    if serve_meshcat:
        print(f"Meshcat: {meshcat.web_url()}")
    info = station_info(scenario)
    diagram = MakeStation(scenario, meshcat)
    build_s = time.perf_counter() - t0

    context = diagram.CreateDefaultContext()
    q_home = np.asarray(scenario.arm.initial_q_rad)
    diagram.GetInputPort("ur5.position").FixValue(context, q_home)
    simulator = Simulator(diagram, context)
    meshcat.StartRecording()
    t1 = time.perf_counter()
    simulator.AdvanceTo(duration_s)
    sim_wall_s = time.perf_counter() - t1
    meshcat.StopRecording()
    meshcat.PublishRecording()

    t2 = time.perf_counter()
    rgb = diagram.GetOutputPort("camera.rgb_image").Eval(context).data
    depth = diagram.GetOutputPort("camera.depth_image").Eval(context).data[:, :, 0].copy()
    render_s = time.perf_counter() - t2
    state = diagram.GetOutputPort("ur5.state_estimated").Eval(context)
    wrench = diagram.GetOutputPort("ur5.wrench_measured").Eval(context)

    cv2.imwrite(str(out / "rgb.png"), cv2.cvtColor(rgb[..., :3], cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(out / "depth.png"), depth_colormap(depth))
    np.save(out / "depth_m.npy", depth)
    cv2.imwrite(str(out / "ground_truth_overlay.png"), ground_truth_overlay(
        rgb, camera_labels(info, rgb.shape[:2])))
    write_diagram_svg(diagram, out / "diagram.svg")
    (out / "meshcat.html").write_text(meshcat.StaticHtml())

    summary = {
        "structure": info.structure.name,
        "seed": scenario.random_seed,
        "noise": {"camera": scenario.camera.noise_summary(),
                  "hand_eye_error": asdict(scenario.camera.hand_eye_error),
                  "wrench": asdict(scenario.arm.wrench_model)},
        "build_s": round(build_s, 3),
        "simulated_s": duration_s,
        "sim_wall_s": round(sim_wall_s, 3),
        "render_s": round(render_s, 3),
        "joint_drift_rad": float(np.abs(state[:6] - q_home).max()),
        "wrench_measured": np.round(wrench, 4).tolist(),
        "depth_missing_fraction": round(float(np.isnan(depth).mean()), 4),
    }
    (out / "snapshot.json").write_text(json.dumps(summary, indent=1))
    print(f"station '{diagram.get_name()}' with structure {info.structure.name} "
          f"(seed {scenario.random_seed})")
    print(f"  built in {build_s:.2f} s; {duration_s:g} s simulated in {sim_wall_s:.2f} s; "
          f"camera render {render_s:.2f} s")
    print(f"  joint drift {summary['joint_drift_rad']:.2e} rad, |f| "
          f"{np.linalg.norm(wrench[3:]):.2f} N, missing depth "
          f"{100 * summary['depth_missing_fraction']:.2f} %")
    print(f"wrote {out.resolve()}/")
    for name in ("rgb.png", "depth.png", "ground_truth_overlay.png", "diagram.svg",
                 "meshcat.html", "snapshot.json"):
        if (out / name).exists():
            print(f"  {name}")
    if serve_meshcat and sys.stdin.isatty():
        input(f"Meshcat is serving at {meshcat.web_url()}; press Enter to exit. ")
    return summary
