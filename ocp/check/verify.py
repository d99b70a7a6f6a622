"""Verification: re-simulate an exported joint trajectory and measure what a user relies on."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ocp.errors import InputError
from ocp.model.collision import DEFAULT_MARGIN, min_clearance
from ocp.model.inverse_dynamics import joint_torques
from ocp.plan.result import Result, Verification
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.model.rotations import attitude_error_deg, quat_conjugate, quat_multiply
from ocp.model.rotations import turn_axis as rotation_turn_axis
from ocp.check.simulate import INTERPOLATIONS, JointMotion, simulate
from ocp.problem.limits import Pointing

__all__ = ["verify", "VerifySettings", "limit_excess", "shape_error", "split_error", "replay", "DEFAULT_TOLERANCE_DEG",
           "LIMIT_TOLERANCE"]

DEFAULT_TOLERANCE_DEG = 0.01
LIMIT_TOLERANCE = 1e-6


def limit_excess(limits: Limits, theta: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray,
                 torque: np.ndarray | None = None) -> dict[str, float]:
    """Worst relative excess over each kind of limit; 0 when it holds. Arrays (N, j).

    ``torque`` (N, j) is checked against ``limits.torque``; without it the torque entry is 0.
    """
    lo, hi = limits.position[:, 0], limits.position[:, 1]
    width = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    over = np.maximum(theta - hi, lo - theta) / width
    pos = float(np.max(over[:, np.isfinite(lo) | np.isfinite(hi)], initial=0.0))

    def ratio(values: np.ndarray, bound: np.ndarray) -> float:
        finite = np.isfinite(bound)
        if not np.any(finite):
            return 0.0
        return float(np.max(np.abs(values[:, finite]) / bound[finite] - 1.0, initial=0.0))

    return {"position": max(pos, 0.0), "velocity": max(ratio(dtheta, limits.velocity), 0.0),
            "acceleration": max(ratio(ddtheta, limits.acceleration), 0.0),
            "torque": 0.0 if torque is None else max(ratio(torque, limits.torque), 0.0)}


def shape_error(theta_end: np.ndarray, theta_start: np.ndarray, wrap: np.ndarray | None = None) -> float:
    """Max ``|theta_end - theta_start|`` (rad); modulo 2 pi on joints flagged in ``wrap``."""
    d = np.asarray(theta_end, float) - np.asarray(theta_start, float)
    if wrap is not None:
        w = np.asarray(wrap, bool)
        d = np.where(w, (d + np.pi) % (2 * np.pi) - np.pi, d)
    return float(np.max(np.abs(d), initial=0.0))


def split_error(q_end: np.ndarray, q_target: np.ndarray, axis) -> dict[str, float]:
    """Split the attitude error ``R_end R_target^T`` into a twist about world ``axis`` and a tilt.

    Returns ``turn_error_deg`` (signed twist) and ``tilt_error_deg`` (the swing's angle).
    """
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    err = quat_multiply(q_end, quat_conjugate(q_target))
    if err[0] < 0:
        err = -err
    twist = 2.0 * np.arctan2(float(np.dot(err[1:], u)), float(err[0]))
    twist_q = np.concatenate([[np.cos(twist / 2)], np.sin(twist / 2) * u])
    swing = quat_multiply(err, quat_conjugate(twist_q))
    tilt = 2.0 * np.arctan2(np.linalg.norm(swing[1:]), abs(swing[0]))
    return {"turn_error_deg": float(np.degrees(twist)), "tilt_error_deg": float(np.degrees(tilt))}


def replay(result: Result, interpolation: str, t_eval: np.ndarray | None = None,
           pointing: Pointing | None = None, momentum: np.ndarray | None = None):
    """The exported samples of ``result`` replayed as a controller using ``interpolation`` would
    move the joints (:meth:`ocp.check.simulate.JointMotion.from_interpolation`), from
    ``result.initial_quaternion``: ``(motion, Simulation)``; ``t_eval`` defaults to the first and
    last sample times, ``momentum`` (world frame, N m s) to ``result.initial_momentum``."""
    motion = JointMotion.from_interpolation(interpolation, result.t, result.theta, result.dtheta, result.ddtheta)
    t_eval = result.t[[0, -1]] if t_eval is None else t_eval
    momentum = result.initial_momentum if momentum is None else momentum
    return motion, simulate(result.robot, motion, result.initial_quaternion, t_eval=t_eval, pointing=pointing,
                            momentum=momentum)


@dataclass(frozen=True)
class VerifySettings:
    """How a plan is judged (what it must reach comes from its problem).

    Attributes
    ----------
    tolerance_deg : float
        Largest final attitude error counted as success.
    interpolation : {"linear", "cubic", "quintic"}
        What the robot's controller does between samples (:data:`ocp.check.simulate.INTERPOLATIONS`).
    limit_tolerance : float
        Largest relative limit excess counted as success.
    shape_tolerance : float
        Largest final shape error (rad) counted as success; for a problem that ends at rest, also
        the largest final joint rate (rad/s).
    readings : tuple of str or None
        The other interpolations replayed too, for ``extra['replay_error_deg']`` (None: all of
        :data:`~ocp.check.simulate.INTERPOLATIONS`). A plan that is not final is judged with fewer:
        the planner's intermediate plans replay only the final controller's reading, which its
        summary compares against (one CVODES replay less per intermediate plan).
    """

    tolerance_deg: float = DEFAULT_TOLERANCE_DEG
    interpolation: str = "linear"
    limit_tolerance: float = LIMIT_TOLERANCE
    shape_tolerance: float = 1e-6
    readings: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(f"must be one of {', '.join(INTERPOLATIONS)} (got {self.interpolation!r})",
                             field="interpolation")
        if not self.tolerance_deg > 0:
            raise InputError(f"must be > 0 deg (got {self.tolerance_deg})", field="tolerance")
        unknown = [name for name in (self.readings or ()) if name not in INTERPOLATIONS]
        if unknown:
            raise InputError(f"must name interpolations among {', '.join(INTERPOLATIONS)} (got {unknown[0]!r})",
                             field="readings")


def verify(result: Result, problem: ReorientationProblem | None = None,
           settings: VerifySettings | None = None) -> Result:
    """Re-simulate ``result``'s sampled joint motion and attach a :class:`Verification`.

    The joint motion is rebuilt from the exported samples only, the way the robot's controller
    reads them (``settings.interpolation``, :data:`ocp.check.simulate.INTERPOLATIONS`): ``linear`` (the default,
    a velocity-controlled motor: rates linear between samples, angles their integral), ``cubic``
    (C1 Hermite through angles and rates) or ``quintic`` (C2 Hermite through angles, rates and
    accelerations). It is integrated from ``result.initial_quaternion`` by the independent
    simulator (rtol 1e-11); the final attitude and shape errors are those of that replay. The
    other two readings are replayed too, and their final attitude errors reported in
    ``extra['replay_error_deg']`` (by name; the linear one also as ``linear_rate_error_deg``,
    with its shape error ``linear_rate_shape_error``), so that a plan made for one controller
    says what another would make of it. The joint torques of the samples (``result.torque``,
    computed here by the zero-momentum inverse dynamics when the method did not) are checked
    against ``result.limits.torque``.

    What the plan must reach comes from ``problem``, as one object, so that no caller can drop a
    requirement: the angular momentum the motion keeps (``initial_momentum``: the replay turns the
    base with it, ``momentum_drift`` is the change of the momentum summed from the link velocities,
    and ``extra['final_body_rate_rad_s']`` the base's world rate at the end), the shapes to start
    from and end in (``joint_start``, ``end_joints``, modulo 2 pi on ``wrap`` joints), rest at the
    end (``end_at_rest``: the largest final joint rate, of the samples and of the replay, is
    ``extra['final_joint_rate_rad_s']``, held to ``shape_tolerance`` in rad/s), the
    pointing vectors (``eta_final``), the turn axis (the attitude error is split into its part
    about that axis, ``turn_error_deg``, signed, and the rest, ``tilt_error_deg``), and, for robots
    with capsules, the clearance ``collision_margin``: the exact capsule distances are evaluated at
    the exported samples and three points inside every interval (``extra['min_clearance_m']``, and
    the pair and time).

    Parameters
    ----------
    result : Result
    problem : ReorientationProblem, optional
        The problem the plan answers. None judges the result against itself: its first sample's
        shape, its own initial and target attitudes, no pointing vectors and the default clearance
        margin (for trajectories that have no problem, such as a test's hand-made motion).
    settings : VerifySettings, optional

    Returns
    -------
    Result
        A copy with ``verification`` and ``torque`` set, and ``problem`` (the plan's problem, written
        in its summary) when one was given.
    """
    settings = settings or VerifySettings()
    interpolation, tolerance_deg = settings.interpolation, settings.tolerance_deg
    limit_tolerance, shape_tolerance = settings.limit_tolerance, settings.shape_tolerance
    if problem is None:
        pointing, theta_start, theta_end, wrap, clearance_margin = None, None, None, None, DEFAULT_MARGIN
        turn_axis = rotation_turn_axis(result.initial_quaternion, result.target_quaternion)
        momentum, at_rest = result.initial_momentum, False
    else:
        pointing, theta_start, wrap = problem.pointing, problem.joint_start, problem.wrap
        turn_axis, clearance_margin = problem.turn_axis_world, problem.collision_margin
        momentum, theta_end, at_rest = problem.initial_momentum, problem.end_joints, problem.end_at_rest
    if result.torque is None:
        torque = joint_torques(result.robot, result.theta, result.dtheta, result.ddtheta, result.quaternion, momentum)
        result = dataclasses.replace(result, trajectory=result.trajectory.with_torque(torque))
    motion, sim = replay(result, interpolation, result.t, pointing, momentum)
    q_end = sim.final_quaternion
    err = float(attitude_error_deg(q_end, result.target_quaternion))
    start = result.theta[0] if theta_start is None else np.asarray(theta_start, float)
    end = start if theta_end is None else np.asarray(theta_end, float)
    replayed_end, replayed_rate = (np.asarray(v, float).ravel() for v in motion(result.t[-1]))
    shape = max(shape_error(result.theta[-1], end, wrap), shape_error(result.theta[0], start, wrap),
                shape_error(replayed_end, end, wrap))
    excess = limit_excess(result.limits, result.theta, result.dtheta, result.ddtheta, result.torque)
    worst = max(excess.values())
    drift = float(np.max(np.linalg.norm(sim.angular_momentum - momentum, axis=1)))
    reasons = []
    if not err <= tolerance_deg:
        reasons.append(f"final attitude off by {err:.4g} deg (tolerance {tolerance_deg:g})")
    if worst > limit_tolerance:
        kind = max(excess, key=excess.get)
        reasons.append(f"{kind} limit exceeded by {100 * excess[kind]:.3g}%")
    if shape > shape_tolerance:
        reasons.append(f"final shape off by {shape:.3g} rad")
    end_rate = float(np.max(np.abs(np.concatenate([result.dtheta[-1], replayed_rate])), initial=0.0))
    if at_rest and end_rate > shape_tolerance:
        reasons.append(f"the joints end moving at up to {end_rate:.3g} rad/s (the problem ends at rest)")
    extra: dict = {} if turn_axis is None else split_error(q_end, result.target_quaternion, turn_axis)
    extra["interpolation"] = interpolation
    # how far the replay ends from the plan's own last attitude: the collocation error alone, also when
    # the plan is a best effort that does not reach the target
    extra["replay_vs_plan_deg"] = float(attitude_error_deg(q_end, result.quaternion[-1]))
    # the base's rate when the motion ends (world frame): with angular momentum it keeps turning
    extra["final_body_rate_rad_s"] = [float(v) for v in sim.omega_world[-1]]
    # What the other controllers would make of the same samples.
    errors, ends = {interpolation: err}, {interpolation: replayed_end}
    for other in INTERPOLATIONS:
        if other != interpolation and (settings.readings is None or other in settings.readings):
            other_motion, other_sim = replay(result, other, momentum=momentum)
            errors[other] = float(attitude_error_deg(other_sim.final_quaternion, result.target_quaternion))
            ends[other] = np.asarray(other_motion(result.t[-1])[0], float).ravel()
    extra["replay_error_deg"] = {name: errors[name] for name in INTERPOLATIONS if name in errors}
    if "linear" in errors:
        extra["linear_rate_error_deg"] = errors["linear"]
        extra["linear_rate_shape_error"] = shape_error(ends["linear"], end, wrap)
    extra["final_joint_rate_rad_s"] = end_rate
    report = min_clearance(result.robot, result.t, result.theta, result.dtheta)
    if report.pairs:
        extra.update(min_clearance_m=report.min_clearance_m, min_clearance_links=list(report.links),
                     min_clearance_time_s=report.time, clearance_margin_m=clearance_margin)
        if report.min_clearance_m < clearance_margin:
            reasons.append(f"links {report.links[0]} and {report.links[1]} come within {1000 * report.min_clearance_m:.3g} "
                           f"mm at t = {report.time:.3f} s (margin {1000 * clearance_margin:g} mm)")
    ver = Verification(success=not reasons, attitude_error_deg=err, shape_error=shape,
                       momentum_drift=drift, max_limit_excess=worst, limit_excess=excess,
                       eta_final=None if sim.eta is None else float(sim.eta[-1]),
                       final_quaternion=q_end, tolerance_deg=tolerance_deg, reasons=tuple(reasons),
                       extra=extra, simulation=sim)
    return dataclasses.replace(result, verification=ver, problem=result.problem if problem is None else problem)

