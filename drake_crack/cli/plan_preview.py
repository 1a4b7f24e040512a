"""``drake-crack plan``: what the robot would touch — one capture of a scenario, the visual
segmenter, the contact planner, and the plan drawn over the image (``contact_plan.png``) and
written out (``contact_plan.json``)."""

from __future__ import annotations

import json
from pathlib import Path

from drake_crack.planning.contacts import plan_contacts
from drake_crack.planning.picture import write_plan_overlay
from drake_crack.scenario import scenario_with
from drake_crack.station.capture import capture_rgbd
from drake_crack.vision.model import load_network, predict_probability, resolve_precision
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS


def run_plan_preview(scenario_path: str | None, structure: str | None, out_dir: str | Path,
                     weights: str | Path = DEFAULT_VISION_WEIGHTS) -> dict:
    scenario = scenario_with(scenario_path, structure)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    capture = capture_rgbd(scenario)
    model, config, _ = load_network(weights, "vision")
    mask = predict_probability(model, capture.rgb, resolve_precision("auto"),
                               config.input_scale) > config.threshold_for(rendered=True)
    info = capture.info
    plan = plan_contacts(mask, capture.depth_m, info.camera_K, info.X_WC_believed,
                         scenario.planner)
    picture = write_plan_overlay(out / "contact_plan.png", capture.rgb, mask, plan,
                                 info.camera_K, info.X_WC_believed)
    summary = {"structure": info.structure.name, **plan.to_json()}
    (out / "contact_plan.json").write_text(json.dumps(summary, indent=1))
    print(plan.message)
    print(f"wrote {picture} and {out / 'contact_plan.json'}")
    return summary
