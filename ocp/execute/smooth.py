"""Smoothing any joint trajectory into a jerk-limited, limit-keeping reorientation.

:func:`smooth_trajectory` takes a sampled joint trajectory (a ``trajectory.csv`` from any method,
e.g. the thesis's gradient method, whose rates jump from step to step) and re-plans it with the
collocation planner under **jerk control**: the accelerations become states, continuous and zero
at both ends (C2 joint motion), every jerk stays within the jerk limit, and the target attitude is
reached exactly (verified by independent re-simulation).

What is solved
--------------
* The problem: the given :class:`~ocp.problem.ReorientationProblem` (a scenario: its target,
  start shape, limits), else one read off the file: initial attitude = first row's quaternion,
  start shape = first row's angles, target = the **last row's quaternion** (smoothing keeps the
  input's own end attitude), limits = the robot's. Like every plan of this package the motion
  ends at rest in the start shape.
* Duration: free in ``[0.1 T_in, T_in]`` when the input keeps every limit (checked with
  :func:`ocp.check.verify.limit_excess` on its samples), so the result is never longer than the input;
  else free in ``[0.1 T_in, 3 T_in]``. If no jerk-limited motion is found within ``T_in`` (a
  time-optimal, bang-bang input cannot be matched with finite jerk), the bound is widened to
  ``3 T_in`` and the report says so.
* Objective: ``time`` plus a small ``jerk`` weight (:data:`JERK_WEIGHT`): near time-optimal, with
  the jerk's bang-bang chatter damped.
* Jerk limit: ``20 x`` the largest finite acceleration limit unless given.
* Warm start: the input's own samples (accelerations from its ``ddtheta``), on a mesh chosen
  from the input's duration (the planner's default counts rate reversals, which a jumpy input has
  hundreds of). If IPOPT does not converge from there, a two-stage fallback first solves with
  acceleration control from the input, then with jerk control from that solution.
* With jerk control the rates are quadratic between collocation points and may overshoot the
  speed limit slightly between them; the speed limits handed to the NLP are then tightened by the
  overshoot found in the exported samples and the plan is re-solved (warm), up to
  :data:`MAX_SPEED_PASSES` times. The result is verified against the true limits.

The report (a dict, written under ``"smoothing"`` in ``summary.json``) says how far the result
moved from the input: max and RMS joint-angle deviation with both time-normalised to [0, 1], and
the duration change.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

import numpy as np

from ocp.errors import InputError
from ocp.warmstart.guess import Guess, guess_from_arrays
from ocp.plan.trajectory import Trajectory
from ocp.problem import ReorientationProblem
from ocp.plan.result import Result
from ocp.problem.limits import Limits
from ocp.model.robot import Robot
from ocp.model.rotations import attitude_error_deg, normalize_quat
from ocp.solver.solve import SolverSettings, solve
from ocp.check.verify import LIMIT_TOLERANCE, limit_excess, shape_error, verify

__all__ = ["smooth_trajectory", "deviation", "problem_from_trajectory", "JERK_WEIGHT", "JERK_LIMIT_FACTOR"]

Progress = Callable[[str], None]

JERK_WEIGHT = 1e-9          # weight of integral |jerk|^2 next to the duration (weight 1)
JERK_LIMIT_FACTOR = 20.0    # default jerk limit: this times the largest acceleration limit (1/s)
SHORTEST_FRACTION = 0.1     # duration lower bound, fraction of the input's
LONGEST_FACTOR = 3.0        # duration upper bound (x input's) when the input breaks a limit
MESH_INTERVAL_S = 0.06      # mesh interval, from the input's duration
MIN_NODES, MAX_NODES = 40, 200
MAX_SPEED_PASSES = 4
SPEED_SLACK = 1e-4          # extra tightening of the speed limits per pass (relative)


def problem_from_trajectory(robot: Robot, traj: Trajectory, name: str = "smooth") -> ReorientationProblem:
    """The problem read off a trajectory alone: its first row's attitude and shape, its last row's
    attitude as the target (the input's own end attitude), the robot's limits."""
    from ocp.problem.scenario import default_pointing
    q0, qt = normalize_quat(traj.quaternion[0]), normalize_quat(traj.quaternion[-1])
    start = np.asarray(traj.theta[0], float)
    return ReorientationProblem(robot=robot, initial_quaternion=q0, target_quaternion=qt, joint_start=start,
                                limits=Limits.from_robot(robot), pointing=default_pointing(robot, q0, qt, start),
                                name=name)


def deviation(t_a: np.ndarray, theta_a: np.ndarray, t_b: np.ndarray, theta_b: np.ndarray,
              samples: int = 2001) -> dict[str, float]:
    """Max and RMS of ``theta_b - theta_a`` (rad, over joints and time) with both time-normalised
    to [0, 1] and linearly interpolated on ``samples`` common points."""
    s = np.linspace(0.0, 1.0, samples)

    def on(t, th):
        t = np.asarray(t, float)
        u = (t - t[0]) / (t[-1] - t[0])
        return np.column_stack([np.interp(s, u, th[:, i]) for i in range(th.shape[1])])

    d = on(t_b, theta_b) - on(t_a, theta_a)
    per_joint = np.max(np.abs(d), axis=0)
    return {"max_rad": float(np.max(np.abs(d))), "rms_rad": float(np.sqrt(np.mean(d ** 2))),
            "max_deg": float(np.degrees(np.max(np.abs(d)))), "rms_deg": float(np.degrees(np.sqrt(np.mean(d ** 2)))),
            "max_per_joint_rad": per_joint.tolist()}


def _default_jerk_limit(limits: Limits) -> float:
    acc = limits.acceleration[np.isfinite(limits.acceleration)]
    if acc.size == 0:
        raise InputError("no finite acceleration limit to derive a jerk limit from; give --jerk-limit",
                         field="jerk_limit")
    return JERK_LIMIT_FACTOR * float(np.max(acc))


def _guess_of(result: Result, source: str) -> Guess:
    return guess_from_arrays(result.t, result.quaternion, result.theta, result.dtheta, result.ddtheta, source)


def smooth_trajectory(robot: Robot, traj: Trajectory, problem: ReorientationProblem | None = None,
                      jerk_limit: float | np.ndarray | None = None, settings: SolverSettings | None = None,
                      progress: Progress | None = None) -> tuple[Result, dict[str, Any]]:
    """Re-plan ``traj`` as a smooth (jerk-controlled, C2) verified reorientation.

    Parameters
    ----------
    robot : Robot
        Must have ``traj.n_joints`` joints.
    traj : Trajectory
        The input, e.g. :func:`ocp.plan.io.read_trajectory`'s.
    problem : ReorientationProblem, optional
        Target, start, limits (e.g. a scenario's); its ``robot`` is replaced by ``robot``, its
        duration, objective and control by the smoothing's. Default: read off ``traj``
        (:func:`problem_from_trajectory`).
    jerk_limit : float or array (j,), optional
        |jerk| bound, rad/s^3 (default ``20 x`` the largest acceleration limit).
    settings : SolverSettings, optional
        ``nodes`` None (default) picks the mesh from the input's duration; the default
        interpolation is ``quintic`` (``linear`` cannot follow C2 motion exactly and is refused).
    progress : callable, optional

    Returns
    -------
    (Result, dict)
        The verified plan (``result.success``), and the report: input checks, what was solved,
        deviation from the input, duration change, max jerk used.
    """
    started = time.perf_counter()
    session = _Smoothing(robot, traj, problem, progress)
    session.check_input()
    session.declare(jerk_limit, settings)
    result = session.plan()
    result = session.keep_speed_limits(result)
    # --- verify against the true limits, report ----------------------------------------------
    result = dataclasses.replace(result, limits=session.limits, method="smooth",
                                 params={**result.params, "smoothing_runs": session.runs})
    result = verify(result, session.base, session.settings.verify_settings)   # the problem smoothed: jerk control, its duration bounds
    return result, session.report(result, started)


class _Smoothing:
    """One smoothing of ``traj``, in named steps: the problem and the input's checks, the smoothing
    problem, the solves from the input (widened when needed), the speed passes, the report.

    Attributes
    ----------
    problem : ReorientationProblem
        The problem smoothed to (robot replaced; duration, objective and control the problem's own).
    base : ReorientationProblem
        The smoothing problem: free duration, time and jerk objective, jerk control.
    notes : list of str
        The report's notes, in the order they arose.
    runs : list of dict
        One entry per IPOPT solve.
    kept : bool
        Whether the input keeps every limit (:meth:`check_input`).
    nlp_limits : Limits
        The limits of the last speed pass (:meth:`keep_speed_limits`).
    """

    def __init__(self, robot: Robot, traj: Trajectory, problem: ReorientationProblem | None,
                 progress: Progress | None) -> None:
        self.robot, self.traj = robot, traj
        self.progress = progress
        self.say = progress or (lambda line: None)
        if traj.n_joints != robot.n_joints:
            raise InputError(f"the trajectory has {traj.n_joints} joints but robot {robot.name} has {robot.n_joints}")
        self.notes: list[str] = []
        self.runs: list[dict[str, Any]] = []
        self.from_file = problem is None
        self.problem = self._problem_of(problem)
        self.limits = self.problem.limits
        self.t_in = float(traj.t[-1] - traj.t[0])
        if not self.t_in > 0:
            raise InputError("the trajectory has zero duration")

    def _problem_of(self, problem: ReorientationProblem | None) -> ReorientationProblem:
        robot = self.robot
        if problem is None:
            self.notes.append("no scenario: smoothing keeps the input's own end attitude (its last row's "
                              "quaternion) as the target")
            return problem_from_trajectory(robot, self.traj)
        if problem.n_joints != robot.n_joints:
            raise InputError(f"the scenario has {problem.n_joints} joints but robot {robot.name} has "
                             f"{robot.n_joints}")
        return problem.replace(robot=robot) if problem.robot != robot else problem

    # --- the input, checked as it is ---------------------------------------------------------
    def check_input(self) -> None:
        """The input's limit excess and how far it starts and ends from the problem's start and target."""
        traj, problem, notes = self.traj, self.problem, self.notes
        excess_in = limit_excess(self.limits, traj.theta, traj.dtheta, traj.ddtheta)
        self.kept = max(excess_in.values()) <= LIMIT_TOLERANCE
        if not self.kept:
            kind = max(excess_in, key=excess_in.get)
            notes.append(f"the input breaks its {kind} limit by {100 * excess_in[kind]:.3g}%: the duration may grow "
                         f"up to {LONGEST_FACTOR:g}x the input's")
        start_gap_deg = float(attitude_error_deg(traj.quaternion[0], problem.initial_quaternion))
        start_shape_gap = shape_error(traj.theta[0], problem.joint_start, problem.wrap)
        end_gap_deg = float(attitude_error_deg(traj.quaternion[-1], problem.target_quaternion))
        end_shape_gap = shape_error(traj.theta[-1], problem.joint_start, problem.wrap)
        end_rate = float(np.max(np.abs(traj.dtheta[-1])))
        if start_gap_deg > 1e-6 or start_shape_gap > 1e-6:
            notes.append(f"the input starts {start_gap_deg:.4g} deg / {start_shape_gap:.3g} rad away from the "
                         "problem's start; the plan starts at the problem's")
        if end_shape_gap > 1e-6 or end_rate > 1e-6:
            notes.append(f"the input ends {end_shape_gap:.3g} rad from the start shape at {end_rate:.3g} rad/s; the "
                         "plan ends at rest in the start shape, so it must depart from the input near the end")
        if end_gap_deg > 1e-3:
            notes.append(f"the input's own attitude ends {end_gap_deg:.4g} deg from the target")
        self.input = {"duration": self.t_in, "samples": len(traj.t), "keeps_limits": self.kept,
                      "limit_excess": excess_in, "start_gap_deg": start_gap_deg,
                      "start_shape_gap_rad": start_shape_gap, "end_gap_to_target_deg": end_gap_deg,
                      "end_shape_gap_rad": end_shape_gap, "end_rate_rad_s": end_rate}

    # --- the smoothing problem ---------------------------------------------------------------
    def declare(self, jerk_limit: float | np.ndarray | None, settings: SolverSettings | None) -> None:
        """The smoothing problem (:attr:`base`), the settings it is solved with, the input as a warm start."""
        t_in, traj = self.t_in, self.traj
        jl = _default_jerk_limit(self.limits) if jerk_limit is None else jerk_limit
        jl = np.broadcast_to(np.asarray(jl, float), (self.robot.n_joints,)).copy()
        if np.any(~(jl > 0)) or not np.all(np.isfinite(jl)):
            raise InputError(f"the jerk limit must be a positive number (got {jl.tolist()})", field="jerk_limit")
        self.jerk_limit = jl
        self.shortest = SHORTEST_FRACTION * t_in
        hi = t_in if self.kept else LONGEST_FACTOR * t_in
        self.objective = {"time": 1.0, "jerk": JERK_WEIGHT}
        self.base = self.problem.replace(duration=(self.shortest, hi), objective=self.objective, control="jerk",
                                         jerk_limit=jl)
        self.settings = _smoothing_settings(settings, t_in)
        self.file_guess = guess_from_arrays(traj.t, traj.quaternion, traj.theta, traj.dtheta, traj.ddtheta,
                                            "the input trajectory")

    def attempt(self, prob: ReorientationProblem, guess: Guess, label: str, nodes: int | None = None,
                stage: bool = False) -> Result:
        """One solve of ``prob`` from ``guess``, recorded in :attr:`runs`."""
        settings = self.settings
        s = settings if nodes is None else dataclasses.replace(settings, nodes=nodes)
        if stage:  # a warm start for the jerk-controlled plan only: no export of its own
            s = dataclasses.replace(s, controller_exact=False, interpolation="cubic")
        self.say(f"{label}: control {prob.control}, duration in [{prob.duration_bounds[0]:.4g}, "
                 f"{prob.duration_bounds[1]:.4g}] s, {s.nodes} intervals")
        t0 = time.perf_counter()
        res = solve(prob, s, guess=guess, progress=self.progress)
        self.runs.append({"stage": label, "control": prob.control, "duration_bounds": list(prob.duration_bounds),
                          "converged": res.converged, "status": res.status, "duration": res.duration,
                          "iterations": res.iterations, "nodes": res.params.get("nodes"),
                          "time_s": time.perf_counter() - t0})
        return res

    def from_input(self, prob: ReorientationProblem, label: str, may_widen: bool) -> Result:
        """``prob`` from the input; else in two stages, acceleration control first."""
        res = self.attempt(prob, self.file_guess, label)
        if res.converged or (may_widen and res.status == "Infeasible_Problem_Detected"):
            return res  # infeasible within the input's duration: the caller widens it first
        self.say(f"{label}: {res.message}; trying two stages (acceleration control first)")
        acc_prob = prob.replace(control="acceleration", jerk_limit=None, objective={"time": 1.0, "acceleration": 1e-6})
        first = self.attempt(acc_prob, self.file_guess, f"{label}, stage 1", stage=True)
        if not first.converged:
            return res
        second = self.attempt(prob, _guess_of(first, "stage 1 (acceleration control)"), f"{label}, stage 2")
        return second if second.converged else res

    def plan(self) -> Result:
        """The smoothing problem from the input; when the input keeps its limits and no motion is found
        within its duration, again with up to :data:`LONGEST_FACTOR` times it."""
        result = self.from_input(self.base, "jerk control from the input", may_widen=self.kept)
        self.widened = False
        if not result.converged and self.kept:
            self.widened = True
            self.notes.append(f"no jerk-limited motion found within the input's duration ({self.t_in:.4g} s): "
                              f"allowed up to {LONGEST_FACTOR:g}x")
            self.base = self.base.replace(duration=(self.shortest, LONGEST_FACTOR * self.t_in))
            result = self.from_input(self.base, "jerk control, longer duration allowed", may_widen=False)
        return result

    # --- speed limits between collocation points ---------------------------------------------
    def keep_speed_limits(self, result: Result) -> Result:
        """Re-solved with tighter NLP speed limits while its rates overshoot them between collocation points."""
        limits = self.limits
        self.nlp_limits, self.passes = limits, 0
        while result.converged and self.passes < MAX_SPEED_PASSES:
            vmax = np.max(np.abs(result.dtheta), axis=0)
            over = np.isfinite(limits.velocity) & (vmax > limits.velocity * (1 + LIMIT_TOLERANCE))
            if not np.any(over):
                break
            self.passes += 1
            factor = np.where(over, limits.velocity / np.maximum(vmax, 1e-300) * (1 - SPEED_SLACK), 1.0)
            prev = self.nlp_limits
            self.nlp_limits = Limits(prev.position, prev.velocity * factor, prev.acceleration, prev.torque)
            worst = float(np.max(vmax[over] / limits.velocity[over] - 1))
            self.say(f"speed overshoots its limit by {100 * worst:.3g}% between collocation points: tightening the "
                     f"NLP's speed limits (pass {self.passes})")
            retry = self.attempt(self.base.replace(limits=self.nlp_limits), _guess_of(result, "previous pass"),
                                 f"speed pass {self.passes}", nodes=result.params.get("nodes"))
            if not retry.converged:
                break
            result = retry
        return result

    def report(self, result: Result, started: float) -> dict[str, Any]:
        """How far the verified ``result`` moved from the input, what was solved, and the notes."""
        traj, t_in = self.traj, self.t_in
        dev = deviation(traj.t, traj.theta, result.t, result.theta)
        return {
            "input": {**self.input, "max_jerk_rad_s3": _max_jerk(traj.t, traj.ddtheta).tolist()},
            "target_from": "file (last row's quaternion)" if self.from_file else f"scenario {self.problem.name}",
            "jerk_limit": self.jerk_limit.tolist(),
            "objective_weights": self.objective,
            "duration_bounds": list(self.base.duration_bounds),
            "duration_widened": self.widened,
            "duration_in": t_in,
            "duration_out": result.duration,
            "duration_change_s": result.duration - t_in,
            "duration_ratio": result.duration / t_in,
            "deviation": dev,
            "max_jerk_rad_s3": _jerk_used(result, self.robot.n_joints).tolist(),
            "acceleration_start_end": [float(np.max(np.abs(result.ddtheta[0]))),
                                       float(np.max(np.abs(result.ddtheta[-1])))],
            "speed_passes": self.passes,
            "nlp_speed_limits": self.nlp_limits.velocity.tolist(),
            "runs": self.runs,
            "notes": self.notes,
            "wall_time_s": time.perf_counter() - started,
        }


def _smoothing_settings(settings: SolverSettings | None, t_in: float) -> SolverSettings:
    """``settings`` (default quintic interpolation), refusing linear, with the mesh from the input's duration."""
    settings = settings or SolverSettings(interpolation="quintic")
    if settings.interpolation == "linear" and settings.controller_exact:
        raise InputError("a smoothed plan is C2 (jerk control), which linear rate interpolation cannot follow exactly; "
                         "use interpolation quintic or cubic", field="interpolation")
    if settings.nodes is None:
        nodes = int(np.clip(math.ceil(t_in / MESH_INTERVAL_S), MIN_NODES, MAX_NODES))
        settings = dataclasses.replace(settings, nodes=nodes)
    return settings


def _max_jerk(t: np.ndarray, ddtheta: np.ndarray) -> np.ndarray:
    """Per joint max |jerk| (j,) of samples, by finite differences of the accelerations."""
    return np.max(np.abs(np.diff(ddtheta, axis=0)) / np.diff(t)[:, None], axis=0)


def _jerk_used(result: Result, n_joints: int) -> np.ndarray:
    """:func:`_max_jerk` of the plan's samples; zero when it has a single sample."""
    return _max_jerk(result.t, result.ddtheta) if len(result.t) > 1 else np.zeros(n_joints)
