"""``solve``, ``gait`` and ``bound``: planning a reorientation, its fastest gait and its lower bounds."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ocp.cli.common import (EXIT_FAILED, EXIT_OK, EXPORT_HELP, INTERPOLATION_CHOICES, INTERPOLATION_HELP, ROBOT_HELP,
                            add_executor, check_out, curvature_map, floats, ipopt_options, objective_weights, percent,
                            positive, print_summary, problem_from_args, progress, SOLVER_CHOICES, standard_figures,
                            write_exports)
from ocp.cli.library import check_library_option, initial_attitude, momentum_vector
from ocp.errors import InputError, ReorientError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    gait = sub.add_parser("gait", help="the fastest gait: the periodic joint loop that turns the body fastest "
                                       "about the scenario's turn axis")
    gait.add_argument("scenario", help="built-in scenario name or scenario TOML file (robot, limits, start shape, axis)")
    gait.add_argument("--robot", help=f"use this robot instead of the scenario's ({ROBOT_HELP})")
    gait.add_argument("--starts", type=int, default=6, metavar="K", help="seeded starts: ellipses and figure-eights "
                                                                        "both ways round (default 6)")
    gait.add_argument("--intervals", type=int, default=40, metavar="N", help="mesh intervals per cycle (default 40)")
    gait.add_argument("--seed", type=int, default=0, help="seed of the starts (default 0)")
    gait.add_argument("--free-axis", action="store_true",
                      help="maximise the turn about the axis without holding the cycle's off-axis rotation at zero "
                           "(the relaxation the gait estimate of a lower bound uses)")
    gait.add_argument("--no-plots", action="store_true", help="skip the PNG figure")
    gait.add_argument("--out", required=True, type=Path, help="output directory (gait.csv, gait.json, gait.png)")
    gait.add_argument("--max-acceleration", type=positive, metavar="RAD_S2", help=argparse.SUPPRESS)
    gait.set_defaults(handler=_run_gait, joint_limit=None, no_joint_limits=False, objective=None, duration=None,
                      control=None, jerk_limit=None, wrap=False)

    bnd = sub.add_parser("bound", help="lower bounds on the minimum reorientation time: certified (two-joint robots "
                                       "whose attitude is one angle) and the gait estimate")
    bnd.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    bnd.add_argument("--robot", help=f"use this robot instead of the scenario's ({ROBOT_HELP})")
    bnd.add_argument("--cells", type=int, default=48, metavar="N",
                     help="grid cells per joint of the certified bound's linear program (default 48)")
    bnd.add_argument("--certified", action="store_true", help="require the certified bound (exit 2 where it does not "
                                                              "apply) and skip the gait estimate")
    bnd.add_argument("--no-plots", action="store_true", help="skip the PNG figure")
    bnd.add_argument("--out", type=Path, help="output directory (bound.json, bound.png)")
    bnd.add_argument("--max-acceleration", type=positive, metavar="RAD_S2", help=argparse.SUPPRESS)
    bnd.set_defaults(handler=_run_bound, joint_limit=None, no_joint_limits=False, objective=None, duration=None,
                     control=None, jerk_limit=None, wrap=False)

    sol = sub.add_parser("solve", help="plan an optimal reorientation (direct collocation + IPOPT)")
    sol.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    sol.add_argument("--robot", help=f"use this robot instead of the scenario's ({ROBOT_HELP})")
    sol.add_argument("--initial-attitude", type=initial_attitude, metavar="PHI,RHO,PSI",
                     help="start from this attitude instead of the scenario's (Euler XYZ, deg)")
    sol.add_argument("--initial-momentum", type=momentum_vector, metavar="LX,LY,LZ",
                     help="initial angular momentum about the CM, N m s, world frame, instead of the scenario's "
                          "(with --library: the nearest momentum's plans start it)")
    sol.add_argument("--library", type=Path, metavar="DIR",
                     help="start from the nearest plan of this library (reorient family) and its multipliers: "
                          "its mesh re-solved, then the controller-exact step")
    sol.add_argument("--objective", type=objective_weights, help="time | energy | acceleration | jerk, or weights "
                                                          "like time=1,energy=0.01")
    sol.add_argument("--duration", type=floats, metavar="S", help="fixed duration S, or bounds LO,HI (s)")
    sol.add_argument("--joint-limit", type=positive, metavar="DEG", help="symmetric joint range about the start, deg")
    sol.add_argument("--no-joint-limits", action="store_true", help="drop the position limits")
    sol.add_argument("--max-acceleration", type=positive, metavar="RAD_S2",
                     help="acceleration limit of every joint (also what a URDF robot without one gets)")
    sol.add_argument("--control", choices=("acceleration", "jerk"), help="piecewise-constant accelerations "
                                                                         "(default) or jerks")
    sol.add_argument("--jerk-limit", type=positive, metavar="RAD_S3", help="|jerk| bound with --control jerk")
    sol.add_argument("--wrap", action="store_true", help="joints may end whole turns away from the start")
    sol.add_argument("--transcription", default="radau", help="radau (default), legendre or trapezoidal")
    sol.add_argument("--nodes", type=int, help="mesh intervals (default: from the duration, refined as needed)")
    sol.add_argument("--degree", type=int, default=3, help="collocation degree (default 3)")
    sol.add_argument("--warm-start", default="auto", metavar="auto|FAMILY|FILE.csv",
                     help="initial guess (default auto: elliptic joint loops, both ways round "
                          "below 6 joints); FAMILY: loops, gait or an installed plugin's (the thesis's "
                          "methods add sinusoid, gradient, adaptive)")
    sol.add_argument("--rate", type=positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    sol.add_argument("--interpolation", choices=INTERPOLATION_CHOICES,
                     help=INTERPOLATION_HELP + " (default linear; quintic with --control jerk)")
    sol.add_argument("--controller-exact", action=argparse.BooleanOptionalAction, default=True,
                     help="re-solve on a mesh aligned with the export grid so that the export is exact under "
                          "--interpolation (default; --no-controller-exact keeps the plan as solved)")
    sol.add_argument("--time-margin", type=percent, default=0.0, metavar="PCT",
                     help="extra duration over the optimum of the controller-exact plan, %% (default 0); more "
                          "leaves a closed-loop controller room to correct model errors (reorient track)")
    sol.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    sol.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration limit (default 3000)")
    sol.add_argument("--ipopt", action="append", default=[], metavar="KEY=VALUE",
                     help="extra IPOPT option, repeatable (e.g. --ipopt linear_solver=ma57)")
    sol.add_argument("--compile", choices=("auto", "always", "never"), default="auto",
                     help="compile the per-interval derivative functions to C, cached on disk (default auto: "
                          "when a C compiler is found)")
    sol.add_argument("--derivatives", choices=("assembled", "casadi"), default="assembled",
                     help="NLP Jacobian/Hessian summed from per-interval blocks (default) or CasADi's AD of the "
                          "whole NLP (reference)")
    sol.add_argument("--linear-solver", default="auto", metavar="NAME",
                     help="IPOPT linear solver (default auto: ma57 when an HSL library is installed, else mumps)")
    sol.add_argument("--solver", choices=SOLVER_CHOICES, default="auto",
                     help="NLP solver of every mesh: ipopt, or fatrop (the NLP ordered stage by stage, a Riccati "
                          "factorisation per stage); default auto: ipopt, the faster on every scenario measured")
    sol.add_argument("--seed", type=int, default=0, help="seed of the warm start search (default 0)")
    sol.add_argument("--starts", type=int, default=1, metavar="K",
                     help="multi-start: K seeded loop warm starts, keep the best verified plan (default 1)")
    sol.add_argument("--jobs", type=int, default=1, metavar="J", help="parallel processes for --starts (default 1)")
    add_executor(sol, "the --starts", jobs=False)
    sol.add_argument("--verbose", action="store_true", help="show IPOPT's full log")
    sol.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=EXPORT_HELP)
    sol.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    sol.add_argument("--out", type=Path, help="output directory (default out/SCENARIO)")
    sol.set_defaults(handler=_run_solve)


def _run_solve(args: argparse.Namespace) -> int:
    from ocp.check.reachability import UnreachableError
    from ocp.plan.io import write_refusal, write_result
    from ocp.solver.solve import SolverSettings, check_controller_exact, solve
    from ocp.warmstart import family_names

    started = time.perf_counter()
    problem = problem_from_args(args)
    if args.initial_attitude is not None:
        from ocp.model.rotations import quat_from_euler_xyz
        problem = problem.replace(initial_quaternion=quat_from_euler_xyz(np.radians(args.initial_attitude)))
    if args.initial_momentum is not None:
        problem = problem.replace(initial_momentum=np.asarray(args.initial_momentum, float))
    check_library_option(args)
    library = None
    if args.library is not None:
        from ocp.tools.library import Library
        library = Library(args.library)
        library.check(problem)
    warm = args.warm_start
    strategies = ["auto"] + [name for name in family_names() if name != "file"]
    if warm not in strategies and not Path(warm).is_file():
        raise InputError(f"--warm-start must be {', '.join(strategies)} or an existing trajectory.csv "
                         f"(got {warm!r})")
    interpolation = args.interpolation or ("quintic" if problem.control == "jerk" else "linear")
    settings = SolverSettings(transcription=args.transcription, degree=args.degree, nodes=args.nodes,
                              tolerance_deg=args.tolerance, rate_hz=args.rate, interpolation=interpolation,
                              controller_exact=args.controller_exact, time_margin=args.time_margin / 100.0,
                              max_iter=args.max_iter, ipopt=ipopt_options(args.ipopt), verbose=args.verbose,
                              seed=args.seed, compile=args.compile, derivatives=args.derivatives,
                              linear_solver=args.linear_solver, nlp_solver=args.solver)
    check_controller_exact(problem, settings)
    out = args.out or Path("out") / problem.name
    check_out(out, [Path(warm)] if warm not in strategies else [])
    print(f"reorient solve: {problem.name} on {problem.robot.name}, turn {math.degrees(problem.turn_angle):.4g} deg, "
          f"objective {problem.objective}", file=sys.stderr)
    if args.scheduler and args.starts < 2:
        raise InputError("--scheduler runs the --starts on a Dask cluster; add --starts K with K >= 2")
    if library is not None:
        result = library.plan(problem, settings, progress=progress)
    elif args.starts > 1:
        if warm != "auto":
            raise InputError("--starts builds its own warm starts; drop --warm-start")
        from ocp.solver.multistart import solve_multistart
        result, _ = solve_multistart(problem, settings, starts=args.starts, jobs=args.jobs, progress=progress,
                                     scheduler=args.scheduler)
    else:
        try:
            result = solve(problem, settings, guess=warm, progress=progress)
        except UnreachableError as exc:   # answered before solving: the directory says why, exit 2
            write_refusal(out, problem, exc, extra={"wall_time_s": time.perf_counter() - started})
            raise
    summary = write_result(out, result, extra={"scenario": problem.name, "wall_time_s": time.perf_counter() - started})
    figures = standard_figures(result, out, problem.pointing, args.no_plots, joint_path=f"Joint path: {problem.name}",
                       problem=problem)
    print_summary(result, summary, out, figures)
    write_exports(out, args.export)
    return EXIT_OK if result.success else EXIT_FAILED


def _run_gait(args: argparse.Namespace) -> int:
    import json

    from ocp.plan.io import _clean
    from ocp.warmstart.gait import GaitSettings, cached_gait, check_gait_applies, fastest_gait

    started = time.perf_counter()
    problem = problem_from_args(args)
    settings = GaitSettings(intervals=args.intervals, starts=args.starts, seed=args.seed)
    check_out(args.out, [])
    print(f"reorient gait: {problem.name} on {problem.robot.name}, turn axis {np.round(problem.turn_axis_world, 4).tolist()} "
          "(world)", file=sys.stderr)
    free = cached_gait(problem, settings=settings, constrain_axis=False, progress=progress)
    gait, note = free, None
    if not args.free_axis and check_gait_applies(problem, free.axis_body):
        try:
            gait = fastest_gait(problem, settings=settings, constrain_axis=True, progress=progress, free=free)
        except ReorientError:
            note = (f"no cycle that turns about the axis alone was found (the fastest cycle turns about an axis "
                    f"{math.degrees(math.atan2(math.sin(math.radians(free.off_axis_deg)), math.sin(free.turn))):.2g} deg "
                    "from it); written: the free-axis gait (its off-axis part adds up over repetitions: the gait "
                    "warm start pairs it with its mirror image)")
    args.out.mkdir(parents=True, exist_ok=True)
    j = problem.n_joints
    header = ["t"] + [f"{p}_{k + 1}" for p in ("theta", "dtheta", "ddtheta") for k in range(j)] + ["qw", "qx", "qy", "qz"]
    np.savetxt(args.out / "gait.csv", np.column_stack([gait.t, gait.theta, gait.dtheta, gait.ddtheta, gait.quaternion]),
               delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    summary = {"scenario": problem.name, "robot": problem.robot.name, **gait.summary(),
               "estimate_s": gait.time_estimate(problem.turn_angle), "angle_rad": problem.turn_angle,
               "free_axis": free.summary(), "note": note, "wall_time_s": time.perf_counter() - started}
    (args.out / "gait.json").write_text(json.dumps(_clean(summary), indent=2) + "\n", encoding="utf-8")
    files = ["gait.csv", "gait.json"]
    if not args.no_plots:
        from ocp.viz.plots import plot_joint_path, plot_joints
        title = (f"Fastest gait of {problem.robot.name}: {math.degrees(gait.turn):.3g} deg per {gait.period:.3g} s cycle")
        if j == 2:
            loop = np.vstack([gait.theta, gait.theta[:1]])
            plot_joint_path([("gait", loop)], args.out / "gait.png", title=title,
                            curvature=curvature_map(problem, gait.theta))
        else:
            plot_joints(gait.t, gait.theta, args.out / "gait.png", limits=problem.limits, title=title)
        files.append("gait.png")
    held = "held at zero" if gait.axis_constrained else "free"
    print(f"  gait: rate {gait.rate:.4g} rad/s ({math.degrees(gait.rate):.3g} deg/s) about the axis; cycle {gait.period:.4g} s, "
          f"turn per cycle {gait.turn:.4g} rad ({math.degrees(gait.turn):.3g} deg); off-axis rotation {gait.off_axis_deg:.3g} "
          f"deg per cycle ({held})")
    print(f"  re-simulated cycle: turn {gait.resimulated['turn_rad']:.6g} rad, off-axis {gait.resimulated['off_axis_deg']:.3g} deg")
    print(f"  {math.degrees(problem.turn_angle):.4g} deg at this rate: {gait.time_estimate(problem.turn_angle):.4g} s "
          f"({problem.turn_angle / gait.turn:.3g} cycles)")
    if gait is not free:
        print(f"  free-axis gait (the gait estimate's relaxation): rate {free.rate:.4g} rad/s, cycle {free.period:.4g} s")
    if note:
        print(f"  note: {note}")
    print(f"  wrote {args.out}/: " + ", ".join(files) + f" ({time.perf_counter() - started:.1f} s)")
    return EXIT_OK


def _run_bound(args: argparse.Namespace) -> int:
    import json

    from ocp.plan.io import _clean
    from ocp.solver.bound import (certified_bound, check_certified_applies, check_gait_estimate_applies, curvature_grid,
                                  gait_estimate, joint_box)

    started = time.perf_counter()
    if args.cells < 4:   # checked before anything runs: the certified bound may not apply and never read it
        raise InputError(f"--cells must be an integer >= 4 (got {args.cells}; default 48)")
    problem = problem_from_args(args)
    if args.out is not None:
        check_out(args.out, [])
    print(f"reorient bound: {problem.name} on {problem.robot.name}, turn {math.degrees(problem.turn_angle):.4g} deg",
          file=sys.stderr)
    lines, out = [], {"scenario": problem.name, "robot": problem.robot.name, "angle_rad": problem.turn_angle}
    certified = None
    try:
        check_certified_applies(problem)
    except InputError as exc:
        if args.certified:
            raise
        lines.append(f"  certified bound: does not apply ({exc.detail})")
        out["certified"] = {"applies": False, "reason": exc.detail}
    else:
        certified = certified_bound(problem, cells=args.cells, progress=progress)
        lines.append(f"  certified bound: T >= {certified.seconds:.4g} s (turn rate at most {certified.rate:.4g} rad/s "
                     f"within the speed limits; {args.cells} x {args.cells} cells, {certified.detail['elapsed_s']:.1f} s)")
        out["certified"] = {"applies": True, **certified.summary()}
    estimate = None
    if not args.certified:
        try:
            check_gait_estimate_applies(problem)
        except InputError as exc:
            lines.append(f"  gait estimate: does not apply ({exc.detail})")
            out["gait_estimate"] = {"applies": False, "reason": exc.detail}
        else:
            estimate = gait_estimate(problem, progress=progress)
            lines.append(f"  gait estimate: T ~ {estimate.seconds:.4g} s (fastest loop found {estimate.rate:.4g} rad/s, "
                         f"cycle {estimate.detail['period_s']:.4g} s; a local search, so an estimate)")
            out["gait_estimate"] = estimate.summary()
    out["wall_time_s"] = time.perf_counter() - started
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bound.json").write_text(json.dumps(_clean(out), indent=2) + "\n", encoding="utf-8")
        files = ["bound.json"]
        if not args.no_plots and problem.n_joints == 2:
            from ocp.model.rotations import quat_to_matrix
            from ocp.viz.plots import plot_joint_path
            box, _ = joint_box(problem)
            axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
            region = None
            winding = getattr(certified, "_winding", None) if certified is not None else None
            if winding is not None:
                n1, n2 = winding.shape
                region = (np.linspace(box[0, 0], box[0, 1], n1 + 1)[:-1] + 0.5 * (box[0, 1] - box[0, 0]) / n1,
                          np.linspace(box[1, 0], box[1, 1], n2 + 1)[:-1] + 0.5 * (box[1, 1] - box[1, 0]) / n2, winding)
            series = []
            if estimate is not None:
                from ocp.warmstart.gait import cached_gait
                gait = cached_gait(problem, constrain_axis=False)
                series.append(("fastest gait found", np.vstack([gait.theta, gait.theta[:1]])))
            else:
                series.append(("start shape", np.vstack([problem.joint_start, problem.joint_start])))
            plot_joint_path(series, args.out / "bound.png", title=f"Curvature map of {problem.robot.name}",
                            curvature=curvature_grid(problem.robot, axis, box, 121), region=region)
            files.append("bound.png")
        lines.append(f"  wrote {args.out}/: " + ", ".join(files))
    print("\n".join(lines))
    return EXIT_OK

