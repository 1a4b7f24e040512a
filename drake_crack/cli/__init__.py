"""``drake-crack``: the command line of the project."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path

from drake_crack.errors import InputError, RunInterrupted, writable_folder
from drake_crack.planning.lifting import DepthError
from drake_crack.structures.spec import WIDTH_DISTRIBUTIONS, RandomSpecRanges
from hw_ur5_rtde.errors import RobotFault
from hw_ur5_rtde.emulator import EmulatorError
from hw_ur5_rtde.gelsight_webcam import WebcamError
from hw_ur5_rtde.streaming import TrackingError


def _make_structure(args) -> int:
    from drake_crack.structures.build import build_structure
    from drake_crack.structures.spec import resolve_spec

    spec = resolve_spec(args.spec)
    files = build_structure(spec, args.out)
    print(f"built structure '{files.name}' in {files.folder}")
    for note in spec.notes():
        print(f"  note: {note}")
    for path in (files.obj, files.texture, files.sdf, files.ground_truth):
        print(f"  {path}")
    return 0


def _make_photo_structures(args) -> int:
    from drake_crack.structures.photo_specs import write_photo_specs
    from drake_crack.vision.data import find_pairs

    out = writable_folder(args.out)
    pairs = find_pairs(Path(args.images), Path(args.masks))
    written = 0
    for item in write_photo_specs(pairs, out, args.n, args.seed):
        notes = "".join(f"; {note}" for note in item.spec.notes())
        print(f"{item.path}: {item.message}{notes}", flush=True)
        written += 1
    print(f"wrote {written} photo structure specs in {out.resolve()} (of {len(pairs)} "
          "labelled photos)")
    return 0


def _random_structure(args) -> int:
    from drake_crack.structures.build import build_structure
    from drake_crack.structures.spec import random_spec

    with_fakes = {"any": None, "yes": True, "no": False}[args.fakes]
    spec = random_spec(args.seed, name=args.name, with_fakes=with_fakes,
                       ranges=_spec_ranges(args))
    if args.spec_only:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        flags = "".join(f" --{flag} {value:g}" if isinstance(value, float) else f" --{flag} {value}"
                        for flag, value in (
            ("crack-widths-mm", " ".join(f"{v:g}" for v in args.crack_widths_mm or ())),
            ("width-distribution", args.width_distribution),
            ("branch-probability", args.branch_probability),
            ("shallow-branch-share", args.shallow_branch_share)) if value not in (None, ""))
        out.write_text(f"# drake-crack random-structure --seed {args.seed} --fakes {args.fakes}"
                       f"{flags}\n" + spec.to_yaml())
        print(f"wrote spec {out}")
        return 0
    files = build_structure(spec, args.out)
    print(f"built random structure '{spec.name}' (seed {args.seed}: {len(spec.cracks)} cracks, "
          f"{len(spec.fakes)} fakes) in {files.folder}")
    return 0


def _snapshot(args) -> int:
    from drake_crack.cli.snapshot import run_snapshot

    run_snapshot(scenario_path=args.scenario, structure=args.structure, out_dir=args.out,
                 seed=args.seed, serve_meshcat=args.meshcat, duration_s=args.duration)
    return 0


def _make_dataset(args) -> int:
    if args.kind == "vision":
        from drake_crack.vision.dataset import FIRST_SEED, make_vision_dataset

        if not args.n:
            raise InputError(f"--n: make-dataset vision needs the number of images, got "
                             f"{args.n}")
        for flag, given in (("--sensor-variation", args.sensor_variation),
                            ("--structures", args.structures is not None)):
            if given:
                raise InputError(f"{flag}: only for make-dataset tactile")
        first_seed = FIRST_SEED if args.first_seed is None else args.first_seed
        out = make_vision_dataset(args.out, args.n, first_seed=first_seed,
                                  scenario_path=args.scenario, workers=_workers(args),
                                  ray_address=args.ray_address, ranges=_spec_ranges(args))
        summary = json.loads((Path(out) / "dataset.json").read_text())
        print(f"vision data set: {summary['complete']} of {args.n} samples in "
              f"{Path(out).resolve()}" + (f"; failed: {'; '.join(summary['failed'])}"
                                          if summary["failed"] else ""))
    else:
        from drake_crack.tactile.dataset import VARIED, TactileDatasetParams, make_tactile_dataset

        # A tactile structure's seed is its index past FIRST_SEED (the split follows it), and
        # its touches are the default scenario's.
        for flag, given in (("--first-seed", args.first_seed is not None),
                            ("--scenario", args.scenario is not None)):
            if given:
                raise InputError(f"{flag}: only for make-dataset vision")
        params = replace(VARIED if args.sensor_variation else TactileDatasetParams(),
                         ranges=_spec_ranges(args))
        if args.n is not None:
            params = replace(params, structures=args.n)
        if args.structures is not None:
            if not Path(args.structures).is_dir():
                raise InputError(f"--structures: {args.structures} is not a folder of specs")
            params = replace(params, spec_dir=str(Path(args.structures).resolve()))
        if params.structures == 0 and params.spec_dir is None:
            raise InputError("--n: 0 procedural structures and no --structures folder: "
                             "nothing to render")
        out = make_tactile_dataset(args.out, params, workers=_workers(args),
                                   ray_address=args.ray_address)
        failed = json.loads((Path(out) / "dataset.json").read_text())["failed"]
        print(f"tactile data set in {Path(out).resolve()} (train/ and test/, split by structure)"
              + (f"; failed: {failed}" if failed else ""))
    return 0


def _train(args) -> int:
    from drake_crack.vision.train import load_train_config, train, with_data, with_overrides

    config = with_data(load_train_config(args.config), args.data, args.images, args.masks)
    config = with_overrides(config, out_dir=args.out, steps=args.steps, seed=args.seed)
    if config.kind != args.kind:
        raise InputError(f"{args.config}: kind is '{config.kind}', the command trains "
                         f"'{args.kind}'")
    best = train(config)
    print(f"best weights: {best}")
    return 0


def _calibrate(args) -> int:
    from drake_crack.vision.train import calibrate_threshold, load_train_config, with_data

    config = with_data(load_train_config(args.config), args.data)
    if config.kind != args.kind:
        raise InputError(f"{args.config}: kind is '{config.kind}', the command calibrates "
                         f"'{args.kind}'")
    threshold = calibrate_threshold(args.weights, config)
    print(f"{args.weights}: mask threshold {threshold:.2f} (best validation score)")
    return 0


def _eval(args) -> int:
    if bool(args.images) != bool(args.masks):
        raise InputError("--images and --masks: give both (a labelled folder pair, same stems)")
    if args.stems and not args.images:
        raise InputError("--stems: only with --images and --masks")
    if args.images:
        from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS
        from drake_crack.vision.evaluate_folder import (evaluate_folder, format_folder_table,
                                                        read_stems)
        from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS

        default = DEFAULT_VISION_WEIGHTS if args.kind == "vision" else DEFAULT_TACTILE_WEIGHTS
        stems = read_stems(args.stems) if args.stems else None
        result = evaluate_folder(args.weights or default, args.images, args.masks, args.kind,
                                 args.tolerance_px, args.out, stems)
        table, written = format_folder_table(result), f"eval_{args.kind}_folder.json"
    elif args.kind == "vision":
        from drake_crack.vision.evaluate import evaluate_vision, format_table
        from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS

        result = evaluate_vision(args.weights or DEFAULT_VISION_WEIGHTS, args.scenario, args.out)
        table, written = format_table(result), "eval_vision.json"
    else:
        from drake_crack.scenario import load_scenario
        from drake_crack.tactile.evaluate import evaluate_tactile, format_table
        from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS

        wide_gaps = load_scenario(args.scenario).wide_gaps
        if args.no_wide_gaps:
            wide_gaps = replace(wide_gaps, enabled=False)
        result = evaluate_tactile(args.weights or DEFAULT_TACTILE_WEIGHTS, args.data, args.out,
                                  wide_gaps=wide_gaps)
        table, written = format_table(result), "eval_tactile.json"
    if args.json:
        import json

        print(json.dumps({k: v for k, v in result.items() if k != "per_image"}, indent=1))
    else:
        print(table)
        print(f"overlays and {written} in {Path(args.out).resolve()}")
    return 0


def _inspect(args) -> int:
    from drake_crack.evaluation.run import format_metrics, run_inspection

    weights = {f"{kind}_weights": path for kind, path in
               (("tactile", args.tactile_weights), ("vision", args.vision_weights))
               if path is not None}
    result = run_inspection(args.scenario, args.structure, args.method, args.seed, args.out,
                            args.meshcat, overwrite=args.overwrite, **weights)
    print(format_metrics(result))
    folder = Path(args.out).resolve()
    files = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir()
                   if p.name != "status.json")
    print(f"run folder: {folder} ({', '.join(files)})")
    return 0


def _bench(args) -> int:
    from drake_crack.evaluation.bench import markdown_tables, passive_seeds_of, run_bench
    from drake_crack.tactile.evaluate import evaluate_tactile
    from drake_crack.tactile.segmenter import DEFAULT_TACTILE_WEIGHTS
    from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS

    weights = args.tactile_weights or DEFAULT_TACTILE_WEIGHTS
    vision_weights = args.vision_weights or DEFAULT_VISION_WEIGHTS
    for option, path in (("--tactile-weights", weights), ("--vision-weights", vision_weights)):
        if not Path(path).is_file():
            raise InputError(f"{option}: {path} is not a file")
    passive_seeds = passive_seeds_of(args.seeds, args.passive_seeds)
    tactile = None
    if Path(args.tactile_data, "test").exists():
        from drake_crack.scenario import load_scenario

        tactile = {k: v for k, v in evaluate_tactile(
            weights, data_dir=args.tactile_data, out_dir=None,
            wide_gaps=load_scenario(args.scenario).wide_gaps).items() if k != "per_image"}
    result = run_bench(tuple(args.structures), tuple(args.seeds), tuple(args.passive),
                       args.out, tactile, args.scenario, _workers(args), args.ray_address,
                       weights, vision_weights, passive_seeds)
    for failure in result["failed"]:
        print(f"bench: {failure['structure']} seed {failure['seed']} failed: "
              f"{failure['traceback'].strip().splitlines()[-1]} (traceback in bench.json)",
              file=sys.stderr)
    print(markdown_tables(result))
    print(f"bench.json in {Path(args.out).resolve()}")
    return 0


def _robot_check(args) -> int:
    from drake_crack.scenario import scenario_with
    from drake_crack.station.hardware_station import driver_from_scenario
    from hw_ur5_rtde.check import robot_check_report
    from hw_ur5_rtde.errors import HostNotAllowed

    scenario = scenario_with(args.scenario)
    try:
        report, ready = robot_check_report(driver_from_scenario(scenario, args.log,
                                                                host=args.host))
    except (HostNotAllowed, RobotFault, OSError, RuntimeError) as e:
        print(f"drake-crack robot-check: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(f"UR5 at {args.host} ({scenario.arm.controller})")
    print(report)
    return 0 if ready else 1


def _plan(args) -> int:
    from drake_crack.cli.plan_preview import run_plan_preview
    from drake_crack.vision.segmenter import DEFAULT_VISION_WEIGHTS

    run_plan_preview(args.scenario, args.structure, args.out, args.weights or
                     DEFAULT_VISION_WEIGHTS)
    return 0


def _count(low: int):
    """An argparse type: an integer ≥ ``low``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value
    return parse


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value:g}")
    return value


