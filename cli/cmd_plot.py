"""``armplan plot DIR``: redraw the plots of an output folder from its files."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plot", help="redraw the plots of an output folder (trajectory.csv, summary.json, sim.csv)",
        description="Draw DIR/plots/*.png from the files armplan plan wrote into DIR: joint "
                    "q, qd, qdd, tau against their limits, the 3-D hand path with the waypoints, "
                    "the tracking error and torques, and the robot's bone frames. The files "
                    "are checked first; the plots are drawn beside DIR/plots and renamed into "
                    "place at the end, so a failure leaves the old plots/ untouched.",
        epilog="example:\n  armplan plan problems/circle.yaml --quiet\n  armplan plot results/circle "
               "--frames 12",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", metavar="DIR", help="an output folder of armplan plan")
    p.add_argument("--frames", type=_frames, default=8,
                   help="bone frames to draw, 2 to 24 (default 8)")
    p.set_defaults(func=run)


def _frames(text: str) -> int:
    """--frames as a whole number in [2, MAX_FRAMES] (argparse prints the one-line error)."""
    from armplan.errors import InputError
    from armplan.io.plotset import check_frames

    try:
        return check_frames(int(text))
    except (ValueError, InputError) as exc:
        msg = exc.message if isinstance(exc, InputError) else f"'{text}' is not a whole number"
        raise argparse.ArgumentTypeError(msg) from None


def run(args) -> int:
    from armplan.io.plotset import make_plots

    for path in make_plots(args.dir, frames=args.frames):
        print(path)
    return 0
