"""``scenarios``: the built-in scenarios, each with its robot and description."""

from __future__ import annotations

import argparse

from ocp.cli.common import EXIT_OK


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    scn = sub.add_parser("scenarios", help="list the built-in scenarios (the names solve, compare, gait, bound and "
                                           "study take), with their robots and descriptions")
    scn.set_defaults(handler=_run_scenarios)


def _run_scenarios(args: argparse.Namespace) -> int:
    from ocp.problem.scenario import scenario_catalogue, scenario_directory

    rows = scenario_catalogue()
    width = max(len(name) for name, _, _ in rows)
    robots = max(len(robot) for _, robot, _ in rows)
    print(f"{'scenario':<{width}}  {'robot':<{robots}}  description")
    for name, robot, description in rows:
        print(f"{name:<{width}}  {robot:<{robots}}  {description}")
    print(f"\n{len(rows)} built-in scenarios, the files in {scenario_directory()}: 'reorient solve NAME' plans one; "
          "copy a file to make your own (its path goes wherever a name does)")
    return EXIT_OK
