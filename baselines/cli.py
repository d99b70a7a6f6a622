"""The thesis's methods on the ``reorient`` command line: ``reorient baseline sinusoid|gradient|adaptive``
and the thesis's studies ``reorient study delay|initial-offset|amplitude|parameters``.

:func:`add_parsers` and :func:`add_studies` are what the ``reorient.commands`` and
``reorient.studies`` entry points in ``pyproject.toml`` name; the command line calls them with its
subparsers and those of ``reorient study`` (:mod:`ocp.plugins`).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ocp.cli.common import (AXES, DEFAULT_OUT, EXIT_FAILED, EXIT_OK, EXPORT_HELP, ROBOT_HELP, Parser, add_executor, check_out, floats,
                            positive, print_summary, progress, rotate, standard_figures, write_exports)
from ocp.errors import InputError

__all__ = ["add_parsers", "add_studies"]


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    base = sub.add_parser("baseline", help="run one of the thesis's methods")
    methods = base.add_subparsers(dest="method", required=True, parser_class=Parser)
    sin = methods.add_parser("sinusoid", help="repeated sinusoidal joint cycles (thesis section 2.2)")
    sin.add_argument("--robot", default="planar3", help=f"{ROBOT_HELP} (default planar3)")
    sin.add_argument("--amplitude", type=floats, help="amplitude(s) A_i in rad, one for all joints or one per joint "
                                                       "(default: searched, eq. 2.24)")
    sin.add_argument("--omega", type=positive, help="joint-1 frequency w_1 in rad/s (default: fastest the limits allow)")
    sin.add_argument("--ratio", type=positive, help="frequency ratio s_1 = w_1/w_2, rounded by eq. 2.22 "
                                                     "(default: best of 2 and 1/2)")
    sin.add_argument("--joint-limit", type=positive, metavar="DEG",
                     help="symmetric joint range limit about the start shape, deg (default: the robot's)")
    sin.add_argument("--target-angle", type=float, default=180.0, metavar="DEG", help="turn to make, deg (default 180)")
    sin.add_argument("--axis", choices=sorted(AXES), default="z", help="world axis of the turn (default z)")
    sin.add_argument("--starts", type=int, default=4, help="random SLSQP starts per ratio (default 4)")
    sin.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    _add_run_outputs(sin)
    sin.set_defaults(handler=_run_sinusoid)

    for name, text in (("gradient", "offline gradient projection on the potential eta (thesis 2.1.2)"),
                       ("adaptive", "offline start, then random targets with attitude feedback (thesis 2.1.3)")):
        grad = methods.add_parser(name, help=text)
        grad.add_argument("scenario", help="built-in scenario name or scenario TOML file")
        for param in ("gamma1", "gamma2", "xi", "alpha"):
            grad.add_argument(f"--{param}", type=float, help=f"{param} (default: the thesis's table for the "
                                                             "built-in scenarios, else our search's)")
        grad.add_argument("--search-budget", type=int, default=0, metavar="N",
                          help="run the parameter search of Fig. 2.7 with up to N random starts first")
        grad.add_argument("--seed", type=int, default=0, help="seed of the search and of the random targets")
        grad.add_argument("--psi-offset", type=float, default=0.0, metavar="RAD",
                          help="start turned by this angle about z (the disturbance of Fig. 2.27)")
        if name == "adaptive":
            grad.add_argument("--t-lim", type=positive, default=10.0, metavar="S",
                              help="longest random-target phase (default 10 s)")
        _add_run_outputs(grad)
        grad.set_defaults(handler=_run_gradient)


_THESIS_TABLES = {"planar3-flip": "thesis Table 2.1", "planar3-flip-limited": "thesis Table 2.2",
                  "spatial4-flip": "thesis Table 2.3"}


def _add_run_outputs(parser: argparse.ArgumentParser) -> None:
    """The options every baseline run shares: export rate, success tolerance, exports, figures, output."""
    parser.add_argument("--rate", type=positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    parser.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                        help="final attitude error counted as success (default 0.01)")
    parser.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=EXPORT_HELP)
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--out", required=True, type=Path, help="output directory")


def _run_sinusoid(args: argparse.Namespace) -> int:
    from baselines.sinusoid import plan_sinusoid
    from ocp.check.verify import VerifySettings, verify
    from ocp.model.robot import load_robot
    from ocp.plan.io import write_result
    from ocp.problem import Limits, Pointing, ReorientationProblem

    robot = load_robot(args.robot)
    if args.starts < 1:
        raise InputError("--starts must be >= 1")
    limits = Limits.from_robot(robot)
    theta0 = np.zeros(robot.n_joints)
    if args.joint_limit is not None:
        half = math.radians(args.joint_limit)
        limits = limits.with_position(np.column_stack([theta0 - half, theta0 + half]))
    amplitudes = None
    if args.amplitude is not None:
        if len(args.amplitude) not in (1, robot.n_joints):
            raise InputError(f"--amplitude needs 1 or {robot.n_joints} values (got {len(args.amplitude)})")
        amplitudes = np.broadcast_to(np.array(args.amplitude), (robot.n_joints,)).copy()
    axis = np.array(AXES[args.axis])
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    print(f"reorient baseline sinusoid: {robot.name}, turn {args.target_angle:g} deg about {args.axis}",
          file=sys.stderr)
    started = time.perf_counter()
    result = plan_sinusoid(robot, limits, q0, axis, math.radians(args.target_angle), theta0=theta0,
                           amplitudes=amplitudes, omega=args.omega, ratio=args.ratio, starts=args.starts,
                           seed=args.seed, rate_hz=args.rate, progress=progress)
    pointing = Pointing.uniform(robot.n_links, body=(0.0, 1.0, 0.0),
                                target=rotate((0.0, 1.0, 0.0), axis, math.radians(args.target_angle)))
    problem = ReorientationProblem(robot=robot, initial_quaternion=q0, target_quaternion=result.target_quaternion,
                                   joint_start=theta0, limits=limits, pointing=pointing,
                                   name=f"sinusoid-{args.target_angle:g}-{args.axis}")
    result = verify(result, problem, VerifySettings(tolerance_deg=args.tolerance))
    summary = write_result(args.out, result, extra={"wall_time_s": time.perf_counter() - started})
    figures = standard_figures(result, args.out, pointing, args.no_plots)
    print_summary(result, summary, args.out, figures)
    write_exports(args.out, args.export)
    return EXIT_OK if result.success else EXIT_FAILED


def _run_gradient(args: argparse.Namespace) -> int:
    import dataclasses

    from baselines import gradient
    from ocp.check.verify import VerifySettings, verify
    from ocp.plan.io import write_result
    from ocp.problem.scenario import load_scenario

    started = time.perf_counter()
    problem = load_scenario(args.scenario)
    problem.check_zero_momentum_rest_to_rest(f"the {args.method} method")
    if args.search_budget < 0:
        raise InputError("--search-budget must be >= 0")
    base = gradient.default_params(problem)
    source = _THESIS_TABLES.get(problem.name, "our search's defaults")
    print(f"reorient baseline {args.method}: {problem.name} on {problem.robot.name}", file=sys.stderr)
    search = None
    if args.search_budget:
        search = gradient.search_gradient(problem, budget=args.search_budget, seed=args.seed, base=base,
                                          progress=progress)
        base, source = search.params, f"search ({search.runs} runs, seed {args.seed})"
    overrides = {k: getattr(args, k) for k in ("gamma1", "gamma2", "xi", "alpha") if getattr(args, k) is not None}
    params = dataclasses.replace(base, **overrides) if overrides else base
    q0 = gradient.offset_attitude(problem.initial_quaternion, args.psi_offset)
    if args.method == "adaptive":
        from baselines.adaptive import run_adaptive
        result = run_adaptive(problem, params, t_lim=args.t_lim, seed=args.seed, initial_psi_offset=args.psi_offset,
                              rate_hz=args.rate)
    else:
        result = gradient.run_gradient(problem, params, initial_quaternion=q0, rate_hz=args.rate)
    result = verify(result, problem, VerifySettings(tolerance_deg=args.tolerance))
    extra = {"scenario": problem.name, "parameters_from": source, "wall_time_s": time.perf_counter() - started,
             "eta_final": result.verification.eta_final}
    if search is not None:
        extra["search"] = {"eta": search.eta, "runs": search.runs, "elapsed_s": search.elapsed_s,
                           "feasible": search.feasible}
    summary = write_result(args.out, result, extra=extra)
    figures = standard_figures(result, args.out, problem.pointing, args.no_plots, joint_path="Joint paths")
    print_summary(result, summary, args.out, figures)
    write_exports(args.out, args.export)
    print(f"  parameters ({source}): " + ", ".join(f"{k} {getattr(params, k):.5g}"
                                                  for k in ("gamma1", "gamma2", "xi", "alpha")))
    return EXIT_OK if result.success else EXIT_FAILED


def add_studies(studies) -> None:
    """Register the thesis's studies on the ``reorient study`` subparsers ``studies``."""
    for name, text, points, span, unit in (
            ("delay", "final psi vs a delay of joint 2's rate profile (Fig. 2.14)", 21, (0.0, 1.0), "s"),
            ("initial-offset", "final eta vs an initial psi offset, open loop and adaptive (Fig. 2.27)", 16,
             (0.0, 1.5), "rad"),
            ("amplitude", "sinusoid turn per cycle vs amplitude, ratio 2 (Fig. 2.33)", 20, (0.1, 2.0), "rad"),
            ("parameters", "Monte-Carlo over link mass/inertia errors, nominal plans open loop", None, None, None)):
        st = studies.add_parser(name, help=text)
        st.add_argument("--scenario", default="planar3-flip", help="built-in scenario name or scenario TOML file "
                                                                   "(default planar3-flip)")
        if points is not None:
            st.add_argument("--points", type=int, default=points, help=f"grid points (default {points})")
            st.add_argument("--range", type=floats, default=list(span), metavar="LO,HI",
                            help=f"grid range, {unit} (default {span[0]:g},{span[1]:g})")
        if name == "delay":
            st.add_argument("--method", choices=("gradient", "ocp"), default="gradient",
                            help="whose trajectory to delay (default gradient, thesis Table 2.1)")
        if name == "parameters":
            st.add_argument("--samples", type=int, default=20, help="perturbed robots (default 20)")
            st.add_argument("--error", type=float, default=5.0, metavar="PERCENT",
                            help="half-width of the uniform mass/inertia factors, %% (default 5)")
            st.add_argument("--methods", default="ocp,sinusoid,gradient",
                            help="comma-separated subset of ocp, sinusoid, gradient (default all three)")
        if name != "amplitude":  # the amplitude study has nothing random
            st.add_argument("--seed", type=int, default=0, help="seed of the randomised parts (default 0)")
        st.add_argument("--out", type=Path, default=DEFAULT_OUT / "studies",
                        help="output directory (default out/studies)")
        add_executor(st, "the nominal plans and the samples" if points is None else "the plan and the grid points")
        st.set_defaults(handler=_run_study)


