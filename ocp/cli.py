"""The ``reorient`` command line. Thin: parses, calls the library, prints, writes files.

Exit codes: 0 verified success; 1 solver/search failure or failed verification (files are still
written, with ``success: false`` and the reason); 2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import math
import shlex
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


def _ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or comma-separated integers, got {text!r}") from None
    if any(v < 2 for v in values):
        raise argparse.ArgumentTypeError(f"each must be >= 2, got {text!r}")
    return values


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _percent(text: str) -> float:
    """A percentage ``P`` or ``P%`` in [0, 100), returned as given (percent)."""
    try:
        value = float(text.strip().removesuffix("%"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a percentage such as 5 or 5%, got {text!r}") from None
    if not (math.isfinite(value) and 0 <= value < 100):
        raise argparse.ArgumentTypeError(f"must be a percentage in [0, 100), got {text!r}")
    return value


def _progress(line: str) -> None:
    print(f"  {line}", file=sys.stderr, flush=True)


_SCHEDULER_HELP = ("run {what} on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://HOST:8786) instead of "
                   "local processes; --jobs is then ignored (needs reorient[dask])")


def _add_executor(parser: argparse.ArgumentParser, what: str, jobs: bool = True, note: str = "") -> None:
    """``--jobs J`` and ``--scheduler ADDRESS``: where ``what`` (independent tasks) run."""
    if jobs:
        parser.add_argument("--jobs", type=int, default=1, metavar="J",
                            help=f"parallel local processes for {what} (default 1{note})")
    parser.add_argument("--scheduler", metavar="ADDRESS", help=_SCHEDULER_HELP.format(what=what))


INTERPOLATION_CHOICES = ("linear", "cubic", "quintic")
def _add_plant_options(parser: argparse.ArgumentParser, plants: bool = True) -> None:
    """The plant, its model errors, delay, noise and re-planning of ``track`` and ``study robustness``."""
    if plants:
        parser.add_argument("--plant", choices=("nominal", "perturbed", "mujoco"), default="nominal",
                            help="nominal: our model; perturbed: our model with seeded mass, inertia and CM errors; "
                                 "mujoco: MuJoCo with PD servos and the plan's torques as feed-forward (needs "
                                 "reorient[mujoco]) (default nominal)")
    parser.add_argument("--perturb", type=_percent, default=5.0, metavar="PCT",
                        help="model errors of the perturbed plant: masses and inertias scaled by factors in "
                             "[1 - PCT, 1 + PCT], CMs moved by up to PCT of each link's size (default 5%%)")
    parser.add_argument("--cm-error", type=_percent, metavar="PCT",
                        help="CM offsets in %% of each link's size (default: --perturb; 0: masses and inertias only)")
    parser.add_argument("--delay", type=float, default=0.0, metavar="S",
                        help="measurement-to-actuation delay of a re-plan, s (rounded up to whole ticks; default 0)")
    parser.add_argument("--noise", type=float, default=0.0, metavar="DEG",
                        help="standard deviation of each component of the attitude measurement error, deg (default 0)")
    parser.add_argument("--replan-hz", type=float, default=10.0, metavar="H",
                        help="re-plans per second, counted back from the end (0: open loop; default 10)")
    parser.add_argument("--corrections", type=int, default=0, metavar="K",
                        help="after the plan's end, up to K correction manoeuvres from the measured attitude while it "
                             "is off by more than --tolerance (default 0: the plan's end time is kept)")
    parser.add_argument("--bandwidth", type=_positive, default=20.0, metavar="HZ",
                        help="the mujoco plant's PD servo bandwidth (default 20 Hz)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the model errors and the noise (default 0)")


_INTERPOLATION_HELP = ("what the robot's controller does between samples: linear (rates linear, a velocity-controlled "
                       "motor), cubic (C1 through angles and rates) or quintic (C2 through angles, rates and "
                       "accelerations); the export is made exact under it and verified with it")

_EXPORT_HELP = ("also write the plan for robot software, repeatable: ros (trajectory_msgs/JointTrajectory-shaped "
                "joint_trajectory.yaml) or npz (trajectory.npz, arrays with units); both at the export rate")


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
    sin.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=_EXPORT_HELP)
    sin.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    sin.add_argument("--out", required=True, type=Path, help="output directory")
    sin.set_defaults(handler=_run_sinusoid)

    for name, text in (("gradient", "offline gradient projection on the potential eta (thesis 2.1.2)"),
                       ("adaptive", "offline start, then random targets with attitude feedback (thesis 2.1.3)")):
        grad = methods.add_parser(name, help=text)
        grad.add_argument("scenario", help="built-in scenario name or scenario TOML file")
        for param in ("gamma1", "gamma2", "xi", "alpha"):
            grad.add_argument(f"--{param}", type=float, help=f"{param} (default: the thesis's table for the "
                                                             "built-in scenarios, else our search's)")
        grad.add_argument("--search-budget", type=int, default=0, metavar="N",
                          help="run the parameter search of Fig. 2.7 with up to N random starts first")
        grad.add_argument("--seed", type=int, default=0, help="seed of the search and of the random targets")
        grad.add_argument("--psi-offset", type=float, default=0.0, metavar="RAD",
                          help="start turned by this angle about z (the disturbance of Fig. 2.27)")
        if name == "adaptive":
            grad.add_argument("--t-lim", type=_positive, default=10.0, metavar="S",
                              help="longest random-target phase (default 10 s)")
        grad.add_argument("--rate", type=_positive, default=125.0, metavar="HZ",
                          help="export sample rate (default 125)")
        grad.add_argument("--tolerance", type=_positive, default=0.01, metavar="DEG",
                          help="final attitude error counted as success (default 0.01)")
        grad.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=_EXPORT_HELP)
        grad.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
        grad.add_argument("--out", required=True, type=Path, help="output directory")
        grad.set_defaults(handler=_run_gradient)

    gait = sub.add_parser("gait", help="the fastest gait: the periodic joint loop that turns the body fastest "
                                       "about the scenario's turn axis")
    gait.add_argument("scenario", help="built-in scenario name or scenario TOML file (robot, limits, start shape, axis)")
    gait.add_argument("--robot", help="use this robot instead of the scenario's (built-in name, TOML or URDF file)")
    gait.add_argument("--starts", type=int, default=6, metavar="K", help="seeded starts: ellipses and figure-eights "
                                                                        "both ways round (default 6)")
    gait.add_argument("--intervals", type=int, default=40, metavar="N", help="mesh intervals per cycle (default 40)")
    gait.add_argument("--seed", type=int, default=0, help="seed of the starts (default 0)")
    gait.add_argument("--free-axis", action="store_true",
                      help="maximise the turn about the axis without holding the cycle's off-axis rotation at zero "
                           "(the relaxation the gait estimate of a lower bound uses)")
    gait.add_argument("--no-plots", action="store_true", help="skip the PNG figure")
    gait.add_argument("--out", required=True, type=Path, help="output directory (gait.csv, gait.json, gait.png)")
    gait.add_argument("--max-acceleration", type=_positive, metavar="RAD_S2", help=argparse.SUPPRESS)
    gait.set_defaults(handler=_run_gait, joint_limit=None, no_joint_limits=False, objective=None, duration=None,
                      control=None, jerk_limit=None, wrap=False)

    bnd = sub.add_parser("bound", help="lower bounds on the minimum reorientation time: certified (two-joint robots "
                                       "whose attitude is one angle) and the gait estimate")
    bnd.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    bnd.add_argument("--robot", help="use this robot instead of the scenario's (built-in name, TOML or URDF file)")
    bnd.add_argument("--cells", type=int, default=48, metavar="N",
                     help="grid cells per joint of the certified bound's linear program (default 48)")
    bnd.add_argument("--certified", action="store_true", help="require the certified bound (exit 2 where it does not "
                                                              "apply) and skip the gait estimate")
    bnd.add_argument("--no-plots", action="store_true", help="skip the PNG figure")
    bnd.add_argument("--out", type=Path, help="output directory (bound.json, bound.png)")
    bnd.add_argument("--max-acceleration", type=_positive, metavar="RAD_S2", help=argparse.SUPPRESS)
    bnd.set_defaults(handler=_run_bound, joint_limit=None, no_joint_limits=False, objective=None, duration=None,
                     control=None, jerk_limit=None, wrap=False)

    sol = sub.add_parser("solve", help="plan an optimal reorientation (direct collocation + IPOPT)")
    sol.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    sol.add_argument("--robot", help="use this robot instead of the scenario's (built-in name or TOML file)")
    sol.add_argument("--objective", type=_objective, help="time | energy | acceleration | jerk, or weights "
                                                          "like time=1,energy=0.01")
    sol.add_argument("--duration", type=_floats, metavar="S", help="fixed duration S, or bounds LO,HI (s)")
    sol.add_argument("--joint-limit", type=_positive, metavar="DEG", help="symmetric joint range about the start, deg")
    sol.add_argument("--no-joint-limits", action="store_true", help="drop the position limits")
    sol.add_argument("--max-acceleration", type=_positive, metavar="RAD_S2",
                     help="acceleration limit of every joint (also what a URDF robot without one gets)")
    sol.add_argument("--control", choices=("acceleration", "jerk"), help="piecewise-constant accelerations "
                                                                         "(default) or jerks")
    sol.add_argument("--jerk-limit", type=_positive, metavar="RAD_S3", help="|jerk| bound with --control jerk")
    sol.add_argument("--wrap", action="store_true", help="joints may end whole turns away from the start")
    sol.add_argument("--transcription", default="radau", help="radau (default), legendre or trapezoidal")
    sol.add_argument("--nodes", type=int, help="mesh intervals (default: from the duration, refined as needed)")
    sol.add_argument("--degree", type=int, default=3, help="collocation degree (default 3)")
    sol.add_argument("--warm-start", default="auto", metavar="auto|loops|sinusoid|gradient|adaptive|FILE.csv",
                     help="initial guess (default auto: elliptic joint loops, both ways round "
                          "below 6 joints)")
    sol.add_argument("--rate", type=_positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    sol.add_argument("--interpolation", choices=INTERPOLATION_CHOICES,
                     help=_INTERPOLATION_HELP + " (default linear; quintic with --control jerk)")
    sol.add_argument("--controller-exact", action=argparse.BooleanOptionalAction, default=True,
                     help="re-solve on a mesh aligned with the export grid so that the export is exact under "
                          "--interpolation (default; --no-controller-exact keeps the plan as solved)")
    sol.add_argument("--time-margin", type=_percent, default=0.0, metavar="PCT",
                     help="extra duration over the optimum of the controller-exact plan, %% (default 0); more "
                          "leaves a closed-loop controller room to correct model errors (reorient track)")
    sol.add_argument("--tolerance", type=_positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    sol.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration limit (default 3000)")
    sol.add_argument("--ipopt", action="append", default=[], metavar="KEY=VALUE",
                     help="extra IPOPT option, repeatable (e.g. --ipopt linear_solver=ma57)")
    sol.add_argument("--compile", choices=("auto", "always", "never"), default="auto",
                     help="compile the per-interval derivative functions to C, cached on disk (default auto: "
                          "when a C compiler is found)")
    sol.add_argument("--derivatives", choices=("assembled", "casadi"), default="assembled",
                     help="NLP Jacobian/Hessian summed from per-interval blocks (default) or CasADi's AD of the "
                          "whole NLP (reference)")
    sol.add_argument("--linear-solver", default="auto", metavar="NAME",
                     help="IPOPT linear solver (default auto: ma57 when an HSL library is installed, else mumps)")
    sol.add_argument("--seed", type=int, default=0, help="seed of the warm start search (default 0)")
    sol.add_argument("--starts", type=int, default=1, metavar="K",
                     help="multi-start: K seeded loop warm starts, keep the best verified plan (default 1)")
    sol.add_argument("--jobs", type=int, default=1, metavar="J", help="parallel processes for --starts (default 1)")
    _add_executor(sol, "the --starts", jobs=False)
    sol.add_argument("--verbose", action="store_true", help="show IPOPT's full log")
    sol.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=_EXPORT_HELP)
    sol.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    sol.add_argument("--out", type=Path, help="output directory (default out/SCENARIO)")
    sol.set_defaults(handler=_run_solve)

    smo = sub.add_parser("smooth", help="turn any joint trajectory into a smooth (jerk-limited, C2) verified one")
    smo.add_argument("trajectory", type=Path, help="input trajectory.csv (any method's)")
    smo.add_argument("--robot", required=True, help="built-in robot name or robot TOML file")
    smo.add_argument("--scenario", help="take target, start shape and limits from this scenario (built-in name or "
                                        "TOML file); default: from the file, keeping its own end attitude")
    smo.add_argument("--jerk-limit", type=_positive, metavar="RAD_S3",
                     help="|jerk| bound (default 20 x the largest acceleration limit)")
    smo.add_argument("--rate", type=_positive, default=125.0, metavar="HZ", help="export sample rate (default 125)")
    smo.add_argument("--interpolation", choices=("cubic", "quintic"), default="quintic",
                     help=_INTERPOLATION_HELP.replace("linear (rates linear, a velocity-controlled motor), ", "")
                     + " (default quintic; a smoothed plan is C2, which linear rates cannot follow exactly)")
    smo.add_argument("--tolerance", type=_positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    smo.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration limit per solve (default 3000)")
    smo.add_argument("--export", action="append", choices=("ros", "npz"), default=[], help=_EXPORT_HELP)
    smo.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    smo.add_argument("--out", type=Path, help="output directory (default out/smooth-<input's directory name>)")
    smo.set_defaults(handler=_run_smooth)

    cmp_ = sub.add_parser("compare", help="run every method on a scenario, verified alike, into one table")
    cmp_.add_argument("scenario", help="built-in scenario name or scenario TOML file")
    cmp_.add_argument("--methods", default="ocp,sinusoid,gradient,gradient-search,adaptive",
                      help="comma-separated subset of ocp, sinusoid, gradient (thesis table), "
                           "gradient-search (our search's parameters), adaptive")
    cmp_.add_argument("--seed", type=int, default=0, help="seed of the randomised methods")
    cmp_.add_argument("--out", required=True, type=Path, help="output directory")
    cmp_.add_argument("--page-only", action="store_true",
                      help="only rewrite --out/comparison.html from the files an earlier run left there")
    cmp_.set_defaults(handler=_run_compare)

    study = sub.add_parser("study", help="sensitivity studies: thesis Figs. 2.14, 2.27, 2.33 and mass/inertia errors")
    studies = study.add_subparsers(dest="study", required=True, parser_class=_Parser)
    for name, text, points, span, unit in (
            ("delay", "final psi vs a delay of joint 2's rate profile (Fig. 2.14)", 21, (0.0, 1.0), "s"),
            ("initial-offset", "final eta vs an initial psi offset, open loop and adaptive (Fig. 2.27)", 16,
             (0.0, 1.5), "rad"),
            ("amplitude", "sinusoid turn per cycle vs amplitude, ratio 2 (Fig. 2.33)", 20, (0.1, 2.0), "rad"),
            ("parameters", "Monte-Carlo over link mass/inertia errors, nominal plans open loop", None, None, None)):
        st = studies.add_parser(name, help=text)
        st.add_argument("--scenario", default="planar3-flip", help="built-in scenario name or scenario TOML file "
                                                                   "(default planar3-flip)")
        if points is not None:
            st.add_argument("--points", type=int, default=points, help=f"grid points (default {points})")
            st.add_argument("--range", type=_floats, default=list(span), metavar="LO,HI",
                            help=f"grid range, {unit} (default {span[0]:g},{span[1]:g})")
        if name == "delay":
            st.add_argument("--method", choices=("gradient", "ocp"), default="gradient",
                            help="whose trajectory to delay (default gradient, thesis Table 2.1)")
        if name == "parameters":
            st.add_argument("--samples", type=int, default=20, help="perturbed robots (default 20)")
            st.add_argument("--error", type=float, default=5.0, metavar="PERCENT",
                            help="half-width of the uniform mass/inertia factors, %% (default 5)")
            st.add_argument("--methods", default="ocp,sinusoid,gradient",
                            help="comma-separated subset of ocp, sinusoid, gradient (default all three)")
        if name != "amplitude":  # the amplitude study has nothing random
            st.add_argument("--seed", type=int, default=0, help="seed of the randomised parts (default 0)")
        st.add_argument("--out", type=Path, default=Path("results/studies"),
                        help="output directory (default results/studies)")
        _add_executor(st, "the nominal plans and the samples" if points is None else "the plan and the grid points")
        st.set_defaults(handler=_run_study)
    rb = studies.add_parser("robustness", help="Monte-Carlo over mass, inertia and CM errors: the plan's final error "
                                               "open loop, and closed loop (re-plans) with --closed-loop")
    rb.add_argument("--scenario", default="planar3-flip", help="built-in scenario name or scenario TOML file "
                                                               "(default planar3-flip)")
    rb.add_argument("--closed-loop", action="store_true", help="also execute every sample in closed loop (reorient "
                                                               "track's perturbed plant)")
    rb.add_argument("--samples", type=int, default=50, help="perturbed robots (default 50)")
    rb.add_argument("--tolerance", type=_positive, default=0.01, metavar="DEG",
                    help="with --corrections: correct while the attitude is off by more (default 0.01)")
    rb.add_argument("--time-margin", type=_percent, default=0.0, metavar="PCT",
                    help="the nominal plan's time margin, as reorient solve --time-margin (default 0)")
    _add_plant_options(rb, plants=False)
    rb.add_argument("--out", type=Path, default=Path("results/studies"), help="output directory (default results/studies)")
    _add_executor(rb, "the samples")
    rb.set_defaults(handler=_run_robustness)

    trk = sub.add_parser("track", help="execute a plan in closed loop on a simulated plant, re-planning from "
                                       "measurements (shrinking horizon)")
    trk.add_argument("plan", type=Path, help="plan directory written by reorient solve (trajectory.csv, summary.json, "
                                             "robot.toml), exported for linear rate interpolation")
    _add_plant_options(trk)
    trk.add_argument("--tolerance", type=_positive, default=0.01, metavar="DEG",
                     help="final attitude error counted as success (default 0.01)")
    trk.add_argument("--no-plots", action="store_true", help="skip tracking.png")
    trk.add_argument("--out", required=True, type=Path, help="output directory")
    trk.set_defaults(handler=_run_track)

    rob = sub.add_parser("robot", help="robot files: import a URDF as an editable robot TOML")
    robot_cmds = rob.add_subparsers(dest="robot_command", required=True, parser_class=_Parser)
    imp = robot_cmds.add_parser("import", help="write the robot TOML equivalent to a URDF file (frames at the link "
                                               "CMs, fixed joints merged, capsules fitted to mesh geometry)")
    imp.add_argument("urdf", type=Path, help="the URDF file (its overrides TOML next to it is read when present)")
    imp.add_argument("--out", required=True, type=Path, help="robot TOML to write")
    imp.add_argument("--overrides", type=Path, help="overrides TOML (default: FILE.overrides.toml next to the URDF)")
    imp.add_argument("--max-acceleration", type=_positive, metavar="RAD_S2",
                     help="acceleration limit for every joint the URDF and overrides leave without one")
    imp.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    imp.set_defaults(handler=_run_robot_import)

    anim = sub.add_parser("animate", help="a movie of a plan's re-simulated motion (GIF, or MP4 with ffmpeg)")
    anim.add_argument("plan", type=Path, help="plan directory (trajectory.csv, summary.json, robot.toml)")
    anim.add_argument("--format", choices=("gif", "mp4"), help="movie format (default: from --out's suffix, else gif)")
    anim.add_argument("--fps", type=_positive, default=25.0, help="frames per second (default 25)")
    anim.add_argument("--view", choices=("top", "side", "iso"),
                      help="top (down the world z axis), side (along y) or iso (default: top for robots moving in x-y "
                           "planes, else iso)")
    anim.add_argument("--robot", help="robot of the plan (default: the directory's robot.toml)")
    anim.add_argument("--out", type=Path, help="movie file (default PLAN/animation.gif or .mp4)")
    anim.set_defaults(handler=_run_animate)

    view = sub.add_parser("view", help="one self-contained HTML page of a plan: 3D view, curves, summary (opens offline)")
    view.add_argument("plan", type=Path, help="plan directory (trajectory.csv, summary.json, robot.toml)")
    view.add_argument("--robot", help="robot of the plan (default: the directory's robot.toml)")
    view.add_argument("--out", type=Path, help="page file (default PLAN/view.html)")
    view.add_argument("--screenshot", type=Path, metavar="PNG",
                      help="also take a 1280x900 screenshot of the page with headless Chromium")
    view.add_argument("--at", type=float, metavar="S", help="time the screenshot shows, s (default 0; a browser opens "
                                                           "the page at a time with PAGE.html#t=S)")
    view.set_defaults(handler=_run_view)

    exp = sub.add_parser("export", help="write a plan directory for robot software (ROS JointTrajectory YAML, NPZ)")
    exp.add_argument("plan", type=Path, help="plan directory (trajectory.csv, summary.json, robot.toml)")
    exp.add_argument("--format", choices=("ros", "npz"), required=True,
                     help="ros: trajectory_msgs/JointTrajectory-shaped YAML; npz: the arrays with units in 'meta'")
    exp.add_argument("--robot", help="robot of the plan (default: the directory's robot.toml)")
    exp.add_argument("--out", type=Path, help="output file (default PLAN/joint_trajectory.yaml or PLAN/trajectory.npz)")
    exp.set_defaults(handler=_run_export)

    bench = sub.add_parser("bench", help="time the planner on the built-in scenarios")
    bench.add_argument("--scenarios", nargs="+", help="scenario names (default: planar3-flip, planar3-flip-limited "
                                                     "and spatial4-flip; the planar3 ones with --peers; the "
                                                     "optimality set with --optimality)")
    bench.add_argument("--repeat", type=int, default=1, help="runs per scenario; the median is reported")
    bench.add_argument("--out", type=Path, help="markdown table (default results/bench.md; results/peers.md with "
                                                "--peers, results/variants.md with --variants)")
    _add_executor(bench, "the scenario runs", note="; runs sharing a machine slow each other down")
    bench.add_argument("--solve-args", default="", metavar="'ARGS'",
                       help="extra reorient solve arguments for every run, e.g. '--starts 4 --jobs 2'")
    bench.add_argument("--variants", action="store_true",
                       help="instead: solve one fixed mesh with each derivative mode and IPOPT option set, side by "
                            "side (scenarios default planar3-flip spatial4-flip)")
    bench.add_argument("--peers", action="store_true",
                       help="solve the planar3 scenarios with rockit too (same discretisation and start) and compare")
    bench.add_argument("--nodes", type=_ints, metavar="N[,N2...]",
                       help="mesh intervals: with --variants the first (default 80); with --peers all (default: the "
                            "coarse and refined meshes reorient solve uses from the warm start, up to 400)")
    bench.add_argument("--optimality", action="store_true",
                       help="instead: per scenario the default and multi-start plans against the gait estimate and "
                            "the certified bound; writes optimality.md and optimality.png (default into results/)")
    bench.add_argument("--starts", type=int, default=8, metavar="K", help="with --optimality: multi-start starts "
                                                                          "(default 8)")
    bench.add_argument("--scaling", action="store_true",
                       help="scaling study instead: solve time against the mesh intervals (one scenario, the same warm "
                            "start, one IPOPT run per N; --scenarios S picks it, default planar3-flip) and against the "
                            "number of links (seeded random 3D chains, 90 deg about x, default solve); writes "
                            "scaling.csv, scaling.md and scaling.png and prints the fitted log-log slopes. Exit code 1 "
                            "if a point failed (IPOPT did not converge on an N; a chain's plan did not verify); the "
                            "timing targets are reported, never an exit code")
    bench.add_argument("--intervals", type=int, nargs="*", metavar="N",
                       help="with --scaling: mesh intervals, each >= 2 (default 25 50 100 200 400 800; none: skip)")
    bench.add_argument("--links", type=int, nargs="*", metavar="L",
                       help="with --scaling: numbers of links, each >= 3 (default 3 4 5 6 7 8 9 10; none: skip)")
    bench.add_argument("--seed", type=int, help="with --scaling: seed of the random chains (default 0)")
    bench.add_argument("--out-dir", type=Path, help="with --scaling or --optimality: output directory (default results)")
    bench.add_argument("--corpus", action="store_true", help="the robot corpus instead (ocp/tools/corpus.py): seeded "
                       "random chains and trees and public URDFs, seeded turns, each solved by reorient solve; writes "
                       "corpus.md and corpus.csv (into --out-dir, default results; --seed, --jobs, --scheduler apply)")
    bench.add_argument("--only", metavar="PATTERN", help="with --corpus: robots whose name matches (e.g. 'chain*,a1')")
    bench.add_argument("--quick", action="store_true", help="with --corpus: a smoke subset (3 chains, 1 tree, 90 deg)")
    bench.add_argument("--timeout", type=_positive, metavar="S", help="with --corpus: seconds per run (default 900)")
    bench.add_argument("--work-dir", type=Path, help="with --corpus: keep every run's files and plan here")
    bench.set_defaults(handler=_run_bench)
    return parser


def _objective(text: str) -> dict[str, float]:
    weights: dict[str, float] = {}
    for part in text.split(","):
        name, _, value = part.partition("=")
        try:
            weights[name.strip()] = float(value) if value else 1.0
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad weight in {part!r}; use NAME or NAME=NUMBER") from None
    return weights


def _ipopt_options(pairs: list[str]) -> dict:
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


def _problem_from_args(args: argparse.Namespace):
    from ocp.result import Limits
    from ocp.model.robot import load_robot
    from ocp.scenario import load_scenario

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


def _run_solve(args: argparse.Namespace) -> int:
    from ocp.io import write_result
    from ocp.solve import SolverSettings, check_controller_exact, solve
    from ocp.warmstart import family_names

    started = time.perf_counter()
    problem = _problem_from_args(args)
    warm = args.warm_start
    strategies = ["auto"] + [name for name in family_names() if name != "file"]
    if warm not in strategies and not Path(warm).is_file():
        raise InputError(f"--warm-start must be {', '.join(strategies)} or an existing trajectory.csv "
                         f"(got {warm!r})")
    interpolation = args.interpolation or ("quintic" if problem.control == "jerk" else "linear")
    settings = SolverSettings(transcription=args.transcription, degree=args.degree, nodes=args.nodes,
                              tolerance_deg=args.tolerance, rate_hz=args.rate, interpolation=interpolation,
                              controller_exact=args.controller_exact, time_margin=args.time_margin / 100.0,
                              max_iter=args.max_iter, ipopt=_ipopt_options(args.ipopt), verbose=args.verbose,
                              seed=args.seed, compile=args.compile, derivatives=args.derivatives,
                              linear_solver=args.linear_solver)
    check_controller_exact(problem, settings)
    out = args.out or Path("out") / problem.name
    _check_out(out, [Path(warm)] if warm not in strategies else [])
    print(f"reorient solve: {problem.name} on {problem.robot.name}, turn {math.degrees(problem.turn_angle):.4g} deg, "
          f"objective {problem.objective}", file=sys.stderr)
    if args.scheduler and args.starts < 2:
        raise InputError("--scheduler runs the --starts on a Dask cluster; add --starts K with K >= 2")
    if args.starts > 1:
        if warm != "auto":
            raise InputError("--starts builds its own warm starts; drop --warm-start")
        from ocp.multistart import solve_multistart
        result, _ = solve_multistart(problem, settings, starts=args.starts, jobs=args.jobs, progress=_progress,
                                     scheduler=args.scheduler)
    else:
        result = solve(problem, settings, guess=warm, progress=_progress)
    summary = write_result(out, result, extra={"scenario": problem.name, "wall_time_s": time.perf_counter() - started})
    figures = _figures(result, out, problem.pointing, args.no_plots, joint_path=f"Joint path: {problem.name}",
                       problem=problem)
    _print_summary(result, summary, out, figures)
    _write_exports(out, args.export)
    return EXIT_OK if result.success else EXIT_FAILED


def _track_settings(args: argparse.Namespace, plant: str):
    from ocp.track import TrackSettings

    if not (math.isfinite(args.delay) and args.delay >= 0):
        raise InputError(f"--delay must be a number of seconds >= 0 (got {args.delay:g})")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise InputError(f"--noise must be a standard deviation >= 0 deg (got {args.noise:g})")
    if not (math.isfinite(args.replan_hz) and args.replan_hz >= 0):
        raise InputError(f"--replan-hz must be >= 0 (got {args.replan_hz:g}; 0 runs open loop)")
    cm = args.perturb if args.cm_error is None else args.cm_error
    try:
        return TrackSettings(plant=plant, perturb=args.perturb / 100.0, cm_error=cm / 100.0, delay_s=args.delay,
                             noise_deg=args.noise, replan_hz=args.replan_hz, seed=args.seed,
                             bandwidth_hz=args.bandwidth, corrections=args.corrections,
                             correct_above_deg=args.tolerance)
    except InputError as exc:   # name the option, not the dataclass field
        raise InputError(exc.detail, field=f"--{(exc.field or 'track').replace('_', '-')}") from None


def _run_track(args: argparse.Namespace) -> int:
    from ocp.track import read_plan, track, write_track

    settings = _track_settings(args, args.plant)
    problem, rows, per = read_plan(args.plan)
    _check_out(args.out, [])
    if args.out.resolve() == args.plan.resolve():
        raise InputError(f"--out {args.out} is the plan's own directory; choose another --out")
    if settings.plant == "mujoco":
        from ocp.model.mjcf import mujoco_model
        mujoco_model(problem.robot)   # fails early, in one line, without MuJoCo
    print(f"reorient track: {args.plan} ({problem.name}, {rows.end / rows.rate_hz:.3f} s at {rows.rate_hz:g} Hz) "
          f"on the {settings.plant} plant, re-planning at {settings.replan_hz:g} Hz", file=sys.stderr)
    run = track(problem, rows, settings, samples_per_interval=per, progress=_progress)
    summary, files = write_track(args.out, problem, run, plan_dir=args.plan, plots=not args.no_plots,
                                 tolerance_deg=args.tolerance)
    stats = run.replan_stats()
    lines = [f"  plant: {settings.plant}" + (f", model errors +-{100 * settings.perturb:g} % (CM {100 * settings.cm_error:g} "
                                             f"% of link size), seed {settings.seed}" if settings.plant == "perturbed" else "")
             + (f", PD servos at {settings.bandwidth_hz:g} Hz with torque feed-forward" if settings.plant == "mujoco" else "")
             + f"; delay {settings.delay_s:g} s, attitude noise {settings.noise_deg:g} deg"]
    if stats["count"]:
        lines.append(f"  re-plans: {stats['count']} at {settings.replan_hz:g} Hz ({stats['failed']} kept the plan, "
                     f"{sum(1 for r in run.replans if r['success'] and not r['landed'])} best effort); time median "
                     f"{1000 * stats['median_s']:.0f} ms, max {1000 * stats['max_s']:.0f} ms; iterations median "
                     f"{stats['median_iterations']:g}, max {stats['max_iterations']}; solvers built in "
                     f"{run.prepare_s:.2f} s before the run")
    lines.append(f"  final attitude error: closed loop {run.end_error_deg:.4g} deg at the plan's end, open loop "
                 f"{run.open_loop_error_deg:.4g} deg; final shape error {run.final_shape_error:.2g} rad")
    if run.corrections:
        lines.append(f"  corrections: {len(run.corrections)} in {run.overrun_s:.3f} s after the end (planned in "
                     f"{sum(c['compute_s'] for c in run.corrections):.1f} s): "
                     + " -> ".join([f"{run.corrections[0]['error_before_deg']:.3g}"]
                                   + [f"{c['error_after_deg']:.3g}" for c in run.corrections if c["success"]]) + " deg")
    lines.append(f"  {'SUCCESS' if summary['success'] else 'FAILED: ' + summary['message']}")
    lines.append(f"  wrote {args.out}/: " + ", ".join(f.name for f in files) + f" ({run.elapsed_s:.1f} s)")
    print("\n".join(lines))
    return EXIT_OK if summary["success"] else EXIT_FAILED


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


def _run_gait(args: argparse.Namespace) -> int:
    import json

    from ocp.gait import GaitSettings, cached_gait, check_gait_applies, fastest_gait
    from ocp.io import _clean

    started = time.perf_counter()
    problem = _problem_from_args(args)
    settings = GaitSettings(intervals=args.intervals, starts=args.starts, seed=args.seed)
    _check_out(args.out, [])
    print(f"reorient gait: {problem.name} on {problem.robot.name}, turn axis {np.round(problem.turn_axis_world, 4).tolist()} "
          "(world)", file=sys.stderr)
    free = cached_gait(problem, settings=settings, constrain_axis=False, progress=_progress)
    gait, note = free, None
    if not args.free_axis and check_gait_applies(problem, free.axis_body):
        try:
            gait = fastest_gait(problem, settings=settings, constrain_axis=True, progress=_progress, free=free)
        except ReorientError:
            note = (f"no cycle that turns about the axis alone was found (the fastest cycle turns about an axis "
                    f"{math.degrees(math.atan2(math.sin(math.radians(free.off_axis_deg)), math.sin(free.turn))):.2g} deg "
                    "from it); written: the free-axis gait (its off-axis part adds up over repetitions: the gait "
                    "warm start pairs it with its mirror image)")
    args.out.mkdir(parents=True, exist_ok=True)
    j = problem.n_joints
    header = ["t"] + [f"{p}_{k + 1}" for p in ("theta", "dtheta", "ddtheta") for k in range(j)] + ["qw", "qx", "qy", "qz"]
    np.savetxt(args.out / "gait.csv", np.column_stack([gait.t, gait.theta, gait.dtheta, gait.ddtheta, gait.quaternion]),
               delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    summary = {"scenario": problem.name, "robot": problem.robot.name, **gait.summary(),
               "estimate_s": gait.time_estimate(problem.turn_angle), "angle_rad": problem.turn_angle,
               "free_axis": free.summary(), "note": note, "wall_time_s": time.perf_counter() - started}
    (args.out / "gait.json").write_text(json.dumps(_clean(summary), indent=2) + "\n", encoding="utf-8")
    files = ["gait.csv", "gait.json"]
    if not args.no_plots:
        from ocp.plots import plot_joint_path, plot_joints
        title = (f"Fastest gait of {problem.robot.name}: {math.degrees(gait.turn):.3g} deg per {gait.period:.3g} s cycle")
        if j == 2:
            loop = np.vstack([gait.theta, gait.theta[:1]])
            plot_joint_path([("gait", loop)], args.out / "gait.png", title=title,
                            curvature=_curvature_map(problem, gait.theta))
        else:
            plot_joints(gait.t, gait.theta, args.out / "gait.png", limits=problem.limits, title=title)
        files.append("gait.png")
    held = "held at zero" if gait.axis_constrained else "free"
    print(f"  gait: rate {gait.rate:.4g} rad/s ({math.degrees(gait.rate):.3g} deg/s) about the axis; cycle {gait.period:.4g} s, "
          f"turn per cycle {gait.turn:.4g} rad ({math.degrees(gait.turn):.3g} deg); off-axis rotation {gait.off_axis_deg:.3g} "
          f"deg per cycle ({held})")
    print(f"  re-simulated cycle: turn {gait.resimulated['turn_rad']:.6g} rad, off-axis {gait.resimulated['off_axis_deg']:.3g} deg")
    print(f"  {math.degrees(problem.turn_angle):.4g} deg at this rate: {gait.time_estimate(problem.turn_angle):.4g} s "
          f"({problem.turn_angle / gait.turn:.3g} cycles)")
    if gait is not free:
        print(f"  free-axis gait (the gait estimate's relaxation): rate {free.rate:.4g} rad/s, cycle {free.period:.4g} s")
    if note:
        print(f"  note: {note}")
    print(f"  wrote {args.out}/: " + ", ".join(files) + f" ({time.perf_counter() - started:.1f} s)")
    return EXIT_OK


def _run_bound(args: argparse.Namespace) -> int:
    import json

    from ocp.bound import certified_bound, check_certified_applies, curvature_grid, gait_estimate, joint_box
    from ocp.io import _clean

    started = time.perf_counter()
    problem = _problem_from_args(args)
    if args.out is not None:
        _check_out(args.out, [])
    print(f"reorient bound: {problem.name} on {problem.robot.name}, turn {math.degrees(problem.turn_angle):.4g} deg",
          file=sys.stderr)
    lines, out = [], {"scenario": problem.name, "robot": problem.robot.name, "angle_rad": problem.turn_angle}
    certified = None
    try:
        check_certified_applies(problem)
    except InputError as exc:
        if args.certified:
            raise
        lines.append(f"  certified bound: does not apply ({exc.detail})")
        out["certified"] = {"applies": False, "reason": exc.detail}
    else:
        certified = certified_bound(problem, cells=args.cells, progress=_progress)
        lines.append(f"  certified bound: T >= {certified.seconds:.4g} s (turn rate at most {certified.rate:.4g} rad/s "
                     f"within the speed limits; {args.cells} x {args.cells} cells, {certified.detail['elapsed_s']:.1f} s)")
        out["certified"] = {"applies": True, **certified.summary()}
    estimate = None
    if not args.certified:
        estimate = gait_estimate(problem, progress=_progress)
        lines.append(f"  gait estimate: T ~ {estimate.seconds:.4g} s (fastest loop found {estimate.rate:.4g} rad/s, cycle "
                     f"{estimate.detail['period_s']:.4g} s; a local search, so an estimate)")
        out["gait_estimate"] = estimate.summary()
    out["wall_time_s"] = time.perf_counter() - started
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bound.json").write_text(json.dumps(_clean(out), indent=2) + "\n", encoding="utf-8")
        files = ["bound.json"]
        if not args.no_plots and problem.n_joints == 2:
            from ocp.plots import plot_joint_path
            from ocp.model.rotations import quat_to_matrix
            box, _ = joint_box(problem)
            axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
            region = None
            winding = getattr(certified, "_winding", None) if certified is not None else None
            if winding is not None:
                n1, n2 = winding.shape
                region = (np.linspace(box[0, 0], box[0, 1], n1 + 1)[:-1] + 0.5 * (box[0, 1] - box[0, 0]) / n1,
                          np.linspace(box[1, 0], box[1, 1], n2 + 1)[:-1] + 0.5 * (box[1, 1] - box[1, 0]) / n2, winding)
            series = []
            if estimate is not None:
                from ocp.gait import cached_gait
                gait = cached_gait(problem, constrain_axis=False)
                series.append(("fastest gait found", np.vstack([gait.theta, gait.theta[:1]])))
            else:
                series.append(("start shape", np.vstack([problem.joint_start, problem.joint_start])))
            plot_joint_path(series, args.out / "bound.png", title=f"Curvature map of {problem.robot.name}",
                            curvature=curvature_grid(problem.robot, axis, box, 121), region=region)
            files.append("bound.png")
        lines.append(f"  wrote {args.out}/: " + ", ".join(files))
    print("\n".join(lines))
    return EXIT_OK


def _check_out(out: Path, inputs: list[Path]) -> None:
    """Refuse an --out that would overwrite one of the inputs."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory; choose another --out")
    for path in inputs:
        if path.resolve().parent == out.resolve() and path.name in ("trajectory.csv", "summary.json"):
            raise InputError(f"--out {out} would overwrite the input {path}; choose another --out")