SEED = _count(0)


def _add_sweep_arguments(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--workers", type=_count(1), default=None,
                   help=f"{what} at once on a local Ray (default: as many as the cores when Ray "
                        f"is installed, else 1: one after another in this process)")
    p.add_argument("--ray-address", default=None,
                   help="join this Ray cluster (e.g. HOST:6379 of `ray start --head`) instead of "
                        "starting one")


def _add_spec_range_arguments(p: argparse.ArgumentParser) -> None:
    default = RandomSpecRanges()
    low_mm, high_mm = (1000.0 * w for w in default.width_m)
    p.add_argument("--crack-widths-mm", type=float, nargs=2, metavar=("LOW", "HIGH"),
                   default=None,
                   help=f"random structures' crack widths (default {low_mm:g} {high_mm:g})")
    p.add_argument("--width-distribution", choices=WIDTH_DISTRIBUTIONS, default=None,
                   help=f"how crack widths are drawn (default {default.width_distribution})")
    p.add_argument("--branch-probability", type=float, default=None,
                   help=f"a random crack's chance of a branch (default "
                        f"{default.branch_probability:g})")
    p.add_argument("--shallow-branch-share", type=float, default=None,
                   help=f"the share of branches that run alongside their crack, a ridge of part "
                        f"between the two (default {default.shallow_branch_share:g})")


