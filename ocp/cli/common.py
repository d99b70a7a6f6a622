"""What every ``reorient`` command shares: argument types, option groups, exit codes, the
progress line, output checks and the standard figures and summary lines."""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np

from ocp import plugins
from ocp.errors import InputError, PluginError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

DEFAULT_OUT = Path("out")
"""Where a command writes when it is given no ``--out``: ``out/`` of the working directory, which this
repository's ``.gitignore`` ignores. The committed files under ``results/`` are written only when a
command is told to (``--out results/...``; ``results/README.md`` names each command)."""


ROBOT_HELP = "built-in robot name, robot TOML or URDF file"

AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


class Parser(argparse.ArgumentParser):
    """argparse that reports usage errors on one line, exit code 2, and takes ``-5%``, ``-1,2`` or
    ``-1e-3`` as an option's value (plain argparse takes only ``-5`` and ``-.5`` and reads the rest as an
    unknown option: ``expected one argument``). No option of ours starts with a digit, so a dash and a
    digit is always a value, which the option's type then accepts or refuses with its own range."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")   # what argparse asks "a value, not an option?"

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{message} (see '{self.prog} --help')")


def add_plugin_parsers(group: str, sub) -> None:
    """Call every ``group`` plugin's ``add_parsers(sub)`` (:mod:`ocp.plugins`); one that takes a name
    already there is a :class:`~ocp.errors.PluginError` naming it."""
    for name, add in plugins.load(group):
        try:
            add(sub)
        except argparse.ArgumentError as exc:
            raise PluginError(f"{group} plugin {name!r}: {exc}") from None


def floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or comma-separated numbers, got {text!r}") from None


def ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or comma-separated integers, got {text!r}") from None
    if any(v < 2 for v in values):
        raise argparse.ArgumentTypeError(f"each must be >= 2, got {text!r}")
    return values


def positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def percent(text: str) -> float:
    """A percentage ``P`` or ``P%`` in [0, 100), returned as given (percent)."""
    try:
        value = float(text.strip().removesuffix("%"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a percentage such as 5 or 5%, got {text!r}") from None
    if not (math.isfinite(value) and 0 <= value < 100):
        raise argparse.ArgumentTypeError(f"must be a percentage in [0, 100), got {text!r}")
    return value


def progress(line: str) -> None:
    print(f"  {line}", file=sys.stderr, flush=True)


SCHEDULER_HELP = ("run {what} on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://HOST:8786) instead of "
                   "local processes; --jobs is then ignored (needs reorient[dask])")


def add_executor(parser: argparse.ArgumentParser, what: str, jobs: bool = True, note: str = "") -> None:
    """``--jobs J`` and ``--scheduler ADDRESS``: where ``what`` (independent tasks) run."""
    if jobs:
        parser.add_argument("--jobs", type=int, default=1, metavar="J",
                            help=f"parallel local processes for {what} (default 1{note})")
    parser.add_argument("--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP.format(what=what))


INTERPOLATION_CHOICES = ("linear", "cubic", "quintic")
SOLVER_CHOICES = ("auto", "ipopt", "fatrop")   # ocp.solver.ipopt.NLP_SOLVERS, without importing the solver seam


def add_plant_options(parser: argparse.ArgumentParser, plants: bool = True) -> None:
    """The plant, its model errors, delay, noise and re-planning of ``track`` and ``study robustness``."""
    if plants:
        parser.add_argument("--plant", choices=("nominal", "perturbed", "mujoco"), default="nominal",
                            help="nominal: our model; perturbed: our model with seeded mass and inertia errors "
                                 "(--perturb) and, with --cm-error, CM errors; "
                                 "mujoco: MuJoCo with PD servos and the plan's torques as feed-forward (needs "
                                 "reorient[mujoco]) (default nominal)")
    parser.add_argument("--perturb", type=percent, default=5.0, metavar="PCT",
                        help="model errors of the perturbed plant: masses and inertias scaled by factors in "
                             "[1 - PCT, 1 + PCT] (default 5%%)")
    parser.add_argument("--cm-error", type=percent, default=0.0, metavar="PCT",
                        help="also move each link's CM by up to PCT of its size, on top of --perturb (default 0: "
                             "masses and inertias only)")
    parser.add_argument("--delay", type=float, default=0.0, metavar="S",
                        help="measurement-to-actuation delay of a re-plan, s (rounded up to whole ticks; default 0)")
    parser.add_argument("--noise", type=float, default=0.0, metavar="DEG",
                        help="standard deviation of each component of the attitude measurement error, deg (default 0)")
    parser.add_argument("--replan-hz", type=float, default=10.0, metavar="H",
                        help="re-plans per second, counted back from the end (0: open loop; default 10)")
    parser.add_argument("--corrections", type=int, default=0, metavar="K",
                        help="after the plan's end, up to K correction manoeuvres from the measured attitude while it "
                             "is off by more than --tolerance (default 0: the plan's end time is kept)")
    parser.add_argument("--no-estimate", dest="estimate", action="store_false",
                        help="re-plan with the nominal model throughout (default: fit the links' mass and inertia "
                             "factors to the measured turns between re-plans, and aim the re-plans with the fit)")
    parser.add_argument("--model-uncertainty", type=percent, default=5.0, metavar="PCT",
                        help="the fit's prior: mass and inertia factors believed within 1 +- PCT (default 5%%; the "
                             "plant's own errors are not used)")
    parser.add_argument("--bandwidth", type=positive, default=20.0, metavar="HZ",
                        help="the mujoco plant's PD servo bandwidth (default 20 Hz)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the model errors and the noise (default 0)")


INTERPOLATION_HELP = ("what the robot's controller does between samples: linear (rates linear, a velocity-controlled "
                       "motor), cubic (C1 through angles and rates) or quintic (C2 through angles, rates and "
                       "accelerations); the export is made exact under it and verified with it")


EXPORT_HELP = ("also write the plan for robot software, repeatable: ros (trajectory_msgs/JointTrajectory-shaped "
                "joint_trajectory.yaml) or npz (trajectory.npz, arrays with units); both at the export rate")


def objective_weights(text: str) -> dict[str, float]:
    weights: dict[str, float] = {}
    for part in text.split(","):
        name, _, value = part.partition("=")
        try:
            weights[name.strip()] = float(value) if value else 1.0
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad weight in {part!r}; use NAME or NAME=NUMBER") from None
    return weights


def ipopt_options(pairs: list[str]) -> dict:
    options: dict = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise InputError(f"--ipopt needs KEY=VALUE (got {pair!r})")
        for cast in (int, float):
            try:
                options[key] = cast(value)
                break
            except ValueError:
                continue
        else:
            options[key] = value
    return options


def problem_from_args(args: argparse.Namespace):
    from ocp.model.robot import load_robot
    from ocp.problem.limits import Limits
    from ocp.problem.scenario import load_scenario

    problem = load_scenario(args.scenario, max_acceleration=args.max_acceleration)
    changes: dict = {}
    if args.robot:
        robot = load_robot(args.robot, max_acceleration=args.max_acceleration)
        if robot.n_joints != problem.n_joints:
            raise InputError(f"--robot {args.robot} has {robot.n_joints} joints but the scenario's joint_start has "
                             f"{problem.n_joints}")
        changes.update(robot=robot, limits=Limits.from_robot(robot))
    limits = changes.get("limits", problem.limits)
    if args.max_acceleration is not None:
        limits = Limits(limits.position, limits.velocity, np.full(problem.n_joints, args.max_acceleration))
    if args.no_joint_limits:
        limits = limits.with_position(np.tile([-np.inf, np.inf], (problem.n_joints, 1)))
    if args.joint_limit is not None:
        half = math.radians(args.joint_limit)
        limits = limits.with_position(np.column_stack([problem.joint_start - half, problem.joint_start + half]))
    changes["limits"] = limits
    if args.objective is not None:
        changes["objective"] = args.objective
    if args.duration is not None:
        if len(args.duration) not in (1, 2):
            raise InputError("--duration takes S or LO,HI")
        changes["duration"] = args.duration[0] if len(args.duration) == 1 else tuple(args.duration)
    if args.control is not None:
        changes["control"] = args.control
    if args.jerk_limit is not None:
        changes["jerk_limit"] = args.jerk_limit
    if args.wrap:
        changes["wrap"] = np.ones(problem.n_joints, bool)
    return problem.replace(**changes) if changes else problem


def check_out(out: Path, inputs: list[Path]) -> None:
    """Refuse an --out that would overwrite one of the inputs."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory; choose another --out")
    for path in inputs:
        if path.resolve().parent == out.resolve() and path.name in ("trajectory.csv", "summary.json"):
            raise InputError(f"--out {out} would overwrite the input {path}; choose another --out")