def _run_smooth(args: argparse.Namespace) -> int:
    from ocp.io import read_trajectory, write_result
    from ocp.model.robot import load_robot
    from ocp.scenario import load_scenario
    from ocp.smooth import smooth_trajectory
    from ocp.solve import SolverSettings

    started = time.perf_counter()
    path: Path = args.trajectory
    if args.max_iter < 1:
        raise InputError("--max-iter must be >= 1")
    robot = load_robot(args.robot)
    traj = read_trajectory(path, n_joints=robot.n_joints)
    problem = None
    if args.scenario:
        problem = load_scenario(args.scenario)
        if problem.n_joints != robot.n_joints:
            raise InputError(f"--robot {args.robot} has {robot.n_joints} joints but scenario {args.scenario} has "
                             f"{problem.n_joints}")
    out = args.out or Path("out") / f"smooth-{path.resolve().parent.name or 'input'}"
    _check_out(out, [path])
    if out.exists() and out.resolve() == path.resolve().parent:
        raise InputError(f"--out {out} is the input's own directory; choose another --out")
    settings = SolverSettings(tolerance_deg=args.tolerance, rate_hz=args.rate, max_iter=args.max_iter,
                              interpolation=args.interpolation)
    source = f"scenario {problem.name}" if problem is not None else "the file (smoothing keeps the input's own end attitude)"
    print(f"reorient smooth: {path} on {robot.name}, {len(traj.t)} samples, {traj.t[-1]:.4g} s; target from {source}",
          file=sys.stderr)
    result, report = smooth_trajectory(robot, traj, problem=problem, jerk_limit=args.jerk_limit, settings=settings,
                                       progress=_progress)
    summary = write_result(out, result, extra={"input": str(path), "scenario": None if problem is None else problem.name,
                                               "smoothing": report, "wall_time_s": time.perf_counter() - started})
    figures = []
    if not args.no_plots:
        from ocp.scenario import default_pointing
        pointing = problem.pointing if problem is not None else default_pointing(
            robot, result.initial_quaternion, result.target_quaternion, result.theta[0])
        figures = _figures(result, out, pointing, args.no_plots)
    _print_summary(result, summary, out, figures)
    _write_exports(out, args.export)
    dev = report["deviation"]
    print(f"  smoothing: duration {report['duration_in']:.4f} s -> {report['duration_out']:.4f} s "
          f"({report['duration_change_s']:+.4f} s, bound {report['duration_bounds'][1]:.4g} s); deviation from the "
          f"input (time-normalised) max {dev['max_deg']:.4g} deg, RMS {dev['rms_deg']:.4g} deg; max |jerk| "
          + ", ".join(f"{v:.4g}" for v in report["max_jerk_rad_s3"]) + " rad/s^3 (limit "
          + ", ".join(f"{v:g}" for v in report["jerk_limit"]) + f"); {report['wall_time_s']:.1f} s")
    for note in report["notes"]:
        print(f"  note: {note}")
    return EXIT_OK if result.success else EXIT_FAILED


