"""Where one inspection's time goes: ``drake-crack inspect`` under cProfile.

    .venv/bin/python bench/profile_inspection.py [--structure s06] [--method active] [--top 25]

Prints the wall time, the profiled time, and the functions with the most time of their own
(tottime) and the most cumulative time — on a quiet machine, since the profile is of wall time.
The run folder goes to a temporary directory. The profiler itself slows Python-heavy code
(about 1.5× here); compare profiles with profiles, and wall times with ``time``.
"""

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--structure", default="s06")
    parser.add_argument("--method", default="active")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args()
    started = time.perf_counter()
    profiler = cProfile.Profile()
    profiler.enable()
    # Imports inside the profile: start-up is part of what a user waits for.
    from drake_crack.evaluation.run import run_inspection

    with tempfile.TemporaryDirectory() as folder:
        run_inspection(structure=args.structure, method=args.method, seed=args.seed,
                       out_dir=Path(folder) / "run")
    profiler.disable()
    wall = time.perf_counter() - started
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out)
    print(f"{args.structure} seed {args.seed} --method {args.method}: {wall:.1f} s wall under "
          f"the profiler, {stats.total_tt:.1f} s profiled", file=sys.stderr)
    for order in ("tottime", "cumulative"):
        stats.sort_stats(order).print_stats(args.top)
    print(out.getvalue())


if __name__ == "__main__":
    main()
