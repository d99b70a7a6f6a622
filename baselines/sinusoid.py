"""The thesis's sinusoidal joint motions (section 2.2) as a baseline.

``theta_i(t) = theta0_i + A_i sin(w_i t)`` with ``w_i = w_1 / s_i`` and integer (or inverse
integer) ratios ``s_i`` (eq. 2.22; the thesis's 2-joint ``s_1 = w_1 / w_2``). One *shape cycle*
is the shortest time after which every joint is back at its start; the motion simply continues
for ``k`` cycles, so rates stay continuous between repetitions (with ratio 2 a full period of the
slower joint is two shape cycles).

The net turn of one cycle is a geometric phase: it depends on the joint path, not on its speed.
The amplitude search (eq. 2.24; scipy SLSQP as the analogue of fmincon active-set, seeded
random restarts) therefore maximises the turn per cycle about the target axis, and the speed
``w_1`` is then set to the largest value the speed and acceleration limits allow (within the
eq. 2.24 bound ``w_1 <= 10``), which minimises the total time. ``k`` is the number of cycles
needed; the amplitudes are then scaled down so that ``k`` cycles land exactly on the target
angle. Like the thesis's, the motion starts and ends with non-zero joint rates ``A_i w_i``.

Each evaluation of the search integrates the attitude with CasADi's CVODES (with forward
sensitivities); the final trajectory is then verified by the independent DOP853 simulator.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from functools import reduce
from typing import Callable

import casadi as ca
import numpy as np
from scipy.optimize import brentq, minimize

from ocp.model.dynamics import momentum_model
from ocp.model.inverse_dynamics import joint_torques
from ocp.errors import InputError, ReorientError
from ocp.warmstart.periodic import cycle_integrator, twist_angle, twist_angle_sx
from ocp.check.resample import export_rows
from ocp.plan.result import Result
from ocp.problem.limits import Limits
from ocp.model.robot import Robot
from ocp.model.rotations import quat_multiply

__all__ = ["SinusoidParams", "SinusoidSearch", "sinusoid_result", "search_sinusoid",
           "cycle_turn", "shape_cycle_period", "apply_ratio_rule", "plan_sinusoid"]

AMPLITUDE_BOUND = 2.0   # eq. (2.24): |A_i| <= 2 rad
OMEGA_BOUND = 10.0      # eq. (2.24): 0 <= w_1 <= 10 rad/s
DEFAULT_RATIOS = (2.0, 0.5)


def apply_ratio_rule(s: float) -> float:
    """Eq. (2.22): round a ratio to an integer above 1, to an inverse integer below."""
    if s <= 0:
        raise InputError(f"frequency ratio must be > 0 (got {s})", field="ratio")
    return float(round(s)) if s > 1 else 1.0 / round(1.0 / s)


def _fractions(ratios) -> list[Fraction]:
    return [Fraction(r).limit_denominator(1000) for r in ratios]


def shape_cycle_period(omega1: float, ratios) -> float:
    """Shortest T > 0 with every ``theta_i(T) = theta0_i``: ``T = m pi / w_1``, ``m = lcm(p_i)``.

    ``ratios`` are ``s_i = w_1 / w_i`` per joint (``s_1 = 1``), reduced to ``p_i / q_i``.
    """
    m = reduce(math.lcm, (f.numerator for f in _fractions(ratios)), 1)
    return m * math.pi / omega1


@dataclass(frozen=True)
class SinusoidParams:
    """One sinusoidal motion: amplitudes (rad), joint-1 frequency (rad/s), ratios, start shape.

    Attributes
    ----------
    amplitudes : ndarray, shape (j,)
    omega : float
        ``w_1``, rad/s.
    ratios : ndarray, shape (j,)
        ``s_i = w_1 / w_i`` (``s_1 = 1``).
    theta0 : ndarray, shape (j,)
    cycles : int
        Number of shape cycles.
    """

    amplitudes: np.ndarray
    omega: float
    ratios: np.ndarray
    theta0: np.ndarray
    cycles: int = 1

    @property
    def omegas(self) -> np.ndarray:
        return self.omega / self.ratios

    @property
    def cycle_period(self) -> float:
        return shape_cycle_period(self.omega, self.ratios)

    @property
    def duration(self) -> float:
        return self.cycles * self.cycle_period

    def joint_state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta, dtheta, ddtheta`` at times ``t (N,)`` -> three (N, j) arrays."""
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        a, w = self.amplitudes[None, :], self.omegas[None, :]
        s, c = np.sin(w * t), np.cos(w * t)
        return self.theta0 + a * s, a * w * c, -a * w * w * s