PLAN_FILES = ("trajectory.csv", "summary.json", "robot.toml")


def plan_output(plan_dir: Path, out: Path | None, default_name: str, suffixes: tuple[str, ...], option: str) -> Path:
    """Where a command writing from a plan directory puts its file; never over the plan's own files."""
    path = out if out is not None else plan_dir / default_name
    if path.suffix.lower() not in suffixes:
        raise InputError(f"{option} {path}: the file name must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory; give a file name")
    if path.resolve().parent == plan_dir.resolve() and path.name in PLAN_FILES:
        raise InputError(f"{option} {path} would overwrite the plan's {path.name}; choose another {option}")
    return path


def write_exports(plan_dir: Path, formats: list[str]) -> list[Path]:
    """The ``--export`` files of a plan just written, read back from its directory like ``reorient export``."""
    if not formats:
        return []
    from ocp.viz.export import export_plan
    from ocp.plan.plan import Plan
    plan = Plan.read(plan_dir)
    paths = [export_plan(plan, fmt) for fmt in dict.fromkeys(formats)]
    print("  exported: " + ", ".join(str(p) for p in paths))
    return paths


def standard_figures(result, out: Path, pointing, no_plots: bool, joint_path: str | None = None, problem=None) -> list:
    """The standard figure set (and, with ``joint_path`` as its title, the joint path of a 2-joint robot,
    over the curvature map when ``problem`` gives the turn axis)."""
    if no_plots:
        return []
    from ocp.viz.plots import plot_joint_path, save_figure_set
    figures = save_figure_set(result, out, pointing=pointing)
    if joint_path is not None and result.n_joints == 2:
        curvature = None if problem is None else curvature_map(problem, result.theta)
        figures.append(plot_joint_path([(result.method, result.theta)], Path(out) / "joint_path.png", title=joint_path,
                                       curvature=curvature))
    return figures


