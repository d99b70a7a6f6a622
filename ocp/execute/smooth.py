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
    say = progress or (lambda line: None)
    started = time.perf_counter()
    if traj.n_joints != robot.n_joints:
        raise InputError(f"the trajectory has {traj.n_joints} joints but robot {robot.name} has {robot.n_joints}")
    notes: list[str] = []
    from_file = problem is None
    if from_file:
        problem = problem_from_trajectory(robot, traj)
        notes.append("no scenario: smoothing keeps the input's own end attitude (its last row's quaternion) "
                     "as the target")
    else:
        if problem.n_joints != robot.n_joints:
            raise InputError(f"the scenario has {problem.n_joints} joints but robot {robot.name} has "
                             f"{robot.n_joints}")
        if problem.robot != robot:
            problem = problem.replace(robot=robot)
    limits = problem.limits
    t_in = float(traj.t[-1] - traj.t[0])
    if not t_in > 0:
        raise InputError("the trajectory has zero duration")

    # --- the input, checked as it is ---------------------------------------------------------
    excess_in = limit_excess(limits, traj.theta, traj.dtheta, traj.ddtheta)
    kept = max(excess_in.values()) <= LIMIT_TOLERANCE
    if not kept:
        kind = max(excess_in, key=excess_in.get)
        notes.append(f"the input breaks its {kind} limit by {100 * excess_in[kind]:.3g}%: the duration may grow "
                     f"up to {LONGEST_FACTOR:g}x the input's")
    start_gap_deg = float(attitude_error_deg(traj.quaternion[0], problem.initial_quaternion))
    start_shape_gap = shape_error(traj.theta[0], problem.joint_start, problem.wrap)
    end_gap_deg = float(attitude_error_deg(traj.quaternion[-1], problem.target_quaternion))
    end_shape_gap = shape_error(traj.theta[-1], problem.joint_start, problem.wrap)
    end_rate = float(np.max(np.abs(traj.dtheta[-1])))
    if start_gap_deg > 1e-6 or start_shape_gap > 1e-6:
        notes.append(f"the input starts {start_gap_deg:.4g} deg / {start_shape_gap:.3g} rad away from the problem's "
                     "start; the plan starts at the problem's")
    if end_shape_gap > 1e-6 or end_rate > 1e-6:
        notes.append(f"the input ends {end_shape_gap:.3g} rad from the start shape at {end_rate:.3g} rad/s; the plan "
                     "ends at rest in the start shape, so it must depart from the input near the end")
    if end_gap_deg > 1e-3:
        notes.append(f"the input's own attitude ends {end_gap_deg:.4g} deg from the target")

    # --- the smoothing problem ---------------------------------------------------------------
    jl = _default_jerk_limit(limits) if jerk_limit is None else jerk_limit
    jl = np.broadcast_to(np.asarray(jl, float), (robot.n_joints,)).copy()
    if np.any(~(jl > 0)) or not np.all(np.isfinite(jl)):
        raise InputError(f"the jerk limit must be a positive number (got {jl.tolist()})", field="jerk_limit")
    lo = SHORTEST_FRACTION * t_in
    hi = t_in if kept else LONGEST_FACTOR * t_in
    objective = {"time": 1.0, "jerk": JERK_WEIGHT}
    base = problem.replace(duration=(lo, hi), objective=objective, control="jerk", jerk_limit=jl)
    settings = settings or SolverSettings(interpolation="quintic")
    if settings.interpolation == "linear" and settings.controller_exact:
        raise InputError("a smoothed plan is C2 (jerk control), which linear rate interpolation cannot follow exactly; "
                         "use interpolation quintic or cubic", field="interpolation")
    if settings.nodes is None:
        nodes = int(np.clip(math.ceil(t_in / MESH_INTERVAL_S), MIN_NODES, MAX_NODES))
        settings = dataclasses.replace(settings, nodes=nodes)
    file_guess = guess_from_arrays(traj.t, traj.quaternion, traj.theta, traj.dtheta, traj.ddtheta, "the input trajectory")
    runs: list[dict[str, Any]] = []

    def attempt(prob: ReorientationProblem, guess: Guess, label: str, nodes: int | None = None,
                stage: bool = False) -> Result:
        s = settings if nodes is None else dataclasses.replace(settings, nodes=nodes)
        if stage:  # a warm start for the jerk-controlled plan only: no export of its own
            s = dataclasses.replace(s, controller_exact=False, interpolation="cubic")
        say(f"{label}: control {prob.control}, duration in [{prob.duration_bounds[0]:.4g}, "
            f"{prob.duration_bounds[1]:.4g}] s, {s.nodes} intervals")
        t0 = time.perf_counter()
        res = solve(prob, s, guess=guess, progress=progress)
        runs.append({"stage": label, "control": prob.control, "duration_bounds": list(prob.duration_bounds),
                     "converged": res.converged, "status": res.status, "duration": res.duration,
                     "iterations": res.iterations, "nodes": res.params.get("nodes"),
                     "time_s": time.perf_counter() - t0})
        return res

    def from_input(prob: ReorientationProblem, label: str, may_widen: bool) -> Result:
        res = attempt(prob, file_guess, label)
        if res.converged or (may_widen and res.status == "Infeasible_Problem_Detected"):
            return res  # infeasible within the input's duration: the caller widens it first
        say(f"{label}: {res.message}; trying two stages (acceleration control first)")
        acc_prob = prob.replace(control="acceleration", jerk_limit=None, objective={"time": 1.0, "acceleration": 1e-6})
        first = attempt(acc_prob, file_guess, f"{label}, stage 1", stage=True)
        if not first.converged:
            return res
        second = attempt(prob, _guess_of(first, "stage 1 (acceleration control)"), f"{label}, stage 2")
        return second if second.converged else res

    result = from_input(base, "jerk control from the input", may_widen=kept)
    widened = False
    if not result.converged and kept:
        widened = True
        notes.append(f"no jerk-limited motion found within the input's duration ({t_in:.4g} s): allowed up to "
                     f"{LONGEST_FACTOR:g}x")
        base = base.replace(duration=(lo, LONGEST_FACTOR * t_in))
        result = from_input(base, "jerk control, longer duration allowed", may_widen=False)

    # --- speed limits between collocation points ---------------------------------------------
    nlp_limits = limits
    passes = 0
    while result.converged and passes < MAX_SPEED_PASSES:
        vmax = np.max(np.abs(result.dtheta), axis=0)
        over = np.isfinite(limits.velocity) & (vmax > limits.velocity * (1 + LIMIT_TOLERANCE))
        if not np.any(over):
            break
        passes += 1
        factor = np.where(over, limits.velocity / np.maximum(vmax, 1e-300) * (1 - SPEED_SLACK), 1.0)
        nlp_limits = Limits(nlp_limits.position, nlp_limits.velocity * factor, nlp_limits.acceleration,
                            nlp_limits.torque)
        worst = float(np.max(vmax[over] / limits.velocity[over] - 1))
        say(f"speed overshoots its limit by {100 * worst:.3g}% between collocation points: tightening the NLP's "
            f"speed limits (pass {passes})")
        retry = attempt(base.replace(limits=nlp_limits), _guess_of(result, "previous pass"), f"speed pass {passes}",
                        nodes=result.params.get("nodes"))
        if not retry.converged:
            break
        result = retry

    # --- verify against the true limits, report ----------------------------------------------
    result = dataclasses.replace(result, limits=limits, method="smooth",
                                 params={**result.params, "smoothing_runs": runs})
    result = verify(result, base, settings.verify_settings)   # the problem smoothed: jerk control, its duration bounds
    dev = deviation(traj.t, traj.theta, result.t, result.theta)
    dt = np.diff(result.t)
    jerk_used = np.max(np.abs(np.diff(result.ddtheta, axis=0)) / dt[:, None], axis=0) if len(dt) else np.zeros(robot.n_joints)
    report: dict[str, Any] = {
        "input": {"duration": t_in, "samples": len(traj.t), "keeps_limits": kept, "limit_excess": excess_in,
                  "start_gap_deg": start_gap_deg, "start_shape_gap_rad": start_shape_gap,
                  "end_gap_to_target_deg": end_gap_deg, "end_shape_gap_rad": end_shape_gap,
                  "end_rate_rad_s": end_rate,
                  "max_jerk_rad_s3": (np.max(np.abs(np.diff(traj.ddtheta, axis=0)) / np.diff(traj.t)[:, None], axis=0)
                                      .tolist())},
        "target_from": "file (last row's quaternion)" if from_file else f"scenario {problem.name}",
        "jerk_limit": jl.tolist(),
        "objective_weights": objective,
        "duration_bounds": list(base.duration_bounds),
        "duration_widened": widened,
        "duration_in": t_in,
        "duration_out": result.duration,
        "duration_change_s": result.duration - t_in,
        "duration_ratio": result.duration / t_in,
        "deviation": dev,
        "max_jerk_rad_s3": jerk_used.tolist(),
        "acceleration_start_end": [float(np.max(np.abs(result.ddtheta[0]))), float(np.max(np.abs(result.ddtheta[-1])))],
        "speed_passes": passes,
        "nlp_speed_limits": nlp_limits.velocity.tolist(),
        "runs": runs,
        "notes": notes,
        "wall_time_s": time.perf_counter() - started,
    }
    return result, report
