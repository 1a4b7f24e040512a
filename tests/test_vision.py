import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from conftest import labelled_folder
from drake_crack.vision import metrics
from drake_crack.vision.data import CropConfig, CropSampler, load_folder, split_by_stem
from drake_crack.vision.errors import DatasetError, WeightsError
from drake_crack.vision.model import (InferenceNetwork, SegmentationModelConfig, build_model,
                                      load_weights, predict_probability, save_weights)
from drake_crack.vision.segmenter import VisualCrackSegmenter

SMALL = SegmentationModelConfig(encoder="resnet18", output_stride=16, decoder_channels=32)


@pytest.fixture(scope="module")
def small_model():
    torch.manual_seed(0)
    return build_model(SMALL).eval()


def test_metrics_on_hand_made_masks():
    truth = np.zeros((4, 5), bool)
    truth[1, 1:4] = True                        # 3 crack pixels
    pred = np.zeros_like(truth)
    pred[1, 2:5] = True                         # 2 right, 1 wrong
    assert metrics.iou(pred, truth) == pytest.approx(2 / 4)
    assert metrics.f1(pred, truth) == pytest.approx(2 * 2 / 6)
    assert metrics.pixel_accuracy(pred, truth) == pytest.approx(18 / 20)
    roi = np.zeros_like(truth)
    roi[1] = True
    assert metrics.pixel_accuracy(pred, truth, roi) == pytest.approx(3 / 5)
    assert metrics.iou(np.zeros_like(truth), np.zeros_like(truth)) == 1.0
    fake = np.zeros_like(truth)
    fake[1, 3:5] = True
    assert metrics.share_predicted(pred, fake) == 1.0
    assert np.isnan(metrics.share_predicted(pred, np.zeros_like(truth)))
    with pytest.raises(ValueError, match="shape"):
        metrics.iou(pred, truth[:3])


def test_weights_round_trip_through_fp16_safetensors(tmp_path, small_model):
    path = save_weights(small_model, SMALL, tmp_path / "w.safetensors", "vision", {"step": 3})
    loaded, config, extra = load_weights(path, "vision")
    assert config == SMALL and extra == {"step": 3}
    rgb = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    p0 = predict_probability(small_model, rgb)
    p1 = predict_probability(loaded, rgb)
    assert p0.shape == (64, 96)
    assert np.abs(p0 - p1).max() < 0.02          # fp16 storage
    assert path.stat().st_size < 30e6


def test_the_frozen_network_gives_the_module_s_probabilities():
    torch.manual_seed(1)
    module = build_model(SMALL).eval()
    network = InferenceNetwork(module)
    rng = np.random.default_rng(0)
    for shape in ((240, 320, 3), (70, 96, 3)):     # a new shape is traced anew
        rgb = rng.integers(0, 255, shape, dtype=np.uint8)
        frozen = predict_probability(network, rgb)
        assert frozen.shape == shape[:2]
        assert np.abs(frozen - predict_probability(module, rgb)).max() < 1e-4
    assert network.traced_shapes == ((1, 3, 256, 320), (1, 3, 96, 96))   # padded to 32
    rgb = rng.integers(0, 255, (64, 96, 3), dtype=np.uint8)
    np.testing.assert_array_equal(predict_probability(network, rgb, torch.bfloat16),
                                  predict_probability(module, rgb, torch.bfloat16))
    assert (1, 3, 64, 96) not in network.traced_shapes      # autocast runs the module itself
    for rows in range(32, 32 * (InferenceNetwork.MAX_SHAPES + 2), 32):
        predict_probability(network, rng.integers(0, 255, (rows, 64, 3), dtype=np.uint8))
    assert len(network.traced_shapes) == InferenceNetwork.MAX_SHAPES
    assert network.traced_shapes[-1] == (1, 3, 32 * (InferenceNetwork.MAX_SHAPES + 1), 64)


def test_bad_weights_files_are_clear_errors(tmp_path, small_model):
    with pytest.raises(WeightsError, match="weights file not found: .*missing.safetensors"):
        load_weights(tmp_path / "missing.safetensors", "vision")
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00not json at all")
    with pytest.raises(WeightsError, match="corrupt.safetensors: not a readable"):
        load_weights(corrupt, "vision")
    tactile = save_weights(small_model, SMALL, tmp_path / "t.safetensors", "tactile")
    with pytest.raises(WeightsError, match="holds 'tactile' weights, expected 'vision'"):
        load_weights(tactile, "vision")