def _spec_ranges(args) -> RandomSpecRanges:
    """The random structure generator's ranges with ``--crack-widths-mm`` (mm to m here),
    ``--width-distribution``, ``--branch-probability`` and ``--shallow-branch-share`` applied; a
    bad value is a one-line error naming the flag."""
    ranges = RandomSpecRanges()
    if args.crack_widths_mm is not None:
        lo, hi = args.crack_widths_mm
        if not (0.0 < lo <= hi < float("inf")):
            raise InputError(f"--crack-widths-mm: must be 0 < LOW <= HIGH, got {lo:g} {hi:g}")
        ranges = replace(ranges, width_m=(lo / 1000.0, hi / 1000.0))
    if args.width_distribution is not None:
        ranges = replace(ranges, width_distribution=args.width_distribution)
    for name in ("branch_probability", "shallow_branch_share"):
        value = getattr(args, name)
        if value is not None:
            if not 0.0 <= value <= 1.0:
                raise InputError(f"--{name.replace('_', '-')}: must be within 0-1, got {value:g}")
            ranges = replace(ranges, **{name: value})
    return ranges


def _workers(args) -> int:
    """``--workers``, or its default: the cores when Ray is installed, else 1."""
    if args.workers is not None:
        return args.workers
    if importlib.util.find_spec("ray") is None:
        return 1
    return os.cpu_count() or 1


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line naming the argument (argparse prints the usage block too)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="drake-crack", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("make-structure", help="build a structure spec into OBJ/texture/SDF/GT")
    p.add_argument("spec", help="a default structure's name (s01..s10) or a spec YAML path")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_make_structure)

    p = sub.add_parser("make-photo-structures",
                       help="one structure spec per labelled crack photo (real cracks cut from "
                            "its mask, a painted fake from another photo on every second one)")
    p.add_argument("--images", required=True, help="folder of photos")
    p.add_argument("--masks", required=True, help="folder of label masks of the same stems "
                                                  "(255 = crack)")
    p.add_argument("--out", required=True, help="folder the NAME.yaml specs are written to")
    p.add_argument("--n", type=_count(1), default=None,
                   help="how many photos, in sorted order (default all)")
    p.add_argument("--seed", type=SEED, default=0, help="seeds where the fakes are cut and put")
    p.set_defaults(func=_make_photo_structures)

    p = sub.add_parser("random-structure", help="draw a random structure spec and build it")
    p.add_argument("--seed", type=SEED, required=True)
    p.add_argument("--out", required=True, help="output folder (or spec file with --spec-only)")
    p.add_argument("--name", default=None, help="structure name (default r<seed>)")
    p.add_argument("--fakes", choices=("any", "yes", "no"), default="any",
                   help="painted fakes: any number (0-3), at least one, or none")
    p.add_argument("--spec-only", action="store_true", help="write only the spec YAML")
    _add_spec_range_arguments(p)
    p.set_defaults(func=_random_structure)

    p = sub.add_parser("snapshot", help="build the station, hold the arm, save camera images, "
                                        "the Meshcat replay and the diagram")
    p.add_argument("--scenario", default=None, help="scenario YAML (default "
                                                    "diagrams/sim_default.yaml)")
    p.add_argument("--structure", default=None, help="override: default name or spec YAML")
    p.add_argument("--seed", type=SEED, default=None, help="override the scenario's random_seed")
    p.add_argument("--out", default="runs/snapshot", help="run folder")
    p.add_argument("--duration", type=_positive_float, default=1.0, help="simulated seconds")
    p.add_argument("--meshcat", action="store_true",
                   help="serve Meshcat on localhost and print its URL")
    p.set_defaults(func=_snapshot)

    p = sub.add_parser("make-dataset", help="render a training data set")
    p.add_argument("kind", choices=("vision", "tactile"))
    p.add_argument("--n", type=_count(0), default=None,
                   help="vision: number of images; tactile: number of procedural structures "
                        "(default 24; 0 with --structures: the folder's only)")
    p.add_argument("--out", required=True, help="data set folder (an existing one is completed)")
    p.add_argument("--first-seed", type=SEED, default=None,
                   help="vision: seed of sample 0 (default 100000; the default structures' "
                        "seeds 1-21 are refused)")
    p.add_argument("--scenario", default=None, help="vision: base scenario YAML")
    p.add_argument("--sensor-variation", action="store_true",
                   help="tactile: a real sensor's variations (LEDs, background, markers, wear, "
                        "exposure, JPEG; deeper, shallower and tilted presses), with each image's "
                        "no-contact reference frame")
    p.add_argument("--structures", default=None,
                   help="tactile: a folder of structure specs touched besides the procedural "
                        "ones (e.g. make-photo-structures' parts: real crack outlines)")
    _add_spec_range_arguments(p)
    _add_sweep_arguments(p, "samples (vision) or structures (tactile) rendered")
    p.set_defaults(func=_make_dataset)

    p = sub.add_parser("train", help="train a segmentation network")
    p.add_argument("kind", choices=("vision", "tactile"))
    p.add_argument("--config", required=True, help="training config YAML "
                                                   "(diagrams/train_vision_cpu.yaml)")
    p.add_argument("--data", default=None, help="override: generated data set folder")
    p.add_argument("--images", default=None, help="a real data set's image folder")
    p.add_argument("--masks", default=None, help="its mask folder (same stems, crack > 0)")
    p.add_argument("--out", default=None, help="override: run folder (resumes if it has a "
                                                "checkpoint)")
    p.add_argument("--steps", type=_count(1), default=None)
    p.add_argument("--seed", type=SEED, default=None)
    p.set_defaults(func=_train)

    p = sub.add_parser("calibrate", help="choose a weights file's mask threshold on its "
                                         "training config's validation split (rewrites it)")
    p.add_argument("kind", choices=("vision", "tactile"))
    p.add_argument("--weights", required=True, help="weights file to calibrate")
    p.add_argument("--config", required=True, help="the training config YAML it was trained with")
    p.add_argument("--data", default=None, help="override: generated data set folder")
    p.set_defaults(func=_calibrate)

    p = sub.add_parser("eval", help="evaluate a segmenter: vision on the default structures, "
                                    "tactile on the held-out structures")
    p.add_argument("kind", choices=("vision", "tactile"))
    p.add_argument("--weights", default=None, help="weights file (default: the shipped one)")
    p.add_argument("--scenario", default=None)
    p.add_argument("--data", default="data/tactile", help="tactile: the data set folder")
    p.add_argument("--no-wide-gaps", action="store_true",
                   help="tactile on the held-out set: the network's mask alone, without the "
                        "gaps wider than it sees found by their walls (the scenario's "
                        "wide_gaps; a folder given by --images is always scored on the network "
                        "alone)")
    p.add_argument("--images", default=None, help="a labelled folder's images (PNG/JPG) instead "
                                                  "of the built-in test set; a tactile model "
                                                  "reading difference images (the default) "
                                                  "needs references/<stem>.png beside it")
    p.add_argument("--masks", default=None, help="its masks: same stems, crack where > 0")
    p.add_argument("--stems", default=None, help="with --images: only the stems listed in this "
                                                 "file (e.g. a run's split/<source>_val.txt)")
    p.add_argument("--tolerance-px", type=float, default=2.0,
                   help="with --images: the tolerant metrics' pixel tolerance (default 2)")
    p.add_argument("--out", default=None, help="folder for overlays and JSON "
                                               "(default runs/eval_<kind>)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.set_defaults(func=_eval)

    p = sub.add_parser("inspect", help="the full inspection: look, plan, touch, reject, "
                                       "reconstruct; metrics and report")
    p.add_argument("--scenario", default=None)
    p.add_argument("--structure", default=None, help="override: default name or spec YAML")
    p.add_argument("--method", default="active",
                   choices=("active", "passive", "vision", "aligned-vision", "all"))
    p.add_argument("--seed", type=SEED, default=None)
    p.add_argument("--out", default="runs/inspect",
                   help="run folder: new or empty (a previous run there is refused unless "
                        "--overwrite)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the previous run in --out")
    p.add_argument("--meshcat", action="store_true", help="serve Meshcat on localhost")
    p.add_argument("--tactile-weights", default=None,
                   help="tactile weights (default: the shipped ones, which read frames "
                        "against the GelSight's no-contact reference; models/weights/"
                        "tactile_rgb.safetensors reads the raw frame)")
    p.add_argument("--vision-weights", default=None,
                   help="visual weights (default: the shipped ones, trained on cracks "
                        "0.1–10 mm wide; models/weights/vision_mixed.safetensors is the "
                        "previous default, trained on 0.5–3 mm)")
    p.set_defaults(func=_inspect)

    p = sub.add_parser("bench", help="inspect default structures × seeds; Tables I–III")
    p.add_argument("--structures", nargs="+", default=[f"s{i:02d}" for i in range(1, 11)],
                   help="default structures' names, spec files, or folders of specs (every "
                        "*.yaml in them, sorted), e.g. from make-photo-structures")
    p.add_argument("--seeds", nargs="+", type=SEED, default=[0, 1, 2])
    p.add_argument("--passive", nargs="*", default=["s06"],
                   help="structures that also get the passive scan (at --passive-seeds)")
    p.add_argument("--passive-seeds", nargs="+", type=SEED, default=None,
                   help="the seeds of the passive scan (default: the first of --seeds)")
    p.add_argument("--tactile-data", default="data/tactile")
    p.add_argument("--tactile-weights", default=None,
                   help="tactile weights of every run and of Table I (default: the shipped ones)")
    p.add_argument("--vision-weights", default=None,
                   help="visual weights of every run (default: the shipped ones)")
    p.add_argument("--scenario", default=None,
                   help="the scenario of every run (default diagrams/sim_default.yaml; a CB3: "
                        "diagrams/sim_cb3.yaml)")
    p.add_argument("--out", default="runs/bench")
    _add_sweep_arguments(p, "runs")
    p.set_defaults(func=_bench)

    p = sub.add_parser("robot-check", help="connect to the UR5 over RTDE and print its "
                                           "controller version, modes, joints and wrench")
    p.add_argument("--host", required=True, help="the controller's address (must be in the "
                                                 "scenario's arm.allowed_hosts)")
    p.add_argument("--scenario", default="diagrams/hardware_ur5.yaml")
    p.add_argument("--log", default=None, help="append the driver's JSON-lines log here")
    p.set_defaults(func=_robot_check)

    p = sub.add_parser("plan", help="capture, segment and plan the contacts; draw the plan")
    p.add_argument("--scenario", default=None)
    p.add_argument("--structure", default=None, help="override: default name or spec YAML")
    p.add_argument("--weights", default=None, help="visual weights (default: the shipped ones)")
    p.add_argument("--out", default="runs/plan", help="folder for contact_plan.png/.json")
    p.set_defaults(func=_plan)
    return parser


def _check_outputs(args) -> None:
    """Where the command will write must be a folder it can write in (a file for
    ``random-structure --spec-only`` and ``robot-check --log``): one line naming the flag."""
    if getattr(args, "func", None) is _random_structure and args.spec_only:
        out = Path(args.out)
        if out.is_dir():
            raise InputError(f"--out: {out} is a folder; --spec-only writes a spec file")
        writable_folder(out.parent if str(out.parent) else Path("."), "--out (its folder)")
    elif getattr(args, "out", None) is not None:
        writable_folder(args.out, "--out")
    log = getattr(args, "log", None)
    if log is not None:
        if Path(log).is_dir():
            raise InputError(f"--log: {log} is a folder, not a file")
        writable_folder(Path(log).parent, "--log (its folder)")


def _interrupt(signum, frame):
    raise RunInterrupted(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:           # --help, or a usage error already printed as one line
        return int(e.code or 0)
    if getattr(args, "func", None) is _eval and args.out is None:
        args.out = f"runs/eval_{args.kind}" + ("_folder" if args.images else "")
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        _check_outputs(args)
        return args.func(args)
    except (InputError, DepthError) as e:
        print(f"drake-crack: error: {e}", file=sys.stderr)
        return 2
    except (RobotFault, TrackingError, EmulatorError, WebcamError) as e:
        where = getattr(args, "out", None)
        record = f" ({Path(where) / 'status.json'} says where it stopped)" if (
            args.func is _inspect) else ""
        print(f"drake-crack: {type(e).__name__}: {e}{record}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, RunInterrupted) as e:
        name = e.signal_name if isinstance(e, RunInterrupted) else "SIGINT"
        detail = f" ({e})" if isinstance(e, KeyboardInterrupt) and str(e) else ""
        print(f"drake-crack: interrupted by {name}{detail}", file=sys.stderr)
        return 128 + signal.Signals[name].value
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