def _run_compare(args: argparse.Namespace) -> int:
    from ocp.tools.compare import METHODS, compare
    from ocp.scenario import load_scenario
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise InputError(f"--methods: unknown {', '.join(unknown) or '(none given)'}; choose from {', '.join(METHODS)}")
    problem = load_scenario(args.scenario)
    if args.page_only:
        from ocp.tools.compare import page_from_directory
        print(f"  wrote {page_from_directory(args.out, problem.name)}")
        return EXIT_OK
    rows = compare(problem, args.out, methods, args.seed, progress=_progress)
    print((args.out / "comparison.md").read_text(encoding="utf-8"))
    return EXIT_OK if any(r["success"] for r in rows) else EXIT_FAILED


_PLAN_FILES = ("trajectory.csv", "summary.json", "robot.toml")


def _plan_output(plan_dir: Path, out: Path | None, default_name: str, suffixes: tuple[str, ...], option: str) -> Path:
    """Where a command writing from a plan directory puts its file; never over the plan's own files."""
    path = out if out is not None else plan_dir / default_name
    if path.suffix.lower() not in suffixes:
        raise InputError(f"{option} {path}: the file name must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory; give a file name")
    if path.resolve().parent == plan_dir.resolve() and path.name in _PLAN_FILES:
        raise InputError(f"{option} {path} would overwrite the plan's {path.name}; choose another {option}")
    return path


