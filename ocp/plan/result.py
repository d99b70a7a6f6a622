"""The one result type shared by the planner and every baseline, and its verification report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ocp.errors import InputError
from ocp.model.robot import Robot
from ocp.plan.trajectory import Trajectory, TrajectoryView
from ocp.problem.declaration import ReorientationProblem
from ocp.problem.limits import Limits

__all__ = ["Limits", "Verification", "Result", "Trajectory"]  # Limits: re-exported from ocp.problem


@dataclass(frozen=True)
class Verification:
    """What an independent re-simulation of an exported trajectory found.

    Attributes
    ----------
    success : bool
        Attitude error within tolerance and no limit exceeded beyond ``limit_tolerance``.
    attitude_error_deg : float
        Geodesic angle between the re-simulated final attitude and the target.
    shape_error : float
        Max over joints of ``|theta(T) - theta_start|`` (rad), modulo 2 pi for wrapped joints.
    momentum_drift : float
        Max norm of the change of the total angular momentum along the re-simulation, from the
        problem's ``initial_momentum`` (kg m^2/s; for zero momentum, the momentum itself).
    max_limit_excess : float
        Worst relative excess over any limit (0 when all hold): ``max(|rate|/limit - 1)`` for
        speed and acceleration, the overshoot divided by the range width for positions.
    limit_excess : dict
        The same split by ``position``, ``velocity``, ``acceleration``, ``torque``.
    eta_final : float or None
        The thesis's potential at the end, when pointing vectors are known.
    final_quaternion : ndarray, shape (4,)
    reasons : tuple of str
        Why verification failed (empty on success).
    """

    success: bool
    attitude_error_deg: float
    shape_error: float
    momentum_drift: float
    max_limit_excess: float
    limit_excess: dict[str, float]
    eta_final: float | None
    final_quaternion: np.ndarray
    tolerance_deg: float
    reasons: tuple[str, ...] = ()
    extra: dict[str, float] = field(default_factory=dict)
    simulation: Any = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {"success": self.success, "attitude_error_deg": self.attitude_error_deg,
                "shape_error": self.shape_error, "momentum_drift": self.momentum_drift,
                "max_limit_excess": self.max_limit_excess, "limit_excess": dict(self.limit_excess),
                "eta_final": self.eta_final, "final_quaternion": self.final_quaternion.tolist(),
                "tolerance_deg": self.tolerance_deg, "reasons": list(self.reasons), **self.extra}


@dataclass(frozen=True)
class Result(TrajectoryView):
    """A joint trajectory from any method, sampled on an export grid, with its verification.

    Attributes
    ----------
    method : str
        ``"ocp"``, ``"sinusoid"``, ``"gradient"``, ...
    robot : Robot
    trajectory : Trajectory
        The exported samples: times ``t`` (N,) with ``t[0] = 0`` and ``t[-1] = duration``
        exactly; joint angles, rates, accelerations ``theta, dtheta, ddtheta`` (N, j); the
        attitude of link 1 ``quaternion`` (N, 4, scalar first) along the exported motion (the
        planner's own prediction; for the baselines, a replay of their exported rows); and the
        joint torques ``torque`` (N, j, N m), the zero-momentum inverse dynamics
        (:func:`ocp.model.inverse_dynamics.joint_torques`) of each sample, or None until computed
        (verification fills it). ``t, theta, dtheta, ddtheta, quaternion, torque`` are read-only
        properties of the result too.
    initial_quaternion, target_quaternion : ndarray, shape (4,)
    converged : bool
        The method's own success (solver converged, search met its goal).
    status, message : str
        Machine-readable status and one human line.
    limits : Limits
    params : dict
        Method parameters, for the summary.
    iterations : int or None
    build_time_s, solve_time_s : float
    objective : dict
        Objective terms by name.
    eta : ndarray, shape (N,), or None
    verification : Verification or None
    interpolant : callable or None
        ``interpolant(t) -> (theta, dtheta, ddtheta)`` following the method's own continuous
        representation (e.g. the collocation polynomials).
    problem : ReorientationProblem or None
        The problem the plan answers (its start shape, objective, control, duration bounds,
        ...): set by :func:`ocp.check.verify.verify` to the problem it verified against, and by
        :func:`ocp.solver.solve.solve` to the problem it was asked. ``summary.json`` writes it as
        its ``problem`` block (:func:`ocp.plan.io.summary_dict`).
    """

    method: str
    robot: Robot
    trajectory: Trajectory
    initial_quaternion: np.ndarray
    target_quaternion: np.ndarray
    converged: bool
    status: str
    message: str
    limits: Limits
    params: dict[str, Any] = field(default_factory=dict)
    iterations: int | None = None
    build_time_s: float = 0.0
    solve_time_s: float = 0.0
    objective: dict[str, float] = field(default_factory=dict)
    eta: np.ndarray | None = None
    verification: Verification | None = None
    interpolant: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = \
        field(default=None, repr=False, compare=False)
    problem: ReorientationProblem | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.trajectory, Trajectory):
            raise InputError(f"must be a Trajectory (got {type(self.trajectory).__name__})", field="trajectory")
        if self.trajectory.n_joints != self.robot.n_joints:
            raise InputError(f"has {self.trajectory.n_joints} joints but robot {self.robot.name} has "
                             f"{self.robot.n_joints}", field="trajectory")

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    @property
    def success(self) -> bool:
        """Converged and verified by independent re-simulation."""
        return bool(self.converged and self.verification is not None and self.verification.success)

    @property
    def n_joints(self) -> int:
        return self.trajectory.n_joints

    @property
    def initial_momentum(self) -> np.ndarray:
        """The angular momentum (3,) of the motion (N m s, world frame): its problem's, else zero."""
        return np.zeros(3) if self.problem is None else np.asarray(self.problem.initial_momentum, float)
