"""Visual segmenter inference speed on one 1280×720 image (the default camera's), on this
machine's cores.

    .venv/bin/python bench/bench_vision_inference.py [--weights PATH] [--repeats 10]
        [--precision auto|float32|bfloat16]

Prints JSON with the median and quartiles after one warm-up call, the precision used and the
torch thread count. The weights decide nothing about speed, only the architecture does.
"""

import argparse
import json
import platform
import time

import numpy as np
import torch

from drake_crack.vision.model import load_network, predict_probability, resolve_precision
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--weights", default=str(DEFAULT_VISION_WEIGHTS))
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--precision", default="auto")
    args = parser.parse_args()
    model, config, _ = load_network(args.weights, "vision")
    autocast = resolve_precision(args.precision)
    rgb = np.random.default_rng(0).integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    predict_probability(model, rgb, autocast)
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        predict_probability(model, rgb, autocast)
        times.append(time.perf_counter() - start)
    q1, median, q3 = np.percentile(times, [25, 50, 75])
    print(json.dumps({"benchmark": "vision inference 1280x720", "model": config.__dict__,
                      "precision": "bfloat16" if autocast else "float32",
                      "repeats": args.repeats, "median_s": round(median, 3),
                      "q1_s": round(q1, 3), "q3_s": round(q3, 3),
                      "threads": torch.get_num_threads(),
                      "machine": platform.processor() or platform.machine()}))


if __name__ == "__main__":
    main()
