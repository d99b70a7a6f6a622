"""The ``reorient`` command line. Thin: parses, calls the library, prints, writes files.

Exit codes: 0 verified success; 1 solver/search failure or failed verification (files are still
written, with ``success: false`` and the reason); 2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ocp.errors import InputError, ReorientError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors on one line, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{message} (see '{self.prog} --help')")


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or comma-separated numbers, got {text!r}") from None


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _progress(line: str) -> None:
    print(f"  {line}", file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="reorient", description="Reorient a free-floating robot with its own joint motions.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    base = sub.add_parser("baseline", help="run one of the thesis's methods")
    methods = base.add_subparsers(dest="method", required=True, parser_class=_Parser)
    sin = methods.add_parser("sinusoid", help="repeated sinusoidal joint cycles (thesis section 2.2)")
    sin.add_argument("--robot", default="planar3", help="built-in robot name or robot TOML file (default planar3)")
    sin.add_argument("--amplitude", type=_floats, help="amplitude(s) A_i in rad, one for all joints or one per joint "
                                                       "(default: searched, eq. 2.24)")
    sin.add_argument("--omega", type=_positive, help="joint-1 frequency w_1 in rad/s (default: fastest the limits allow)")
    sin.add_argument("--ratio", type=_positive, help="frequency ratio s_1 = w_1/w_2, rounded by eq. 2.22 "
                                                     "(default: best of 2 and 1/2)")
    sin.add_argument("--joint-limit", type=_positive, metavar="DEG",
                     help="symmetric joint range limit about the start shape, deg (default: the robot's)")
    sin.add_argument("--target-angle", type=float, default=180.0, metavar="DEG", help="turn to make, deg (default 180)")
    sin.add_argument("--axis", choices=sorted(AXES), default="z", help="world axis of the turn (default z)")
    sin.add_argument("--starts", type=int, default=4, help="random SLSQP starts per ratio (default 4)")
    sin.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    sin.add_argument("--rate", type=_positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    sin.add_argument("--tolerance", type=_positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    sin.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    sin.add_argument("--out", required=True, type=Path, help="output directory")
    sin.set_defaults(handler=_run_sinusoid)
    return parser


def _run_sinusoid(args: argparse.Namespace) -> int:
    from baselines.sinusoid import plan_sinusoid
    from ocp.io import write_result
    from ocp.result import Limits
    from ocp.robot import load_robot
    from ocp.simulate import Pointing
    from ocp.verify import verify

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
                           seed=args.seed, rate_hz=args.rate, progress=_progress)
    pointing = Pointing.uniform(robot.n_links, body=(0.0, 1.0, 0.0),
                                target=_rotate((0.0, 1.0, 0.0), axis, math.radians(args.target_angle)))
    result = verify(result, pointing=pointing, theta_start=theta0, tolerance_deg=args.tolerance, turn_axis=axis)
    summary = write_result(args.out, result, extra={"wall_time_s": time.perf_counter() - started})
    figures = []
    if not args.no_plots:
        from ocp.plots import save_figure_set
        figures = save_figure_set(result, args.out, pointing=pointing)
    _print_summary(result, summary, args.out, figures)
    return EXIT_OK if result.success else EXIT_FAILED


def _rotate(v, axis, angle: float) -> tuple[float, float, float]:
    from scipy.spatial.transform import Rotation
    return tuple(Rotation.from_rotvec(np.asarray(axis) * angle).apply(np.asarray(v, float)))


def _print_summary(result, summary: dict, out: Path, figures: list) -> None:
    p, ver = result.params, result.verification
    lines = [f"  method: {result.method} on {result.robot.name}: {result.message}"]
    if "amplitudes" in p:
        amps = ", ".join(f"{a:.4f}" for a in np.ravel(p["amplitudes"]))
        lines.append(f"  motion: amplitudes [{amps}] rad, ratio {np.ravel(p['ratios'])[-1]:g}, "
                     f"w1 {p['omega']:.4f} rad/s, {p['cycles']} cycles x {p['cycle_period']:.4f} s "
                     f"= {result.duration:.3f} s")
    vmax = np.max(np.abs(result.dtheta), axis=0)
    amax = np.max(np.abs(result.ddtheta), axis=0)
    lines.append("  used: max |rate| " + ", ".join(f"{v:.3g}" for v in vmax) + " rad/s (limits "
                 + ", ".join(f"{v:g}" for v in result.limits.velocity) + "); max |acc| "
                 + ", ".join(f"{v:.3g}" for v in amax) + " rad/s^2 (limits "
                 + ", ".join(f"{v:g}" for v in result.limits.acceleration) + ")")
    if ver is not None:
        split = ""
        if "turn_error_deg" in ver.extra:
            split = f" (about the turn axis {ver.extra['turn_error_deg']:+.4f}, tilt {ver.extra['tilt_error_deg']:.4f})"
        eta = "" if ver.eta_final is None else f", eta {ver.eta_final:.4f}"
        lines.append(f"  verified by re-simulation: attitude error {ver.attitude_error_deg:.4f} deg{split}, "
                     f"shape error {ver.shape_error:.2g} rad{eta}, momentum drift {ver.momentum_drift:.1e}, "
                     f"limit excess {ver.max_limit_excess:.2g}")
    verdict = "SUCCESS" if result.success else "FAILED: " + summary["message"]
    lines.append(f"  {verdict}")
    names = ["trajectory.csv", "summary.json"] + [f.name for f in figures]
    lines.append(f"  wrote {out}/: " + ", ".join(names))
    print("\n".join(lines))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``reorient`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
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


if __name__ == "__main__":
    sys.exit(main())
