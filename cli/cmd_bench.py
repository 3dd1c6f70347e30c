"""``armplan bench [fk|ik|timing|sim|scale|all]``: benchmarks that print figures.

Each benchmark lives in ``armplan_cli.bench_<name>`` and provides
``run(quick: bool, seed: int, out) -> dict``: it prints a human-readable table to ``out`` (a
text stream) and returns its figures for ``--json``. Benchmarks are not tests: they measure,
and compare against the obvious alternative in the same run where one is installed.
"""

from __future__ import annotations

import argparse
import importlib
import io
import sys

from armplan_cli.common import print_json, seed_arg

BENCHES = ("fk", "ik", "timing", "sim", "scale", "avoid", "collision")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench", help="benchmarks: FK/IK throughput, timing optimality, simulation speed",
        description="Run benchmarks and print their figures (seeded, deterministic inputs).",
        epilog="examples:\n  armplan bench ik\n  armplan bench all --quick\n"
               "  armplan bench timing --quick --json > timing.json\n"
               "without --quick, bench timing runs its converged references in full (16 seeded\n"
               "paths, grids of 20,000 points, the time-domain reference on two paths, IPOPT\n"
               "to convergence on every example): 367 s CPU (635 s wall at a load of 3-6 on\n"
               "2 cores), about 6 minutes on an idle machine",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", nargs="?", default="all", choices=BENCHES + ("all",),
                   help="which benchmark (default: all)")
    p.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    p.add_argument("--seed", type=seed_arg, default=0,
                   help="seed of the random inputs, 0 to 2^32 - 1 (default 0)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    names = BENCHES if args.name == "all" else (args.name,)
    results = {}
    for name in names:
        try:
            mod = importlib.import_module(f"armplan_cli.bench_{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"armplan_cli.bench_{name}":
                raise
            print(f"bench {name}: not available", file=sys.stderr)
            continue
        out = io.StringIO() if args.json else sys.stdout
        if not args.json:
            print(f"== bench {name} ==")
        results[name] = mod.run(quick=args.quick, seed=args.seed, out=out)
        if not args.json:
            print()
    if args.json:
        print_json(results)
    return 0
