"""``study``: the Monte-Carlo robustness study, and the studies installed plugins add (the
``reorient.studies`` entry points: the thesis's sensitivity studies come with its methods)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ocp.cli.common import (DEFAULT_OUT, EXIT_OK, Parser, add_executor, add_plant_options, add_plugin_parsers, check_out,
                            percent, positive, progress, track_settings)
from ocp.errors import InputError, ReorientError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    study = sub.add_parser("study", help="sensitivity studies: robustness to model errors, and the installed "
                                         "plugins' (the thesis's Figs. 2.14, 2.27, 2.33 and mass/inertia errors)")
    studies = study.add_subparsers(dest="study", required=True, parser_class=Parser)
    rb = studies.add_parser("robustness", help="Monte-Carlo over mass and inertia errors (and CM errors with "
                                               "--cm-error): the plan's final error open loop, and closed loop "
                                               "(re-plans) with --closed-loop")
    rb.add_argument("--scenario", default="planar3-flip", help="built-in scenario name or scenario TOML file "
                                                               "(default planar3-flip)")
    rb.add_argument("--closed-loop", action="store_true", help="also execute every sample in closed loop (reorient "
                                                               "track's perturbed plant)")
    rb.add_argument("--samples", type=int, default=50, help="perturbed robots (default 50)")
    rb.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                    help="with --corrections: correct while the attitude is off by more (default 0.01)")
    rb.add_argument("--time-margin", type=percent, default=0.0, metavar="PCT",
                    help="the nominal plan's time margin, as reorient solve --time-margin (default 0)")
    rb.add_argument("--deadline", type=deadline_value, default=None, metavar="S|Fx",
                    help="the motion must end by S seconds, or by F times the scenario's minimum time (e.g. 1.1x): "
                         "the plan is solved with that deadline and the closed loop's re-plans end there; the errors "
                         "are taken at the deadline (default: the scenario's own, if any)")
    rb.add_argument("--also-nominal-model", action="store_true",
                    help="with --closed-loop: also run every sample's closed loop without the model fit (as "
                         "--no-estimate), side by side")
    add_plant_options(rb, plants=False)
    rb.add_argument("--out", type=Path, default=DEFAULT_OUT / "studies", help="output directory (default out/studies)")
    add_executor(rb, "the samples")
    rb.set_defaults(handler=_run_robustness)
    add_plugin_parsers("reorient.studies", studies)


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
    if args.also_nominal_model and not (args.closed_loop and args.estimate):
        raise InputError("--also-nominal-model goes with --closed-loop, without --no-estimate")
    check_out(args.out, [])
    problem = load_scenario(args.scenario)
    print(f"reorient study robustness: {problem.name} on {problem.robot.name}, {args.samples} samples", file=sys.stderr)
    if args.deadline is not None:
        problem = _with_deadline(problem, args.deadline)
    plan = solve(problem, SolverSettings(time_margin=args.time_margin / 100.0), progress=progress)
    if not plan.success:
        raise ReorientError(f"the nominal plan did not verify ({plan.message})")
    study = studies.robustness_study(problem, plan, settings.perturb, settings.cm_error, args.samples, args.seed,
                                     closed_loop=args.closed_loop, delay_s=settings.delay_s,
                                     noise_deg=settings.noise_deg, replan_hz=settings.replan_hz,
                                     corrections=settings.corrections, correct_above_deg=settings.correct_above_deg,
                                     progress=progress, jobs=args.jobs, scheduler=args.scheduler,
                                     estimate=settings.estimate, model_uncertainty=settings.model_uncertainty,
                                     also_nominal=args.also_nominal_model)
    files = studies.write_robustness(study, args.out)
    table = [[loop, f"{study.percentile(loop, 50):.4g}", f"{study.percentile(loop, 90):.4g}",
              f"{float(np.max(study.errors[loop])):.4g}"] for loop in study.errors]
    files += (study_page(args.out / f"{studies.robustness_stem(study)}.html",
                          f"{problem.name}: +-{args.perturb:g} % mass/inertia, CM {100 * settings.cm_error:g} %, "
                          f"{args.samples} samples", {"ocp": plan}, figure=files[2],
                          table=(("loop", "median deg", "90th percentile deg", "max deg"), table)),)
    lines = [f"  nominal plan: {plan.duration:.4f} s, verified {plan.verification.attitude_error_deg:.2g} deg"
             + ("" if problem.deadline is None else f"; deadline {problem.deadline.seconds:.4g} s, errors taken there")]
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


def deadline_value(text: str) -> tuple[float, bool]:
    """``S`` (seconds) or ``Fx`` (a multiple of the minimum time): ``(value, relative)``."""
    relative = text.strip().lower().endswith("x")
    try:
        value = float(text.strip()[:-1] if relative else text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds (3.3) or a multiple of the minimum time (1.1x), "
                                         f"got {text!r}") from None
    if not (math.isfinite(value) and value > 0) or (relative and value < 1.0):
        raise argparse.ArgumentTypeError(f"must be > 0 s, or a multiple >= 1 of the minimum time (got {text!r})")
    return value, relative


def _with_deadline(problem, deadline: tuple[float, bool]):
    """``problem`` with the deadline ``--deadline`` asks: seconds, or a multiple of its time-optimal duration."""
    from ocp.problem import Deadline
    from ocp.solver.solve import SolverSettings, solve

    value, relative = deadline
    if relative:
        fastest = solve(problem.replace(deadline=None), SolverSettings(), progress=progress)
        if not fastest.success:
            raise ReorientError(f"the minimum time of {problem.name} did not verify ({fastest.message})")
        value *= fastest.duration
        print(f"  deadline: {deadline[0]:g} x the minimum time {fastest.duration:.4f} s = {value:.4f} s", file=sys.stderr)
    return problem.replace(deadline=Deadline(value))


def study_page(path: Path, title: str, plans: dict, sweep=None, figure: Path | None = None,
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