def curvature_map(problem, theta: np.ndarray | None = None, points: int = 101):
    """The curvature map of a two-joint problem over its joint box (and the path, when it leaves it)."""
    from ocp.model.rotations import quat_to_matrix
    from ocp.solver.bound import curvature_grid, joint_box

    box, _ = joint_box(problem)
    if theta is not None:
        box = np.column_stack([np.minimum(box[:, 0], theta.min(axis=0) - 0.1), np.maximum(box[:, 1], theta.max(axis=0) + 0.1)])
        if not np.all(np.isfinite(problem.limits.position)):  # a free joint: just around the path
            box = np.column_stack([theta.min(axis=0) - 0.3, theta.max(axis=0) + 0.3])
    axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
    return curvature_grid(problem.robot, axis, box, points)


def print_summary(result, summary: dict, out: Path, figures: list) -> None:
    p, ver = result.params, result.verification
    lines = [f"  method: {result.method} on {result.robot.name}: {result.message}"]
    if result.method == "ocp":
        obj = ", ".join(f"{k} {v:.4g}" for k, v in result.objective.items() if v)
        lines.append(f"  mesh: {p['transcription']}, {p['nodes']} intervals; warm start {p['warm_start']}; "
                     f"{result.iterations} IPOPT iterations; warm start {p.get('guess_time_s', 0.0):.2f} s, "
                     f"build {result.build_time_s:.2f} s, solve {result.solve_time_s:.2f} s")
        stats = p.get("ipopt_stats", {})
        if "derivatives" in stats:
            lines.append(f"  derivatives: {stats['derivatives']}; linear solver {stats.get('linear_solver', '?')}")
        bound = p.get("bound") or {}
        if bound.get("lower_bound_s") is not None:
            gap = (f"; lower bound {bound['lower_bound_s']:.4g} s ({bound['lower_bound_kind']}), "
                   f"gap {100 * bound['optimality_gap']:.1f} %")
        else:
            gap = f"; {bound['lower_bound_note']}" if bound.get("lower_bound_note") else ""
        lines.append(f"  plan: duration {result.duration:.4f} s{gap}; objective terms: {obj}")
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
    if summary.get("peak_torque_nm") is not None:
        torque_limits = ("; limits " + ", ".join(f"{v:g}" for v in result.limits.torque)
                         if result.limits.has_torque_limits else "")
        lines.append("  torques: peak |tau| " + ", ".join(f"{v:.3g}" for v in summary["peak_torque_nm"])
                     + " N m" + torque_limits + "; peak |power| "
                     + ", ".join(f"{v:.3g}" for v in summary["peak_power_w"]) + " W")
    if ver is not None:
        split = ""
        if "turn_error_deg" in ver.extra:
            split = f" (about the turn axis {ver.extra['turn_error_deg']:+.4f}, tilt {ver.extra['tilt_error_deg']:.4f})"
        eta = "" if ver.eta_final is None else f", eta {ver.eta_final:.4f}"
        lines.append(f"  verified by re-simulation: attitude error {ver.attitude_error_deg:.4f} deg{split}, "
                     f"shape error {ver.shape_error:.2g} rad{eta}, momentum drift {ver.momentum_drift:.1e}, "
                     f"limit excess {ver.max_limit_excess:.2g}")
        interpolation = ver.extra.get("interpolation")
        errors = ver.extra.get("replay_error_deg") or {}
        if interpolation is not None and errors:
            others = ", ".join(f"{name} {value:.4f}" for name, value in errors.items() if name != interpolation)
            lines.append(f"  replayed as the controller moves the joints ({interpolation} interpolation at "
                         f"{p.get('rate_hz', 125):g} Hz); other controllers would end off by: {others} deg")
        exact = p.get("controller_exact")
        if isinstance(exact, dict):
            before = exact.get("replay_error_before_deg") or {}
            gain = (f"; before it, {exact['interpolation']} replay {before[exact['interpolation']]:.4f} deg off"
                    if exact.get("interpolation") in before else "")
            lines.append(f"  controller-exact: {exact['mesh']}; duration {exact['duration_before_s']:.4f} -> "
                         f"{exact['duration_after_s']:.4f} s ({100 * exact['duration_increase']:+.2f} %), "
                         f"{exact['extra_solve_s']:.2f} s and {exact['extra_iterations']} iterations more{gain}"
                         + ("" if exact.get("applied") else "; NOT applied (the aligned re-solve failed)"))
    lines += _fall_lines(summary)
    verdict = "SUCCESS" if result.success else "FAILED: " + summary["message"]
    lines.append(f"  {verdict}")
    names = ["trajectory.csv", "summary.json"] + (["robot.toml"] if summary.get("robot_file") else []) + \
        [f.name for f in figures]
    lines.append(f"  wrote {out}/: " + ", ".join(names))
    print("\n".join(lines))


