"""``drake-crack eval vision``: the visual segmenter on the 10 default structures × 3 camera views
(the paper's 3 test images per object), separately for the structures without painted fakes
(s01–s05) and with them (s06–s10): the first two rows of the paper's Table II.

Metrics (``drake_crack.vision.metrics``): pixel accuracy inside the structure's top face, crack IoU
and F1 over the whole image, pooled over a group's images; with fakes also the share of painted-fake
pixels predicted as crack — the false positives touch has to remove. The test views use the default
scenario's lighting and sensor noise; the training data never contains these structures.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drake_crack.scenario import Scenario, load_scenario
from drake_crack.station.capture import capture_rgbd
from drake_crack.structures.spec import DEFAULT_NAMES, resolve_spec
from drake_crack.vision import metrics
from drake_crack.vision.labels import camera_labels
from drake_crack.vision.model import load_network, predict_probability, resolve_precision
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS

# Camera position and look-at offsets (m) of the three test views from the scenario's camera.
EVAL_VIEWS = (
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((-0.035, 0.025, 0.015), (0.005, -0.005, 0.0)),
    ((0.03, -0.03, -0.015), (-0.005, 0.005, 0.0)),
)


def view_scenario(base: Scenario, structure: str, view: int) -> Scenario:
    s = copy.deepcopy(base)
    s.structure.spec = structure
    s.random_seed = base.random_seed + view
    dp, dl = EVAL_VIEWS[view]
    s.camera.position_m = (np.asarray(s.camera.position_m) + dp).tolist()
    s.camera.look_at_m = (np.asarray(s.camera.look_at_m) + dl).tolist()
    return s


def overlay(rgb: np.ndarray, pred: np.ndarray, truth: np.ndarray, fake: np.ndarray) -> np.ndarray:
    """BGR picture: true positives green, false positives red, missed cracks blue, fakes outlined
    yellow."""
    image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    image[pred & truth] = (0, 200, 0)
    image[pred & ~truth] = (0, 0, 255)
    image[~pred & truth] = (255, 80, 0)
    contours, _ = cv2.findContours(fake.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(image, contours, -1, (0, 220, 255), 1)
    return image


def _group_scores(items: list[dict]) -> dict:
    pred = np.concatenate([i["pred"].ravel() for i in items])
    truth = np.concatenate([i["truth"].ravel() for i in items])
    roi = np.concatenate([i["roi"].ravel() for i in items])
    fake = np.concatenate([i["fake"].ravel() for i in items])
    scores = {"images": len(items), "pix_acc": metrics.pixel_accuracy(pred, truth, roi),
              "iou": metrics.iou(pred, truth), "f1": metrics.f1(pred, truth),
              "mean_image_iou": float(np.mean([metrics.iou(i["pred"], i["truth"])
                                               for i in items]))}
    if fake.any():
        scores["fake_pixels_predicted_crack"] = metrics.share_predicted(pred, fake)
        scores["iou_excluding_fakes"] = metrics.iou(pred & ~fake, truth)
    return scores


def evaluate_vision(weights: str | Path = DEFAULT_VISION_WEIGHTS, scenario_path: str | None = None,
                    out_dir: str | Path | None = "runs/eval_vision",
                    structures: tuple[str, ...] = DEFAULT_NAMES, precision: str = "auto") -> dict:
    model, config, _ = load_network(weights, "vision")
    autocast = resolve_precision(precision)
    base = load_scenario(scenario_path)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    groups: dict[str, list[dict]] = {"without_fakes": [], "with_fakes": []}
    per_image = []
    jobs = [(name, view) for name in structures for view in range(len(EVAL_VIEWS))]
    for name, view in tqdm(jobs, desc="eval vision", unit="img"):
        capture = capture_rgbd(view_scenario(base, name, view), with_depth=False)
        labels = camera_labels(capture.info, capture.rgb.shape[:2])
        pred = (predict_probability(model, capture.rgb, autocast, config.input_scale) >
                config.threshold_for(rendered=True))
        item = {"pred": pred, "truth": labels.real, "roi": labels.part, "fake": labels.fake}
        groups["with_fakes" if resolve_spec(name).has_fakes else "without_fakes"].append(item)
        per_image.append({"structure": name, "view": view,
                          "iou": metrics.iou(pred, labels.real),
                          "pix_acc": metrics.pixel_accuracy(pred, labels.real, labels.part)})
        if out is not None:
            cv2.imwrite(str(out / f"{name}_view{view}.png"),
                        overlay(capture.rgb, pred, labels.real, labels.fake))
    result = {"weights": str(weights), "model": config.__dict__,
              "groups": {k: _group_scores(v) for k, v in groups.items() if v},
              "per_image": per_image}
    if out is not None:
        (out / "eval_vision.json").write_text(json.dumps(result, indent=1))
    return result


def format_table(result: dict) -> str:
    """The paper's Table II rows, as text."""
    lines = ["modality  fakes  images  pixAcc   IoU    F1    fake px → crack",
             "--------  -----  ------  ------  -----  -----  ---------------"]
    for key, label in (("without_fakes", "no "), ("with_fakes", "yes")):
        g = result["groups"].get(key)
        if g is None:
            continue
        fake = g.get("fake_pixels_predicted_crack")
        fake_text = f"{100 * fake:.1f} %" if fake is not None else "—"
        lines.append(f"vision    {label}    {g['images']:6d}  {g['pix_acc']:.3f}  {g['iou']:.3f}  "
                     f"{g['f1']:.3f}  {fake_text}")
    return "\n".join(lines)
