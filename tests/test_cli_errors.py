"""Bad input on the command line: one line naming the field or the file, exit status 2, no
traceback — and nothing run or written before the refusal."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from drake_crack.cli import main
from drake_crack.errors import InputError
from drake_crack.evaluation.run_folder import prepare_run_folder

ROOT = Path(__file__).resolve().parents[1]
TRAIN_CONFIG = ROOT / "diagrams" / "train_vision_cpu.yaml"


def _refused(capsys, argv, *needles) -> str:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert str(needle) in err, err
    return err


@pytest.fixture
def files(tmp_path):
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    huge = tmp_path / "huge.yaml"
    huge.write_text("# padding\n" * 200_000)
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    return {"binary": binary, "huge": huge, "dir": tmp_path, "file": a_file}


def _spec(tmp_path, **changes) -> Path:
    spec = {"name": "t", "size": [0.07, 0.05, 0.01], "color": [0.7, 0.7, 0.7],
            "cracks": [{"points": [[-0.02, 0.0], [0.02, 0.0]], "width": 0.0015,
                        "depth": 0.01}]}
    spec.update(changes)
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_binary_directory_and_oversized_specs(capsys, files, tmp_path):
    out = tmp_path / "out"
    _refused(capsys, ["make-structure", files["binary"], "--out", out], files["binary"],
             "not a text")
    _refused(capsys, ["make-structure", files["dir"], "--out", out], "is a folder")
    _refused(capsys, ["make-structure", files["huge"], "--out", out], "bytes, more than")
    _refused(capsys, ["inspect", "--structure", files["dir"], "--out", out], "is a folder")
    _refused(capsys, ["inspect", "--tactile-weights", tmp_path / "none.safetensors",
                      "--out", tmp_path / "w"], "weights file not found")
    _refused(capsys, ["inspect", "--tactile-weights", files["binary"], "--out", tmp_path / "w2"],
             "not a readable safetensors")
    _refused(capsys, ["inspect", "--vision-weights", tmp_path / "none.safetensors",
                      "--out", tmp_path / "w3"], "weights file not found")
    assert not (tmp_path / "w3").exists() or not any((tmp_path / "w3").iterdir())


def test_unbounded_sizes_in_a_spec_are_refused(capsys, tmp_path):
    out = tmp_path / "out"
    _refused(capsys, ["make-structure", _spec(tmp_path, size=[3.0, 0.05, 0.01]), "--out", out],
             "size[0]: must be <= 0.5")
    stain = [{"center": [0.0, 0.0], "radius": 4.0, "color": [0.5, 0.5, 0.5]}]
    _refused(capsys, ["make-structure", _spec(tmp_path, stains=stain), "--out", out],
             "stains[0].radius: must be <= 0.05")


def test_binary_and_directory_scenarios(capsys, files, tmp_path):
    _refused(capsys, ["plan", "--scenario", files["binary"], "--out", tmp_path / "p"],
             "scenario", "not a text")
    _refused(capsys, ["plan", "--scenario", files["dir"], "--out", tmp_path / "p"],
             "is a folder")


def test_unsafe_scenario_values_name_the_key(capsys, tmp_path):
    base = (ROOT / "diagrams" / "hardware_emulated.yaml").read_text()
    arm_line = "  sensors: simulated\n"
    cases = {"watchdog": (base.replace(arm_line, arm_line + "  watchdog_hz: 0.0\n"),
                          "arm.watchdog_hz: must be > 0"),
             "tracking": (base.replace("max_tracking_error_rad: 0.1",
                                       "max_tracking_error_rad: 3.0"),
                          "arm.streaming.max_tracking_error_rad"),
             "device": (base.replace(arm_line, arm_line + "  gelsight_device: rtsp://x/1\n"),
                        "arm.gelsight_device"),
             "dropout": (base.replace("camera:\n", "camera:\n  depth_model: "
                                                    "!Gaussian {edge_dropout: 1.5}\n"),
                         "camera.depth_model.edge_dropout: must be in [0, 1]"),
             "seed": (base.replace("random_seed: 0", "random_seed: -4"), "random_seed"),
             "structure": (base.replace("spec: s06", "spec: nowhere/s99.yaml"),
                           "structure.spec: 'nowhere/s99.yaml'")}
    for name, (text, key) in cases.items():
        assert text != base, name
        scenario = tmp_path / f"{name}.yaml"
        scenario.write_text(text)
        _refused(capsys, ["robot-check", "--host", "127.0.0.1", "--scenario", scenario], key)


def test_weights_with_bad_extra_metadata(capsys, tmp_path):
    from safetensors.torch import save_file

    from drake_crack.vision.model import SegmentationModelConfig, build_model

    config = SegmentationModelConfig()
    model = build_model(config)
    weights = tmp_path / "bad.safetensors"
    save_file({k: v.detach().contiguous() for k, v in model.state_dict().items()}, str(weights),
              metadata={"kind": "vision", "config": json.dumps(config.__dict__),
                        "extra": "{not json"})
    _refused(capsys, ["eval", "vision", "--weights", weights, "--out", tmp_path / "e"],
             weights, "'extra' metadata")


def test_training_inputs(capsys, tmp_path):
    _refused(capsys, ["train", "vision", "--config", TRAIN_CONFIG, "--images", tmp_path,
                      "--out", tmp_path / "t"], "--images and --masks")
    config = tmp_path / "train.yaml"
    config.write_text(TRAIN_CONFIG.read_text() + "\nbatch_sise: 4\n")
    _refused(capsys, ["train", "vision", "--config", config, "--out", tmp_path / "t"],
             config, "batch_sise: unknown key")
    config.write_text(TRAIN_CONFIG.read_text().replace("val_fraction: 0.1", "val_fraction: 1.5"))
    _refused(capsys, ["train", "vision", "--config", config, "--out", tmp_path / "t"],
             config, "val_fraction: must be in (0, 1)")


def test_out_that_is_a_file_or_cannot_be_written(capsys, files, tmp_path):
    _refused(capsys, ["make-structure", "s01", "--out", files["file"]], "--out",
             "is a file, not a folder")
    _refused(capsys, ["make-structure", "s01", "--out", files["file"] / "sub"], "--out",
             "cannot write in")
    _refused(capsys, ["robot-check", "--host", "127.0.0.1", "--log", tmp_path], "--log",
             "is a folder")


def test_seeds_and_counts_are_refused_not_changed(capsys, tmp_path):
    _refused(capsys, ["inspect", "--seed", "-1", "--out", tmp_path / "i"], "--seed",
             "must be an integer >= 0, got -1")
    assert not (tmp_path / "i").exists()
    _refused(capsys, ["make-dataset", "vision", "--n", "-3", "--out", tmp_path / "d"], "--n",
             ">= 0, got -3")
    _refused(capsys, ["make-dataset", "vision", "--n", "0", "--out", tmp_path / "d"], "--n",
             "needs the number of images, got 0")
    _refused(capsys, ["make-dataset", "tactile", "--n", "0", "--out", tmp_path / "t"], "--n",
             "nothing to render")
    _refused(capsys, ["make-dataset", "tactile", "--structures", tmp_path / "none",
                      "--out", tmp_path / "t"], "--structures", "is not a folder of specs")
    (tmp_path / "empty").mkdir()
    _refused(capsys, ["make-dataset", "tactile", "--structures", tmp_path / "empty",
                      "--out", tmp_path / "t"], "--structures", "holds no *.yaml spec")
    _refused(capsys, ["make-dataset", "vision", "--n", "2", "--structures", tmp_path,
                      "--out", tmp_path / "d"], "--structures: only for make-dataset tactile")
    _refused(capsys, ["make-dataset", "vision", "--n", "2", "--first-seed", "0",
                      "--out", tmp_path / "d"], "first_seed (--first-seed): 0 overlaps")
    _refused(capsys, ["make-dataset", "tactile", "--first-seed", "300000",
                      "--out", tmp_path / "t"], "--first-seed: only for make-dataset vision")
    _refused(capsys, ["make-dataset", "tactile", "--scenario", "diagrams/sim_cb3.yaml",
                      "--out", tmp_path / "t"], "--scenario: only for make-dataset vision")
    _refused(capsys, ["make-dataset", "tactile", "--shallow-branch-share", "1.5",
                      "--out", tmp_path / "t"], "--shallow-branch-share: must be within 0-1")
    _refused(capsys, ["make-dataset", "tactile", "--crack-widths-mm", "3", "0.5",
                      "--out", tmp_path / "tw"], "--crack-widths-mm: must be 0 < LOW <= HIGH")
    assert not (tmp_path / "tw").exists() or not any((tmp_path / "tw").iterdir())
    _refused(capsys, ["bench", "--tactile-weights", tmp_path / "none.safetensors",
                      "--out", tmp_path / "b"], "--tactile-weights:", "is not a file")
    _refused(capsys, ["bench", "--vision-weights", tmp_path / "none.safetensors",
                      "--out", tmp_path / "b"], "--vision-weights:", "is not a file")
    _refused(capsys, ["bench", "--seeds", "0", "1", "--passive-seeds", "2",
                      "--out", tmp_path / "b"], "--passive-seeds: 2 is not among --seeds [0, 1]")
    assert not (tmp_path / "b").exists() or not any((tmp_path / "b").iterdir())
    assert not (tmp_path / "d" / "images").exists() or not any((tmp_path / "d" /
                                                                 "images").iterdir())


def test_a_folder_holding_a_run_is_refused_unless_replaced(capsys, tmp_path):
    run = tmp_path / "run"
    (run / "touches").mkdir(parents=True)
    (run / "touches" / "manifest.jsonl").write_text('{"index": 0}\n')
    (run / "status.json").write_text(json.dumps({"state": "finished"}))
    (run / "notes.txt").write_text("mine")
    _refused(capsys, ["inspect", "--out", run], "already holds a run", "finished",
             "--overwrite")
    prepare_run_folder(run, overwrite=True)
    assert sorted(p.name for p in run.iterdir()) == ["notes.txt"]
    other = tmp_path / "other"
    other.mkdir()
    (other / "x").write_text("")
    with pytest.raises(InputError, match="holds no run"):
        prepare_run_folder(other, overwrite=True)
