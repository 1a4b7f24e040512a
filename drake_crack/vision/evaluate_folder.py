"""``drake-crack eval vision|tactile --images DIR --masks DIR``: a segmenter on any labelled
folder — real photos above all, where no renderer knows the truth.

Pairs images and masks by stem (any of PNG/JPG; crack where the mask is > 0) and reports, pooled
over the images, pixel IoU, F1, precision and recall and the crack benchmarks' tolerant
precision, recall and F1 (``metrics.segmentation_counts``: within ``tolerance_px``). Two rows: at
the weights' calibrated threshold, and at the candidate threshold with the best tolerant F1 on
these very images — marked ``oracle``, an upper bound, never a figure to quote as the model's.
Each image gets an overlay: tolerant hits green, predictions farther than the tolerance from any
label red, labels farther than it from any prediction blue.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drake_crack.errors import writable_folder
from drake_crack.station.gelsight_variation import difference_image
from drake_crack.vision import metrics
from drake_crack.vision.data import find_pairs, load_sample, read_reference
from drake_crack.vision.errors import DatasetError
from drake_crack.vision.model import load_network, predict_probability, resolve_precision


def read_stems(path: str | Path) -> set[str]:
    """The stems listed in a text file, one per line (a training run's ``split/<source>_val.txt``)."""
    path = Path(path)
    try:
        stems = {line.strip() for line in path.read_text().splitlines() if line.strip()}
    except OSError as e:
        raise DatasetError(f"--stems: cannot read {path} ({e.strerror})") from None
    if not stems:
        raise DatasetError(f"--stems: {path} lists no stems")
    return stems


def tolerant_overlay(rgb: np.ndarray, pred: np.ndarray, truth: np.ndarray,
                     tolerance_px: float) -> np.ndarray:
    """BGR picture: predictions within the tolerance of a label green, other predictions red,
    labels not within the tolerance of a prediction blue."""
    image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    near_truth = metrics.within(truth, tolerance_px)
    near_pred = metrics.within(pred, tolerance_px)
    image[truth & ~near_pred] = (255, 80, 0)
    image[pred & near_truth] = (0, 200, 0)
    image[pred & ~near_truth] = (0, 0, 255)
    return image


def _row(counts: np.ndarray, threshold: float, oracle: bool) -> dict:
    return {"threshold": threshold, "oracle": oracle,
            **{k: round(v, 4) for k, v in metrics.scores_from_counts(counts).items()}}


def evaluate_folder(weights: str | Path, images_dir: str | Path, masks_dir: str | Path,
                    kind: str = "vision", tolerance_px: float = 2.0,
                    out_dir: str | Path | None = None, stems: set[str] | None = None,
                    precision: str = "auto") -> dict:
    """Scores ``weights`` (of ``kind``) on the labelled folder pair; with ``out_dir``, writes
    ``eval_<kind>_folder.json`` and one overlay per image there. A model whose card says
    ``input: difference`` reads each image against its no-contact frame, ``references/<stem>.png``
    beside the images folder (the layout training reads)."""
    if not tolerance_px >= 0.0:
        raise DatasetError(f"--tolerance-px: must be >= 0, got {tolerance_px}")
    model, config, _ = load_network(weights, kind)
    autocast = resolve_precision(precision)
    pairs = find_pairs(Path(images_dir), Path(masks_dir), stems)
    out = writable_folder(out_dir) if out_dir is not None else None
    candidates = metrics.THRESHOLD_CANDIDATES
    counts = np.zeros((len(candidates), len(metrics.COUNT_NAMES)), np.int64)
    at_calibrated = np.zeros(len(metrics.COUNT_NAMES), np.int64)
    per_image = []
    for stem, image_path, mask_path in tqdm(pairs, desc=f"eval {kind} folder", unit="img"):
        sample = load_sample(stem, image_path, mask_path, None)
        rgb = (difference_image(sample.rgb, read_reference(Path(images_dir).parent, stem))
               if config.input == "difference" else sample.rgb)
        probability = predict_probability(model, rgb, autocast, config.input_scale)
        near = metrics.within(sample.mask, tolerance_px)
        for i, t in enumerate(candidates):
            counts[i] += metrics.segmentation_counts(probability > t, sample.mask,
                                                     tolerance_px, near)
        pred = probability > config.threshold
        image_counts = metrics.segmentation_counts(pred, sample.mask, tolerance_px, near)
        at_calibrated += image_counts
        scores = metrics.scores_from_counts(image_counts)
        per_image.append({"stem": stem, "iou": round(scores["iou"], 4),
                          "tolerant_f1": round(scores["tolerant_f1"], 4),
                          "crack_fraction_true": round(float(sample.mask.mean()), 5),
                          "crack_fraction_pred": round(float(pred.mean()), 5)})
        if out is not None:
            cv2.imwrite(str(out / f"{stem}.png"),
                        tolerant_overlay(sample.rgb, pred, sample.mask, tolerance_px))
    tolerant_f1 = [metrics.scores_from_counts(c)["tolerant_f1"] for c in counts]
    best = int(np.argmax(tolerant_f1))
    result = {"weights": str(weights), "kind": kind, "images_dir": str(images_dir),
              "masks_dir": str(masks_dir), "images": len(pairs), "tolerance_px": tolerance_px,
              "calibrated": _row(at_calibrated, float(config.threshold), oracle=False),
              "oracle": _row(counts[best], candidates[best], oracle=True),
              "per_image": per_image}
    if out is not None:
        (out / f"eval_{kind}_folder.json").write_text(json.dumps(result, indent=1))
    return result


def format_folder_table(result: dict) -> str:
    lines = [f"{result['kind']} segmentation on {result['images']} images of "
             f"{result['images_dir']} (tolerance {result['tolerance_px']:g} px)",
             "threshold          IoU    F1     prec   recall  tol-P  tol-R  tol-F1",
             "-----------------  -----  -----  -----  ------  -----  -----  ------"]
    for key, label in (("calibrated", "calibrated"), ("oracle", "best (oracle)")):
        r = result[key]
        lines.append(f"{label:13s} {r['threshold']:.2f}  {r['iou']:.3f}  {r['f1']:.3f}  "
                     f"{r['precision']:.3f}  {r['recall']:.3f}   {r['tolerant_precision']:.3f}  "
                     f"{r['tolerant_recall']:.3f}  {r['tolerant_f1']:.3f}")
    return "\n".join(lines)