def test_segmenter_runs_once_per_capture_and_latches(small_model):
    image = ImageRgba8U(96, 64)
    image.mutable_data[:] = 120
    segmenter = VisualCrackSegmenter(96, 64, model=small_model)
    context = segmenter.CreateDefaultContext()
    segmenter.get_input_port().FixValue(context, image)
    simulator = Simulator(segmenter, context)
    simulator.AdvanceTo(1.0)
    assert segmenter.inference_count(context) == 1
    probability = segmenter.GetOutputPort("crack_probability").Eval(context)
    mask = segmenter.GetOutputPort("crack_mask").Eval(context)
    assert probability.shape == (64, 96) and mask.dtype == bool
    np.testing.assert_array_equal(mask, probability > 0.5)
    assert segmenter.GetOutputPort("segmentation").Eval(context).time_s == 0.0
    assert segmenter.inference_count(context) == 1          # reading outputs runs nothing

    periodic = VisualCrackSegmenter(96, 64, model=small_model, capture_period_s=0.5)
    context = periodic.CreateDefaultContext()
    periodic.get_input_port().FixValue(context, image)
    Simulator(periodic, context).AdvanceTo(1.2)
    assert periodic.inference_count(context) == 3           # t = 0, 0.5, 1.0


def test_segmenter_without_weights_names_the_path(tmp_path):
    with pytest.raises(WeightsError, match="nowhere.safetensors"):
        VisualCrackSegmenter(96, 64, weights_path=tmp_path / "nowhere.safetensors")


def _tiny_folder(root):
    labelled_folder(root)
    cv2.imwrite(str(root / "images" / "unlabelled.jpg"), np.zeros((72, 90, 3), np.uint8))


