"""``drake-crack bench``: the inspection over default structures and seeds, aggregated like the
paper's Tables I–III (mean ± SD across structures and seeds), into ``bench.json`` and Markdown.

Every run is a full ``drake-crack inspect`` (its folder is kept under ``runs/bench/<s>_<seed>``),
run as a sweep job (``drake_crack.sweep``: one after another, or on Ray);
the passive scan, ~15 simulated minutes per structure, runs on ``passive_structures`` at
``passive_seeds`` (the first seed unless told). Table I comes from ``drake-crack eval tactile``
on the tactile data set's held-out structures.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from drake_crack.errors import InputError
from drake_crack.evaluation.run import ALL_PIXELS, run_inspection
from drake_crack.scenario import load_scenario
from drake_crack.station.gelsight import GELSIGHT
from drake_crack.structures.spec import DEFAULT_NAMES, resolve_spec, spec_files
from drake_crack.sweep import SweepInterrupted, run_jobs
from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS
from drake_crack.vision.model import weights_digest
from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS


def _mean_sd(values) -> dict:
    values = [v for v in values if v is not None]
    if not values:
        return {"mean": None, "sd": None, "n": 0}
    return {"mean": round(float(np.mean(values)), 4), "sd": round(float(np.std(values)), 4),
            "n": len(values)}


def aggregate(runs: list[dict]) -> dict:
    groups = {"without_fakes": [r for r in runs if not r["with_fakes"]],
              "with_fakes": [r for r in runs if r["with_fakes"]]}
    table2 = {}
    for group, members in groups.items():
        for modality in ("vision", "vision_tactile"):
            rows = [m["metrics"]["detection"].get(modality) for m in members]
            rows = [r for r in rows if r]
            if rows:
                table2[f"{modality}/{group}"] = {
                    "pix_acc": _mean_sd([r["pix_acc"] for r in rows]),
                    "iou": _mean_sd([r["iou"] for r in rows])}
    table3 = {}
    for group, members in groups.items():
        for method in ("vision", "aligned_vision", "passive_tactile", "active_tactile",
                       f"vision{ALL_PIXELS}", f"aligned_vision{ALL_PIXELS}"):
            rows = [m["metrics"]["reconstruction"].get(method) for m in members]
            rows = [r for r in rows if r and r.get("mean_mm") is not None]
            if rows:
                table3[f"{method}/{group}"] = {k: _mean_sd([r[k] for r in rows]) for k in (
                    "mean_mm", "sd_mm", "max_mm", "coverage", "robot_time_s")}
    edges = {k: int(sum(m["metrics"]["edges"].get(k, 0) for m in runs))
             for k in ("real_total", "real_kept", "fake_total", "fake_rejected",
                       "spurious_total", "spurious_rejected")}
    edges_paper = {k: int(sum(m["metrics"].get("edges_paper_rule", {}).get(k, 0) for m in runs))
                   for k in edges}
    ratios = [m["metrics"]["reconstruction"]["passive_tactile"]["robot_time_s"] /
              m["metrics"]["reconstruction"]["active_tactile"]["robot_time_s"]
              for m in runs if "passive_tactile" in m["metrics"]["reconstruction"]]
    return {"table2": table2, "table3": table3, "edges": edges, "edges_paper_rule": edges_paper,
            "presses": _presses(runs), "cracks": _cracks(runs),
            "touches_over_ideal": _touches_over_ideal(runs),
            "passive_over_active_robot_time": [round(r, 2) for r in ratios],
            "real_time_factor": _mean_sd([m["metrics"].get("timing", {}).get("active", {}).get(
                "real_time_factor") for m in runs]),
            "wall_s_per_run": _mean_sd([m["metrics"]["wall_s"] for m in runs])}


def _touches_over_ideal(runs: list[dict]) -> dict:
    """Active touches against ``metrics.ideal_touches`` per run: median, max and the run at the
    max."""
    ratios = {f"{r['structure']}_{r['seed']}": r["metrics"]["touches"]["active"]
              / r["metrics"]["touches"]["ideal"] for r in runs
              if r["metrics"]["touches"].get("ideal")}
    if not ratios:
        return {}
    worst = max(ratios, key=ratios.get)
    return {"median": round(float(np.median(list(ratios.values()))), 3),
            "max": round(ratios[worst], 3), "max_run": worst}


def _cracks(runs: list[dict]) -> dict:
    """The reported cracks against the true ones over all runs (``metrics.crack_scores`` of
    each): counts summed; width errors over every tactile width sample, length errors over
    every matched true crack (means weighted so, maxima over all)."""
    rows = [r["metrics"].get("cracks") for r in runs]
    rows = [r for r in rows if r]
    if not rows:
        return {}
    counts = {k: sum(r[k] for r in rows) for k in ("true_real", "true_fakes", "matched", "missed",
                                                     "spurious", "fakes_reported_fake",
                                                     "width_samples")}

    def pooled(key: str, weight: str) -> dict | None:
        parts = [(r[key], r[weight]) for r in rows if r[key]]
        total = sum(n for _, n in parts)
        if not total:
            return None
        return {"mean": round(sum(p["mean"] * n for p, n in parts) / total, 4),
                "max": round(max(p["max"] for p, _ in parts), 4)}

    return {**counts, "width_error_mm": pooled("width_error_mm", "width_samples"),
            "length_error_pct": pooled("length_error_pct", "matched")}


def _presses(runs: list[dict]) -> dict:
    """The active touches' presses over all runs (``metrics.press_summary`` of each)."""
    rows = [r["metrics"]["touches"].get("active_presses") for r in runs]
    rows = [r for r in rows if r and r["pressed"]]
    if not rows:
        return {}
    pressed = sum(r["pressed"] for r in rows)
    forced = [r["true_force_N"] for r in rows if r["true_force_N"]]
    captured = [r["pressed"] - r["no_contact"] for r in rows if r["true_force_N"]]
    return {"pressed": pressed,
            "contact_first_press": round(sum(r["contact_first_press"] * r["pressed"]
                                             for r in rows) / pressed, 4),
            "repressed": sum(r["repressed"] for r in rows),
            "no_contact": sum(r["no_contact"] for r in rows),
            "true_force_N": {"min": min(f["min"] for f in forced),
                             "max": max(f["max"] for f in forced),
                             "share_in_range": round(sum(f["share_in_range"] * n for f, n in
                                                         zip(forced, captured)) / sum(captured),
                                                     4)} if forced else None}


