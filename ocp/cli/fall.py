"""``fall``: a scenario planned for a grid of drop heights, the attitude error at touchdown against
the height (:mod:`ocp.tools.falls`)."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from ocp.cli.common import DEFAULT_OUT, EXIT_FAILED, EXIT_OK, add_executor, check_out, progress
from ocp.errors import InputError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    fall = sub.add_parser("fall", help="sweep the drop height: plan the scenario with each height's fall time as "
                                       "its deadline; a table (fall.md, fall.csv) and a figure (fall.png) of the "
                                       "attitude error at touchdown, the least height that makes it marked")
    fall.add_argument("scenario", help="built-in scenario name or scenario TOML file (its gravity and "
                                       "initial_vertical_velocity are used when it has a deadline)")
    fall.add_argument("--heights", required=True, metavar="LO:HI:STEP",
                      help="drop heights in m, LO to HI included, e.g. 40:48:1")
    fall.add_argument("--out", type=Path, default=DEFAULT_OUT / "fall", help="output directory (default out/fall)")
    add_executor(fall, "the heights' solves")
    fall.set_defaults(handler=_run_fall)


def _run_fall(args: argparse.Namespace) -> int:
    from ocp.problem.scenario import load_scenario
    from ocp.tools.falls import fall_sweep, height_grid, write_fall

    started = time.perf_counter()
    heights = height_grid(args.heights)
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1 (got {args.jobs})", field="jobs")
    check_out(args.out, [])
    problem = load_scenario(args.scenario)
    print(f"reorient fall: {problem.name} on {problem.robot.name}, {heights.size} drop heights from {heights[0]:g} "
          f"to {heights[-1]:g} m", file=sys.stderr)
    sweep = fall_sweep(problem, heights, jobs=args.jobs, scheduler=args.scheduler, progress=progress)
    command = "reorient fall " + " ".join(shlex.quote(a) for a in
                                          (args.scenario, "--heights", args.heights, "--out", str(args.out)))
    files = write_fall(sweep, args.out, command)
    least = sweep.least_height_made
    lines = []
    if sweep.min_deadline_s is not None:
        lines.append(f"  time-optimal plan: {sweep.min_deadline_s:.4f} s, the least height that makes it "
                     f"{sweep.min_drop_height_m:.4g} m")
    for p in sweep.points:
        plan = "failed" if p.duration_s is None else "best effort" if p.best_effort else "in time"
        lines.append(f"  {p.height_m:g} m ({p.deadline_s:.4f} s): {plan}, {p.attitude_error_deg:.4g} deg at touchdown"
                     + (", makes it" if p.made else ""))
    lines.append("  lowest swept height that makes it: " + ("none" if least is None else f"{least:g} m"))
    lines.append(f"  wrote {args.out}/: " + ", ".join(f.name for f in files) + f" ({time.perf_counter() - started:.1f} s)")
    print("\n".join(lines))
    return EXIT_OK if sweep.min_deadline_s is not None else EXIT_FAILED