def _run_animate(args: argparse.Namespace) -> int:
    from ocp.viz.animation import AnimationSettings, animate_plan, default_view
    from ocp.viz.frames import load_plan

    fmt = args.format or (args.out.suffix.lower().lstrip(".") if args.out is not None and
                          args.out.suffix.lower() in (".gif", ".mp4") else "gif")
    out = _plan_output(args.plan, args.out, f"animation.{fmt}", (f".{fmt}",), "--out")
    plan = load_plan(args.plan, robot=args.robot)
    settings = AnimationSettings(fps=args.fps, view=args.view or default_view(plan))
    report = animate_plan(plan, out, fmt, settings, progress=_progress)
    if report.note:
        print(f"reorient animate: note: {report.note}", file=sys.stderr)
    print(f"  wrote {report.path}: {report.n_frames} frames at {report.fps:g} fps ({report.duration_s:.2f} s of a "
          f"{plan.duration:.3f} s plan), {settings.view} view, {report.size_bytes / 1e6:.2f} MB")
    return EXIT_OK


def _run_view(args: argparse.Namespace) -> int:
    from ocp.viz.frames import load_plan
    from ocp.viz.page import write_viewer

    out = _plan_output(args.plan, args.out, "view.html", (".html", ".htm"), "--out")
    if args.screenshot is not None and args.screenshot.suffix.lower() != ".png":
        raise InputError(f"--screenshot {args.screenshot}: the file name must end in .png")
    if args.at is not None and args.screenshot is None:
        raise InputError("--at goes with --screenshot (in a browser, open PAGE.html#t=S)")
    plan = load_plan(args.plan, robot=args.robot)
    path = write_viewer(plan, out)
    print(f"  wrote {path} ({path.stat().st_size / 1e6:.2f} MB, self-contained: open it in any browser)")
    if args.screenshot is not None:
        from ocp.viz.browser import screenshot
        print(f"  wrote {screenshot(path, args.screenshot, at_s=args.at)}")
    return EXIT_OK


