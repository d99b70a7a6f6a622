"""``family``: a plan library, one scenario solved from many initial attitudes (:mod:`ocp.tools.library`)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ocp.cli.common import (EXIT_FAILED, EXIT_OK, INTERPOLATION_CHOICES, INTERPOLATION_HELP, ROBOT_HELP, add_executor,
                            ipopt_options, positive, problem_from_args, progress)
from ocp.errors import InputError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    fam = sub.add_parser("family", help="a plan library: the scenario solved from many initial attitudes, "
                                        "neighbours warm-starting each other")
    fam.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    fam.add_argument("--initial-attitudes", required=True, metavar="grid:N|random:N|FILE.csv",
                     help="the initial attitudes: grid:N, N offsets evenly spaced over [-SPAN, +SPAN] about the "
                          "joint axis for robots whose joint axes are all parallel (planar3), else an N x N grid of "
                          "offsets about world x and y; random:N, N offsets drawn from the same range (--seed); "
                          "FILE.csv, one attitude a line, phi,rho,psi (Euler XYZ, deg) or qw,qx,qy,qz")
    fam.add_argument("--initial-momenta", metavar="LX,LY,LZ;...|FILE.csv",
                     help="also over initial angular momenta (N m s about the CM, world frame): a list "
                          "Lx,Ly,Lz;Lx,Ly,Lz;... or FILE.csv, one Lx,Ly,Lz a line; every attitude is solved at "
                          "every momentum (default: the scenario's own momentum)")
    fam.add_argument("--span", type=positive, default=30.0, metavar="DEG",
                     help="largest offset from the scenario's initial attitude of grid:N and random:N (default 30)")
    fam.add_argument("--seed", type=int, default=0, help="seed of random:N (default 0)")
    fam.add_argument("--anchors", type=int, metavar="K",
                     help="attitudes solved with the whole pipeline; the others start from the nearest of them "
                          "(default: one in three)")
    fam.add_argument("--robot", help=f"use this robot instead of the scenario's ({ROBOT_HELP})")
    fam.add_argument("--rate", type=positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    fam.add_argument("--interpolation", choices=INTERPOLATION_CHOICES,
                     help=INTERPOLATION_HELP + " (default linear; quintic with a jerk-controlled scenario)")
    fam.add_argument("--tolerance", type=positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    fam.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration limit (default 3000)")
    fam.add_argument("--ipopt", action="append", default=[], metavar="KEY=VALUE",
                     help="extra IPOPT option, repeatable")
    add_executor(fam, "the attitudes")
    fam.add_argument("--no-plots", action="store_true", help="skip family.png")
    fam.add_argument("--out", required=True, type=Path, help="library directory (index.npz, library.json, one plan "
                                                             "directory per attitude, family.png)")
    fam.set_defaults(handler=_run_family, max_acceleration=None, joint_limit=None, no_joint_limits=False,
                     objective=None, duration=None, control=None, jerk_limit=None, wrap=False)


def _run_family(args: argparse.Namespace) -> int:
    from ocp.solver.settings import SolverSettings
    from ocp.tools.library import FIGURE_FILE, TABLE_FILE, build_family, check_out, choose_anchors, parse_attitudes, parse_momenta

    started = time.perf_counter()
    problem = problem_from_args(args)
    attitudes = parse_attitudes(args.initial_attitudes, problem, args.span, args.seed)
    momenta = parse_momenta(args.initial_momenta, problem)
    interpolation = args.interpolation or ("quintic" if problem.control == "jerk" else "linear")
    settings = SolverSettings(tolerance_deg=args.tolerance, rate_hz=args.rate, interpolation=interpolation,
                              max_iter=args.max_iter, ipopt=ipopt_options(args.ipopt))
    choose_anchors(attitudes.quaternion, problem.initial_quaternion, args.anchors)   # checks --anchors
    check_out(args.out)
    where = (f"{args.jobs} process{'es' if args.jobs > 1 else ''}" if args.scheduler is None
             else f"the Dask cluster at {args.scheduler}")
    spins = "" if args.initial_momenta is None else f" x {len(momenta)} initial momenta"
    print(f"reorient family: {problem.name} on {problem.robot.name}, {len(attitudes)} initial attitudes "
          f"({args.initial_attitudes}){spins} on {where}", file=sys.stderr)
    index = build_family(problem, settings, attitudes, args.out, jobs=args.jobs, scheduler=args.scheduler,
                         anchors=args.anchors, progress=progress, plots=not args.no_plots, momenta=momenta)
    ok = index.success
    wall = time.perf_counter() - started
    lines = [f"  {int(ok.sum())} of {len(ok)} plans verified in {wall:.1f} s"]
    if ok.any():
        d = index.duration[ok]
        lines.append(f"  duration T from {d.min():.4f} to {d.max():.4f} s; worst attitude error "
                     f"{np.nanmax(index.attitude_error_deg[ok]):.2g} deg")
    failed = [str(name) for name, good in zip(index.directory, ok, strict=True) if not good]
    if failed:
        lines.append("  FAILED: " + ", ".join(failed) + " (each directory's summary.json says why)")
    names = ["index.npz", "library.json", TABLE_FILE] + ([] if args.no_plots else [FIGURE_FILE])
    lines.append(f"  wrote {args.out}/: " + ", ".join(names) + f", {len(ok)} plan directories")
    print("\n".join(lines))
    return EXIT_OK if ok.all() else EXIT_FAILED


def _three_numbers(text: str, names: str, unit: str) -> list[float]:
    """Three finite comma-separated numbers, or an argparse error naming them (``names``, ``unit``)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {names} in {unit}, got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three finite numbers {names} ({unit}), got {text!r}")
    return values


def initial_attitude(text: str) -> list[float]:
    """``--initial-attitude a,b,c``: Euler XYZ angles in degrees."""
    return _three_numbers(text, "phi,rho,psi", "deg")


def momentum_vector(text: str) -> list[float]:
    """``--initial-momentum Lx,Ly,Lz``: N m s."""
    return _three_numbers(text, "Lx,Ly,Lz", "N m s")


def check_library_option(args: argparse.Namespace) -> None:
    """Refuse ``--library`` with the options it replaces."""
    if args.library is None:
        return
    if args.starts > 1 or args.scheduler:
        raise InputError("--library starts from the library's nearest plan; drop --starts and --scheduler")
    if args.warm_start != "auto":
        raise InputError("--library starts from the library's nearest plan; drop --warm-start")
    if not args.library.is_dir():
        raise InputError(f"--library {args.library}: no such directory; give a directory written by reorient family")
