"""End to end: the whole inspection Diagram on a small structure with the shipped models."""

import json
from pathlib import Path

import pytest
import yaml

from drake_crack.evaluation.run import run_inspection

SMALL = {
    "name": "tiny", "size": [0.07, 0.05, 0.01], "color": [0.75, 0.73, 0.70],
    "cracks": [{"points": [[-0.022, -0.006], [-0.004, 0.002], [0.014, 0.0]], "width": 0.0015,
                "depth": 0.01}],
    "fakes": [{"points": [[-0.015, 0.016], [0.018, 0.014]], "width": 0.0018,
               "color": [0.12, 0.12, 0.12]}],
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("inspect")
    spec = folder / "tiny.yaml"
    spec.write_text(yaml.safe_dump(SMALL))
    out = folder / "run"
    result = run_inspection(structure=str(spec), method="active", out_dir=out)
    return result, out


def test_metrics_follow_the_schema(run):
    result, out = run
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk == json.loads(json.dumps(result))
    for key in ("structure", "seed", "noise", "detection", "edges", "reconstruction", "touches",
                "wall_s"):
        assert key in on_disk
    assert set(on_disk["detection"]) >= {"vision", "vision_tactile"}
    assert set(on_disk["edges"]) >= {"real_total", "real_kept", "fake_total", "fake_rejected"}
    for method in ("vision", "aligned_vision", "active_tactile"):
        scores = on_disk["reconstruction"][method]
        assert set(scores) >= {"mean_mm", "sd_mm", "max_mm", "coverage", "robot_time_s"}
    assert on_disk["touches"]["active"] > 0
    assert json.loads((out / "status.json").read_text())["state"] == "finished"


def test_touch_beats_vision_and_rejects_the_fake(run):
    result, _ = run
    recon = result["reconstruction"]
    assert recon["active_tactile"]["mean_mm"] < recon["aligned_vision"]["mean_mm"]
    assert recon["active_tactile"]["mean_mm"] < recon["vision"]["mean_mm"]
    edges = result["edges"]
    assert edges["real_kept"] == edges["real_total"] >= 1
    assert edges["fake_rejected"] == edges["fake_total"] >= 1
    assert result["detection"]["vision_tactile"]["iou"] > result["detection"]["vision"]["iou"]


def test_run_folder_keeps_report_replay_and_every_touch(run):
    result, out = run
    assert (out / "report.html").read_text().count("<img") >= 5
    assert (out / "meshcat.html").stat().st_size > 10_000
    assert (out / "contact_plan.png").exists()
    plan = json.loads((out / "contact_plan.json").read_text())
    manifest = (out / "touches" / "manifest.jsonl").read_text().splitlines()
    targets = {json.loads(line)["target_id"] for line in manifest}
    assert targets <= set(range(len(plan["contacts"]))) and len(plan["part_outline_W"]) == 4
    assert len(manifest) >= result["touches"]["active"]
    assert len(list((out / "touches").glob("touch_*.png"))) == result["touches"]["active"]


def test_hardware_in_the_loop_inspection_matches_the_simulated_one(run, tmp_path):
    """The arm on the loopback UR emulator over RTDE (the real ur_rtde client), the sensors
    simulated following it: the same Diagram completes, and touch reconstructs the crack
    within 2× the all-simulated run's mean distance."""
    simulated, sim_out = run
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "hil"
    result = run_inspection(scenario_path=str(root / "diagrams" / "hardware_emulated.yaml"),
                            structure=str(sim_out.parent / "tiny.yaml"), method="active",
                            out_dir=out)
    assert json.loads((out / "status.json").read_text())["state"] == "finished"
    assert result["touches"]["active"] == simulated["touches"]["active"]
    hil, sim = (r["reconstruction"]["active_tactile"] for r in (result, simulated))
    assert hil["mean_mm"] <= 2.0 * sim["mean_mm"] and hil["coverage"] >= 0.9
    log = [json.loads(line) for line in (out / "arm_log.jsonl").read_text().splitlines()]
    assert log[0]["event"] == "connect" and log[-1]["event"] == "closed"