def _write_exports(plan_dir: Path, formats: list[str]) -> list[Path]:
    """The ``--export`` files of a plan just written, read back from its directory like ``reorient export``."""
    if not formats:
        return []
    from ocp.viz.export import export_plan
    from ocp.viz.frames import load_plan
    plan = load_plan(plan_dir)
    paths = [export_plan(plan, fmt) for fmt in dict.fromkeys(formats)]
    print("  exported: " + ", ".join(str(p) for p in paths))
    return paths


def _run_export(args: argparse.Namespace) -> int:
    from ocp.viz.export import DEFAULT_NAMES, export_plan
    from ocp.viz.frames import load_plan

    suffixes = (".yaml", ".yml", ".json") if args.format == "ros" else (".npz",)
    out = _plan_output(args.plan, args.out, DEFAULT_NAMES[args.format], suffixes, "--out")
    plan = load_plan(args.plan, robot=args.robot)
    path = export_plan(plan, args.format, out)
    print(f"  wrote {path}: {len(plan.trajectory.t)} points, {plan.robot.n_joints} joints, {plan.duration:.4g} s")
    return EXIT_OK


def _run_bench(args: argparse.Namespace) -> int:
    if args.corpus or args.only is not None or args.quick or args.timeout is not None or args.work_dir is not None:
        from ocp.tools.corpus import run_corpus_command
        return run_corpus_command(args, progress=_progress)
    if args.optimality:
        from ocp.tools.optimality import optimality_table, run_optimality
        if args.starts < 1 or args.jobs < 1:
            raise InputError(f"--starts and --jobs must be >= 1 (got {args.starts}, {args.jobs})")
        out = args.out_dir if args.out_dir is not None else Path("results")
        rows = run_optimality(args.scenarios, args.starts, args.jobs, out, progress=_progress)
        print(optimality_table(rows))
        print(f"wrote {out}/: optimality.md, optimality.png")
        return EXIT_OK if all(r["default verified"] and r["multi-start verified"] for r in rows) else EXIT_FAILED
    if args.scaling or any(getattr(args, k) is not None for k in ("intervals", "links", "seed", "out_dir")):
        return _run_scaling(args)
    if args.variants:
        return _run_variants(args)
    if args.peers:
        from ocp.tools.peers import run_peers
        return run_peers(args.scenarios, args.repeat, args.nodes, args.out or Path("results/peers.md"), progress=_progress)
    if args.nodes is not None:
        raise InputError("--nodes goes with --peers or --variants (reorient bench times whole solves, which pick "
                         "their own mesh)")
    from ocp.tools.bench import run_bench
    return run_bench(args.scenarios, args.repeat, args.out or Path("results/bench.md"), progress=_progress,
                     jobs=args.jobs, scheduler=args.scheduler, solve_args=tuple(shlex.split(args.solve_args)))


