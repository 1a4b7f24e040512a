import json
import subprocess
import sys

import cv2
import numpy as np


def test_snapshot_writes_images_replay_diagram_and_summary(tmp_path):
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "drake_crack.cli", "snapshot", "--out", str(out),
                           "--duration", "0.2", "--structure", "s02", "--seed", "5"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    rgb = cv2.imread(str(out / "rgb.png"))
    assert rgb.shape == (720, 1280, 3)
    depth = np.load(out / "depth_m.npy")
    valid = depth[np.isfinite(depth)]
    assert 0.25 < np.median(valid) < 0.40          # the table and structure about 0.33 m away
    html = (out / "meshcat.html").read_text()
    assert html.startswith("<!DOCTYPE html>") or "<html" in html[:500]
    summary = json.loads((out / "snapshot.json").read_text())
    assert summary["structure"] == "s02" and summary["seed"] == 5
    assert summary["joint_drift_rad"] < 1e-4
    assert summary["noise"]["camera"]["depth_model"]["tag"] == "Stereo"
    svg = out / "diagram.svg"
    assert svg.exists() and "plant" in svg.read_text()
    assert str(out.resolve()) in done.stdout


def test_snapshot_rejects_an_unknown_structure(tmp_path):
    done = subprocess.run([sys.executable, "-m", "drake_crack.cli", "snapshot", "--out",
                           str(tmp_path), "--structure", "s42"], capture_output=True, text=True)
    assert done.returncode == 2 and "structure: 's42' is neither" in done.stderr
