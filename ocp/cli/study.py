"""``study``: the thesis's sensitivity studies and the Monte-Carlo robustness study."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ocp.cli.common import (EXIT_OK, Parser, add_executor, add_plant_options, check_out, floats, percent, positive,
                            progress, track_settings)
from ocp.errors import InputError, ReorientError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    study = sub.add_parser("study", help="sensitivity studies: thesis Figs. 2.14, 2.27, 2.33 and mass/inertia errors")
    studies = study.add_subparsers(dest="study", required=True, parser_class=Parser)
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
        st.add_argument("--out", type=Path, default=Path("results/studies"),
                        help="output directory (default results/studies)")
        add_executor(st, "the nominal plans and the samples" if points is None else "the plan and the grid points")
        st.set_defaults(handler=_run_study)
    rb = studies.add_parser("robustness", help="Monte-Carlo over mass, inertia and CM errors: the plan's final error "
                                               "open loop, and closed loop (re-plans) with --closed-loop")
    rb.add_argument("--scenario", default="planar3-flip", help="built-in scenario name or scenario TOML file "
                                                               "(default planar3-flip)")
    rb.add_argument("--closed-loop", action="store_true", help="also execute every sample in closed loop (reorient "
                                                               "track's perturbed plant)")
    rb.add_argument("--samples", type=int, default=50, help="perturbed robots (default 50)")
    rb.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                    help="with --corrections: correct while the attitude is off by more (default 0.01)")
    rb.add_argument("--time-margin", type=percent, default=0.0, metavar="PCT",
                    help="the nominal plan's time margin, as reorient solve --time-margin (default 0)")
    add_plant_options(rb, plants=False)
    rb.add_argument("--out", type=Path, default=Path("results/studies"), help="output directory (default results/studies)")
    add_executor(rb, "the samples")
    rb.set_defaults(handler=_run_robustness)


def _run_study(args: argparse.Namespace) -> int:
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
        files += (_study_page(args.out / f"delay_{args.method}.html", f"{problem.name}: delay study",
                              {args.method: plan}, sweep=sweep, figure=files[1]),)
        psi = sweep.series["final_psi_rad"]
        lines.append(f"  {args.method} ({plan.duration:.3f} s): final psi {psi[0]:.4f} rad at d = {grid[0]:g} s "
                     f"(undelayed {sweep.meta['psi_undelayed_rad']:.4f}) -> {psi[-1]:.4f} rad at d = {grid[-1]:g} s; "
                     f"range {np.min(psi):.4f}..{np.max(psi):.4f} rad")
    elif args.study == "initial-offset":
        plan = studies.nominal_plans(problem, ["ocp"], seed, progress=progress, **where)["ocp"]
        if not plan.success:
            lines.append(f"  warning: the planner's nominal plan is not verified ({plan.message})")
        sweep = studies.initial_offset_study(problem, grid, seed=seed, replays={"ocp": plan}, progress=progress,
                                             **where)
        files = studies.write_sweep(sweep, args.out, "initial_offset")
        files += (_study_page(args.out / "initial_offset.html", f"{problem.name}: initial offset study",
                              {"ocp": plan}, sweep=sweep, figure=files[1]),)
        for name, values in sweep.series.items():
            lines.append(f"  {name}: final eta {values[0]:.4f} at psi0 = {grid[0]:g} rad, {values[-1]:.4f} at "
                         f"{grid[-1]:g} rad (worst {np.max(values):.4f})")
    elif args.study == "amplitude":
        axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
        sweep = studies.amplitude_study(problem.robot, grid, ratio=2.0, axis=axis, theta0=problem.joint_start,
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
        files += (_study_page(args.out / "parameters.html", f"{problem.name}: +-{args.error:g} % mass/inertia errors, "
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


def _run_robustness(args: argparse.Namespace) -> int:
    from ocp.problem.scenario import load_scenario
    from ocp.solver.solve import SolverSettings, solve
    from ocp.tools import studies

    started = time.perf_counter()
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1 (got {args.jobs})")
    if args.samples < 1:
        raise InputError(f"--samples must be >= 1 (got {args.samples})")
    settings = track_settings(args, "perturbed")   # checks the plant options, names them on failure
    if args.corrections and not args.closed_loop:
        raise InputError("--corrections goes with --closed-loop")
    check_out(args.out, [])
    problem = load_scenario(args.scenario)
    print(f"reorient study robustness: {problem.name} on {problem.robot.name}, {args.samples} samples", file=sys.stderr)
    plan = solve(problem, SolverSettings(time_margin=args.time_margin / 100.0), progress=progress)
    if not plan.success:
        raise ReorientError(f"the nominal plan did not verify ({plan.message})")
    study = studies.robustness_study(problem, plan, settings.perturb, settings.cm_error, args.samples, args.seed,
                                     closed_loop=args.closed_loop, delay_s=settings.delay_s,
                                     noise_deg=settings.noise_deg, replan_hz=settings.replan_hz,
                                     corrections=settings.corrections, correct_above_deg=settings.correct_above_deg,
                                     progress=progress, jobs=args.jobs, scheduler=args.scheduler)
    files = studies.write_robustness(study, args.out)
    table = [[loop, f"{study.percentile(loop, 50):.4g}", f"{study.percentile(loop, 90):.4g}",
              f"{float(np.max(study.errors[loop])):.4g}"] for loop in study.errors]
    files += (_study_page(args.out / f"{studies.robustness_stem(study)}.html",
                          f"{problem.name}: +-{args.perturb:g} % mass/inertia, CM {100 * settings.cm_error:g} %, "
                          f"{args.samples} samples", {"ocp": plan}, figure=files[2],
                          table=(("loop", "median deg", "90th percentile deg", "max deg"), table)),)
    lines = [f"  nominal plan: {plan.duration:.4f} s, verified {plan.verification.attitude_error_deg:.2g} deg"]
    for loop in study.errors:
        lines.append(f"  {loop}: final attitude error median {study.percentile(loop, 50):.4g} deg, 90th percentile "
                     f"{study.percentile(loop, 90):.4g} deg, max {float(np.max(study.errors[loop])):.4g} deg")
    times = study.replan_times_s
    if study.overrun_s.size and np.any(study.overrun_s > 0):
        lines.append(f"  corrections: overrun median {np.median(study.overrun_s):.3f} s, max {np.max(study.overrun_s):.3f} s")
    if times.size:
        lines.append(f"  re-plans: {times.size} in all, time median {1000 * np.median(times):.0f} ms, max "
                     f"{1000 * np.max(times):.0f} ms; {int(study.failed.sum())} kept the plan, "
                     f"{int(study.best_effort.sum())} best effort")
    lines.append(f"  wrote {args.out}/: " + ", ".join(f.name for f in files) + f" ({time.perf_counter() - started:.1f} s)")
    print("\n".join(lines))
    return EXIT_OK


def _study_page(path: Path, title: str, plans: dict, sweep=None, figure: Path | None = None,
                table: tuple | None = None) -> Path:
    """A study's page: its figure and table, and the nominal plans it replays, animated side by side."""
    from ocp.plan.plan import Plan
    from ocp.viz.page import comparison_html

    if table is None:  # a sweep: one row per grid point
        columns = (sweep.x_name, *sweep.series)
        rows = [[f"{x:.6g}", *(f"{v[k]:.6g}" for v in sweep.series.values())] for k, x in enumerate(sweep.x)]
    else:
        columns, rows = table
    views = [Plan.from_result(result, label=f"nominal {name}", extra={"scenario": title.split(":")[0]})
             for name, result in plans.items()]
    path.write_text(comparison_html(views, title, columns, rows, figures=[figure] if figure else [], caption="Study",
                                    subtitle="The nominal plans the study replays, re-simulated on the nominal robot; "
                                             "the figure and table are the study's."), encoding="utf-8")
    return path

