"""``armplan view DIR``: write (or refresh) the 3-D viewer of an output folder."""

from __future__ import annotations

import argparse

HELP = """\
Write DIR/viewer.html from the files in DIR and print its path: one self-contained page (three.js
inlined, no server, no network) that plays the motion in 3-D, with the links coloured by how
close their joints come to the velocity and torque limits, the planned and simulated hand paths
and the waypoints. Open it in any browser; 'armplan plan' writes it too (unless --no-viewer).

DIR is an output folder of 'armplan plan' (trajectory.csv, sim.csv, summary.json), or a folder
with the tracking log of 'armplan simulate --out DIR/sim.csv', or a CSV file: a trajectory in
armplan's columns (say one checked by 'armplan check') or a tracking log; its page is written
beside it as FILE.html.

--png and --gif take pictures of the page in headless Chromium (needs Playwright for Python:
pip install 'armplan[viewer]', and a chromium on PATH or in $ARMPLAN_CHROMIUM).
"""

EPILOG = """\
examples:
  armplan plan problems/circle.yaml --quiet && armplan view results/circle --open
  armplan simulate traj.csv --problem problems/reach.yaml --out /tmp/run/sim.csv
  armplan view /tmp/run
  armplan view my_trajectory.csv          writes my_trajectory.html
  armplan view my_trajectory.csv --problem problems/fail_collision.yaml   (its obstacles too)
  armplan view results/wave --gif docs/wave.gif --frames 48
  armplan view results/both_arms --png docs/viewer.png --time 0.6
"""


MAX_GIF_FRAMES = 300
"""Bound on --frames (each frame is a screenshot, ~0.1-0.3 s in software WebGL)."""


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="write the 3-D viewer (viewer.html) of an output folder",
                       description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", metavar="DIR", help="an output folder (plan or simulate) or a CSV file")
    p.add_argument("--problem", metavar="FILE",
                   help="a problem file: its robot, waypoints, start, obstacles and held object "
                        "(for a CSV or a simulate log, which do not say them)")
    p.add_argument("--robot", metavar="FILE",
                   help="robot file (default: the problem's, the one summary.json names, or "
                        "the humanoid)")
    p.add_argument("-o", "--output", metavar="FILE", help="where to write (default DIR/viewer.html, or FILE.html)")
    p.add_argument("--open", action="store_true", help="open it in the default browser")
    p.add_argument("--png", metavar="FILE", help="also save a screenshot of the page")
    p.add_argument("--time", type=float, metavar="S",
                   help="time of the screenshot in s (default: the middle of the motion)")
    p.add_argument("--gif", metavar="FILE", help="also save an animated GIF of the motion")
    p.add_argument("--frames", type=int, default=40, help=f"frames of the GIF, 2 to {MAX_GIF_FRAMES} (default 40)")
    p.add_argument("--camera", choices=("iso", "front", "side", "top"), default="iso",
                   help="camera of --png and --gif (default iso, a 3/4 view)")
    p.set_defaults(func=run)


def run(args) -> int:
    import webbrowser

    from armplan.errors import InputError
    from armplan.io.viewer import write_viewer
    from armplan.model.robot import load_robot

    if args.gif and not 2 <= args.frames <= MAX_GIF_FRAMES:
        raise InputError(f"expected 2 to {MAX_GIF_FRAMES} frames, got {args.frames}",
                         source="<command line>", path="--frames")
    robot = load_robot(args.robot) if args.robot else None
    problem = None
    if args.problem:
        from armplan.problem import load_problem

        problem = load_problem(args.problem)
    path = write_viewer(args.dir, robot=robot, dest=args.output, problem=problem)
    print(path)
    if args.png or args.gif:
        import sys

        from armplan.io import viewer_capture

        what = " and ".join(x for x in (args.png and "a screenshot",
                                        args.gif and f"{args.frames} GIF frames") if x)
        print(f"taking {what} in headless Chromium ...", file=sys.stderr, flush=True)

        for made in viewer_capture.capture(path, png=args.png, gif=args.gif, time_s=args.time,
                                           frames=args.frames, view=args.camera):
            print(made)
    if args.open:
        try:
            opened = webbrowser.open(path.resolve().as_uri())
        except webbrowser.Error:
            opened = False
        if not opened:
            print(f"no browser to open here; open {path} in one", flush=True)
    return 0
