"""Real labelled folders: the crack benchmarks' tolerant metrics, ``eval --images --masks``, and
training from several sources without leaking validation images into training."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from conftest import labelled_folder
from drake_crack.vision import metrics
from drake_crack.vision.errors import DatasetError
from drake_crack.vision.model import SegmentationModelConfig, build_model, save_weights

SMALL = SegmentationModelConfig(encoder="resnet18", output_stride=16, decoder_channels=32)


def _line(shape=(40, 40), row=20) -> np.ndarray:
    mask = np.zeros(shape, bool)
    mask[row, 5:35] = True
    return mask


def test_a_label_shifted_by_a_pixel_is_a_perfect_tolerant_f1_and_a_poor_iou():
    truth = _line()
    pred = _line(row=21)
    scores = metrics.scores_from_counts(metrics.segmentation_counts(pred, truth, 2.0))
    assert scores["iou"] == 0.0 and scores["f1"] == 0.0
    assert scores["tolerant_precision"] == scores["tolerant_recall"] == scores["tolerant_f1"] == 1.0
    # By hand: the first half of the crack found a pixel off (row 21, columns 5–19) and a
    # 10-pixel blob far away. 15 of 25 predicted pixels lie within 2 px of the label; labelled
    # columns 5–20 lie within 2 px of a prediction ((20, 20) is √2 from (21, 19); (20, 21) √5).
    pred = np.zeros_like(truth)
    pred[21, 5:20] = True
    pred[2, 5:15] = True
    counts = metrics.segmentation_counts(pred, truth, 2.0)
    scores = metrics.scores_from_counts(counts)
    assert scores["tolerant_precision"] == pytest.approx(15 / 25)
    assert scores["tolerant_recall"] == pytest.approx(16 / 30)
    # Pooling two images sums their counts.
    pooled = metrics.scores_from_counts(counts + metrics.segmentation_counts(truth, truth, 2.0))
    assert pooled["tolerant_precision"] == pytest.approx((15 + 30) / (25 + 30))
    # At tolerance 0 the tolerant scores are the strict ones.
    strict = metrics.scores_from_counts(metrics.segmentation_counts(pred, truth, 0.0))
    assert strict["tolerant_f1"] == pytest.approx(strict["f1"])
    assert strict["iou"] == pytest.approx(metrics.iou(pred, truth))


def _labelled_folder(root, n=4):
    return labelled_folder(root, n=n, size=(64, 80), prefix="p", crack_px=2, seed=3)


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "drake_crack.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def small_weights(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "small.safetensors"
    return save_weights(build_model(SMALL).eval(), SMALL, path, "vision")


def test_eval_vision_on_a_labelled_folder_writes_json_and_overlays(tmp_path, small_weights):
    folder = _labelled_folder(tmp_path / "real")
    stems = tmp_path / "val.txt"
    stems.write_text("p01\np03\n")
    out = tmp_path / "eval"
    done = _cli("eval", "vision", "--images", str(folder / "images"), "--masks",
                str(folder / "masks"), "--weights", str(small_weights), "--out", str(out),
                "--tolerance-px", "1.5", "--stems", str(stems), "--json")
    assert done.returncode == 0, done.stderr[-2000:]
    printed = json.loads(done.stdout)
    written = json.loads((out / "eval_vision_folder.json").read_text())
    assert printed["images"] == written["images"] == 2 and written["tolerance_px"] == 1.5
    assert [r["stem"] for r in written["per_image"]] == ["p01", "p03"]
    assert not written["calibrated"]["oracle"] and written["oracle"]["oracle"]
    assert written["oracle"]["tolerant_f1"] >= written["calibrated"]["tolerant_f1"]
    for key in ("iou", "f1", "precision", "recall", "tolerant_precision", "tolerant_recall",
                "tolerant_f1"):
        assert 0.0 <= written["calibrated"][key] <= 1.0
    overlays = sorted(p.name for p in out.glob("*.png"))
    assert overlays == ["p01.png", "p03.png"]
    assert cv2.imread(str(out / "p01.png")).shape == (64, 80, 3)


@pytest.mark.parametrize("problem, message", [
    ("no_pairs", "no image in .*images has a mask of the same stem"),
    ("size", "p00.png: mask is \\(10, 10\\), its image is \\(64, 80\\)"),
    ("unreadable", "cannot read image .*p00.jpg"),
    ("no_masks", "masks folder not found: .*nowhere"),
])
def test_bad_labelled_folders_are_one_line_errors_naming_the_file(tmp_path, small_weights,
                                                                   problem, message):
    folder = _labelled_folder(tmp_path / "real", n=2)
    masks = folder / "masks"
    if problem == "no_pairs":
        for p in masks.iterdir():
            p.rename(p.with_name("other_" + p.name))
    elif problem == "size":
        cv2.imwrite(str(masks / "p00.png"), np.zeros((10, 10), np.uint8))
    elif problem == "unreadable":
        (folder / "images" / "p00.jpg").write_bytes(b"not a jpeg")
    elif problem == "no_masks":
        masks = tmp_path / "nowhere"
    done = _cli("eval", "vision", "--images", str(folder / "images"), "--masks", str(masks),
                "--weights", str(small_weights), "--out", str(tmp_path / "eval"))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert lines and lines[-1].startswith("drake-crack: error:") and "Traceback" not in done.stderr
    import re
    assert re.search(message, lines[-1]), lines[-1]


def test_training_from_two_sources_never_sees_a_validation_stem(tmp_path, monkeypatch):
    from drake_crack.vision import data, train

    synthetic = _labelled_folder(tmp_path / "synthetic", n=6)
    real = _labelled_folder(tmp_path / "real", n=6)
    config = train.TrainConfig(
        model=SegmentationModelConfig(encoder="resnet18", decoder_channels=32),
        sources=[train.DataSource(name="synthetic", images_dir=str(synthetic / "images"),
                                  masks_dir=str(synthetic / "masks"), val_fraction=0.34),
                 train.DataSource(name="real", images_dir=str(real / "images"),
                                  masks_dir=str(real / "masks"), val_fraction=0.34, real=True,
                                  weight=2.0)],
        crop=data.CropConfig(size_px=32, scale=0.3, rotation_deg=30.0, jpeg_probability=0.5),
        batch_size=4, steps=6, val_every=3, checkpoint_every=3, precision="float32",
        warmup_steps=1, out_dir=str(tmp_path / "run"))
    seen = []
    original = data.CropSampler.batch

    def recording(self, step, batch_size):
        batch = original(self, step, batch_size)
        seen.extend(zip(batch.sources.tolist(), batch.stems))
        return batch

    monkeypatch.setattr(data.CropSampler, "batch", recording)
    best = train.train(config)
    split = tmp_path / "run" / "split"
    for k, name in enumerate(("synthetic", "real")):
        val = set((split / f"{name}_val.txt").read_text().split())
        trained = set((split / f"{name}_train.txt").read_text().split())
        assert val and trained and not val & trained
        assert val | trained == {f"p{i:02d}" for i in range(6)}
        drawn = {stem for source, stem in seen if source == k}
        assert drawn and drawn <= trained
    assert len(seen) == 6 * 4
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [3, 6]
    assert set(log[0]["sources"]) == {"synthetic", "real"}
    from drake_crack.vision.model import load_weights
    _, calibrated, extra = load_weights(best, "vision")
    assert extra["threshold_chosen_on"] == {"real": "tolerant_f1"}
    assert extra["threshold_val_images"] == len((split / "real_val.txt").read_text().split())
    # The generated source's own best is the threshold for rendered images.
    assert extra["rendered_threshold_chosen_on"] == {"synthetic": "iou"}
    assert calibrated.rendered_threshold in metrics.THRESHOLD_CANDIDATES


def test_rendered_and_real_cameras_get_their_own_threshold(tmp_path):
    from drake_crack.scenario import RtdeUr5, SimUr5
    from drake_crack.vision.segmenter import VisualCrackSegmenter

    torch.manual_seed(0)
    config = SegmentationModelConfig(encoder="resnet18", decoder_channels=32, threshold=0.7,
                                     rendered_threshold=0.95)
    path = save_weights(build_model(config).eval(), config, tmp_path / "w.safetensors", "vision")
    assert VisualCrackSegmenter(64, 64, weights_path=path)._threshold == 0.7
    assert VisualCrackSegmenter(64, 64, weights_path=path, rendered=True)._threshold == 0.95
    single = SegmentationModelConfig(threshold=0.8)
    assert single.threshold_for(rendered=True) == single.threshold_for(rendered=False) == 0.8
    assert SimUr5().sensors_rendered
    assert RtdeUr5(sensors="simulated").sensors_rendered
    assert not RtdeUr5(sensors="real").sensors_rendered


def test_training_configs_name_the_bad_source_field(tmp_path):
    from drake_crack.errors import InputError
    from drake_crack.vision.train import load_train_config

    config = tmp_path / "train.yaml"
    config.write_text("kind: vision\nsources:\n  - {name: a, data_dir: d}\n"
                      "  - {name: b, images_dir: i}\n")
    with pytest.raises(InputError, match="sources\\[1\\]: give data_dir .* or both images_dir"):
        load_train_config(config)
    config.write_text("kind: vision\nsources: [{name: a, data_dir: d, weight: 0}]\n")
    with pytest.raises(InputError, match="sources\\[0\\].weight: must be > 0, got 0"):
        load_train_config(config)
    config.write_text("kind: vision\nsources: [{name: a, data_dir: d}]\ncrop: {scale: 1.5}\n")
    with pytest.raises(InputError, match="crop.scale: must be in \\[0, 1\\), got 1.5"):
        load_train_config(config)


def test_the_shipped_training_configs_load():
    from pathlib import Path

    from drake_crack.vision.train import load_train_config

    for path in sorted(Path("diagrams").glob("train_*.yaml")):
        config = load_train_config(path)
        assert config.sources, path
    mixed = load_train_config("diagrams/train_vision_mixed.yaml")
    assert [s.real for s in mixed.sources] == [False, True]
    assert Path(mixed.init_weights).exists()


def test_the_shipped_visual_model_is_the_every_width_config_s_run():
    """The default was trained on the sources of ``train_vision_every_width.yaml`` (renders drawn
    0.1–10 mm and 0.2–3 mm wide, and the real photos), each with images trained on, from weights
    that ship beside it (not from itself)."""
    from pathlib import Path

    from drake_crack.vision.model import load_weights
    from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS
    from drake_crack.vision.train import load_train_config

    config = load_train_config("diagrams/train_vision_every_width.yaml")
    _, model_config, extra = load_weights(DEFAULT_VISION_WEIGHTS, "vision")
    assert set(extra["train_images"]) == {s.name for s in config.sources}
    assert all(extra["train_images"][s.name] > 0 for s in config.sources)
    assert model_config.decoder_channels == config.model.decoder_channels
    assert Path(config.init_weights).exists()
    assert Path(config.init_weights).resolve() != DEFAULT_VISION_WEIGHTS.resolve()


def test_eval_tactile_renders_its_missing_held_out_set(tmp_path, capsys):
    """A fresh clone has no data/tactile: the held-out structures are rendered (deterministic),
    not reported as a missing folder; the training structures are not."""
    from drake_crack.tactile.dataset import TactileDatasetParams
    from drake_crack.tactile.evaluate import evaluate_tactile

    small = TactileDatasetParams(structures=3, touches_per_structure=2, edge_touches=0)
    result = evaluate_tactile(data_dir=tmp_path / "tactile", out_dir=None, dataset=small)
    assert "rendering the held-out structures" in capsys.readouterr().out
    assert result["test_images"] == 2
    assert not (tmp_path / "tactile" / "train").exists()
    assert 0.0 <= result["iou"] <= 1.0
    # Scored on the part too: the true cracks all lie on it, so only the IoU can change.
    assert result["on_part"]["tp_rate"] == result["tp_rate"]
    assert result["on_part"]["iou"] >= result["iou"]
    with pytest.raises(DatasetError, match=r"--data .*tactile/test: holds images/.*e\.g\. "):
        evaluate_tactile(data_dir=tmp_path / "tactile" / "test", out_dir=None, dataset=small)
    assert not (tmp_path / "tactile" / "test" / "test").exists()


def test_every_shipped_model_card_states_its_files_thresholds():
    """A card's output row names the mask thresholds stored in its weights file (a file
    calibrated again without its card, or the other way round, fails here)."""
    import re

    from drake_crack.paths import MODELS_DIR
    from drake_crack.vision.model import load_weights

    weights = sorted((MODELS_DIR / "weights").glob("*.safetensors"))
    assert len(weights) >= 7
    for path in weights:
        card = path.with_suffix(".md").read_text()
        row = next(line for line in card.splitlines() if line.startswith("| output |"))
        stated = [float(x) for x in re.findall(r">\s*\**([0-9]+\.[0-9]+)", row)]
        kind = "tactile" if path.name.startswith("tactile") else "vision"
        _, config, _ = load_weights(path, kind)
        stored = [config.threshold] + ([config.rendered_threshold]
                                       if config.rendered_threshold is not None else [])
        assert stated == pytest.approx(stored), path.name


def test_a_source_ignores_the_view_past_the_part_only_when_asked(tmp_path):
    """``ignore_off_part`` reads the data set's parts/ into each sample's ignored pixels; without
    it the masks' labels stand; asked of a data set without parts/, or with one image's missing,
    a one-line error naming the source and folder, or the file."""
    from dataclasses import replace

    from drake_crack.vision.train import DataSource, load_source

    root = labelled_folder(tmp_path / "set")
    source = DataSource(name="edges", data_dir=str(root), ignore_off_part=True)
    with pytest.raises(DatasetError, match=r"source edges: ignore_off_part needs .*set/parts"):
        load_source(source)
    (root / "parts").mkdir()
    for mask in (root / "masks").iterdir():
        part = np.full((72, 90), 255, np.uint8)
        part[:, 60:] = 0
        cv2.imwrite(str(root / "parts" / mask.name), part)
    samples = load_source(source)
    assert all(s.ignore is not None and s.ignore[:, 60:].all() and not s.ignore[:, :60].any()
               for s in samples)
    assert all(s.ignore is None for s in load_source(replace(source, ignore_off_part=False)))
    (root / "parts" / "img03.png").unlink()
    with pytest.raises(DatasetError, match=r"parts/img03\.png: missing .*make-dataset"):
        load_source(source)
