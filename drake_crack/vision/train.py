"""``drake-crack train vision``: trains a DeepLabV3+ crack segmenter.

Data: one or more ``sources``, each a generated data set folder (``data_dir``: images/, masks/,
meta/) or a real one (``images_dir`` + ``masks_dir``, same stems, masks crack > 0), with a
sampling ``weight``. Each source is split into train and validation by stem (seeded by ``seed``;
the stems are written to ``split/<source>_{train,val}.txt`` in the run folder). Training draws
augmented crops (``CropSampler``), each from a source drawn in proportion to the weights;
validation runs on whole images at their own resolution, as the segmenters run the model.

A checkpoint is chosen on a stated score: at the mask threshold where it is best, the mean over
the sources of each one's score — tolerant F1 (``tolerance_px``) for a ``real`` source, whose
labels are hand-drawn lines, pixel IoU for a generated one. Training ends by choosing the mask
threshold (``calibrate_threshold``) on the validation split of the real sources when there are
any (their tolerant F1), of all sources otherwise, stored in ``best.safetensors``' config; with
both kinds the generated sources' best is stored too, as the threshold for rendered images
(``SegmentationModelConfig.rendered_threshold``: the simulation's camera).

The run folder keeps ``checkpoint.pt`` (model, optimiser, step, best score; loaded with
``weights_only=True``) every ``checkpoint_every`` steps, ``best.safetensors``, ``log.jsonl`` (one
line per validation), ``config.yaml`` and ``split/``. Re-running with the same ``out_dir``
resumes from the checkpoint and reproduces the same batches (they are seeded by step).
``init_weights`` starts from a trained model of the same architecture (fine-tuning) instead of
random weights.

No ``from __future__ import annotations``: ``yaml_load_typed`` needs real field types.
"""

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from pydrake.common.yaml import yaml_dump_typed
from tqdm import tqdm

from drake_crack.errors import InputError, writable_folder
from drake_crack.typed_yaml import load_typed

from drake_crack.station.gelsight_variation import difference_image
from drake_crack.vision import metrics
from drake_crack.vision.data import (IGNORE_INDEX, CropConfig, CropSampler, Sample,
                                     crop_config_problem, load_folder, read_off_part,
                                     read_reference, rescale, split_by_stem)
from drake_crack.vision.errors import DatasetError
from drake_crack.vision.model import (MODEL_INPUTS, SegmentationModelConfig, build_model,
                                      load_weights, predict_probability, resolve_precision,
                                      save_weights)


@dataclass
class DataSource:
    """One source of training images: a generated data set (``data_dir``) or a folder pair."""

    name: str = "data"
    data_dir: Optional[str] = None
    images_dir: Optional[str] = None
    masks_dir: Optional[str] = None
    weight: float = 1.0               # its share of the crops, relative to the other sources
    val_fraction: float = 0.1
    max_val_images: int = 40          # validated on during training (calibration uses all)
    real: bool = False                # photos of real surfaces with hand-drawn labels
    # A tactile data set's views past the part's edge (its parts/) neither trained on nor scored;
    # False: labelled no crack, as the masks have them.
    ignore_off_part: bool = False

    def metric(self) -> str:
        """The score this source contributes to checkpoint choice and calibration."""
        return "tolerant_f1" if self.real else "iou"


@dataclass
class TrainConfig:
    """Everything a training run depends on."""

    kind: str = "vision"
    model: SegmentationModelConfig = field(default_factory=SegmentationModelConfig)
    sources: list[DataSource] = field(default_factory=lambda: [DataSource()])
    init_weights: Optional[str] = None
    tolerance_px: float = 2.0
    crop: CropConfig = field(default_factory=CropConfig)
    batch_size: int = 8
    steps: int = 1500
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 50
    val_every: int = 150
    checkpoint_every: int = 50
    seed: int = 0
    precision: str = "auto"
    threads: int = 0
    out_dir: str = "runs/train_vision"


def load_train_config(path: str | Path) -> TrainConfig:
    """The training config in ``path``; ``InputError`` naming the file and the key."""
    config = load_typed(TrainConfig, path, what="training config")
    problem = _config_problem(config)
    if problem:
        raise InputError(f"{path}: {problem}")
    return config


