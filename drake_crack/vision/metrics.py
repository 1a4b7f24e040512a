"""Segmentation metrics on boolean masks (pure functions).

``pixel_accuracy`` is the share of pixels labelled correctly inside a region of interest (the
structure's top face by default in evaluation: over the whole image a model that says "no crack"
everywhere would score 0.99). ``iou`` and ``f1`` are of the crack class over the whole image, so
false positives on the table count.
"""

from __future__ import annotations

import numpy as np


def _check(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, truth = np.asarray(pred, bool), np.asarray(truth, bool)
    if pred.shape != truth.shape:
        raise ValueError(f"prediction shape {pred.shape} differs from truth shape {truth.shape}")
    return pred, truth


def pixel_accuracy(pred: np.ndarray, truth: np.ndarray, roi: np.ndarray | None = None) -> float:
    pred, truth = _check(pred, truth)
    region = np.ones_like(truth) if roi is None else np.asarray(roi, bool)
    return float((pred == truth)[region].mean())


def iou(pred: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of the crack class; 1.0 when both are empty."""
    pred, truth = _check(pred, truth)
    union = np.logical_or(pred, truth).sum()
    return 1.0 if union == 0 else float(np.logical_and(pred, truth).sum() / union)


def f1(pred: np.ndarray, truth: np.ndarray) -> float:
    pred, truth = _check(pred, truth)
    total = pred.sum() + truth.sum()
    return 1.0 if total == 0 else float(2 * np.logical_and(pred, truth).sum() / total)


def share_predicted(pred: np.ndarray, region: np.ndarray) -> float:
    """Share of a region's pixels predicted as crack (e.g. painted fakes); NaN for an empty one."""
    pred, region = _check(pred, region)
    return float("nan") if not region.any() else float(pred[region].mean())
