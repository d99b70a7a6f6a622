"""``smooth`` and ``track``: turning any trajectory into a verified one, and closed-loop execution."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ocp.cli.common import (EXIT_FAILED, EXIT_OK, EXPORT_HELP, INTERPOLATION_HELP, ROBOT_HELP, add_plant_options,
                            check_out, positive, print_summary, progress, standard_figures, track_settings,
                            write_exports)
from ocp.errors import InputError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    smo = sub.add_parser("smooth", help="turn any joint trajectory into a smooth (jerk-limited, C2) verified one")
    smo.add_argument("trajectory", type=Path, help="input trajectory.csv (any method's)")
    smo.add_argument("--robot", required=True, help=ROBOT_HELP)
    smo.add_argument("--scenario", help="take target, start shape and limits from this scenario (built-in name or "
                                        "TOML file); default: from the file, keeping its own end attitude")
    smo.add_argument("--jerk-limit", type=positive, metavar="RAD_S3",
                     help="|jerk| bound (default 20 x the largest acceleration limit)")
    smo.add_argument("--rate", type=positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    smo.add_argument("--interpolation", choices=("cubic", "quintic"), default="quintic",
                     help=INTERPOLATION_HELP.replace("linear (rates linear, a velocity-controlled motor), ", "")
                     + " (default quintic; a smoothed plan is C2, which linear rates cannot follow exactly)")
    smo.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    smo.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration limit per solve (default 3000)")
    smo.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=EXPORT_HELP)
    smo.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    smo.add_argument("--out", type=Path, help="output directory (default out/smooth-<input's directory name>)")
    smo.set_defaults(handler=_run_smooth)

    trk = sub.add_parser("track", help="execute a plan in closed loop on a simulated plant, re-planning from "
                                       "measurements (shrinking horizon)")
    trk.add_argument("plan", type=Path, help="plan directory written by reorient solve (trajectory.csv, summary.json, "
                                             "robot.toml), exported for linear rate interpolation")
    add_plant_options(trk)
    trk.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    trk.add_argument("--no-plots", action="store_true", help="skip tracking.png")
    trk.add_argument("--out", required=True, type=Path, help="output directory")
    trk.set_defaults(handler=_run_track)


def _run_smooth(args: argparse.Namespace) -> int:
    from ocp.execute.smooth import smooth_trajectory
    from ocp.model.robot import load_robot
    from ocp.plan.io import read_trajectory, write_result
    from ocp.problem.scenario import load_scenario
    from ocp.solver.solve import SolverSettings

    started = time.perf_counter()
    path: Path = args.trajectory
    if args.max_iter < 1:
        raise InputError("--max-iter must be >= 1")
    robot = load_robot(args.robot)
    traj = read_trajectory(path, n_joints=robot.n_joints)
    problem = None
    if args.scenario:
        problem = load_scenario(args.scenario)
        if problem.n_joints != robot.n_joints:
            raise InputError(f"--robot {args.robot} has {robot.n_joints} joints but scenario {args.scenario} has "
                             f"{problem.n_joints}")
    out = args.out or Path("out") / f"smooth-{path.resolve().parent.name or 'input'}"
    check_out(out, [path])
    if out.exists() and out.resolve() == path.resolve().parent:
        raise InputError(f"--out {out} is the input's own directory; choose another --out")
    settings = SolverSettings(tolerance_deg=args.tolerance, rate_hz=args.rate, max_iter=args.max_iter,
                              interpolation=args.interpolation)
    source = f"scenario {problem.name}" if problem is not None else "the file (smoothing keeps the input's own end attitude)"
    print(f"reorient smooth: {path} on {robot.name}, {len(traj.t)} samples, {traj.t[-1]:.4g} s; target from {source}",
          file=sys.stderr)
    result, report = smooth_trajectory(robot, traj, problem=problem, jerk_limit=args.jerk_limit, settings=settings,
                                       progress=progress)
    summary = write_result(out, result, extra={"input": str(path), "scenario": None if problem is None else problem.name,
                                               "smoothing": report, "wall_time_s": time.perf_counter() - started})
    figures = []
    if not args.no_plots:
        from ocp.problem.scenario import default_pointing
        pointing = problem.pointing if problem is not None else default_pointing(
            robot, result.initial_quaternion, result.target_quaternion, result.theta[0])
        figures = standard_figures(result, out, pointing, args.no_plots)
    print_summary(result, summary, out, figures)
    write_exports(out, args.export)
    dev = report["deviation"]
    print(f"  smoothing: duration {report['duration_in']:.4f} s -> {report['duration_out']:.4f} s "
          f"({report['duration_change_s']:+.4f} s, bound {report['duration_bounds'][1]:.4g} s); deviation from the "
          f"input (time-normalised) max {dev['max_deg']:.4g} deg, RMS {dev['rms_deg']:.4g} deg; max |jerk| "
          + ", ".join(f"{v:.4g}" for v in report["max_jerk_rad_s3"]) + " rad/s^3 (limit "
          + ", ".join(f"{v:g}" for v in report["jerk_limit"]) + f"); {report['wall_time_s']:.1f} s")
    for note in report["notes"]:
        print(f"  note: {note}")
    return EXIT_OK if result.success else EXIT_FAILED


def _run_track(args: argparse.Namespace) -> int:
    from ocp.execute.track import read_plan, track, write_track

    settings = track_settings(args, args.plant)
    problem, rows, per = read_plan(args.plan)
    check_out(args.out, [])
    if args.out.resolve() == args.plan.resolve():
        raise InputError(f"--out {args.out} is the plan's own directory; choose another --out")
    if settings.plant == "mujoco":
        from ocp.model.mjcf import mujoco_model
        mujoco_model(problem.robot)   # fails early, in one line, without MuJoCo
    print(f"reorient track: {args.plan} ({problem.name}, {rows.end / rows.rate_hz:.3f} s at {rows.rate_hz:g} Hz) "
          f"on the {settings.plant} plant, re-planning at {settings.replan_hz:g} Hz", file=sys.stderr)
    run = track(problem, rows, settings, samples_per_interval=per, progress=progress)
    summary, files = write_track(args.out, problem, run, plan_dir=args.plan, tolerance_deg=args.tolerance)
    if not args.no_plots:
        from ocp.viz.plots import plot_tracking
        files.append(plot_tracking(run, args.out / "tracking.png", title=f"{problem.name}: {settings.plant} plant"))
    stats = run.replan_stats()
    lines = [f"  plant: {settings.plant}" + (f", model errors +-{100 * settings.perturb:g} % (CM {100 * settings.cm_error:g} "
                                             f"% of link size), seed {settings.seed}" if settings.plant == "perturbed" else "")
             + (f", PD servos at {settings.bandwidth_hz:g} Hz with torque feed-forward" if settings.plant == "mujoco" else "")
             + f"; delay {settings.delay_s:g} s, attitude noise {settings.noise_deg:g} deg"]
    if stats["count"]:
        lines.append(f"  re-plans: {stats['count']} at {settings.replan_hz:g} Hz ({stats['kept_plan']} kept the plan: "
                     f"{stats['failed']} failed, {stats['worse']} would have ended further from the target; "
                     f"{stats['best_effort']} best effort taken); time median "
                     f"{1000 * stats['median_s']:.0f} ms, max {1000 * stats['max_s']:.0f} ms; iterations median "
                     f"{stats['median_iterations']:g}, max {stats['max_iterations']}; solvers built in "
                     f"{run.prepare_s:.2f} s before the run")
    if run.estimated_factors is not None:
        f = run.estimated_factors
        lines.append(f"  model fit: mass factors {' '.join(f'{v:.3f}' for v in f[:, 0])}, inertia factors "
                     f"{' '.join(f'{v:.3f}' for v in f[:, 1])} (prior +-{100 * settings.model_uncertainty:g} %; "
                     f"--no-estimate re-plans with the nominal model)")
    where = "the plan's end" if problem.deadline is None else f"the deadline ({problem.deadline.seconds:.4g} s)"
    lines.append(f"  final attitude error: closed loop {run.end_error_deg:.4g} deg at {where}, open loop "
                 f"{run.open_loop_error_deg:.4g} deg; final shape error {run.final_shape_error:.2g} rad")
    if run.corrections:
        lines.append(f"  corrections: {len(run.corrections)} in {run.overrun_s:.3f} s after the end (planned in "
                     f"{sum(c['compute_s'] for c in run.corrections):.1f} s): "
                     + " -> ".join([f"{run.corrections[0]['error_before_deg']:.3g}"]
                                   + [f"{c['error_after_deg']:.3g}" for c in run.corrections if c["success"]]) + " deg")
    if run.clearance is not None:
        lines.append(f"  clearance: {1000 * run.clearance.min_clearance_m:.3g} mm (links {run.clearance.links[0]} and "
                     f"{run.clearance.links[1]}, t = {run.clearance.time:.3f} s; margin "
                     f"{1000 * problem.collision_margin:g} mm)")
    lines.append(f"  {'SUCCESS' if summary['success'] else 'FAILED: ' + summary['message']}")
    lines.append(f"  wrote {args.out}/: " + ", ".join(f.name for f in files) + f" ({run.elapsed_s:.1f} s)")
    print("\n".join(lines))
    return EXIT_OK if summary["success"] else EXIT_FAILED

