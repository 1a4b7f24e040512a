"""End to end: the whole inspection Diagram on a small structure with the shipped models."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from drake_crack.evaluation.cpu_load import busy_cores
from drake_crack.evaluation.run import run_inspection
from drake_crack.scenario import load_scenario
from hw_ur5_rtde.errors import ProtectiveStop
from small_structure import SMALL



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
    for method in ("vision", "aligned_vision", "active_tactile", "vision_all_pixels",
                   "aligned_vision_all_pixels"):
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


def test_the_vision_method_captures_once_and_does_not_touch(run, tmp_path):
    """``--method vision``: the same capture and scores as the active run's vision rows (the
    capture at initialisation), no Diagram simulated — no touch records — and its wall time."""
    active, out = run
    spec = out.parent / "tiny.yaml"
    result = run_inspection(structure=str(spec), method="vision", out_dir=tmp_path / "vision")
    assert set(result["reconstruction"]) == {"vision", "vision_all_pixels"}
    for row in result["reconstruction"]:
        assert result["reconstruction"][row] == active["reconstruction"][row]
    assert result["detection"]["vision"] == active["detection"]["vision"]
    assert result["touches"] == {} and "timing" not in result and result["wall_s"] > 0
    assert not (tmp_path / "vision" / "touches").exists()


ROOT = Path(__file__).resolve().parents[1]
EMULATED = ROOT / "diagrams" / "hardware_emulated.yaml"


def _emulated(tmp_path: Path, *replacements: tuple[str, str]) -> Path:
    """The emulated hardware scenario with text replacements applied."""
    text = EMULATED.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return path


def _hil(run, tmp_path, scenario: Path, out: Path | None = None, overwrite: bool = False):
    """The emulated hardware inspection of the tiny structure, checked against the simulated
    one: it completes, touches as often, and reconstructs within 2× its mean distance."""
    simulated, sim_out = run
    out = out or tmp_path / "hil"
    result = run_inspection(scenario_path=str(scenario), structure=str(sim_out.parent /
                                                                        "tiny.yaml"),
                            method="active", out_dir=out, overwrite=overwrite)
    assert json.loads((out / "status.json").read_text())["state"] == "finished"
    assert result["touches"]["active"] == simulated["touches"]["active"]
    hil, sim = (r["reconstruction"]["active_tactile"] for r in (result, simulated))
    assert hil["mean_mm"] <= 2.0 * sim["mean_mm"] and hil["coverage"] >= 0.9
    log = [json.loads(line) for line in (out / "arm_log.jsonl").read_text().splitlines()]
    assert log[0]["event"] == "connect" and log[-1]["event"] == "closed"
    assert not [r for r in log if r["event"] == "fault"]
    events = [json.loads(line) for line in
              (out / "emulator" / "events.jsonl").read_text().splitlines()]
    assert not [e for e in events if e["event"] == "watchdog_timeout"]
    return result, events


def test_hardware_in_the_loop_at_the_real_arm_tracking_tolerance(run, tmp_path):
    """The emulated run streams under the real arm's limits (hardware_ur5.yaml), into a folder
    that held an older run: replaced, not appended to."""
    real = load_scenario(ROOT / "diagrams" / "hardware_ur5.yaml").arm.streaming
    emulated = load_scenario(EMULATED).arm.streaming
    assert emulated.max_tracking_error_rad == real.max_tracking_error_rad == 0.1
    assert emulated == real
    out = tmp_path / "hil"
    (out / "touches").mkdir(parents=True)
    (out / "touches" / "manifest.jsonl").write_text('{"index": 99, "stale": true}\n')
    (out / "status.json").write_text('{"state": "failed"}')
    result, _ = _hil(run, tmp_path, EMULATED, out, overwrite=True)
    manifest = (out / "touches" / "manifest.jsonl").read_text().splitlines()
    assert not any("stale" in line for line in manifest)
    assert sum(json.loads(line)["captured"] for line in manifest) == result["touches"]["active"]


def test_hardware_in_the_loop_with_a_servo_lagging_a_tenth_of_a_second(run, tmp_path):
    scenario = _emulated(tmp_path, ("emulated_servo_lag_s: 0.05", "emulated_servo_lag_s: 0.1"))
    result, _ = _hil(run, tmp_path, scenario)
    # The arm trails its newest target by up to 0.1 rad — the whole tracking limit — and is on
    # track all the same: it follows targets it was sent.
    assert result["streaming"]["holds"]["lag"] == 0


def test_hardware_in_the_loop_with_both_cores_busy(run, tmp_path):
    with busy_cores():
        result, _ = _hil(run, tmp_path, EMULATED)
    # Never two sends closer than a period: what the stalls delayed was not caught up in a burst.
    assert result["streaming"]["smallest_send_gap_s"] >= 1.0 / load_scenario(
        EMULATED).arm.frequency_hz - 1e-6


def test_a_protective_stop_mid_inspection_ends_the_run_truthfully(run, tmp_path):
    """A protective stop 6 s into the servo stream: the run stops with the named error, the
    arm at rest, status.json says where, and every touch written so far is whole."""
    scenario = _emulated(tmp_path, ("launch_emulator: true",
                                    'launch_emulator: true\n  emulator_faults: ["pstop@servoj+6"]'))
    out = tmp_path / "stopped"
    _, sim_out = run
    with pytest.raises(ProtectiveStop):
        run_inspection(scenario_path=str(scenario), structure=str(sim_out.parent / "tiny.yaml"),
                       method="active", out_dir=out)
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "failed" and "ProtectiveStop" in status["error"]
    assert status["stopped_in"] == "active inspection on the RTDE arm"
    manifest = [json.loads(line) for line in
                (out / "touches" / "manifest.jsonl").read_text().splitlines()]
    assert status["touches_on_disk"] == sum(r["captured"] for r in manifest) >= 1
    events = [json.loads(line) for line in
              (out / "emulator" / "events.jsonl").read_text().splitlines()]
    assert any(e["event"] == "fault" for e in events)
    # At rest in the end, whether the stop found it moving or (the stream held under load)
    # standing.
    motion = [e["event"] for e in events if e["event"] in ("arm_moving", "arm_at_rest")]
    assert motion[-1] == "arm_at_rest"
    log = [json.loads(line) for line in (out / "arm_log.jsonl").read_text().splitlines()]
    assert [r["type"] for r in log if r["event"] == "fault"][0] == "ProtectiveStop"


@pytest.mark.parametrize("signal_number", [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_run_says_where_it_stopped(run, tmp_path, signal_number):
    _, sim_out = run
    out = tmp_path / "signalled"
    # A job started in the background of a shell inherits SIGINT ignored; a user's Ctrl-C
    # reaches a foreground run, which this one stands for.
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_crack.cli", "inspect", "--structure",
         str(sim_out.parent / "tiny.yaml"), "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    manifest = out / "touches" / "manifest.jsonl"
    deadline = time.monotonic() + 240.0
    while not (manifest.exists() and manifest.read_text().count("\n") >= 2):
        assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
        time.sleep(0.2)
    process.send_signal(signal_number)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signal_number
    name = signal.Signals(signal_number).name
    assert err.strip().splitlines()[-1] == f"drake-crack: interrupted by {name}"
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "interrupted" and status["signal"] == name
    assert status["stopped_in"] == "active inspection" and status["touches_on_disk"] >= 1
    assert all(json.loads(line) for line in manifest.read_text().splitlines())
