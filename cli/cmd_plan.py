"""``armplan plan PROBLEM.yaml``: the whole pipeline, from a problem file to an output folder."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

from armplan_cli.common import print_json

HELP = """\
Plan a problem file end to end:
  IK (closed form first, CasADi fallback) -> Cartesian path (continuous, within tolerance)
  -> time parametrization (checked at 1 kHz against every limit): by default the
     jerk-limited CasADi timing on the path (timing.method casadi: velocity, acceleration,
     jerk and torque limits; the summary's timing.enforces lists them); toppra (no jerk
     limit), ruckig and optimal when the problem file names them
  -> computed-torque tracking in PyBullet (with the problem's model mismatch) -> outputs.

Outputs, written atomically into DIR (default results/<problem name>/):
  trajectory.csv  t, per joint q, qd, qdd, tau, per hand x, y, z and quaternion (units in header)
  sim.csv         simulated tracking: t, per joint q, q_d, e, tau, hand xyz and desired
  summary.json    every figure printed, versions, problem hash and seed
  robot.urdf      the robot as simulated
  viewer.html     the motion in 3-D: one offline page, open it in a browser ('armplan view')
  plots/          q, qd, qdd, tau against limits; hand path; tracking; bone frames
"""

EPILOG = """\
exit codes:
  0  success
  1  planning failed (unreachable waypoint, infeasible limits, discontinuous path)
  2  bad input (malformed problem file, unknown key or name)
  3  planned, but validation failed its tolerances (tracking or limits); outputs written

examples:
  armplan plan problems/reach.yaml
  armplan plan problems/circle.yaml -o /tmp/circle --json
  armplan plan problems/wave.yaml --quiet && armplan plot results/wave
  armplan plan problems/pick_place.yaml --no-plots --json > summary.json
"""


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan, time, simulate and export a problem file",
                       description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("problem", metavar="PROBLEM.yaml", help="problem file (see problems/)")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="output folder (default: results/<problem name>/)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress or summary on stderr/stdout")
    p.add_argument("--no-plots", action="store_true",
                   help="skip plots/ (as output.plots: false; saves the plot workers' CPU, "
                        "about 2.5 s of it for reach; 'armplan plot DIR' draws them later)")
    p.add_argument("--no-viewer", action="store_true",
                   help="skip viewer.html (as output.viewer: false; 'armplan view DIR' writes "
                        "it later)")
    p.set_defaults(func=run)


def _moves_line(moves) -> str:
    """The free-path moves of timing.method optimal against their fixed reference path (the
    straight joint path, or the path stage's collision-free move), and their clearance rows."""
    g = [m["gain"] for m in moves]
    if "effort_ratio" in g[0]:
        r = [x["effort_ratio"] for x in g]
        what = "effort"
    else:
        r = [x["duration_ratio"] for x in g]
        what = "duration"
    refs = {m.get("reference", "straight joint path") for m in moves}
    ref = refs.pop() if len(refs) == 1 else "fixed path"
    line = (f"  free path       {len(moves)} move(s), {what} {min(r):.4f}-{max(r):.4f}x the "
            f"jerk-limited timing of the {ref}")
    cl = [m["clearance"] for m in moves if "clearance" in m]
    if cl:
        line += (f"; clearance rows for {max(len(c['active_pairs']) for c in cl)} near pair(s) "
                 f"(within {1e3 * cl[0]['activation_m']:.0f} mm), min "
                 f"{1e3 * min(c['min_clearance_m'] for c in cl):.1f} mm")
    return line


def format_summary(result, out_dir: Path) -> str:
    """The console summary of a :class:`armplan.pipeline.PlanResult` (the figures
    summary.json holds, in a few lines)."""
    from armplan.timing.methods import TIMING_METHODS, method_of

    pb, tr, pr = result.problem, result.traj, result.path.report
    ratios = result.limit_ratios
    label = tr.report.extras.get("method", tr.method)  # summary.json's timing.method
    method = method_of(label)
    limits_jerk = method is None or method.limits_jerk
    moves = tr.report.extras.get("moves")
    lines = [f"problem {pb.name}: chain {result.path.chain}, {len(tr.joint_names)} joints, "
             f"seed {pb.seed}",
             f"  duration        {tr.duration:.3f} s ({label}, "
             f"{tr.t.shape[0]} samples at {1e3 * tr.dt:g} ms)",
             f"  timing method   {pb.timing.method} ("
             f"{'named by the problem file' if pb.timing.named else 'the default'}), enforces "
             + ", ".join(TIMING_METHODS[pb.timing.method].enforces),
             "  max |x| / limit " + ", ".join(f"{k} {v:.4f}" for k, v in ratios.items()
                                              if k != "jerk" or limits_jerk)
             + ("" if limits_jerk else
                f"  ({label} does not limit jerk: {ratios['jerk']:.1f})"),
             f"  path deviation  {1e3 * pr.max_position_deviation_m:.4f} mm / "
             f"{math.degrees(pr.max_orientation_deviation_rad):.4f} deg "
             f"(tolerance {1e3 * pb.path.tol_pos:g} mm / "
             f"{math.degrees(pb.path.tol_rot):g} deg)" + _orientation_note(pr, pb.path.tol_roll),
             *([_moves_line(moves)] if moves else []),
             *([f"  corners blended {len(pr.blends)}, passed at up to "
                f"{1e3 * max(b.corner_cut_m for b in pr.blends):.1f} mm from the waypoint"]
               if pr.blends else []),
             f"  joint step      {pr.max_knot_step_rad:.4f} rad between "
             f"knots (bound {pr.joint_step_bound_rad:.4f} rad)",
             "  IK methods      " + ", ".join(f"{m} x{c}" for m, c in
                                               Counter(map(str, pr.ik_method)).items())]
    col = result.clearance
    if col is not None and col.distances.size:
        lines.append(f"  clearance       min {1e3 * col.min_clearance:.1f} mm "
                     f"({col.min_pair}, t = {col.min_time:.3f} s; margin "
                     f"{1e3 * col.margin_m:g} mm), {len(col.pairs)} pairs x "
                     f"{col.samples} samples, <= "
                     f"{1e3 * col.max_motion_between_samples_m:.2f} mm between samples")
    if result.sim is not None:
        for name, r in result.sim.results.items():
            lines.append(f"  tracking {name:16s} rms {r.rms_error:.3e} rad, max "
                         f"{r.max_error:.3e} rad, hand {r.hand_error_max_mm:.3f} mm, "
                         f"peak tau {max(r.peak_torque_ratio):.2f} x limit, saturated "
                         f"{100 * r.saturated_fraction:.1f} %")
    contacts = result.sim.primary.contacts if result.sim is not None else None
    if contacts is not None:
        first = (f"; first {contacts.first[0]} at t = {contacts.first[1]:.3f} s"
                 if contacts.first else "")
        lines.append(f"  contacts        {contacts.contact_samples} of {contacts.samples} "
                     f"simulation steps in contact in PyBullet (checked during the simulation, "
                     f"every {contacts.every} step){first}")
    st = result.stage_s
    lines.append("  time per stage  " + ", ".join(f"{k} {v:.2f} s" for k, v in st.items()))
    lines.append("  verdict         " + ("PASS" if result.passed else
                                         "FAIL: " + "; ".join(map(str, result.failures))))
    lines.append(f"  outputs         {out_dir}/")
    return "\n".join(lines)


def run(args) -> int:
    from armplan.io.plotpool import plot_pool

    t_start = time.perf_counter()
    # the plot workers start first and warm up while the pipeline runs (no-op when unused)
    with plot_pool(0 if args.no_plots else None) as pool:
        return _run(args, t_start, pool)


def _run(args, t_start: float, pool) -> int:
    from armplan.io.export import check_destination
    from armplan.problem.build import load_problem

    quiet = args.quiet

    def progress(msg: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - t_start:6.2f} s] {msg}", file=sys.stderr, flush=True)

    problem = load_problem(args.problem)
    if args.no_plots:
        problem = replace(problem, output=replace(problem.output, plots=False))
    if args.no_viewer:
        problem = replace(problem, output=replace(problem.output, viewer=False))
    progress(f"problem {problem.name}: {args.problem} is valid")
    if pool is not None and problem.output.plots:  # the figures are built while it plans
        from armplan.io.plotset import prepare_figures

        prepare_figures(pool, len(problem.moving.joint_names), problem.output.frames)
    out_dir = Path(args.output) if args.output else Path("results") / problem.name
    check_destination(out_dir, folder=True)  # before the work, not after it
    from armplan.pipeline import Outputs, plan_problem  # the solvers: only for valid input

    # the folder is built beside out_dir while planning: the plots that need only the
    # trajectory draw on the workers during the simulation
    with Outputs.open(out_dir, progress=progress,
                      plot_executor=pool if problem.output.plots else None) as outputs:
        result = plan_problem(problem, progress=progress, on_trajectory=outputs.trajectory)
        outputs.finish(result)
    summary = result.summary
    if args.json:
        print_json(summary)
    elif not quiet:
        print(format_summary(result, out_dir))
    return 0 if result.passed else 3


def _orientation_note(report, tol_roll: float | None) -> str:
    """What the orientation deviation measures when it is not the whole rotation: axis
    targets (that axis' direction, the rotation about it free) and the roll about the
    fingers (``tol_roll`` rad), reported apart."""
    note = ""
    axes = [k.split()[0] for k in report.orientation_targets if k.endswith(" axis")]
    if axes:
        note += "; orientation = the " + ", ".join(axes) + " direction (the rotation about it free)"
    if report.max_roll_deviation_rad is not None and tol_roll is not None:
        note += (f"; roll about the fingers {math.degrees(report.max_roll_deviation_rad):.4f} "
                 f"deg (tolerance {math.degrees(tol_roll):g} deg)")
    return note