def _run_study(args: argparse.Namespace) -> int:
    from baselines import studies as thesis
    from ocp.cli.study import study_page
    from ocp.model.rotations import quat_to_matrix
    from ocp.problem.scenario import load_scenario
    from ocp.tools import studies

    started = time.perf_counter()
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1 (got {args.jobs})")
    where = {"jobs": args.jobs, "scheduler": args.scheduler}
    grid = None
    if hasattr(args, "points"):
        if args.points < 1:
            raise InputError(f"--points must be >= 1 (got {args.points})")
        if len(args.range) != 2 or not args.range[0] <= args.range[1] or not all(map(math.isfinite, args.range)):
            raise InputError(f"--range needs LO,HI with LO <= HI (got {','.join(f'{v:g}' for v in args.range)})")
        if args.study == "delay" and args.range[0] < 0:
            raise InputError(f"--range: delays must be >= 0 s (got {args.range[0]:g})")
        grid = np.linspace(args.range[0], args.range[1], args.points)
    if args.study == "parameters":
        if args.samples < 1:
            raise InputError(f"--samples must be >= 1 (got {args.samples})")
        if not (math.isfinite(args.error) and 0 <= args.error < 100):
            raise InputError(f"--error must be a percentage in [0, 100) (got {args.error:g})")
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in methods if m not in ("ocp", "sinusoid", "gradient")]
        if unknown or not methods:
            raise InputError(f"--methods: unknown {', '.join(unknown) or '(none given)'}; "
                             "choose from ocp, sinusoid, gradient")
    check_out(args.out, [])
    problem = load_scenario(args.scenario)
    seed = getattr(args, "seed", 0)
    print(f"reorient study {args.study}: {problem.name} on {problem.robot.name}", file=sys.stderr)
    lines = []
    if args.study == "delay":
        plan = studies.nominal_plans(problem, [args.method], seed, progress=progress, **where)[args.method]
        sweep = studies.delay_study(plan, grid, joint=2, progress=progress, **where)
        files = studies.write_sweep(sweep, args.out, f"delay_{args.method}")
        files += (study_page(args.out / f"delay_{args.method}.html", f"{problem.name}: delay study",
                              {args.method: plan}, sweep=sweep, figure=files[1]),)
        psi = sweep.series["final_psi_rad"]
        lines.append(f"  {args.method} ({plan.duration:.3f} s): final psi {psi[0]:.4f} rad at d = {grid[0]:g} s "
                     f"(undelayed {sweep.meta['psi_undelayed_rad']:.4f}) -> {psi[-1]:.4f} rad at d = {grid[-1]:g} s; "
                     f"range {np.min(psi):.4f}..{np.max(psi):.4f} rad")
    elif args.study == "initial-offset":
        plan = studies.nominal_plans(problem, ["ocp"], seed, progress=progress, **where)["ocp"]
        if not plan.success:
            lines.append(f"  warning: the planner's nominal plan is not verified ({plan.message})")
        sweep = thesis.initial_offset_study(problem, grid, seed=seed, replays={"ocp": plan}, progress=progress,
                                             **where)
        files = studies.write_sweep(sweep, args.out, "initial_offset")
        files += (study_page(args.out / "initial_offset.html", f"{problem.name}: initial offset study",
                              {"ocp": plan}, sweep=sweep, figure=files[1]),)
        for name, values in sweep.series.items():
            lines.append(f"  {name}: final eta {values[0]:.4f} at psi0 = {grid[0]:g} rad, {values[-1]:.4f} at "
                         f"{grid[-1]:g} rad (worst {np.max(values):.4f})")
    elif args.study == "amplitude":
        axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
        sweep = thesis.amplitude_study(problem.robot, grid, ratio=2.0, axis=axis, theta0=problem.joint_start,
                                        progress=progress, **where)
        files = studies.write_sweep(sweep, args.out, "amplitude")
        turn = sweep.series["turn_per_cycle_rad"]
        lines.append(f"  |delta psi| per cycle {turn[0]:.4f} rad at A = {grid[0]:g} rad -> {turn[-1]:.4f} rad at "
                     f"A = {grid[-1]:g} rad")
    else:
        nominal = studies.nominal_plans(problem, methods, seed, progress=progress, **where)
        mc = studies.parameters_study(problem, nominal, args.error / 100.0, args.samples, seed, progress=progress,
                                      **where)
        files = studies.write_monte_carlo(mc, args.out)
        table = [[m, f"{mc.nominal[m]:.4g}", f"{mc.percentile(m, 50):.4g}", f"{mc.percentile(m, 90):.4g}",
                  f"{float(np.max(mc.errors[m])):.4g}"] for m in methods]
        files += (study_page(args.out / "parameters.html", f"{problem.name}: +-{args.error:g} % mass/inertia errors, "
                              f"{args.samples} samples", nominal, figure=files[2],
                              table=(("method", "nominal error deg", "median deg", "90th percentile deg", "max deg"),
                                     table)),)
        for method in methods:
            lines.append(f"  {method}: nominal {mc.nominal[method]:.4g} deg; with +-{args.error:g} % errors median "
                         f"{mc.percentile(method, 50):.4g} deg, 90th percentile {mc.percentile(method, 90):.4g} deg")
    lines.append(f"  wrote {args.out}/: " + ", ".join(f.name for f in files)
                 + f" ({time.perf_counter() - started:.1f} s)")
    print("\n".join(lines))
    return EXIT_OK
