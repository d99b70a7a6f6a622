"""``compare``: every registered method on one scenario, verified alike, in one side-by-side table."""

from __future__ import annotations

import argparse
from pathlib import Path

from ocp.cli.common import EXIT_FAILED, EXIT_OK, progress
from ocp.errors import InputError
from ocp.methods import method_names


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    cmp_ = sub.add_parser("compare", help="run every registered method on a scenario, verified alike, into one table")
    cmp_.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    cmp_.add_argument("--methods", metavar="M[,M...]",
                      help=f"comma-separated registered methods (default all: {', '.join(method_names())})")
    cmp_.add_argument("--seed", type=int, default=0, help="seed of the randomised methods")
    cmp_.add_argument("--out", required=True, type=Path, help="output directory")
    cmp_.add_argument("--page-only", action="store_true",
                      help="run no method: rewrite --out/comparison.html and the overlays (eta_overlay.png, "
                           "joint_paths.png) from the files an earlier run left there")
    cmp_.set_defaults(handler=_run_compare)


def _run_compare(args: argparse.Namespace) -> int:
    from ocp.problem.scenario import load_scenario
    from ocp.tools.compare import compare
    known = method_names()
    methods = known if args.methods is None else [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in known]
    if unknown or not methods:
        raise InputError(f"--methods: unknown {', '.join(unknown) or '(none given)'}; choose from {', '.join(known)}")
    problem = load_scenario(args.scenario)
    if args.page_only:
        from ocp.tools.compare import overlays_from_directory, page_from_directory
        page = page_from_directory(args.out, problem.name)
        figures = overlays_from_directory(args.out, problem)
        print(f"  wrote {page}, " + ", ".join(f.name for f in figures))
        return EXIT_OK
    rows = compare(problem, args.out, methods, args.seed, progress=progress)
    print((args.out / "comparison.md").read_text(encoding="utf-8"))
    return EXIT_OK if any(r["success"] for r in rows) else EXIT_FAILED

