"""Touch timing on a default structure: the active plan (vision → contact plan → touches) against
the passive raster scan, in robot (simulated) seconds and wall seconds, and the simulator's
real-time factor.

    .venv/bin/python bench/bench_touch.py [--structure s06] [--skip-passive]

Noise and calibration are the scenario's defaults (printed in the JSON): the numbers include them.
"""

import argparse
import json
import platform
import time
from dataclasses import asdict

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_crack.motion.builder import MakeTouchDiagram
from drake_crack.motion.contact_detector import SUCCESS_REASONS
from drake_crack.motion.passive_scan import passive_targets
from drake_crack.motion.sequencer import TouchTargets
from drake_crack.motion.touch_log import timing_summary
from drake_crack.planning.contacts import plan_contacts
from drake_crack.scenario import scenario_with
from drake_crack.station.capture import capture_rgbd
from drake_crack.station.station import MakeStation
from drake_crack.structures.spec import resolve_spec
from drake_crack.vision.model import load_network, predict_probability, resolve_precision
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS


def run_touches(scenario, targets: TouchTargets, limit_s: float = 3600.0) -> dict:
    diagram = MakeTouchDiagram(MakeStation(scenario), scenario, targets)
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    start = time.perf_counter()
    while diagram.GetOutputPort("done").Eval(context)[0] < 1.0 and context.get_time() < limit_s:
        simulator.AdvanceTo(context.get_time() + 1.0)
    wall = time.perf_counter() - start
    records = diagram.GetOutputPort("touch_log").Eval(context).records
    captured = [r for r in records if r.reason in SUCCESS_REASONS]
    return {"targets": len(targets.targets),
            "reasons": {reason: sum(1 for r in records if r.reason == reason)
                        for reason in sorted({r.reason for r in records})},
            **timing_summary(records, context.get_time(), wall),
            "force_N_median": round(float(np.median([r.force_N for r in captured])), 2)
            if captured else None}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--structure", default="s06")
    parser.add_argument("--skip-passive", action="store_true")
    args = parser.parse_args()
    scenario = scenario_with(structure=args.structure)
    capture = capture_rgbd(scenario)
    model, config, _ = load_network(DEFAULT_VISION_WEIGHTS, "vision")
    mask = predict_probability(model, capture.rgb, resolve_precision("auto"),
                               config.input_scale) > 0.5
    info = capture.info
    plan = plan_contacts(mask, capture.depth_m, info.camera_K, info.X_WC_believed,
                         scenario.planner)
    result = {"structure": args.structure, "machine": platform.machine(),
              "noise": {"camera": scenario.camera.noise_summary(),
                        "hand_eye_error": asdict(scenario.camera.hand_eye_error),
                        "gelsight_mount_error": asdict(scenario.gelsight.mount_error),
                        "wrench": asdict(scenario.arm.wrench_model),
                        "repeatability_m": scenario.arm.repeatability_m},
              "active": run_touches(scenario, TouchTargets.from_plan(plan))}
    if not args.skip_passive:
        spec = resolve_spec(args.structure)
        result["passive"] = run_touches(scenario, passive_targets(spec.size_m, info.X_WS))
        result["passive_over_active_robot_time"] = round(
            result["passive"]["run_robot_s"] / result["active"]["run_robot_s"], 2)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