def _config_problem(config: TrainConfig) -> str:
    """``field: what is wrong`` for the first setting out of its range, "" when all are fine."""
    if config.kind not in ("vision", "tactile"):
        return f"kind: must be vision or tactile, got {config.kind!r}"
    for name in ("batch_size", "steps", "val_every", "checkpoint_every"):
        if getattr(config, name) < 1:
            return f"{name}: must be >= 1, got {getattr(config, name)}"
    for name in ("seed", "warmup_steps", "threads"):
        if getattr(config, name) < 0:
            return f"{name}: must be >= 0, got {getattr(config, name)}"
    if not config.learning_rate > 0.0:
        return f"learning_rate: must be > 0, got {config.learning_rate}"
    if not config.tolerance_px >= 0.0:
        return f"tolerance_px: must be >= 0, got {config.tolerance_px}"
    if not config.sources:
        return "sources: give at least one data source"
    if config.model.input not in MODEL_INPUTS:
        return f"model.input: must be one of {MODEL_INPUTS}, got {config.model.input!r}"
    if config.model.input == "difference" and config.kind != "tactile":
        return "model.input: difference (against a no-contact reference frame) is for tactile"
    names = [s.name for s in config.sources]
    for k, source in enumerate(config.sources):
        where = f"sources[{k}]"
        if not source.name or names.count(source.name) > 1:
            return f"{where}.name: must be a unique non-empty name, got {source.name!r}"
        folders = bool(source.images_dir) + bool(source.masks_dir)
        if bool(source.data_dir) == bool(folders) or folders == 1:
            return (f"{where}: give data_dir (a generated data set) or both images_dir and "
                    "masks_dir")
        if not 0.0 < source.val_fraction < 1.0:
            return f"{where}.val_fraction: must be in (0, 1), got {source.val_fraction}"
        if not source.weight > 0.0:
            return f"{where}.weight: must be > 0, got {source.weight}"
        if source.max_val_images < 1:
            return f"{where}.max_val_images: must be >= 1, got {source.max_val_images}"
    return crop_config_problem(config.crop)


def load_source(source: DataSource, model_input: str = "rgb") -> list[Sample]:
    """A source's samples (a generated data set's meta/ crops them to the part; with
    ``ignore_off_part`` a tactile one's parts/ marks what lies past the part's edge as ignored);
    for a model reading ``difference`` images, each image against its ``references/`` frame."""
    if source.data_dir:
        root = Path(source.data_dir)
        meta = root / "meta"
        samples = load_folder(root / "images", root / "masks", meta if meta.is_dir() else None)
    else:
        root = Path(source.images_dir).parent
        samples = load_folder(source.images_dir, source.masks_dir)
    if source.ignore_off_part:
        if not (root / "parts").is_dir():
            raise DatasetError(f"source {source.name}: ignore_off_part needs {root / 'parts'} "
                               "(make-dataset tactile run again on the data set adds it)")
        samples = [dataclasses.replace(s, ignore=read_off_part(root, s.stem)) for s in samples]
    if model_input == "difference":
        samples = [dataclasses.replace(s, rgb=difference_image(s.rgb, read_reference(root, s.stem)))
                   for s in samples]
    return samples


def split_sources(config: TrainConfig) -> dict[str, tuple[list[Sample], list[Sample]]]:
    """Every source's (train, validation) samples, split by stem with ``config.seed``: the
    training side at the model's ``input_scale`` (crops are cut from it), the validation side at
    the images' own resolution, scored as the segmenters run the model — resized to its input
    scale inside ``predict_probability`` and the probability brought back — so that checkpoints
    and the mask threshold are chosen on what the segmenters compute."""
    split = {}
    for source in config.sources:
        train_set, val_set = split_by_stem(load_source(source, config.model.input),
                                           source.val_fraction, config.seed)
        if config.model.input_scale != 1.0:
            train_set = [rescale(s, config.model.input_scale) for s in train_set]
        split[source.name] = (train_set, val_set)
    return split