def _run_variants(args: argparse.Namespace) -> int:
    from ocp.tools.bench import machine_description
    from ocp.tools.variants import run_variants, variants_table
    nodes = args.nodes[0] if args.nodes else 80
    if nodes < 2 or args.repeat < 1:
        raise InputError(f"--nodes must be >= 2 and --repeat >= 1 (got {nodes}, {args.repeat})")
    scenarios = args.scenarios or ["planar3-flip", "spatial4-flip"]
    rows = run_variants(scenarios, nodes, args.repeat, progress=_progress)
    table = variants_table(rows)
    print(table)
    out = args.out or Path("results/variants.md")
    out.parent.mkdir(parents=True, exist_ok=True)
    command = f"reorient bench --variants --nodes {nodes} --repeat {args.repeat}"
    out.write_text(f"# Solver variants\n\nGenerated by `{command}` on a {machine_description()}: the same mesh and "
                   "warm start for every row, variants run round-robin, medians. *evaluations*: IPOPT's time in our "
                   "functions; *IPOPT internal*: the rest (mostly the linear solver).\n\n" + table, encoding="utf-8")
    return 0 if all(r["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for r in rows) else 1


def _run_scaling(args: argparse.Namespace) -> int:
    """``reorient bench --scaling``: see :mod:`ocp.tools.scaling`."""
    from ocp.tools.scaling import ScalingConfig, run_scaling, scaling_report, write_scaling

    if not args.scaling:
        given = [f"--{k.replace('_', '-')}" for k in ("intervals", "links", "seed", "out_dir") if getattr(args, k) is not None]
        raise InputError(f"{', '.join(given)} needs --scaling")
    if args.repeat != 1:
        raise InputError("--repeat does not apply to --scaling (each point is one run)")
    if args.scenarios is not None and len(args.scenarios) != 1:
        raise InputError(f"--scaling takes one scenario for its intervals sweep (got {len(args.scenarios)})")
    out = args.out_dir if args.out_dir is not None else Path("results")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out-dir {out} exists and is not a directory; choose another --out-dir")
    changes: dict = {}
    for key in ("intervals", "links"):
        if getattr(args, key) is not None:
            changes[key] = tuple(getattr(args, key))
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.scenarios is not None:
        changes["scenario"] = args.scenarios[0]
    try:
        config = ScalingConfig(**changes)
    except InputError as exc:  # name the option, not the dataclass field
        raise InputError(exc.detail, field=f"--{(exc.field or 'scaling').replace('_', '-')}") from None
    command = "reorient bench --scaling"
    if args.scenarios is not None:
        command += f" --scenarios {config.scenario}"
    for key in ("intervals", "links"):
        if key in changes:
            command += f" --{key}" + "".join(f" {v}" for v in getattr(config, key))
    if args.seed is not None:
        command += f" --seed {config.seed}"
    if args.out_dir is not None:
        command += f" --out-dir {out}"
    study = run_scaling(config, progress=_progress)
    files = write_scaling(study, out, command)
    print(scaling_report(study))
    print(f"wrote {out}/: " + ", ".join(f.name for f in files) + f" ({study.elapsed_s:.0f} s)")
    return EXIT_FAILED if study.failures else EXIT_OK


def _run_study(args: argparse.Namespace) -> int:
    from ocp.tools import studies
    from ocp.model.rotations import quat_to_matrix
    from ocp.scenario import load_scenario

    started = time.perf_counter()
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1 (got {args.jobs})")
    where = {"jobs": args.jobs, "scheduler": args.scheduler}
    grid = None
    if hasattr(args, "points"):
        if args.points < 1:
            raise InputError(f"--points must be >= 1 (got {args.points})")
        if len(args.range) != 2 or not args.range[0] <= args.range[1] or not all(map(math.isfinite, args.range)):
            raise InputError(f"--range needs LO,HI with LO <= HI (got {','.join(f'{v:g}' for v in args.range)})")
        if args.study == "delay" and args.range[0] < 0:
            raise InputError(f"--range: delays must be >= 0 s (got {args.range[0]:g})")
        grid = np.linspace(args.range[0], args.range[1], args.points)
    if args.study == "parameters":
        if args.samples < 1:
            raise InputError(f"--samples must be >= 1 (got {args.samples})")
        if not (math.isfinite(args.error) and 0 <= args.error < 100):
            raise InputError(f"--error must be a percentage in [0, 100) (got {args.error:g})")
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in methods if m not in ("ocp", "sinusoid", "gradient")]
        if unknown or not methods:
            raise InputError(f"--methods: unknown {', '.join(unknown) or '(none given)'}; "
                             "choose from ocp, sinusoid, gradient")
    _check_out(args.out, [])
    problem = load_scenario(args.scenario)
    seed = getattr(args, "seed", 0)
    print(f"reorient study {args.study}: {problem.name} on {problem.robot.name}", file=sys.stderr)
    lines = []
    if args.study == "delay":
        plan = studies.nominal_plans(problem, [args.method], seed, progress=_progress, **where)[args.method]
        sweep = studies.delay_study(plan, grid, joint=2, progress=_progress, **where)
        files = studies.write_sweep(sweep, args.out, f"delay_{args.method}")
        files += (_study_page(args.out / f"delay_{args.method}.html", f"{problem.name}: delay study",
                              {args.method: plan}, sweep=sweep, figure=files[1]),)
        psi = sweep.series["final_psi_rad"]
        lines.append(f"  {args.method} ({plan.duration:.3f} s): final psi {psi[0]:.4f} rad at d = {grid[0]:g} s "
                     f"(undelayed {sweep.meta['psi_undelayed_rad']:.4f}) -> {psi[-1]:.4f} rad at d = {grid[-1]:g} s; "
                     f"range {np.min(psi):.4f}..{np.max(psi):.4f} rad")
    elif args.study == "initial-offset":
        plan = studies.nominal_plans(problem, ["ocp"], seed, progress=_progress, **where)["ocp"]
        if not plan.success:
            lines.append(f"  warning: the planner's nominal plan is not verified ({plan.message})")
        sweep = studies.initial_offset_study(problem, grid, seed=seed, replays={"ocp": plan}, progress=_progress,
                                             **where)
        files = studies.write_sweep(sweep, args.out, "initial_offset")
        files += (_study_page(args.out / "initial_offset.html", f"{problem.name}: initial offset study",
                              {"ocp": plan}, sweep=sweep, figure=files[1]),)
        for name, values in sweep.series.items():
            lines.append(f"  {name}: final eta {values[0]:.4f} at psi0 = {grid[0]:g} rad, {values[-1]:.4f} at "
                         f"{grid[-1]:g} rad (worst {np.max(values):.4f})")
    elif args.study == "amplitude":
        axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
        sweep = studies.amplitude_study(problem.robot, grid, ratio=2.0, axis=axis, theta0=problem.joint_start,
                                        progress=_progress, **where)
        files = studies.write_sweep(sweep, args.out, "amplitude")
        turn = sweep.series["turn_per_cycle_rad"]
        lines.append(f"  |delta psi| per cycle {turn[0]:.4f} rad at A = {grid[0]:g} rad -> {turn[-1]:.4f} rad at "
                     f"A = {grid[-1]:g} rad")
    else:
        nominal = studies.nominal_plans(problem, methods, seed, progress=_progress, **where)
        mc = studies.parameters_study(problem, nominal, args.error / 100.0, args.samples, seed, progress=_progress,
                                      **where)
        files = studies.write_monte_carlo(mc, args.out)
        table = [[m, f"{mc.nominal[m]:.4g}", f"{mc.percentile(m, 50):.4g}", f"{mc.percentile(m, 90):.4g}",
                  f"{float(np.max(mc.errors[m])):.4g}"] for m in methods]
        files += (_study_page(args.out / "parameters.html", f"{problem.name}: +-{args.error:g} % mass/inertia errors, "
                              f"{args.samples} samples", nominal, figure=files[2],
                              table=(("method", "nominal error deg", "median deg", "90th percentile deg", "max deg"),
                                     table)),)
        for method in methods:
            lines.append(f"  {method}: nominal {mc.nominal[method]:.4g} deg; with +-{args.error:g} % errors median "
                         f"{mc.percentile(method, 50):.4g} deg, 90th percentile {mc.percentile(method, 90):.4g} deg")
    lines.append(f"  wrote {args.out}/: " + ", ".join(f.name for f in files)
                 + f" ({time.perf_counter() - started:.1f} s)")
    print("\n".join(lines))
    return EXIT_OK


def _run_robustness(args: argparse.Namespace) -> int:
    from ocp.scenario import load_scenario
    from ocp.solve import SolverSettings, solve
    from ocp.tools import studies

    started = time.perf_counter()
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1 (got {args.jobs})")
    if args.samples < 1:
        raise InputError(f"--samples must be >= 1 (got {args.samples})")
    settings = _track_settings(args, "perturbed")   # checks the plant options, names them on failure
    if args.corrections and not args.closed_loop:
        raise InputError("--corrections goes with --closed-loop")
    _check_out(args.out, [])
    problem = load_scenario(args.scenario)
    print(f"reorient study robustness: {problem.name} on {problem.robot.name}, {args.samples} samples", file=sys.stderr)
    plan = solve(problem, SolverSettings(time_margin=args.time_margin / 100.0), progress=_progress)
    if not plan.success:
        raise ReorientError(f"the nominal plan did not verify ({plan.message})")
    study = studies.robustness_study(problem, plan, settings.perturb, settings.cm_error, args.samples, args.seed,
                                     closed_loop=args.closed_loop, delay_s=settings.delay_s,
                                     noise_deg=settings.noise_deg, replan_hz=settings.replan_hz,
                                     corrections=settings.corrections, correct_above_deg=settings.correct_above_deg,
                                     progress=_progress, jobs=args.jobs, scheduler=args.scheduler)
    files = studies.write_robustness(study, args.out)
    table = [[loop, f"{study.percentile(loop, 50):.4g}", f"{study.percentile(loop, 90):.4g}",
              f"{float(np.max(study.errors[loop])):.4g}"] for loop in study.errors]
    files += (_study_page(args.out / f"{studies.robustness_stem(study)}.html",
                          f"{problem.name}: +-{args.perturb:g} % mass/inertia, CM {100 * settings.cm_error:g} %, "
                          f"{args.samples} samples", {"ocp": plan}, figure=files[2],
                          table=(("loop", "median deg", "90th percentile deg", "max deg"), table)),)
    lines = [f"  nominal plan: {plan.duration:.4f} s, verified {plan.verification.attitude_error_deg:.2g} deg"]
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


def _study_page(path: Path, title: str, plans: dict, sweep=None, figure: Path | None = None,
                table: tuple | None = None) -> Path:
    """A study's page: its figure and table, and the nominal plans it replays, animated side by side."""
    from ocp.viz.frames import plan_from_result
    from ocp.viz.page import comparison_html

    if table is None:  # a sweep: one row per grid point
        columns = (sweep.x_name, *sweep.series)
        rows = [[f"{x:.6g}", *(f"{v[k]:.6g}" for v in sweep.series.values())] for k, x in enumerate(sweep.x)]
    else:
        columns, rows = table
    views = [plan_from_result(result, label=f"nominal {name}", extra={"scenario": title.split(":")[0]})
             for name, result in plans.items()]
    path.write_text(comparison_html(views, title, columns, rows, figures=[figure] if figure else [], caption="Study",
                                    subtitle="The nominal plans the study replays, re-simulated on the nominal robot; "
                                             "the figure and table are the study's."), encoding="utf-8")
    return path


def _run_sinusoid(args: argparse.Namespace) -> int:
    from baselines.sinusoid import plan_sinusoid
    from ocp.io import write_result
    from ocp.result import Limits
    from ocp.model.robot import load_robot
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
    figures = _figures(result, args.out, pointing, args.no_plots)
    _print_summary(result, summary, args.out, figures)
    _write_exports(args.out, args.export)
    return EXIT_OK if result.success else EXIT_FAILED


_THESIS_TABLES = {"planar3-flip": "thesis Table 2.1", "planar3-flip-limited": "thesis Table 2.2",
                  "spatial4-flip": "thesis Table 2.3"}


def _run_gradient(args: argparse.Namespace) -> int:
    import dataclasses

    from baselines import gradient
    from ocp.io import write_result
    from ocp.scenario import load_scenario
    from ocp.verify import verify

    started = time.perf_counter()
    problem = load_scenario(args.scenario)
    if args.search_budget < 0:
        raise InputError("--search-budget must be >= 0")
    base = gradient.default_params(problem)
    source = _THESIS_TABLES.get(problem.name, "our search's defaults")
    print(f"reorient baseline {args.method}: {problem.name} on {problem.robot.name}", file=sys.stderr)
    search = None
    if args.search_budget:
        search = gradient.search_gradient(problem, budget=args.search_budget, seed=args.seed, base=base,
                                          progress=_progress)
        base, source = search.params, f"search ({search.runs} runs, seed {args.seed})"
    overrides = {k: getattr(args, k) for k in ("gamma1", "gamma2", "xi", "alpha") if getattr(args, k) is not None}
    params = dataclasses.replace(base, **overrides) if overrides else base
    q0 = gradient.offset_attitude(problem.initial_quaternion, args.psi_offset)
    if args.method == "adaptive":
        from baselines.adaptive import run_adaptive
        result = run_adaptive(problem, params, t_lim=args.t_lim, seed=args.seed, initial_psi_offset=args.psi_offset,
                              rate_hz=args.rate)
    else:
        result = gradient.run_gradient(problem, params, initial_quaternion=q0, rate_hz=args.rate)
    result = verify(result, pointing=problem.pointing, theta_start=problem.joint_start,
                    tolerance_deg=args.tolerance, turn_axis=problem.turn_axis_world,
                    clearance_margin=problem.collision_margin)
    extra = {"scenario": problem.name, "parameters_from": source, "wall_time_s": time.perf_counter() - started,
             "eta_final": result.verification.eta_final}
    if search is not None:
        extra["search"] = {"eta": search.eta, "runs": search.runs, "elapsed_s": search.elapsed_s,
                           "feasible": search.feasible}
    summary = write_result(args.out, result, extra=extra)
    figures = _figures(result, args.out, problem.pointing, args.no_plots, joint_path="Joint paths")
    _print_summary(result, summary, args.out, figures)
    _write_exports(args.out, args.export)
    print(f"  parameters ({source}): " + ", ".join(f"{k} {getattr(params, k):.5g}"
                                                  for k in ("gamma1", "gamma2", "xi", "alpha")))
    return EXIT_OK if result.success else EXIT_FAILED


def _rotate(v, axis, angle: float) -> tuple[float, float, float]:
    from scipy.spatial.transform import Rotation
    return tuple(Rotation.from_rotvec(np.asarray(axis) * angle).apply(np.asarray(v, float)))


def _figures(result, out: Path, pointing, no_plots: bool, joint_path: str | None = None, problem=None) -> list:
    """The standard figure set (and, with ``joint_path`` as its title, the joint path of a 2-joint robot,
    over the curvature map when ``problem`` gives the turn axis)."""
    if no_plots:
        return []
    from ocp.plots import plot_joint_path, save_figure_set
    figures = save_figure_set(result, out, pointing=pointing)
    if joint_path is not None and result.n_joints == 2:
        curvature = None if problem is None else _curvature_map(problem, result.theta)
        figures.append(plot_joint_path([(result.method, result.theta)], Path(out) / "joint_path.png", title=joint_path,
                                       curvature=curvature))
    return figures


def _curvature_map(problem, theta: np.ndarray | None = None, points: int = 101):
    """The curvature map of a two-joint problem over its joint box (and the path, when it leaves it)."""
    from ocp.bound import curvature_grid, joint_box
    from ocp.model.rotations import quat_to_matrix

    box, _ = joint_box(problem)
    if theta is not None:
        box = np.column_stack([np.minimum(box[:, 0], theta.min(axis=0) - 0.1), np.maximum(box[:, 1], theta.max(axis=0) + 0.1)])
        if not np.all(np.isfinite(problem.limits.position)):  # a free joint: just around the path
            box = np.column_stack([theta.min(axis=0) - 0.3, theta.max(axis=0) + 0.3])
    axis = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
    return curvature_grid(problem.robot, axis, box, points)


def _print_summary(result, summary: dict, out: Path, figures: list) -> None:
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
    verdict = "SUCCESS" if result.success else "FAILED: " + summary["message"]
    lines.append(f"  {verdict}")
    names = ["trajectory.csv", "summary.json"] + (["robot.toml"] if summary.get("robot_file") else []) + \
        [f.name for f in figures]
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
