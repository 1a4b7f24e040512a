"""``drake-crack eval tactile``: the tactile segmenter on the held-out structures of the tactile
data set (``test/``, split by structure): IoU of the crack class and true-positive rate (the share
of crack pixels found), pooled over the images — the paper's Table I — over the whole view and,
where the data set has ``parts/``, on the part alone (a view past the part's edge looks like a
crack's one wall; the inspection tells them apart by the part's outline, not the network; the
true crack pixels are all on the part, so only IoU differs). A missing ``test/`` is
rendered first (it is deterministic); a split folder given for the data set's root is refused,
so neither a training split is scored as held out nor a new set rendered inside it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drake_crack.scenario import WideGapConfig
from drake_crack.tactile.dataset import TactileDatasetParams, make_tactile_dataset
from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS, TactileSegmentation
from drake_crack.vision import metrics
from drake_crack.vision.data import find_pairs, read_off_part, read_reference
from drake_crack.vision.errors import DatasetError
from drake_crack.vision.evaluate import overlay


def true_positive_rate(pred: np.ndarray, truth: np.ndarray) -> float:
    """TP / (TP + FN): the share of true crack pixels predicted crack (1.0 without any)."""
    pred, truth = np.asarray(pred, bool), np.asarray(truth, bool)
    return 1.0 if not truth.any() else float((pred & truth).sum() / truth.sum())


def evaluate_tactile(weights: str | Path = DEFAULT_TACTILE_WEIGHTS,
                     data_dir: str | Path = "data/tactile",
                     out_dir: str | Path | None = "runs/eval_tactile",
                     overlays: int = 12,
                     dataset: TactileDatasetParams = TactileDatasetParams(),
                     wide_gaps: WideGapConfig | None = None) -> dict:
    """Table I of ``weights`` on ``data_dir``/test (rendered with ``dataset`` when missing), the
    segmentation's masks with the wide gaps ``wide_gaps`` finds (``tactile.wide_gap``)."""
    if (Path(data_dir) / "images").is_dir():
        raise DatasetError(f"--data {data_dir}: holds images/, so it is one split of a data set; "
                           f"give the data set's folder (the one with test/), "
                           f"e.g. {Path(data_dir).parent}")
    wide_gaps = wide_gaps if wide_gaps is not None else WideGapConfig()
    segmentation = TactileSegmentation(weights, wide_gaps=wide_gaps)
    test = Path(data_dir) / "test"
    if not (test / "images").is_dir():
        print(f"{test} not found: rendering the held-out structures of the tactile data set "
              f"there (deterministic; `drake-crack make-dataset tactile --out {data_dir}` makes "
              "the training ones too)")
        make_tactile_dataset(data_dir, dataset, splits=("test",))
    pairs = find_pairs(test / "images", test / "masks")
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    preds, truths, on_part, per_image = [], [], [], []
    for k, (stem, image_path, mask_path) in enumerate(tqdm(pairs, desc="eval tactile",
                                                            unit="img")):
        rgb = cv2.cvtColor(cv2.imread(str(image_path)), cv2.COLOR_BGR2RGB)
        truth = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE) > 0
        pred = segmentation.segment(rgb, read_reference(test, stem)
                                    if segmentation.input == "difference" else None)
        off_part = read_off_part(test, stem)
        preds.append(pred.ravel())
        truths.append(truth.ravel())
        if off_part is not None:
            on_part.append((pred & ~off_part).ravel())
        per_image.append({"stem": stem, "iou": metrics.iou(pred, truth),
                          "tp_rate": true_positive_rate(pred, truth),
                          "crack_fraction_true": float(truth.mean()),
                          "crack_fraction_pred": float(pred.mean())})
        if out is not None and k < overlays:
            cv2.imwrite(str(out / f"{stem}.png"), overlay(rgb, pred, truth, np.zeros_like(truth)))
    pred, truth = np.concatenate(preds), np.concatenate(truths)
    result = {"weights": str(weights), "wide_gaps": dataclasses.asdict(wide_gaps),
              "test_images": len(pairs),
              "iou": metrics.iou(pred, truth), "tp_rate": true_positive_rate(pred, truth),
              "pix_acc": metrics.pixel_accuracy(pred, truth), "per_image": per_image}
    if on_part:
        pred_on_part = np.concatenate(on_part)
        result["on_part"] = {"iou": metrics.iou(pred_on_part, truth),
                             "tp_rate": true_positive_rate(pred_on_part, truth)}
    if out is not None:
        (out / "eval_tactile.json").write_text(json.dumps(result, indent=1))
    return result


def format_table(result: dict) -> str:
    on_part = result.get("on_part")
    return (f"tactile segmentation on {result['test_images']} held-out images: "
            f"IoU {result['iou']:.3f}, TP {100 * result['tp_rate']:.2f} %, "
            f"pixAcc {result['pix_acc']:.3f}"
            + ("" if on_part is None else f"; on the part IoU {on_part['iou']:.3f}")
            + "  (paper, ResNet-101 @256: IoU 0.97, TP 98.87 %)")
