"""``animate``, ``view`` and ``export``: seeing and sharing a plan directory."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ocp.cli.common import EXIT_OK, ROBOT_HELP, plan_output, positive, progress
from ocp.errors import InputError


def add_parsers(sub) -> None:
    """Register this module's commands on the ``reorient`` subparsers ``sub``."""
    anim = sub.add_parser("animate", help="a movie of a plan's re-simulated motion (GIF, or MP4 with ffmpeg)")
    anim.add_argument("plan", type=Path, help="plan directory (trajectory.csv, summary.json, robot.toml)")
    anim.add_argument("--format", choices=("gif", "mp4"), help="movie format (default: from --out's suffix, else gif)")
    anim.add_argument("--fps", type=positive, default=25.0, help="frames per second (default 25)")
    anim.add_argument("--view", choices=("top", "side", "iso"),
                      help="top (down the world z axis), side (along y) or iso (default: top for robots moving in x-y "
                           "planes, else iso)")
    anim.add_argument("--robot", help=f"robot of the plan, {ROBOT_HELP} (default: the directory's robot.toml)")
    anim.add_argument("--out", type=Path, help="movie file (default PLAN/animation.gif or .mp4)")
    anim.set_defaults(handler=_run_animate)

    view = sub.add_parser("view", help="one self-contained HTML page of a plan: 3D view, curves, summary (opens offline)")
    view.add_argument("plan", type=Path, help="plan directory (trajectory.csv, summary.json, robot.toml)")
    view.add_argument("--robot", help=f"robot of the plan, {ROBOT_HELP} (default: the directory's robot.toml)")
    view.add_argument("--out", type=Path, help="page file (default PLAN/view.html)")
    view.add_argument("--screenshot", type=Path, metavar="PNG",
                      help="also take a screenshot of the whole page, 1280 px wide, with headless Chromium")
    view.add_argument("--at", type=float, metavar="S", help="time the screenshot shows, s, from 0 to the plan's "
                                                           "duration (default 0; a browser opens the page at a time "
                                                           "with PAGE.html#t=S)")
    view.set_defaults(handler=_run_view)

    exp = sub.add_parser("export", help="write a plan directory for robot software (ROS JointTrajectory YAML, NPZ)")
    exp.add_argument("plan", type=Path, help="plan directory (trajectory.csv, summary.json, robot.toml)")
    exp.add_argument("--format", choices=("ros", "npz"), required=True,
                     help="ros: trajectory_msgs/JointTrajectory-shaped YAML; npz: the arrays with units in 'meta'")
    exp.add_argument("--robot", help=f"robot of the plan, {ROBOT_HELP} (default: the directory's robot.toml)")
    exp.add_argument("--out", type=Path, help="output file (default PLAN/joint_trajectory.yaml or PLAN/trajectory.npz)")
    exp.set_defaults(handler=_run_export)


def _run_animate(args: argparse.Namespace) -> int:
    from ocp.viz.animation import AnimationSettings, animate_plan, default_view
    from ocp.plan.plan import Plan

    fmt = args.format or (args.out.suffix.lower().lstrip(".") if args.out is not None and
                          args.out.suffix.lower() in (".gif", ".mp4") else "gif")
    out = plan_output(args.plan, args.out, f"animation.{fmt}", (f".{fmt}",), "--out")
    plan = Plan.read(args.plan, robot=args.robot)
    settings = AnimationSettings(fps=args.fps, view=args.view or default_view(plan))
    report = animate_plan(plan, out, fmt, settings, progress=progress)
    if report.note:
        print(f"reorient animate: note: {report.note}", file=sys.stderr)
    print(f"  wrote {report.path}: {report.n_frames} frames at {report.fps:g} fps ({report.duration_s:.2f} s of a "
          f"{plan.duration:.3f} s plan), {settings.view} view, {report.size_bytes / 1e6:.2f} MB")
    return EXIT_OK


def _run_view(args: argparse.Namespace) -> int:
    from ocp.plan.plan import Plan
    from ocp.viz.page import write_viewer

    out = plan_output(args.plan, args.out, "view.html", (".html", ".htm"), "--out")
    if args.screenshot is not None and args.screenshot.suffix.lower() != ".png":
        raise InputError(f"--screenshot {args.screenshot}: the file name must end in .png")
    if args.at is not None and args.screenshot is None:
        raise InputError("--at goes with --screenshot (in a browser, open PAGE.html#t=S)")
    plan = Plan.read(args.plan, robot=args.robot)
    if args.at is not None and not 0.0 <= args.at <= plan.duration:   # the page would show the nearest end
        raise InputError(f"--at {args.at:g} is outside the plan; give a time in [0, {plan.duration:.4g}] s")
    path = write_viewer(plan, out)
    print(f"  wrote {path} ({path.stat().st_size / 1e6:.2f} MB, self-contained: open it in any browser)")
    if args.screenshot is not None:
        from ocp.viz.browser import screenshot
        print(f"  wrote {screenshot(path, args.screenshot, at_s=args.at)}")
    return EXIT_OK


def _run_export(args: argparse.Namespace) -> int:
    from ocp.viz.export import DEFAULT_NAMES, export_plan
    from ocp.plan.plan import Plan

    suffixes = (".yaml", ".yml", ".json") if args.format == "ros" else (".npz",)
    out = plan_output(args.plan, args.out, DEFAULT_NAMES[args.format], suffixes, "--out")
    plan = Plan.read(args.plan, robot=args.robot)
    path = export_plan(plan, args.format, out)
    print(f"  wrote {path}: {len(plan.trajectory.t)} points, {plan.robot.n_joints} joints, {plan.duration:.4g} s")
    return EXIT_OK