def _ratios_for(n_joints: int, ratio: float) -> np.ndarray:
    """Ratios per joint: joint 1 is the reference; the others alternate ``ratio``, 1/ratio... .

    For the thesis's 2-joint robot this is ``[1, s_1]``. For more joints the i-th joint gets
    ``ratio ** i`` when ratio >= 1, so no two joints share a frequency.
    """
    return np.array([ratio ** i for i in range(n_joints)], float)


class _CycleIntegrator:
    """Body-frame attitude over ``cycles`` shape cycles at ``w_1 = 1``, amplitudes as parameters."""

    def __init__(self, robot: Robot, ratios: np.ndarray, theta0: np.ndarray) -> None:
        w = ca.DM(1.0 / ratios)
        start = ca.DM(theta0)

        def motion(t, amp):
            return start + amp * ca.sin(w * t), amp * w * ca.cos(w * t)

        self.function = cycle_integrator(robot, motion, robot.n_joints, shape_cycle_period(1.0, ratios))

    def final(self, amplitudes: np.ndarray, cycles: int) -> np.ndarray:
        """Body-frame attitude after ``cycles`` cycles, from identity: (4,).

        Raises :class:`ReorientError` when CVODES gives up (its step budget over many cycles, e.g.
        a scaled-down sinusoid warm start on spatial4-flip), so that callers report it or try
        another start instead of failing with CasADi's traceback.
        """
        try:
            return np.asarray(self.function(ca.DM(amplitudes), cycles)).ravel()
        except RuntimeError as exc:
            reason = "CV_TOO_MUCH_WORK" if "CV_TOO_MUCH_WORK" in str(exc) else str(exc).splitlines()[-1][:120]
            raise ReorientError(f"sinusoid: the attitude integration over {cycles} cycles gave up ({reason}); "
                                "try other amplitudes or fewer cycles") from None


def cycle_turn(robot: Robot, amplitudes, ratio: float = 2.0, axis=(0.0, 0.0, 1.0), theta0=None,
               cycles: int = 1) -> float:
    """Turn (rad) of link 1 about ``axis`` (its own frame at the start) over ``cycles`` cycles."""
    j = robot.n_joints
    theta0 = np.zeros(j) if theta0 is None else np.asarray(theta0, float)
    integ = _CycleIntegrator(robot, _ratios_for(j, ratio), theta0)
    return twist_angle(integ.final(np.asarray(amplitudes, float), cycles), np.asarray(axis, float))


@dataclass(frozen=True)
class SinusoidSearch:
    """Outcome of :func:`search_sinusoid`.

    Attributes
    ----------
    amplitudes : ndarray, shape (j,)
    ratio : float
    turn_per_cycle : float
        Signed turn (rad) about the target axis over one cycle.
    starts : int
        SLSQP runs made.
    evaluations : int
        Attitude integrations made.
    history : list of dict
        One entry per start: ratio, amplitudes found, turn.
    """

    amplitudes: np.ndarray
    ratio: float
    turn_per_cycle: float
    starts: int
    evaluations: int
    history: list[dict] = field(default_factory=list)


def _amplitude_bounds(limits: Limits, theta0: np.ndarray, amplitude_bound: float) -> np.ndarray:
    lo, hi = limits.position[:, 0], limits.position[:, 1]
    room = np.minimum(hi - theta0, theta0 - lo)
    if np.any(room <= 0):
        bad = int(np.argmin(room)) + 1
        raise InputError(f"start shape of joint {bad} is on or outside its position limits; "
                         "move joint_start inside the limits", field="joint_start")
    return np.minimum(room, amplitude_bound)