def test_real_folder_loader_pairs_stems_and_reports_problems(tmp_path):
    _tiny_folder(tmp_path)
    samples = load_folder(tmp_path / "images", tmp_path / "masks")
    assert sorted(s.stem for s in samples) == [f"img{k:02d}" for k in range(6)]
    assert all(s.mask.sum() > 0 and s.rgb.shape == (72, 90, 3) for s in samples)
    train, val = split_by_stem(samples, 0.34, seed=0)
    assert len(train) + len(val) == 6 and val
    with pytest.raises(DatasetError, match="masks folder not found"):
        load_folder(tmp_path / "images", tmp_path / "nope")
    cv2.imwrite(str(tmp_path / "masks" / "img00.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(DatasetError, match="img00.png: mask is"):
        load_folder(tmp_path / "images", tmp_path / "masks")


def test_validation_scores_images_as_the_segmenter_runs_the_model(tmp_path):
    """A model run at half resolution trains on half-resolution samples, and is validated on the
    full-resolution images (which ``score_sources`` resizes inside ``predict_probability``, as
    the segmenters run it) — not on the half-resolution ones, which it would resize again."""
    from drake_crack.vision.train import DataSource, TrainConfig, split_sources

    _tiny_folder(tmp_path)
    config = TrainConfig(kind="tactile", model=SegmentationModelConfig(input_scale=0.5),
                         sources=[DataSource(name="folder", images_dir=str(tmp_path / "images"),
                                             masks_dir=str(tmp_path / "masks"),
                                             val_fraction=0.5)])
    train_set, val_set = split_sources(config)["folder"]
    assert train_set and val_set
    assert {s.rgb.shape for s in train_set} == {(36, 45, 3)}
    assert {s.rgb.shape for s in val_set} == {(72, 90, 3)}


def test_crop_batches_are_reproducible_per_step(tmp_path):
    _tiny_folder(tmp_path)
    samples = load_folder(tmp_path / "images", tmp_path / "masks")
    crop = CropConfig(size_px=64)
    a = CropSampler([samples], [1.0], crop, seed=4).batch(7, 3)
    b = CropSampler([samples], [1.0], crop, seed=4).batch(7, 3)
    assert a.images.shape == (3, 3, 64, 64) and a.labels.shape == (3, 64, 64)
    assert torch.equal(a.images, b.images) and torch.equal(a.labels, b.labels)
    assert not torch.equal(a.images, CropSampler([samples], [1.0], crop, seed=4).batch(8, 3).images)


REAL_CAMERA = CropConfig(size_px=64, scale=0.3, rotation_deg=45.0, white_balance=0.12,
                         saturation=0.4, defocus_probability=0.5, motion_blur_probability=0.5,
                         jpeg_probability=0.5)


def test_real_camera_augmentations_are_reproducible_and_keep_labels_on_the_crack(tmp_path):
    _tiny_folder(tmp_path)
    samples = load_folder(tmp_path / "images", tmp_path / "masks")
    a = CropSampler([samples], [1.0], REAL_CAMERA, seed=4).batch(3, 16)
    b = CropSampler([samples], [1.0], REAL_CAMERA, seed=4).batch(3, 16)
    assert torch.equal(a.images, b.images) and torch.equal(a.labels, b.labels)
    other = CropSampler([samples], [1.0], REAL_CAMERA, seed=5).batch(3, 16)
    assert not torch.equal(a.images, other.images)
    # The tiny folder's cracks are dark: after every warp and colour change the labelled pixels
    # must still be the dark ones.
    brightness = a.images.mean(dim=1)
    crack, background = a.labels.bool(), ~a.labels.bool()
    assert crack.any()
    assert brightness[crack].mean() < brightness[background].mean() - 0.5


def test_a_source_mix_draws_in_its_weights_proportion(tmp_path):
    _tiny_folder(tmp_path / "a")
    _tiny_folder(tmp_path / "b")
    first = load_folder(tmp_path / "a" / "images", tmp_path / "a" / "masks")
    second = load_folder(tmp_path / "b" / "images", tmp_path / "b" / "masks")
    sampler = CropSampler([first, second], [3.0, 1.0], CropConfig(size_px=32), seed=0)
    drawn = np.concatenate([sampler.batch(step, 8).sources for step in range(400)])
    assert np.mean(drawn == 0) == pytest.approx(0.75, abs=0.03)
    with pytest.raises(DatasetError, match="weights"):
        CropSampler([first, second], [1.0, -1.0], CropConfig(size_px=32), seed=0)


def test_train_cli_on_a_real_style_folder_and_resume(tmp_path):
    _tiny_folder(tmp_path / "data")
    config = tmp_path / "train.yaml"
    config.write_text(f"""kind: vision
model: {{encoder: resnet18, output_stride: 16, decoder_channels: 32}}
crop: {{size_px: 64}}
batch_size: 2
steps: 2
val_every: 1
checkpoint_every: 1
sources: [{{name: data, data_dir: unused, val_fraction: 0.34}}]
precision: float32
out_dir: {tmp_path / 'run'}
""")
    command = [sys.executable, "-m", "drake_crack.cli", "train", "vision", "--config",
               str(config), "--images", str(tmp_path / "data" / "images"), "--masks",
               str(tmp_path / "data" / "masks")]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "run" / "best.safetensors").exists()
    assert len((tmp_path / "run" / "log.jsonl").read_text().splitlines()) == 2
    done = subprocess.run(command + ["--steps", "3"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and "resuming" in done.stdout and "at step 2" in done.stdout
    assert len((tmp_path / "run" / "log.jsonl").read_text().splitlines()) == 3
    _, calibrated, extra = load_weights(tmp_path / "run" / "best.safetensors", "vision")
    assert "mask threshold" in done.stdout
    assert f"{calibrated.threshold:.2f}" in extra["threshold_val_score"]
    assert extra["threshold_chosen_on"] == {"folder": "tolerant_f1"}


class _FixedProbability(torch.nn.Module):
    """Ignores the image: crack logit ``logit(p)`` per pixel of a fixed map."""

    def __init__(self, probability: np.ndarray):
        super().__init__()
        p = torch.from_numpy(probability).float()
        self.crack = torch.log(p / (1 - p))[None, None]

    def forward(self, x):
        return torch.cat([torch.zeros_like(self.crack), self.crack], dim=1)


def test_threshold_is_chosen_on_validation_and_used_by_the_segmenter(tmp_path, small_model):
    from drake_crack.vision.data import Sample
    from drake_crack.vision.train import DataSource, score_sources

    probability = np.full((64, 64), 0.22)
    probability[20:30] = 0.57          # over-painted sides, as a 10x crack weight gives
    probability[23:27] = 0.88          # the crack
    truth = probability > 0.8
    sample = Sample("a", np.zeros((64, 64, 3), np.uint8), truth)
    result = score_sources(_FixedProbability(probability), {"data": [sample]}, [DataSource()],
                           None, 1.0, 2.0)
    threshold, scores = result["threshold"], result["by_threshold"]
    assert 0.57 <= threshold < 0.88 and scores[threshold] == pytest.approx(1.0)
    assert scores[0.5] == pytest.approx(0.4)
    path = save_weights(small_model, SegmentationModelConfig(
        encoder="resnet18", decoder_channels=32, threshold=threshold), tmp_path / "w.safetensors",
        "vision")
    assert VisualCrackSegmenter(64, 64, weights_path=path)._threshold == threshold
    assert VisualCrackSegmenter(64, 64, weights_path=path, threshold=0.3)._threshold == 0.3


def test_learning_rate_is_a_plain_float_in_both_phases():
    # A numpy scalar in the optimiser's state makes checkpoints fail weights_only loading.
    from drake_crack.vision.train import TrainConfig, _learning_rate

    config = TrainConfig(steps=100, warmup_steps=10)
    assert type(_learning_rate(config, 3)) is float and type(_learning_rate(config, 60)) is float
    assert _learning_rate(config, 99) < _learning_rate(config, 20) <= config.learning_rate


def test_ignored_pixels_are_left_out_of_the_loss_and_draw_nothing_from_the_crops(tmp_path):
    """A sample's ignored pixels (a tactile view past the part's edge) get IGNORE_INDEX in the
    batch's labels, and the crops are those drawn without them: ignoring the crack pixels turns
    exactly the crack labels into IGNORE_INDEX, plain crops and warped ones alike."""
    from dataclasses import replace

    from drake_crack.vision.data import IGNORE_INDEX
    from drake_crack.vision.train import segmentation_loss

    _tiny_folder(tmp_path)
    samples = load_folder(tmp_path / "images", tmp_path / "masks")
    ignoring = [replace(s, ignore=s.mask.copy()) for s in samples]
    for crop in (CropConfig(size_px=64), REAL_CAMERA):
        plain = CropSampler([samples], [1.0], crop, seed=4).batch(3, 16)
        ignored = CropSampler([ignoring], [1.0], crop, seed=4).batch(3, 16)
        assert torch.equal(plain.images, ignored.images)
        assert (plain.labels == 1).any() and (ignored.labels == IGNORE_INDEX).any()
        if crop is not REAL_CAMERA:
            expected = torch.where(plain.labels == 1, IGNORE_INDEX, plain.labels)
            assert torch.equal(ignored.labels, expected)
            logits = torch.zeros(16, 2, 64, 64)
            logits[:, 1] = 5.0                      # every pixel called crack
            # The ignored crack pixels carry no loss: the background's alone is averaged.
            loss = segmentation_loss(logits, ignored.labels, torch.tensor([1.0, 1.0]))
            assert loss.item() == pytest.approx(
                torch.nn.functional.softplus(torch.tensor(5.0)).item(), rel=1e-5)
            assert segmentation_loss(logits, plain.labels, torch.tensor([1.0, 1.0])).item() < \
                0.99 * loss.item()
        else:
            # Warped, the label is kept where it covers a quarter and the ignored pixels by
            # nearest neighbour: the two differ only on the crack's outermost pixels.
            crack = plain.labels == 1
            assert (ignored.labels[crack] == IGNORE_INDEX).float().mean() > 0.6
            assert not (ignored.labels[~crack] == IGNORE_INDEX).any()



def test_validation_leaves_the_ignored_pixels_out_of_its_counts():
    """``threshold_counts`` scores a sample's prediction with its ignored pixels set to no crack
    (its label has none there): a model calling every pixel crack loses its false positives in
    the ignored half, and nothing else changes."""
    from dataclasses import replace

    from drake_crack.vision.data import Sample
    from drake_crack.vision.train import threshold_counts

    class EverythingCrack(torch.nn.Module):
        def forward(self, x):
            logits = torch.zeros(x.shape[0], 2, *x.shape[2:])
            logits[:, 1] = 4.0
            return logits

    mask = np.zeros((48, 64), bool)
    mask[20:26, 8:40] = True
    ignore = np.zeros_like(mask)
    ignore[:, 48:] = True
    sample = Sample("a", np.full((48, 64, 3), 128, np.uint8), mask)
    whole, part = (threshold_counts(EverythingCrack(), [s], None, 1.0, 2.0)[0]
                   for s in (sample, replace(sample, ignore=ignore)))
    names = list(metrics.COUNT_NAMES)
    tp, fp, fn = names.index("tp"), names.index("fp"), names.index("fn")
    assert whole[tp] == part[tp] == mask.sum() and whole[fn] == part[fn] == 0
    assert whole[fp] - part[fp] == ignore.sum()
