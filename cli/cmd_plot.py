"""``armplan plot DIR``: redraw the plots of an output folder from its files."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plot", help="redraw the plots of an output folder (trajectory.csv, summary.json, sim.csv)",
        description="Draw DIR/plots/*.png from the files armplan plan wrote into DIR: joint "
                    "q, qd, qdd, tau against their limits, the 3-D hand path with the waypoints, "
                    "the tracking error and torques, and the robot's bone frames.",
        epilog="example:\n  armplan plan problems/circle.yaml --quiet\n  armplan plot results/circle "
               "--frames 12",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", metavar="DIR", help="an output folder of armplan plan")
    p.add_argument("--frames", type=int, default=8, help="bone frames to draw (default 8)")
    p.set_defaults(func=run)


def run(args) -> int:
    from armplan.io.plotset import make_plots

    for path in make_plots(args.dir, frames=max(args.frames, 2)):
        print(path)
    return 0
