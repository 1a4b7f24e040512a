"""The full inspection on structures made from real crack photos (CrackForest, in ../shared/),
and the issue's targets checked run by run.

    .venv/bin/python bench/bench_photo_structures.py [--photos ../shared/data/crackforest]
        [--n 10] [--seeds 0 1 2] [--specs runs/photo_specs] [--out runs/bench_photo]

Writes one spec per photo (``drake-crack make-photo-structures``: the first ``--n`` photos in
sorted order, a painted fake from another photo on every second one), runs ``drake-crack bench
--structures SPECS`` on them (resumable: finished runs are kept) and prints the bench's tables and
a per-run table: detection IoU vision vs vision + tactile, edges kept / rejected, the active
reconstruction, touches and robot time, with the targets (fakes rejected ≥ 95 %, real kept
≥ 98 %, active mean ≤ 0.20 mm, coverage ≥ 0.95, vision + tactile IoU above vision alone on every
run with a fake). The photos stay where they are: the specs point to them. Noise and calibration
are the scenario's defaults (``diagrams/sim_default.yaml``).
"""

import argparse
from pathlib import Path

from drake_crack.evaluation.bench import markdown_tables, run_bench
from drake_crack.structures.photo_specs import write_photo_specs
from drake_crack.vision.data import find_pairs

TARGETS = {"fake_rejected": 0.95, "real_kept": 0.98, "mean_mm": 0.20, "coverage": 0.95}


def per_run_rows(result: dict) -> list[str]:
    lines = ["| run | fakes | IoU vision | IoU vision+tactile | real kept | fake rejected | "
             "mean mm | max mm | coverage | touches | robot s |", "|" + "---|" * 11]
    for run in result["runs"]:
        m = run["metrics"]
        d, e, r = m["detection"], m["edges"], m["reconstruction"]["active_tactile"]
        lines.append(
            f"| {run['structure']} s{run['seed']} | {'yes' if run['with_fakes'] else 'no'} | "
            f"{d['vision']['iou']:.3f} | {d['vision_tactile']['iou']:.3f} | "
            f"{e['real_kept']}/{e['real_total']} | {e['fake_rejected']}/{e['fake_total']} | "
            f"{r['mean_mm']:.3f} | {r['max_mm']:.3f} | {r['coverage']:.3f} | "
            f"{m['touches']['active']} | {r['robot_time_s']:.1f} |")
    return lines


def targets(result: dict) -> list[str]:
    runs = [r["metrics"] for r in result["runs"]]
    edges = {k: sum(m["edges"][k] for m in runs) for k in
             ("real_kept", "real_total", "fake_rejected", "fake_total")}
    real = edges["real_kept"] / max(edges["real_total"], 1)
    fake = edges["fake_rejected"] / max(edges["fake_total"], 1)
    means = [m["reconstruction"]["active_tactile"]["mean_mm"] for m in runs]
    coverages = [m["reconstruction"]["active_tactile"]["coverage"] for m in runs]
    with_fakes = [r["metrics"]["detection"] for r in result["runs"] if r["with_fakes"]]
    better = sum(d["vision_tactile"]["iou"] > d["vision"]["iou"] for d in with_fakes)
    mean_all = sum(means) / len(means)
    return [
        f"fakes rejected {edges['fake_rejected']}/{edges['fake_total']} = {fake:.1%} "
        f"(target ≥ {TARGETS['fake_rejected']:.0%})",
        f"real kept {edges['real_kept']}/{edges['real_total']} = {real:.1%} "
        f"(target ≥ {TARGETS['real_kept']:.0%})",
        f"active mean {mean_all:.3f} mm over the runs, worst run {max(means):.3f} "
        f"(target ≤ {TARGETS['mean_mm']:.2f}); runs at or under: "
        f"{sum(v <= TARGETS['mean_mm'] for v in means)}/{len(means)}",
        f"coverage lowest {min(coverages):.3f} (target ≥ {TARGETS['coverage']:.2f}); runs at or "
        f"over: {sum(c >= TARGETS['coverage'] for c in coverages)}/{len(coverages)}",
        f"vision+tactile IoU above vision alone on {better}/{len(with_fakes)} runs with a fake"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--photos", default="../shared/data/crackforest",
                        help="a folder with images/ and masks/ of the same stems")
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--specs", default="runs/photo_specs")
    parser.add_argument("--out", default="runs/bench_photo")
    args = parser.parse_args()
    photos = Path(args.photos)
    written = list(write_photo_specs(find_pairs(photos / "images", photos / "masks"),
                                     Path(args.specs), args.n, seed=0))
    for item in written:
        print(f"{item.path}: {item.message}")
    result = run_bench(tuple(str(w.path) for w in written), tuple(args.seeds), (), args.out)
    print(markdown_tables(result))
    print("\n".join(per_run_rows(result)))
    print("\n".join(targets(result)))


if __name__ == "__main__":
    main()