def expand_structures(entries) -> list[str]:
    """Structure names and spec paths, with every folder replaced by the ``*.yaml`` specs in it
    (sorted); a folder without specs is refused."""
    expanded = []
    for entry in entries:
        if Path(entry).is_dir():
            expanded += [str(p) for p in spec_files(entry, "--structures")]
        else:
            expanded.append(str(entry))
    return expanded


def bench_job(scenario_path: str | None, scenario: str, entry: str, seed: int, method: str,
              folder: str, tactile_weights: str = str(DEFAULT_TACTILE_WEIGHTS),
              vision_weights: str = str(DEFAULT_VISION_WEIGHTS)) -> dict:
    """One bench run (a sweep job): its ``metrics.json``. Resumes: a run finished on the same
    scenario with the same tactile and visual weights (the same files' bytes, ``weights_digest``:
    a model replaced at its path is another model) and with the passive scan as asked (``method``
    ``all`` has it, ``active`` not) is kept; anything else (a run that did not finish) is done
    again from the start."""
    metrics_path = Path(folder) / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else None
    if (metrics is None or metrics.get("scenario") != scenario
            or metrics.get("tactile_weights_sha256") != weights_digest(tactile_weights)
            or metrics.get("vision_weights_sha256") != weights_digest(vision_weights)
            or ("passive_tactile" in metrics.get("reconstruction", {})) != (method == "all")):
        metrics = run_inspection(scenario_path, structure=entry, method=method, seed=seed,
                                 out_dir=folder, overwrite=True, tactile_weights=tactile_weights,
                                 vision_weights=vision_weights)
    return metrics


def passive_seeds_of(seeds, passive_seeds=None) -> tuple:
    """The seeds that get the passive scan: ``passive_seeds``, each one of ``seeds``, or by
    default the first seed (a scan is hundreds of touches, ~15 simulated minutes)."""
    passive = tuple(seeds[:1]) if passive_seeds is None else tuple(passive_seeds)
    stray = [s for s in passive if s not in seeds]
    if stray:
        raise InputError(f"--passive-seeds: {stray[0]} is not among --seeds {list(seeds)}")
    return passive