def search_sinusoid(robot: Robot, limits: Limits, axis_body: np.ndarray, theta0: np.ndarray,
                    direction: float = 1.0, ratios=DEFAULT_RATIOS, starts: int = 4, seed: int = 0,
                    amplitude_bound: float = AMPLITUDE_BOUND, fixed_amplitudes=None,
                    progress: Callable[[str], None] | None = None) -> SinusoidSearch:
    """Find amplitudes and ratio maximising the turn per cycle toward ``direction`` (eq. 2.24).

    Parameters
    ----------
    robot, limits : the robot and the limits the motion must respect.
    axis_body : ndarray, shape (3,)
        Target rotation axis in link 1's frame at the start.
    theta0 : ndarray, shape (j,)
        Start (and end) shape.
    direction : float
        +1 to turn positively about the axis, -1 negatively.
    ratios : sequence of float
        Candidate ratios (each passed through eq. 2.22).
    starts : int
        Seeded random SLSQP starts per ratio.
    amplitude_bound : float
        Bound on ``|A_i|`` (eq. 2.24: 2 rad), tightened by the position limits.
    fixed_amplitudes : array_like, optional
        Skip the amplitude search and only pick the best ratio.
    """
    rng = np.random.default_rng(seed)
    j = robot.n_joints
    bound = _amplitude_bounds(limits, theta0, amplitude_bound)
    best: SinusoidSearch | None = None
    history = []
    evaluations = 0
    for raw_ratio in ratios:
        ratio = apply_ratio_rule(raw_ratio)
        if ratio == 1.0 and j == 2:
            continue  # equal frequencies trace a line segment: no net turn
        integ = _CycleIntegrator(robot, _ratios_for(j, ratio), theta0)
        amp = ca.MX.sym("A", j)
        turn_expr = twist_angle_sx(integ.function(amp, 1), axis_body) * direction
        fun = ca.Function("turn", [amp], [turn_expr, ca.jacobian(turn_expr, amp)])

        def objective(a: np.ndarray) -> tuple[float, np.ndarray]:
            nonlocal evaluations
            evaluations += 1
            val, grad = fun(a)
            return -float(val), -np.asarray(grad).ravel()

        if fixed_amplitudes is not None:
            candidates = [(np.asarray(fixed_amplitudes, float), -objective(np.asarray(fixed_amplitudes, float))[0])]
        else:
            candidates = []
            for k in range(starts):
                x0 = rng.uniform(-bound, bound)
                sol = minimize(objective, x0, jac=True, method="SLSQP",
                               bounds=list(zip(-bound, bound)), options={"maxiter": 100, "ftol": 1e-12})
                candidates.append((sol.x, -sol.fun))
                if progress:
                    progress(f"sinusoid search: ratio {ratio:g}, start {k + 1}/{starts}: "
                             f"{math.degrees(-sol.fun * direction) * direction:.2f} deg/cycle")
        for a, val in candidates:
            history.append({"ratio": ratio, "amplitudes": a.tolist(), "turn_per_cycle": float(val * direction)})
            if best is None or val > best.turn_per_cycle * direction:
                best = SinusoidSearch(np.array(a), ratio, float(val * direction), 0, 0)
    if best is None:
        raise InputError("no usable frequency ratio (ratio 1 traces a line and cannot turn)", field="ratio")
    return SinusoidSearch(best.amplitudes, best.ratio, best.turn_per_cycle,
                          starts=len(history), evaluations=evaluations, history=history)


def max_omega(amplitudes: np.ndarray, ratios: np.ndarray, limits: Limits,
              omega_bound: float = OMEGA_BOUND) -> float:
    """Largest ``w_1`` with ``|A_i| w_i <= v_max`` and ``|A_i| w_i^2 <= a_max`` for all i."""
    a = np.abs(amplitudes)
    inv = 1.0 / ratios
    with np.errstate(divide="ignore"):
        by_speed = np.where(a > 0, limits.velocity / (a * inv), np.inf)
        by_acc = np.where(a > 0, np.sqrt(limits.acceleration / (a * inv ** 2)), np.inf)
    return float(min(omega_bound, np.min(by_speed), np.min(by_acc)))


def sinusoid_result(robot: Robot, params: SinusoidParams, initial_quaternion: np.ndarray,
                    target_quaternion: np.ndarray, limits: Limits, rate_hz: float = 125.0,
                    converged: bool = True, status: str = "ok", message: str = "",
                    extra_params: dict | None = None, solve_time_s: float = 0.0) -> Result:
    """A sinusoidal motion exported at ``rate_hz`` as a :class:`Result`.

    The rows are consistent under linear rate interpolation (:mod:`ocp.check.resample`: every
    ``1 / rate_hz`` s, the motion slowed to a whole number of samples, which leaves its turn
    unchanged), and the attitude column is their replay. ``params["export"]`` says how far the
    rows are from the sinusoid and how far the sinusoid's own attitude (CVODES on the exact
    sinusoid) ends from that replay.
    """
    duration = params.duration
    q0 = np.asarray(initial_quaternion, float)
    rows = export_rows(robot, lambda s: params.joint_state(s)[0], duration, rate_hz, q0)
    own_end = quat_multiply(q0, _attitude_on_grid(robot, params, np.array([0.0, duration]))[-1])
    info = {"amplitudes": params.amplitudes, "omega": params.omega, "omegas": params.omegas,
            "ratios": params.ratios, "cycles": params.cycles, "cycle_period": params.cycle_period,
            "theta0": params.theta0, "rate_hz": rate_hz,
            "export": {**rows.report(own_end), "rate_hz": rate_hz, "method_duration_s": duration}}
    info.update(extra_params or {})
    trajectory = rows.trajectory.with_torque(joint_torques(robot, rows.theta, rows.dtheta, rows.ddtheta))
    return Result(method="sinusoid", robot=robot, trajectory=trajectory, initial_quaternion=q0,
                  target_quaternion=np.asarray(target_quaternion, float), converged=converged,
                  status=status, message=message, limits=limits, params=info, solve_time_s=solve_time_s,
                  interpolant=lambda s: _scaled_state(params, s, rows.time_scale))


