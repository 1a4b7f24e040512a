"""Contact planning speed: a 1280×720 mask with 5 cracks (straight, curved, branched, crossing,
closed loop) over a noisy, quantised D435i-like depth image of a table 0.33 m away.

    .venv/bin/python bench/bench_planning.py [--repeats 20]

Prints JSON: median and quartiles after a warm-up call.
"""

import argparse
import json
import platform
import time

import cv2
import numpy as np
import torch
from pydrake.math import RigidTransform, RotationMatrix

from drake_crack.planning.contacts import plan_contacts
from drake_crack.scenario import PlannerConfig

H, W = 720, 1280
K = np.array([[920.0, 0, 639.5], [0, 920.0, 359.5], [0, 0, 1]])
X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.33])


def five_crack_mask() -> np.ndarray:
    mask = np.zeros((H, W), np.uint8)
    cv2.line(mask, (150, 120), (450, 160), 1, 4)
    curve = np.array([[500 + 4 * i, int(140 + 40 * np.sin(i / 12))] for i in range(120)])
    cv2.polylines(mask, [curve.astype(np.int32)], False, 1, 3)
    for end in ((300, 300), (180, 520), (420, 540)):
        cv2.line(mask, (300, 420), end, 1, 4)
    cv2.line(mask, (700, 330), (1000, 630), 1, 3)
    cv2.line(mask, (700, 630), (1000, 330), 1, 3)
    cv2.circle(mask, (1130, 480), 90, 1, 3)
    return mask > 0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    depth = 0.33 + rng.normal(0, 0.0004, (H, W))
    depth = (np.round(depth / 0.001) * 0.001).astype(np.float32)
    depth[rng.random((H, W)) < 0.01] = np.nan
    mask = five_crack_mask()
    plan = plan_contacts(mask, depth, K, X_WC, PlannerConfig())
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        plan_contacts(mask, depth, K, X_WC, PlannerConfig())
        times.append(time.perf_counter() - start)
    q1, median, q3 = np.percentile(times, [25, 50, 75])
    print(json.dumps({"benchmark": "plan_contacts 1280x720, 5 cracks", "repeats": args.repeats,
                      "median_ms": round(1e3 * median, 1), "q1_ms": round(1e3 * q1, 1),
                      "q3_ms": round(1e3 * q3, 1), "contacts": len(plan.contacts),
                      "edges": len(plan.edges), "threads": torch.get_num_threads(),
                      "machine": platform.processor() or platform.machine()}))


if __name__ == "__main__":
    main()
