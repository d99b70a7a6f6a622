"""The ``reorient`` command line. Thin: parses, calls the library, prints, writes files.

One module per command group (:mod:`ocp.cli.compare`, :mod:`ocp.cli.plan`, :mod:`ocp.cli.execute`,
:mod:`ocp.cli.study`, :mod:`ocp.cli.fall`, :mod:`ocp.cli.robot`, :mod:`ocp.cli.viz`, :mod:`ocp.cli.bench`,
:mod:`ocp.cli.scenarios`, :mod:`ocp.cli.library`); each registers
its subcommands with ``add_parsers(sub)`` and imports the library where a command runs, so that
``--help`` stays fast. Installed plugins add theirs the same way, after these (the
``reorient.commands`` entry points, :mod:`ocp.plugins`: the thesis's methods add ``baseline``).
Shared argument types and output helpers live in :mod:`ocp.cli.common`.

Exit codes: 0 verified success; 1 solver/search failure or failed verification (files are still
written, with ``success: false`` and the reason); 2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ocp.cli import bench, compare, execute, fall, library, plan, robot, scenarios, study, viz
from ocp.cli.common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, Parser, add_plugin_parsers
from ocp.errors import InputError, ReorientError

__all__ = ["main", "build_parser", "version", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT"]


def build_parser() -> argparse.ArgumentParser:
    """The ``reorient`` parser, with every command group's subcommands and then the plugins'.

    Raises
    ------
    PluginError
        A plugin's commands that fail to load, or that take a command's name.
    """
    parser = Parser(prog="reorient", description="Reorient a free-floating robot with its own joint motions.")
    parser.add_argument("--version", action=_Version, help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in (scenarios, compare, plan, library, execute, study, fall, robot, viz, bench):
        group.add_parsers(sub)
    add_plugin_parsers("reorient.commands", sub)
    return parser


class _Version(argparse.Action):
    """``--version``: print ``reorient VERSION`` (the installed distribution's) on stdout, exit 0."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {version()}")
        parser.exit()


def version() -> str:
    """The version of the installed ``reorient`` distribution (``unknown`` when run from a tree that is not
    installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("reorient")
    except PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``reorient`` console script."""
    try:
        args = build_parser().parse_args(argv)  # building it loads the plugins' commands: errors are one line
        return int(args.handler(args))
    except InputError as exc:
        print(f"reorient: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ReorientError as exc:
        print(f"reorient: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("reorient: interrupted", file=sys.stderr)
        return 130