def _scaled_state(params: SinusoidParams, s: float, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sinusoid slowed by ``scale`` (method time per exported time) at exported time ``s``."""
    theta, dtheta, ddtheta = (x[0] for x in params.joint_state(s * scale))
    return theta, scale * dtheta, scale * scale * ddtheta


def _attitude_on_grid(robot: Robot, params: SinusoidParams, t: np.ndarray) -> np.ndarray:
    """Body-frame attitude (from identity) at times ``t`` via CVODES on a time grid."""
    model = momentum_model(robot)
    q = ca.SX.sym("q", 4)
    s = ca.SX.sym("t")
    w = ca.DM(params.omegas)
    theta = ca.DM(params.theta0) + ca.DM(params.amplitudes) * ca.sin(w * s)
    dtheta = ca.DM(params.amplitudes) * w * ca.cos(w * s)
    f = ca.integrator("grid", "cvodes", {"x": q, "t": s, "ode": model.qdot(q, theta, dtheta)},
                      0.0, list(t[1:]), {"abstol": 1e-11, "reltol": 1e-11, "max_num_steps": 1000000})
    out = np.asarray(f(x0=ca.DM([1, 0, 0, 0]))["xf"]).T
    out = np.vstack([[1.0, 0.0, 0.0, 0.0], out])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def plan_sinusoid(robot: Robot, limits: Limits, initial_quaternion: np.ndarray, target_axis_world,
                  target_angle: float, theta0=None, amplitudes=None, omega: float | None = None,
                  ratio: float | None = None, starts: int = 4, seed: int = 0, rate_hz: float = 125.0,
                  max_cycles: int = 500, progress: Callable[[str], None] | None = None) -> Result:
    """Plan a turn of ``target_angle`` rad about a world axis with repeated sinusoidal cycles.

    Returns an unverified :class:`Result`; call :func:`ocp.check.verify.verify` on it.

    Parameters
    ----------
    amplitudes : array_like (j,) or float, optional
        Fixed amplitudes (rad); searched (eq. 2.24) when omitted.
    omega : float, optional
        Fixed ``w_1`` (rad/s); by default the largest the limits allow (<= 10 rad/s).
    ratio : float, optional
        Fixed ratio ``s_1 = w_1 / w_2``; by default the best of 2 and 1/2.
    max_cycles : int
        Give up (status ``too_many_cycles``) beyond this many cycles.
    """
    start = time.perf_counter()
    j = robot.n_joints
    theta0 = np.zeros(j) if theta0 is None else np.asarray(theta0, float)
    axis_world = np.asarray(target_axis_world, float)
    axis_world = axis_world / np.linalg.norm(axis_world)
    from ocp.model.rotations import quat_to_matrix  # local: keeps the import list short at module top
    axis_body = quat_to_matrix(initial_quaternion).T @ axis_world
    direction = 1.0 if target_angle >= 0 else -1.0
    fixed = None if amplitudes is None else np.broadcast_to(np.asarray(amplitudes, float), (j,)).copy()
    if fixed is not None:
        bound = _amplitude_bounds(limits, theta0, np.inf)
        if np.any(np.abs(fixed) > bound + 1e-12):
            raise InputError(f"amplitudes {fixed.tolist()} exceed the room left by the joint limits "
                             f"({bound.tolist()} rad)", field="amplitude")
    ratios = DEFAULT_RATIOS if ratio is None else (ratio,)
    found = search_sinusoid(robot, limits, axis_body, theta0, direction, ratios, starts, seed,
                            fixed_amplitudes=fixed, progress=progress)
    per_cycle = found.turn_per_cycle
    ratio_vec = _ratios_for(j, found.ratio)
    integ = _CycleIntegrator(robot, ratio_vec, theta0)
    status, message = "ok", ""
    if per_cycle * direction <= 1e-9:
        cycles, amps = 1, found.amplitudes
        status = "no_turn"
        message = ("these sinusoids turn the body the other way; negate one amplitude or the target angle"
                   if per_cycle * direction < -1e-9 else "these sinusoids do not turn the body")
    else:
        cycles = max(1, math.ceil(abs(target_angle) / abs(per_cycle) - 1e-9))
        amps = found.amplitudes
        if cycles > max_cycles:
            status = "too_many_cycles"
            message = f"{cycles} cycles needed (> {max_cycles})"
            cycles = max_cycles
        elif fixed is None:
            # Scale the amplitudes so that k cycles land exactly on the target angle.
            def miss(c: float) -> float:
                return twist_angle(integ.final(c * found.amplitudes, cycles), axis_body) * direction - abs(target_angle)
            if miss(1.0) > 0:
                amps = brentq(miss, 1e-3, 1.0, xtol=1e-13) * found.amplitudes
            amps = _land_exported(robot, amps, ratio_vec, theta0, cycles, limits, omega, rate_hz, axis_body,
                                  direction * abs(target_angle))
    w1 = omega if omega is not None else max_omega(amps, ratio_vec, limits)
    if omega is not None and w1 > max_omega(amps, ratio_vec, limits, np.inf) * (1 + 1e-12):
        raise InputError(f"omega {omega} rad/s exceeds the speed/acceleration limits for these "
                         f"amplitudes (max {max_omega(amps, ratio_vec, limits, np.inf):.4g})", field="omega")
    params = SinusoidParams(amplitudes=amps, omega=w1, ratios=ratio_vec, theta0=theta0, cycles=cycles)
    turn = twist_angle(integ.final(amps, cycles), axis_body)
    if not message:
        message = (f"{cycles} cycles of {params.cycle_period:.4g} s ({math.degrees(per_cycle):.3f} deg/cycle "
                   f"at full amplitude), {params.duration:.4g} s in total")
    extra = {"search_amplitudes": found.amplitudes, "turn_per_cycle_rad": per_cycle,
             "turn_total_rad": turn, "search_starts": found.starts, "search_evaluations": found.evaluations,
             "seed": seed, "target_angle_rad": target_angle, "target_axis_world": axis_world}
    target_q = quat_multiply(_axis_angle_quat(axis_world, target_angle), initial_quaternion)
    return sinusoid_result(robot, params, initial_quaternion, target_q, limits, rate_hz,
                           converged=status == "ok", status=status, message=message, extra_params=extra,
                           solve_time_s=time.perf_counter() - start)


def _land_exported(robot: Robot, amplitudes: np.ndarray, ratios: np.ndarray, theta0: np.ndarray, cycles: int,
                   limits: Limits, omega: float | None, rate_hz: float, axis_body: np.ndarray,
                   target_angle: float) -> np.ndarray:
    """Amplitudes rescaled so that the exported rows, not the exact sinusoid, land on ``target_angle``.

    The rows at ``rate_hz`` (linear rates, :mod:`ocp.check.resample`) follow a path that differs from
    the sinusoid by about ``h^2 / 8`` of its acceleration; over the thesis's 18 cycles that alone
    costs 0.04 deg of turn. A scale within +-0.5 % (and within the amplitude bound) takes it back
    (secant steps); the best scale tried is kept.
    """
    w1 = omega if omega is not None else max_omega(amplitudes, ratios, limits)
    identity = np.array([1.0, 0.0, 0.0, 0.0])

    def miss(c: float) -> float:
        p = SinusoidParams(amplitudes=c * amplitudes, omega=w1, ratios=ratios, theta0=theta0, cycles=cycles)
        rows = export_rows(robot, lambda s: p.joint_state(s)[0], p.duration, rate_hz, identity)
        return (twist_angle(rows.quaternion[-1], axis_body) - target_angle) * math.copysign(1.0, target_angle)

    room = _amplitude_bounds(limits, theta0, AMPLITUDE_BOUND)
    used = np.abs(amplitudes) > 0
    c_hi = min(1.005, float(np.min(room[used] / np.abs(amplitudes[used]), initial=np.inf)))
    # secant steps from c = 1 (each miss is a replay of every row, ~0.3 s for 18 cycles); the
    # turn grows about as c^2 (an enclosed area), which gives the first step
    c_prev, m_prev = 1.0, miss(1.0)
    c = 1.0 - m_prev / (2.0 * abs(target_angle))
    for _ in range(4):
        c = min(max(c, 0.995), c_hi)
        m = miss(c)
        if abs(m) < 1e-10 or m == m_prev:
            break
        c_prev, m_prev, c = c, m, c - m * (c - c_prev) / (m - m_prev)
    best = c_prev if abs(m_prev) < abs(m) else c
    return best * amplitudes


def _axis_angle_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * np.asarray(axis, float)])