def bench_methods(names, seeds, passive_structures, passive_seeds=None) -> list[tuple]:
    """``(name, seed, method)`` for every structure name × seed: ``all`` (the active method, the
    passive scan and the vision baselines) where the name is in ``passive_structures`` and the
    seed in ``passive_seeds_of(seeds, passive_seeds)``, ``active`` elsewhere."""
    passive_seeds = passive_seeds_of(seeds, passive_seeds)
    return [(name, seed, "all" if name in passive_structures and seed in passive_seeds
             else "active") for name in names for seed in seeds]


def run_bench(structures=DEFAULT_NAMES, seeds=(0, 1, 2), passive_structures=("s06",),
              out_dir: str | Path = "runs/bench", tactile_eval: dict | None = None,
              scenario_path: str | None = None, workers: int = 1,
              ray_address: str | None = None,
              tactile_weights: str | Path = DEFAULT_TACTILE_WEIGHTS,
              vision_weights: str | Path = DEFAULT_VISION_WEIGHTS,
              passive_seeds=None) -> dict:
    """Every structure × seed as a sweep job (``drake_crack.sweep``: in this process, or on Ray
    with ``workers`` / ``ray_address``), then the tables over the runs that finished; a run
    that failed is in ``failed`` with its traceback. Ctrl-C writes what finished and stops."""
    scenario = scenario_path or "diagrams/sim_default.yaml"
    out = Path(out_dir).resolve()
    started = time.perf_counter()
    structures = expand_structures(structures)
    specs = {entry: resolve_spec(entry) for entry in structures}
    names = [specs[e].name for e in structures]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        # Runs are kept by name: the second would silently reuse the first's.
        raise InputError(f"--structures: more than one spec is named {', '.join(twice)}")
    # Spec and scenario paths as given: a job resolves them in its worker's working directory
    # (the project root, on every machine of a cluster: docs/scaling.md).
    entries = {specs[e].name: e for e in structures}
    passive_names = {n for n, e in entries.items()
                     if e in passive_structures or n in passive_structures}
    planned = []
    for name, seed, method in bench_methods(names, tuple(seeds), passive_names, passive_seeds):
        entry = entries[name]
        planned.append((f"{name}_{seed}", {
            "scenario_path": scenario_path, "scenario": str(scenario), "entry": entry,
            "seed": seed, "method": method, "folder": str(out / f"{name}_{seed}"),
            "tactile_weights": str(tactile_weights), "vision_weights": str(vision_weights)},
            {"structure": name, "seed": seed, "method": method,
             "with_fakes": specs[entry].has_fakes}))
    out.mkdir(parents=True, exist_ok=True)
    interrupted = False
    try:
        results = run_jobs(bench_job, [(key, kwargs) for key, kwargs, _ in planned],
                           workers=workers, ray_address=ray_address, desc="bench runs",
                           unit="run")
    except SweepInterrupted as stop:
        results, interrupted = stop.results, True
    runs = [{**about, "metrics": results[key].value} for key, _, about in planned
            if key in results and results[key].ok]
    failed = [{**about, "traceback": results[key].error} for key, _, about in planned
              if key in results and not results[key].ok]
    result = {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
              "scenario": str(scenario), "tactile_weights": str(tactile_weights),
              "tactile_weights_sha256": weights_digest(tactile_weights),
              "vision_weights": str(vision_weights),
              "vision_weights_sha256": weights_digest(vision_weights),
              "workers": workers, "ray_address": ray_address,
              "wall_s": round(time.perf_counter() - started, 1),
              "structures": [specs[e].name for e in structures], "seeds": list(seeds),
              "passive_structures": list(passive_structures),
              "passive_seeds": sorted({about["seed"] for _, _, about in planned
                                       if about["method"] == "all"}),
              "noise": runs[0]["metrics"]["noise"] if runs else {},
              "contact_detector": load_scenario(scenario_path).contact_detector.__dict__,
              "tactile_segmentation": tactile_eval, **aggregate(runs),
              "failed": failed, "interrupted": interrupted, "runs": runs}
    (out / "bench.json").write_text(json.dumps(result, indent=1))
    if interrupted:
        raise KeyboardInterrupt(f"bench interrupted: {len(runs)} of {len(planned)} runs in "
                                f"{out / 'bench.json'}")
    return result


def _fmt(stat: dict, digits: int = 3) -> str:
    if stat["mean"] is None:
        return "—"
    return f"{stat['mean']:.{digits}f} ± {stat['sd']:.{digits}f}"


