"""``robot import``: a URDF as an editable robot TOML."""

from __future__ import annotations

import argparse
from pathlib import Path

from ocp.cli.common import EXIT_OK, Parser, positive
from ocp.errors import InputError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    rob = sub.add_parser("robot", help="robot files: import a URDF as an editable robot TOML")
    robot_cmds = rob.add_subparsers(dest="robot_command", required=True, parser_class=Parser)
    imp = robot_cmds.add_parser("import", help="write the robot TOML equivalent to a URDF file (frames at the link "
                                               "CMs, fixed joints merged, capsules fitted to mesh geometry)")
    imp.add_argument("urdf", type=Path, help="the URDF file (its overrides TOML next to it is read when present)")
    imp.add_argument("--out", required=True, type=Path, help="robot TOML to write")
    imp.add_argument("--overrides", type=Path, help="overrides TOML (default: FILE.overrides.toml next to the URDF)")
    imp.add_argument("--max-acceleration", type=positive, metavar="RAD_S2",
                     help="acceleration limit for every joint the URDF and overrides leave without one")
    imp.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    imp.set_defaults(handler=_run_robot_import)


def _run_robot_import(args: argparse.Namespace) -> int:
    from ocp.model.robot import robot_to_toml
    from ocp.model.urdf import load_urdf

    out: Path = args.out
    if out.suffix != ".toml":
        raise InputError(f"--out {out}: give a .toml path for the robot file")
    if out.exists() and not args.force:
        raise InputError(f"--out {out} exists; choose another path or add --force to overwrite it")
    if out.exists() and out.is_dir():
        raise InputError(f"--out {out} is a directory; give a .toml path")
    robot = load_urdf(args.urdf, overrides=args.overrides, max_acceleration=args.max_acceleration, fit_meshes=True)
    fitted = [link.name for link in robot.links if link.capsules]
    from ocp.model.urdf import overrides_path
    side = args.overrides or overrides_path(args.urdf)
    notes = []
    if side.is_file():  # the overrides' opening comments say where its numbers come from: keep them
        for line in side.read_text(encoding="utf-8").splitlines():
            if not line.startswith("#"):
                break
            notes.append(line[1:].strip())
    header = "\n".join(notes + [f"Written by `reorient robot import {args.urdf.name}` (overrides: "
                                 f"{side.name if side.is_file() else 'none'}). Frames: origin at each link's CM, "
                                 "all parallel to the root link's at zero joint angles; fixed and locked joints "
                                 "merged; edit freely."])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(robot_to_toml(robot, header=header), encoding="utf-8")
    print(f"wrote {out}: {robot.n_links} links, {robot.n_joints} joints ({', '.join(robot.joint_names)}); "
          f"capsules on {len(fitted)} of {robot.n_links} links")
    return EXIT_OK

