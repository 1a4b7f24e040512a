"""``drake-crack``: the command line of the project."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_crack.scenario import ScenarioError
from drake_crack.station.structure_spec import StructureSpecError


def _make_structure(args) -> int:
    from drake_crack.station.structure_build import build_structure
    from drake_crack.station.structure_spec import resolve_spec

    files = build_structure(resolve_spec(args.spec), args.out)
    print(f"built structure '{files.name}' in {files.folder}")
    for path in (files.obj, files.texture, files.sdf, files.ground_truth):
        print(f"  {path}")
    return 0


def _random_structure(args) -> int:
    from drake_crack.station.structure_build import build_structure
    from drake_crack.station.structure_spec import random_spec

    with_fakes = {"any": None, "yes": True, "no": False}[args.fakes]
    spec = random_spec(args.seed, name=args.name, with_fakes=with_fakes)
    if args.spec_only:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(f"# drake-crack random-structure --seed {args.seed} --fakes {args.fakes}\n"
                       + spec.to_yaml())
        print(f"wrote spec {out}")
        return 0
    files = build_structure(spec, args.out)
    print(f"built random structure '{spec.name}' (seed {args.seed}: {len(spec.cracks)} cracks, "
          f"{len(spec.fakes)} fakes) in {files.folder}")
    return 0


def _snapshot(args) -> int:
    from drake_crack.station.snapshot import run_snapshot

    run_snapshot(scenario_path=args.scenario, structure=args.structure, out_dir=args.out,
                 seed=args.seed, serve_meshcat=args.meshcat, duration_s=args.duration)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-crack", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("make-structure", help="build a structure spec into OBJ/texture/SDF/GT")
    p.add_argument("spec", help="a default structure's name (s01..s10) or a spec YAML path")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_make_structure)

    p = sub.add_parser("random-structure", help="draw a random structure spec and build it")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out", required=True, help="output folder (or spec file with --spec-only)")
    p.add_argument("--name", default=None, help="structure name (default r<seed>)")
    p.add_argument("--fakes", choices=("any", "yes", "no"), default="any",
                   help="painted fakes: any number (0-3), at least one, or none")
    p.add_argument("--spec-only", action="store_true", help="write only the spec YAML")
    p.set_defaults(func=_random_structure)

    p = sub.add_parser("snapshot", help="build the station, hold the arm, save camera images, "
                                        "the Meshcat replay and the diagram")
    p.add_argument("--scenario", default=None, help="scenario YAML (default "
                                                    "diagrams/sim_default.yaml)")
    p.add_argument("--structure", default=None, help="override: default name or spec YAML")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's random_seed")
    p.add_argument("--out", default="runs/snapshot", help="run folder")
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds")
    p.add_argument("--meshcat", action="store_true",
                   help="serve Meshcat on localhost and print its URL")
    p.set_defaults(func=_snapshot)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, StructureSpecError) as e:
        print(f"drake-crack: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
