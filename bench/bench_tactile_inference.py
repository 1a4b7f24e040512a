"""Tactile segmenter inference speed on one 640×480 GelSight frame (run at the model's
``input_scale``: 320×240 for the shipped one), on one core by default.

    .venv/bin/python bench/bench_tactile_inference.py [--weights PATH] [--repeats 30]
        [--threads 1] [--precision auto|float32|bfloat16]

Times ``TactileSegmentation.segment`` with the wide-gap finder off — the network's per-frame
path: the difference against the no-contact reference for a model that reads one, the resize,
the network, the threshold — on a synthesised frame of a 1 mm gap, with the frozen network the
pipeline runs (``vision.model.InferenceNetwork``) and, alternating with it so both see the same
machine, the eager module it was frozen from; and, in the same loop, the wide-gap finder
(``tactile.wide_gap.find_wide_gaps``, which ``segment`` adds) on that frame's difference against
the reference and on a 6 mm gap's. Prints JSON with the medians and quartiles after two warm-up
calls each, the frozen/eager ratio, the precision, the input the model reads and the torch and
OpenCV thread counts.
"""

import argparse
import json
import platform
import time

import cv2
import numpy as np
import torch

from drake_crack.scenario import WideGapConfig
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.station.gelsight_variation import difference_image
from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS, TactileSegmentation
from drake_crack.tactile.wide_gap import find_wide_gaps


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--weights", default=str(DEFAULT_TACTILE_WEIGHTS))
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--precision", default="auto")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    network_only = WideGapConfig(enabled=False)
    segmentation = TactileSegmentation(args.weights, precision=args.precision,
                                       wide_gaps=network_only)
    shape = (GELSIGHT.image_height_px, GELSIGHT.image_width_px)
    renderer = TactileRenderer()

    def gap_frame(rows: slice) -> np.ndarray:
        height_map_m = np.full(shape, 3e-4, np.float32)
        height_map_m[rows] = 0.0
        return renderer.render(height_map_m, np.random.default_rng(0))

    frame, wide_frame = gap_frame(slice(220, 265)), gap_frame(slice(103, 377))
    reference = renderer.render(np.zeros(shape, np.float32), np.random.default_rng(1))
    eager = TactileSegmentation(args.weights, precision=args.precision, wide_gaps=network_only)
    eager.network = eager.network.module
    calls = {"frozen": lambda: segmentation.segment(frame, reference),
             "eager": lambda: eager.segment(frame, reference),
             "wide_gap_1mm": lambda: find_wide_gaps(difference_image(frame, reference),
                                                    WideGapConfig()).gaps,
             "wide_gap_6mm": lambda: find_wide_gaps(difference_image(wide_frame, reference),
                                                    WideGapConfig()).gaps}
    times: dict[str, list[float]] = {name: [] for name in calls}
    for i in range(args.repeats + 2):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            if i >= 2:
                times[name].append(time.perf_counter() - start)
    q1, median, q3 = np.percentile(times["frozen"], [25, 50, 75])
    eq1, emedian, eq3 = np.percentile(times["eager"], [25, 50, 75])
    print(json.dumps({"benchmark": "tactile inference 640x480", "weights": args.weights,
                      "input": segmentation.input, "input_scale": segmentation.input_scale,
                      "precision": "bfloat16" if segmentation.autocast else "float32",
                      "repeats": args.repeats, "median_ms": round(1e3 * median, 1),
                      "q1_ms": round(1e3 * q1, 1), "q3_ms": round(1e3 * q3, 1),
                      "eager_median_ms": round(1e3 * emedian, 1),
                      "eager_q1_ms": round(1e3 * eq1, 1), "eager_q3_ms": round(1e3 * eq3, 1),
                      "frozen_over_eager": round(median / emedian, 3),
                      **{f"{name}_median_ms": round(1e3 * float(np.median(times[name])), 1)
                         for name in ("wide_gap_1mm", "wide_gap_6mm")},
                      "threads": torch.get_num_threads(), "opencv_threads": cv2.getNumThreads(),
                      "machine": platform.processor() or platform.machine()}))


if __name__ == "__main__":
    main()
