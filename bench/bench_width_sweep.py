"""The inspection across crack widths (issue 25): one crack per part, from a 0.2 mm hairline to an
8 mm open crack, each on three seeds, the active method and the passive baseline.

    .venv/bin/python bench/bench_width_sweep.py [--widths-mm 0.2 0.5 1 2 3 5 8]
        [--seeds 0 1 2] [--specs runs/width_specs] [--out runs/bench_width] [--workers 2]
        [--tactile-weights PATH] [--vision-weights PATH] [--passive-widths-mm W ...]
        [--passive-seeds S ...]

Writes one spec per width (``width_<w>mm.yaml``: a 100 mm crack of constant width with two
bends, on a 150 × 100 × 12 mm part, no painted fakes; depth twice the width, at least 6 mm,
cut through from 6 mm), runs ``drake-crack bench --structures SPECS`` on them (resumable:
finished runs are kept; the passive scan at every width, or at ``--passive-widths-mm``, on
the first seed or on ``--passive-seeds``) and prints per width
the medians over the seeds: vision IoU, the active method's coverage, mean and max distance,
width error and touches; the passive baseline's mean, max and coverage (medians over the seeds it
ran on); with the issue's targets
(coverage ≥ 0.95, active mean ≤ 0.15 mm from 0.3 to 8 mm; width error ≤ 0.05 mm or 5 %,
whichever is larger). Noise and calibration are the scenario's defaults
(``diagrams/sim_default.yaml``).
"""

import argparse
from pathlib import Path
from statistics import median

import yaml

from drake_crack.evaluation.bench import run_bench
from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS

PART_M = (0.15, 0.10, 0.012)
CENTRELINE_M = ((-0.05, -0.012), (-0.015, 0.006), (0.02, -0.004), (0.05, 0.01))
MIN_DEPTH_M = 0.006
DEPTH_PER_WIDTH = 2.0
TARGET_COVERAGE, TARGET_MEAN_MM = 0.95, 0.15
TARGET_WIDTHS_MM = (0.3, 8.0)
TARGET_WIDTH_ERROR_MM, TARGET_WIDTH_ERROR_SHARE = 0.05, 0.05


def spec_name(width_mm: float) -> str:
    return f"width_{width_mm:g}mm".replace(".", "p")


def width_spec(width_mm: float) -> dict:
    width_m = width_mm / 1000.0
    depth_m = min(PART_M[2], max(MIN_DEPTH_M, DEPTH_PER_WIDTH * width_m))
    return {"name": spec_name(width_mm), "size": list(PART_M), "color": [0.74, 0.72, 0.69],
            "cracks": [{"points": [list(p) for p in CENTRELINE_M], "width": width_m,
                        "depth": round(depth_m, 6)}]}


def write_specs(widths_mm, folder: Path) -> dict[float, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    for w in widths_mm:
        path = folder / f"{spec_name(w)}.yaml"
        path.write_text(yaml.safe_dump(width_spec(w), sort_keys=False))
        paths[w] = path
    return paths


def _median(values):
    values = [v for v in values if v is not None]
    return median(values) if values else float("nan")


def sweep_rows(result: dict, widths_mm) -> list[str]:
    runs = {}
    for run in result["runs"]:
        runs.setdefault(run["structure"], []).append(run["metrics"])
    lines = ["| width mm | runs | vision IoU | coverage | active mean mm | active max mm | "
             "width error mm | touches | passive mean mm | passive max mm | passive coverage | "
             "targets |", "|" + "---|" * 12]
    for w in widths_mm:
        ms = runs.get(spec_name(w), [])
        if not ms:
            lines.append(f"| {w:g} | 0 | | | | | | | | | | not run |")
            continue
        active = [m["reconstruction"]["active_tactile"] for m in ms]
        passive = [m["reconstruction"]["passive_tactile"] for m in ms
                   if "passive_tactile" in m["reconstruction"]]
        # No tactile width samples (nothing confirmed) leave the error out of the median.
        width_error = _median([((m.get("cracks") or {}).get("width_error_mm") or {}).get("mean")
                               for m in ms])
        coverage = _median([a["coverage"] for a in active])
        mean_mm = _median([a["mean_mm"] for a in active])
        checked = TARGET_WIDTHS_MM[0] <= w <= TARGET_WIDTHS_MM[1]
        width_ok = width_error <= max(TARGET_WIDTH_ERROR_MM, TARGET_WIDTH_ERROR_SHARE * w)
        met = (coverage >= TARGET_COVERAGE and mean_mm <= TARGET_MEAN_MM and width_ok)
        lines.append(
            f"| {w:g} | {len(ms)} | {_median([m['detection']['vision']['iou'] for m in ms]):.3f}"
            f" | {coverage:.3f} | {mean_mm:.3f} | {_median([a['max_mm'] for a in active]):.3f} | "
            f"{width_error:.3f} | {_median([m['touches']['active'] for m in ms]):g} | "
            + (" | ".join(f"{_median([p[key] for p in passive]):.3f}"
                          for key in ("mean_mm", "max_mm", "coverage")) + " | "
               if passive else "| | | ")
            + (("met" if met else "**not met**") if checked else "outside the targets' range")
            + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--widths-mm", type=float, nargs="+", default=[0.2, 0.5, 1, 2, 3, 5, 8])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--passive-widths-mm", type=float, nargs="*", default=None,
                        help="the widths that also get the passive scan, at --passive-seeds "
                             "(default: every width; a scan takes minutes)")
    parser.add_argument("--passive-seeds", type=int, nargs="+", default=None,
                        help="the seeds of the passive scan (default: the first of --seeds)")
    parser.add_argument("--specs", default="runs/width_specs")
    parser.add_argument("--out", default="runs/bench_width")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--tactile-weights", default=str(DEFAULT_TACTILE_WEIGHTS))
    parser.add_argument("--vision-weights", default=str(DEFAULT_VISION_WEIGHTS))
    args = parser.parse_args()
    paths = write_specs(args.widths_mm, Path(args.specs))
    passive = args.widths_mm if args.passive_widths_mm is None else args.passive_widths_mm
    names = tuple(spec_name(w) for w in passive)
    result = run_bench(tuple(str(p) for p in paths.values()), tuple(args.seeds), names,
                       args.out, workers=args.workers, tactile_weights=args.tactile_weights,
                       vision_weights=args.vision_weights, passive_seeds=args.passive_seeds)
    for failure in result["failed"]:
        print(f"failed: {failure['structure']} seed {failure['seed']}: "
              f"{failure['traceback'].strip().splitlines()[-1]}")
    print("\n".join(sweep_rows(result, args.widths_mm)))


if __name__ == "__main__":
    main()