def write_split(split: dict[str, tuple[list[Sample], list[Sample]]], folder: Path) -> None:
    """``<source>_train.txt`` and ``<source>_val.txt``: the stems on each side, one per line."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, (train_set, val_set) in split.items():
        for side, samples in (("train", train_set), ("val", val_set)):
            (folder / f"{name}_{side}.txt").write_text("".join(f"{s.stem}\n" for s in samples))


def _learning_rate(config: TrainConfig, step: int) -> float:
    """Linear warm-up, then cosine decay to 2 % of the peak."""
    # Plain floats: a numpy scalar in the optimiser's state would make the checkpoint unloadable
    # with ``torch.load(weights_only=True)``.
    if step < config.warmup_steps:
        return float(config.learning_rate * (step + 1) / config.warmup_steps)
    progress = (step - config.warmup_steps) / max(config.steps - config.warmup_steps, 1)
    return float(config.learning_rate *
                 (0.02 + 0.98 * 0.5 * (1 + np.cos(np.pi * min(progress, 1.0)))))


def threshold_counts(model: torch.nn.Module, samples: list[Sample], autocast_dtype,
                     input_scale: float, tolerance_px: float) -> np.ndarray:
    """Pooled ``metrics.segmentation_counts`` of ``samples``, one row per
    ``metrics.THRESHOLD_CANDIDATES`` entry: (thresholds, ``COUNT_NAMES``)."""
    counts = np.zeros((len(metrics.THRESHOLD_CANDIDATES), len(metrics.COUNT_NAMES)), np.int64)
    with torch.no_grad():
        for s in samples:
            probability = predict_probability(model, s.rgb, autocast_dtype, input_scale)
            near = metrics.within(s.mask, tolerance_px)
            for i, t in enumerate(metrics.THRESHOLD_CANDIDATES):
                counts[i] += metrics.segmentation_counts(s.scored(probability > t), s.mask,
                                                         tolerance_px, near)
    return counts


def score_sources(model: torch.nn.Module, val_sets: dict[str, list[Sample]],
                  sources: list[DataSource], autocast_dtype, input_scale: float,
                  tolerance_px: float) -> dict:
    """The stated score of ``model`` on the validation sets: at the candidate threshold where it
    is highest, the mean over the sources of each one's ``DataSource.metric``. Returns
    ``{"score", "threshold", "by_threshold": {t: score}, "sources": {name: scores}}``."""
    was_training = model.training
    model.eval()
    per_source = {s.name: threshold_counts(model, val_sets[s.name], autocast_dtype, input_scale,
                                           tolerance_px) for s in sources}
    model.train(was_training)
    by_threshold = {}
    for i, t in enumerate(metrics.THRESHOLD_CANDIDATES):
        by_threshold[t] = float(np.mean([metrics.scores_from_counts(per_source[s.name][i])
                                         [s.metric()] for s in sources]))
    best = max(by_threshold, key=by_threshold.get)
    i = metrics.THRESHOLD_CANDIDATES.index(best)
    return {"score": by_threshold[best], "threshold": best, "by_threshold": by_threshold,
            "sources": {s.name: metrics.scores_from_counts(per_source[s.name][i])
                        for s in sources}}


def calibration_sources(config: TrainConfig) -> list[DataSource]:
    """The sources the mask threshold is chosen on: the real ones when there are any."""
    real = [s for s in config.sources if s.real]
    return real or list(config.sources)


def _best_threshold(model, config: TrainConfig, sources: list[DataSource], input_scale: float
                    ) -> tuple[dict, int]:
    """``score_sources`` on the whole validation split of ``sources``, and its image count."""
    split = split_sources(dataclasses.replace(config, sources=sources))
    result = score_sources(model, {name: val for name, (_, val) in split.items()}, sources,
                           resolve_precision(config.precision), input_scale, config.tolerance_px)
    return result, sum(len(val) for _, val in split.values())


def calibrate_threshold(weights_path: str | Path, config: TrainConfig) -> float:
    """Sets the weights file's mask threshold to the best one (``score_sources``) on the whole
    validation split of ``calibration_sources`` — the same split training used, never the test
    structures — and rewrites the file. With real and generated sources both, the generated
    ones' best becomes ``rendered_threshold`` (the simulation's camera); returns ``threshold``."""
    model, model_config, extra = load_weights(weights_path, config.kind)
    chosen = calibration_sources(config)
    result, images = _best_threshold(model, config, chosen, model_config.input_scale)
    extra["threshold_val_score"] = {f"{t:.2f}": round(v, 4)
                                    for t, v in result["by_threshold"].items()}
    extra["threshold_chosen_on"] = {s.name: s.metric() for s in chosen}
    extra["threshold_val_images"] = images
    rendered = [s for s in config.sources if not s.real]
    rendered_threshold = None
    if rendered and len(chosen) < len(config.sources):
        rendered_result, rendered_images = _best_threshold(model, config, rendered,
                                                           model_config.input_scale)
        rendered_threshold = rendered_result["threshold"]
        extra["rendered_threshold_val_score"] = {
            f"{t:.2f}": round(v, 4) for t, v in rendered_result["by_threshold"].items()}
        extra["rendered_threshold_chosen_on"] = {s.name: s.metric() for s in rendered}
        extra["rendered_threshold_val_images"] = rendered_images
    save_weights(model, dataclasses.replace(model_config, threshold=result["threshold"],
                                            rendered_threshold=rendered_threshold),
                 weights_path, config.kind, extra=extra)
    return result["threshold"]


def segmentation_loss(logits: torch.Tensor, labels: torch.Tensor, class_weight: torch.Tensor
                      ) -> torch.Tensor:
    """The paper's (class-weighted) cross-entropy over the labelled pixels; pixels labelled
    ``IGNORE_INDEX`` carry none."""
    return torch.nn.functional.cross_entropy(logits.float(), labels, weight=class_weight,
                                             ignore_index=IGNORE_INDEX)


def _initial_model(config: TrainConfig) -> torch.nn.Module:
    model = build_model(config.model)
    if config.init_weights:
        start, start_config, _ = load_weights(config.init_weights, config.kind)
        for name in ("encoder", "output_stride", "decoder_channels"):
            if getattr(start_config, name) != getattr(config.model, name):
                raise InputError(f"init_weights: {config.init_weights} has model.{name} "
                                 f"{getattr(start_config, name)!r}, the config "
                                 f"{getattr(config.model, name)!r}")
        model.load_state_dict(start.state_dict())
    return model


def train(config: TrainConfig) -> Path:
    problem = _config_problem(config)
    if problem:
        raise InputError(f"training config: {problem}")
    out = writable_folder(config.out_dir, "out_dir (--out)")
    (out / "config.yaml").write_text(yaml_dump_typed(config))
    torch.manual_seed(config.seed)
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    autocast_dtype = resolve_precision(config.precision)
    split = split_sources(config)
    write_split(split, out / "split")
    val_sets = {s.name: split[s.name][1][: s.max_val_images] for s in config.sources}
    sampler = CropSampler([split[s.name][0] for s in config.sources],
                          [s.weight for s in config.sources], config.crop, config.seed)

    model = _initial_model(config).train().to(memory_format=torch.channels_last)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    class_weight = torch.tensor([1.0, config.model.crack_class_weight])
    step, best_score = 0, -1.0
    checkpoint = out / "checkpoint.pt"
    if checkpoint.exists():
        state = torch.load(checkpoint, weights_only=True)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step, best_score = int(state["step"]), float(state["best_score"])
        print(f"resuming {out} at step {step} (best validation score {best_score:.3f})")
    sizes = ", ".join(f"{name} {len(t)}/{len(val_sets[name])}" for name, (t, _) in split.items())
    stated = " + ".join(f"{s.name} {s.metric()}" for s in config.sources)
    print(f"training {config.kind} {config.model.encoder} OS{config.model.output_stride} "
          f"(train/validation images: {sizes}); checkpoint score: mean of {stated}; precision "
          f"{'bfloat16' if autocast_dtype else 'float32'}")

    def save_checkpoint():
        tmp = checkpoint.with_suffix(".tmp")
        torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                    "step": step, "best_score": best_score}, tmp)
        tmp.replace(checkpoint)

    bar = tqdm(total=config.steps, initial=step, desc=f"train {config.kind}", unit="step")
    started = time.perf_counter()
    while step < config.steps:
        for group in optimizer.param_groups:
            group["lr"] = _learning_rate(config, step)
        batch = sampler.batch(step, config.batch_size)
        images = batch.images.contiguous(memory_format=torch.channels_last)
        with torch.autocast("cpu", dtype=autocast_dtype or torch.bfloat16,
                            enabled=autocast_dtype is not None):
            logits = model(images)
        loss = segmentation_loss(logits, batch.labels, class_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        step += 1
        bar.update()
        bar.set_postfix(loss=f"{loss.item():.3f}", best=f"{max(best_score, 0):.3f}")
        if step % config.val_every == 0 or step == config.steps:
            scores = score_sources(model, val_sets, config.sources, autocast_dtype,
                                   config.model.input_scale, config.tolerance_px)
            record = {"step": step, "loss": round(loss.item(), 5),
                      "wall_s": round(time.perf_counter() - started, 1),
                      "score": round(scores["score"], 5), "threshold": scores["threshold"],
                      "sources": {name: {k: round(v, 5) for k, v in r.items()}
                                  for name, r in scores["sources"].items()}}
            with open(out / "log.jsonl", "a") as log:
                log.write(json.dumps(record) + "\n")
            if scores["score"] > best_score:
                best_score = scores["score"]
                save_weights(model, config.model, out / "best.safetensors", config.kind,
                             extra={"step": step, "val": record,
                                    "train_images": {n: len(t) for n, (t, _) in split.items()},
                                    "val_images": {n: len(v) for n, v in val_sets.items()}})
            parts = ", ".join(f"{name} {r['iou']:.3f} IoU / {r['tolerant_f1']:.3f} tol-F1"
                              for name, r in scores["sources"].items())
            bar.write(f"step {step}: score {scores['score']:.3f} at {scores['threshold']:.2f} "
                      f"({parts}; best {best_score:.3f})")
        if step % config.checkpoint_every == 0 or step == config.steps:
            save_checkpoint()
    bar.close()
    best = out / "best.safetensors"
    threshold = calibrate_threshold(best, config)
    on = ", ".join(s.name for s in calibration_sources(config))
    rendered = load_weights(best, config.kind)[1].rendered_threshold
    print(f"mask threshold {threshold:.2f} (best validation score on {on} of "
          f"{metrics.THRESHOLD_CANDIDATES[0]}–{metrics.THRESHOLD_CANDIDATES[-1]})"
          + ("" if rendered is None else f"; for rendered images {rendered:.2f}"))
    return best


def with_overrides(config: TrainConfig, **changes) -> TrainConfig:
    """The config with the given non-None fields replaced (command-line overrides)."""
    return dataclasses.replace(config, **{k: v for k, v in changes.items() if v is not None})


def with_data(config: TrainConfig, data: str | None = None, images: str | None = None,
              masks: str | None = None) -> TrainConfig:
    """Command-line data overrides: ``data`` replaces the folder of the generated sources;
    ``images`` + ``masks`` replace all sources with that one folder pair (a user's real set,
    validated on its tolerant F1), split with the first source's ``val_fraction``."""
    if bool(images) != bool(masks):
        raise InputError("--images and --masks: give both (a real data set's image and mask "
                         "folders, same file stems)")
    sources = config.sources
    if images:
        sources = [DataSource(name="folder", images_dir=images, masks_dir=masks,
                              val_fraction=sources[0].val_fraction,
                              max_val_images=sources[0].max_val_images, real=True)]
    if data:
        if not any(s.data_dir for s in sources):
            raise InputError("--data: the config has no generated data set source to replace")
        sources = [dataclasses.replace(s, data_dir=data) if s.data_dir else s for s in sources]
    return dataclasses.replace(config, sources=sources)
