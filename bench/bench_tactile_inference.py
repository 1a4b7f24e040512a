"""Tactile segmenter inference speed on one 640×480 GelSight frame (run at the model's
``input_scale``: 320×240 for the shipped one), on one core by default.

    .venv/bin/python bench/bench_tactile_inference.py [--weights PATH] [--repeats 30]
        [--threads 1] [--precision auto|float32|bfloat16]

Times ``TactileSegmentation.segment`` — the whole per-frame path: the difference against the
no-contact reference for a model that reads one, the resize, the network, the threshold — on a
synthesised frame of a 1 mm gap, with the frozen network the pipeline runs
(``vision.model.InferenceNetwork``) and, alternating with it so both see the same machine, the
eager module it was frozen from. Prints JSON with the medians and quartiles after two warm-up
calls each, their ratio, the precision, the input the model reads and the torch thread count.
"""

import argparse
import json
import platform
import time

import numpy as np
import torch

from drake_crack.station.gelsight import GELSIGHT
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS, TactileSegmentation


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--weights", default=str(DEFAULT_TACTILE_WEIGHTS))
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--precision", default="auto")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    segmentation = TactileSegmentation(args.weights, precision=args.precision)
    shape = (GELSIGHT.image_height_px, GELSIGHT.image_width_px)
    height_map_m = np.full(shape, 3e-4, np.float32)
    height_map_m[220:265] = 0.0
    renderer = TactileRenderer()
    frame = renderer.render(height_map_m, np.random.default_rng(0))
    reference = renderer.render(np.zeros(shape, np.float32), np.random.default_rng(1))
    eager = TactileSegmentation(args.weights, precision=args.precision)
    eager.network = eager.network.module
    times: dict[str, list[float]] = {"frozen": [], "eager": []}
    for i in range(args.repeats + 2):
        for name, which in (("frozen", segmentation), ("eager", eager)):
            start = time.perf_counter()
            which.segment(frame, reference)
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
                      "threads": torch.get_num_threads(),
                      "machine": platform.processor() or platform.machine()}))


if __name__ == "__main__":
    main()