def markdown_tables(result: dict) -> str:
    lines = []
    t1 = result.get("tactile_segmentation")
    if t1:
        lines += ["Table I — tactile segmentation (held-out structures)", "",
                  "| model | images | IoU | TP rate | paper |", "|---|---|---|---|---|",
                  f"| `{Path(t1['weights']).name}` | {t1['test_images']} | "
                  f"{t1['iou']:.3f} | {100 * t1['tp_rate']:.2f} % | 0.97 / 98.87 % |", ""]
    lines += ["Table II — detection", "", "| modality | fakes | pixAcc | IoU | paper pixAcc / IoU |",
              "|---|---|---|---|---|"]
    paper2 = {"vision/without_fakes": "0.899 / 0.504", "vision/with_fakes": "0.866 / 0.376",
              "vision_tactile/with_fakes": "0.909 / 0.636"}
    for key, row in result["table2"].items():
        modality, group = key.split("/")
        lines.append(f"| {modality.replace('_', '+')} | {'yes' if group == 'with_fakes' else 'no'}"
                     f" | {_fmt(row['pix_acc'])} | {_fmt(row['iou'])} | {paper2.get(key, '')} |")
    e = result["edges"]
    lines += ["", f"Edges (both groups): real kept {e['real_kept']}/{e['real_total']}, fake "
                  f"rejected {e['fake_rejected']}/{e['fake_total']}, spurious rejected "
                  f"{e['spurious_rejected']}/{e['spurious_total']}; the paper's rule alone: real "
                  f"kept {result['edges_paper_rule']['real_kept']}, fake rejected "
                  f"{result['edges_paper_rule']['fake_rejected']}.", "",
              "Table III — reconstruction", "",
              "| method | fakes | MeanD mm | SD mm | MaxD mm | coverage | robot s | paper Mean/SD/Max, s |",
              "|---|---|---|---|---|---|---|---|"]
    paper3 = {"vision": "0.82 / 0.92 / 4.87, 1", "aligned_vision": "0.55 / 0.53 / 3.78, 1",
              "passive_tactile": "0.20 / 0.17 / 0.99, 400", "active_tactile": "0.24 / 0.16 / 0.82, 35"}
    for key, row in result["table3"].items():
        method, group = key.split("/")
        lines.append(f"| {method} | {'yes' if group == 'with_fakes' else 'no'} | "
                     f"{_fmt(row['mean_mm'])} | {_fmt(row['sd_mm'])} | {_fmt(row['max_mm'])} | "
                     f"{_fmt(row['coverage'])} | {_fmt(row['robot_time_s'], 1)} | "
                     f"{paper3.get(method, '')} |")
    p = result.get("presses")
    if p:
        force = p["true_force_N"]
        low, high = GELSIGHT.press_force_range_N
        lines += ["", f"Active presses: {p['pressed']} touches pressed; "
                      f"{100 * p['contact_first_press']:.1f} % of them showed contact in their "
                      f"first press's frame; pressed again "
                      f"{p['repressed']}, no contact after the represses {p['no_contact']}"
                  + (f"; true force at the captures {force['min']:.1f}–{force['max']:.1f} N, "
                     f"{100 * force['share_in_range']:.1f} % within {low:g}–{high:g} N."
                     if force else ".")]
    c = result.get("cracks")
    if c:
        width, length = c["width_error_mm"], c["length_error_pct"]
        lines += ["", f"Cracks (cracks.json against the ground truth): real matched "
                      f"{c['matched']}/{c['true_real']}, missed {c['missed']}, spurious "
                      f"{c['spurious']}, fakes reported fake {c['fakes_reported_fake']}/"
                      f"{c['true_fakes']}"
                  + (f"; width error mean {width['mean']:.3f} mm, max {width['max']:.3f} mm "
                     f"over {c['width_samples']} tactile samples" if width else "")
                  + (f"; length error mean {length['mean']:.1f} %, max {length['max']:.1f} %."
                     if length else ".")]
    ideal = result.get("touches_over_ideal")
    if ideal:
        lines += ["", f"Active touches against the ideal Σ(⌈L/d⌉ + 1): median {ideal['median']}, "
                      f"max {ideal['max']} ({ideal['max_run']})."]
    if result["passive_over_active_robot_time"]:
        lines += ["", f"Passive / active robot time: {result['passive_over_active_robot_time']}"]
    lines += ["", f"Simulator real-time factor of the active runs: "
                  f"{_fmt(result['real_time_factor'], 2)}; wall per run "
                  f"{_fmt(result['wall_s_per_run'], 1)} s."]
    return "\n".join(lines)