def _fall_lines(summary: dict) -> list[str]:
    """The summary's momentum and deadline, when the request had them (ocp/solver/deadline.py)."""
    lines = []
    momentum = summary.get("initial_momentum") or [0.0, 0.0, 0.0]
    rate = summary.get("final_body_rate_rad_s")
    if any(momentum) and rate is not None:
        lines.append("  falling: angular momentum [" + ", ".join(f"{v:g}" for v in momentum) + "] N m s; the body "
                     "turns at [" + ", ".join(f"{v:.4g}" for v in rate) + "] rad/s (world) when the motion ends")
    if summary.get("deadline_s") is not None:
        drop = f" (a drop of {summary['drop_height_m']:g} m)" if summary.get("drop_height_m") is not None else ""
        if summary.get("deadline_met"):
            lines.append(f"  deadline: {summary['deadline_s']:.4g} s{drop}, met in {summary['duration']:.4g} s")
        elif summary.get("min_deadline_s") is not None:
            lines.append(f"  deadline: {summary['deadline_s']:.4g} s{drop}, missed: best effort "
                         f"{summary['attitude_error_deg']:.3g} deg off at {summary['duration']:.4g} s; the time-optimal "
                         f"plan needs {summary['min_deadline_s']:.4g} s (a drop of {summary['min_drop_height_m']:.3g} m)")
        else:
            lines.append(f"  deadline: {summary['deadline_s']:.4g} s{drop}, missed: best effort "
                         f"{summary['attitude_error_deg']:.3g} deg off at {summary['duration']:.4g} s")
        if summary.get("touchdown_attitude_error_deg") is not None:
            lines.append(f"  at the deadline, the body having turned on with the joints held: "
                         f"{summary['touchdown_attitude_error_deg']:.4g} deg from the target")
    return lines


def rotate(v, axis, angle: float) -> tuple[float, float, float]:
    from scipy.spatial.transform import Rotation
    return tuple(Rotation.from_rotvec(np.asarray(axis) * angle).apply(np.asarray(v, float)))


def track_settings(args: argparse.Namespace, plant: str):
    from ocp.execute.track import TrackSettings

    if not (math.isfinite(args.delay) and args.delay >= 0):
        raise InputError(f"--delay must be a number of seconds >= 0 (got {args.delay:g})")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise InputError(f"--noise must be a standard deviation >= 0 deg (got {args.noise:g})")
    if not (math.isfinite(args.replan_hz) and args.replan_hz >= 0):
        raise InputError(f"--replan-hz must be >= 0 (got {args.replan_hz:g}; 0 runs open loop)")
    try:
        return TrackSettings(plant=plant, perturb=args.perturb / 100.0, cm_error=args.cm_error / 100.0, delay_s=args.delay,
                             noise_deg=args.noise, replan_hz=args.replan_hz, seed=args.seed,
                             bandwidth_hz=args.bandwidth, corrections=args.corrections,
                             correct_above_deg=args.tolerance, estimate=args.estimate,
                             model_uncertainty=args.model_uncertainty / 100.0)
    except InputError as exc:   # name the option, not the dataclass field
        raise InputError(exc.detail, field=f"--{(exc.field or 'track').replace('_', '-')}") from None

