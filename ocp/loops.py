"""Elliptic joint loops: the default warm start of the planner.

``theta(t) = theta0 + a (1 - cos w t) + b sin w t`` traces an ellipse through the start shape in
joint space (vectors ``a``, ``b`` of shape (j,)). Repeating it ``m`` times turns the base by ``m``
times its geometric phase. The search maximises the turn *rate*, the turn per loop times
``w / 2 pi``, with ``w`` as fast as the speed and acceleration limits allow for that loop size,
inside the position limits (scipy SLSQP, seeded random starts). The loop is then repeated and
scaled to land on the target angle. Big loops along the directions where the robot's
connection is strong are what time-optimal solutions look like, so this start lands IPOPT near
good optima; the thesis's sinusoids (a fixed 2:1 Lissajous figure) are kept as a baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import brentq, minimize

from ocp.errors import ReorientError
from ocp.periodic import cycle_integrator, twist_angle, twist_angle_sx
from ocp.result import Limits
from ocp.robot import Robot
from ocp.rotations import quat_multiply, quat_to_matrix

__all__ = ["EllipseLoop", "search_loop", "plan_loops"]

RADIUS_BOUND = math.pi  # |a_i|, |b_i| <= pi: loops wider than a turn repeat the connection


@dataclass(frozen=True)
class EllipseLoop:
    """``loops`` repetitions of one elliptic joint loop.

    Attributes
    ----------
    theta0, a, b : ndarray, shape (j,)
    omega : float
        rad/s; one loop lasts ``2 pi / omega``.
    loops : int
    turn_per_loop : float
        Signed turn (rad) about the target axis.
    """

    theta0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega: float
    loops: int
    turn_per_loop: float

    @property
    def duration(self) -> float:
        return self.loops * 2 * math.pi / self.omega

    def joint_state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta, dtheta, ddtheta`` at ``t (N,)``, each (N, j)."""
        wt = self.omega * np.atleast_1d(np.asarray(t, float))[:, None]
        c, s = np.cos(wt), np.sin(wt)
        w = self.omega
        return (self.theta0 + self.a * (1 - c) + self.b * s, w * (self.a * s + self.b * c),
                w * w * (self.a * c - self.b * s))


def _fastest(a: np.ndarray, b: np.ndarray, limits: Limits) -> float:
    """Largest ``w`` keeping ``w r_i <= v_i`` and ``w^2 r_i <= acc_i`` (``r_i = |(a_i, b_i)|``)."""
    r = np.hypot(a, b)
    with np.errstate(divide="ignore"):
        w = np.minimum(np.where(r > 0, limits.velocity / r, np.inf), np.where(r > 0, np.sqrt(limits.acceleration / r), np.inf))
    w_min = float(np.min(w))
    return w_min if math.isfinite(w_min) else 2 * math.pi  # no limits: one loop a second


def _loop_function(robot: Robot, theta0: np.ndarray, grid: int = 0) -> ca.Function:
    """Attitude after ``loops`` loops of ``p = [a, b]`` (see :func:`ocp.periodic.cycle_integrator`)."""
    j = robot.n_joints
    start = ca.DM(theta0)

    def motion(t, p):
        a, b = p[:j], p[j:]
        return start + a * (1 - ca.cos(t)) + b * ca.sin(t), a * ca.sin(t) + b * ca.cos(t)

    return cycle_integrator(robot, motion, 2 * j, 2 * math.pi, grid=grid)


def _loop_turn_function(robot: Robot, theta0: np.ndarray, axis_body: np.ndarray) -> ca.Function:
    """``p = [a, b] -> (twist, d twist/dp)``: the turn of one loop about ``axis_body``."""
    j = robot.n_joints
    f = _loop_function(robot, theta0)
    p = ca.MX.sym("p", 2 * j)
    twist = twist_angle_sx(f(p, 1), axis_body)
    return ca.Function("loop_turn", [p], [twist, ca.jacobian(twist, p)])


class _LoopProblem:
    """SLSQP pieces over ``x = [a (j), b (j), w]`` for loops inside the limits (smooth forms)."""

    def __init__(self, robot: Robot, limits: Limits, theta0: np.ndarray, axis_body: np.ndarray) -> None:
        self.j = robot.n_joints
        self.fun = _loop_turn_function(robot, theta0, axis_body)
        self._cache: tuple[bytes, tuple] | None = None
        j = self.j
        vmax = np.where(np.isfinite(limits.velocity), limits.velocity, 1e3)
        amax = np.where(np.isfinite(limits.acceleration), limits.acceleration, 1e5)
        r2 = lambda x: x[:j] ** 2 + x[j:2 * j] ** 2  # noqa: E731
        self.limit_rows = [{"type": "ineq", "fun": lambda x: (vmax / x[-1]) ** 2 - r2(x)},
                           {"type": "ineq", "fun": lambda x: (amax / x[-1] ** 2) ** 2 - r2(x)}]
        self.limit_rows += _position_constraints(theta0, limits, j)
        self.bounds = [(-RADIUS_BOUND, RADIUS_BOUND)] * (2 * j) + [(1e-3, 1e3)]

    def eval(self, x: np.ndarray) -> tuple:
        key = x[:2 * self.j].tobytes()
        if self._cache is None or self._cache[0] != key:
            out = self.fun(x[:2 * self.j])
            self._cache = (key, tuple(np.asarray(v) for v in out))
        return self._cache[1]


def search_loop(robot: Robot, limits: Limits, theta0: np.ndarray, axis_body: np.ndarray, direction: float,
                starts: int = 4, seed: int = 0, rate_weight: float = 1.0) -> EllipseLoop:
    """Best single loop (``loops = 1``) for turning toward ``direction`` about ``axis_body``.

    Maximises ``turn * w ** rate_weight`` (1: the fastest turn rate; 0: the largest turn per
    loop). Loops also tilt the body a little each time (off-plane inertia, a geometric phase
    too); loops with no tilt at all turn much less, so the tilt is left for the planner to
    remove.
    """
    j = robot.n_joints
    rng = np.random.default_rng(seed)
    lp = _LoopProblem(robot, limits, theta0, axis_body)

    def objective(x):
        twist, grad = lp.eval(x)[0].item(), lp.eval(x)[1].ravel()
        speed = x[-1] ** rate_weight
        g = np.append(grad * speed, twist * rate_weight * x[-1] ** (rate_weight - 1))
        return -direction * twist * speed, -direction * g

    room = np.minimum(np.minimum(np.where(np.isfinite(limits.position[:, 1]), limits.position[:, 1] - theta0, RADIUS_BOUND),
                                 np.where(np.isfinite(limits.position[:, 0]), theta0 - limits.position[:, 0], RADIUS_BOUND)),
                      RADIUS_BOUND)
    best = None
    for _ in range(starts):
        ab = rng.uniform(-0.5, 0.5, 2 * j) * np.tile(room, 2)
        x0 = np.append(ab, 0.5 * _fastest(ab[:j], ab[j:], limits))
        try:
            sol = minimize(objective, x0, jac=True, method="SLSQP", bounds=lp.bounds,
                           constraints=lp.limit_rows, options={"maxiter": 200, "ftol": 1e-10})
        except (RuntimeError, ValueError):
            continue  # an integrator failure at a wild iterate: try the next start
        if not np.all(np.isfinite(sol.x)):
            continue
        a, b = sol.x[:j], sol.x[j:2 * j]
        w = _fastest(a, b, limits)
        twist = lp.eval(sol.x)[0].item() * direction
        score = twist * w ** rate_weight
        if _inside(theta0, a, b, limits) and (best is None or score > best[0]):
            best = (score, a, b, w, twist)
    if best is None or best[4] <= 1e-9:
        raise ReorientError("no elliptic joint loop turns the body toward the target")
    _, a, b, w, twist = best
    return EllipseLoop(theta0, a, b, w, 1, twist * direction)


def _inside(theta0, a, b, limits: Limits, tol: float = 1e-6) -> bool:
    r = np.hypot(a, b)
    return bool(np.all(theta0 + a + r <= limits.position[:, 1] + tol) and np.all(theta0 + a - r >= limits.position[:, 0] - tol))


def _position_constraints(theta0: np.ndarray, limits: Limits, j: int) -> list[dict]:
    """SLSQP rows keeping the ellipse ``theta0 + a (1 - cos) + b sin`` inside the ranges; x = [a, b, ...]."""
    lo = limits.position[:, 0] - theta0
    hi = limits.position[:, 1] - theta0
    up, dn = np.isfinite(hi), np.isfinite(lo)

    def r2(x):
        return x[:j] ** 2 + x[j:2 * j] ** 2

    cons = []
    if np.any(up):
        cons.append({"type": "ineq", "fun": lambda x: hi[up] - x[:j][up]})
        cons.append({"type": "ineq", "fun": lambda x: (hi[up] - x[:j][up]) ** 2 - r2(x)[up]})
    if np.any(dn):
        cons.append({"type": "ineq", "fun": lambda x: x[:j][dn] - lo[dn]})
        cons.append({"type": "ineq", "fun": lambda x: (x[:j][dn] - lo[dn]) ** 2 - r2(x)[dn]})
    return cons


def _rest_warp(duration: float, ramp: float, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time warp ``s(t)`` on ``[0, duration + ramp]`` that starts and stops at rest.

    ``ds/dt`` rises from 0 to 1 over ``ramp`` seconds as ``(1 - cos)/2``, stays 1, and falls back
    to 0 over the last ``ramp`` seconds; ``s`` covers ``[0, duration]``. Returns ``s, ds, dds``.
    """
    total = duration + ramp
    t = np.asarray(times, float)
    up = np.clip(t / ramp, 0.0, 1.0)
    down = np.clip((total - t) / ramp, 0.0, 1.0)
    rate = np.minimum(0.5 * (1 - np.cos(np.pi * up)), 0.5 * (1 - np.cos(np.pi * down)))
    acc = np.where(t < ramp, 0.5 * np.pi / ramp * np.sin(np.pi * up),
                   np.where(t > total - ramp, -0.5 * np.pi / ramp * np.sin(np.pi * down), 0.0))
    s_up = 0.5 * (t - ramp / np.pi * np.sin(np.pi * up))                       # integral of the rise
    s_mid = 0.5 * ramp + (t - ramp)
    s_down = duration - 0.5 * ((total - t) - ramp / np.pi * np.sin(np.pi * down))
    s = np.where(t < ramp, s_up, np.where(t > total - ramp, s_down, s_mid))
    return np.clip(s, 0.0, duration), rate, acc


def plan_loops(robot: Robot, limits: Limits, initial_quaternion: np.ndarray, axis_world, angle: float,
               theta0: np.ndarray, starts: int = 4, seed: int = 0, rate_hz: float = 125.0,
               rate_weight: float = 1.0, loop: EllipseLoop | None = None):
    """Repeat, scale and fit the best loop to turn ``angle`` (rad) about ``axis_world``.

    The loop is scaled so that the repetitions turn exactly ``angle`` about the axis (their
    small tilt remains). The loops start and end at rest (a smooth time warp adds ramps, at no
    cost in attitude: the turn is geometric).

    ``loop``: a loop found before (e.g. for the other way round); it is traversed backwards when
    it turns the wrong way (a reversed loop turns the body back by exactly as much), and the
    search is skipped.

    Returns ``(found, loop, t, quaternion, theta, dtheta, ddtheta)`` sampled at ``rate_hz``:
    ``found`` is the single loop searched (before scaling, for reuse), ``loop`` the repeated one.
    """
    axis_world = np.asarray(axis_world, float) / np.linalg.norm(axis_world)
    axis_body = quat_to_matrix(initial_quaternion).T @ axis_world
    direction = 1.0 if angle >= 0 else -1.0
    if loop is None:
        loop = search_loop(robot, limits, theta0, axis_body, direction, starts, seed, rate_weight)
    found = loop
    if loop.turn_per_loop * direction < 0:
        loop = EllipseLoop(loop.theta0, loop.a, -loop.b, loop.omega, loop.loops, -loop.turn_per_loop)
    loops = max(1, math.ceil(abs(angle) / abs(loop.turn_per_loop) - 1e-9))
    f = _loop_function(robot, theta0)

    def miss(c: float) -> float:
        q = np.asarray(f(np.concatenate([c * loop.a, c * loop.b]), loops)).ravel()
        return twist_angle(q, axis_body) * direction - abs(angle)

    # the turn grows with the loop's area: shrink the loop until the repetitions land on the angle
    scale = brentq(miss, 1e-3, 1.0, xtol=1e-12) if miss(1.0) > 0 and miss(1e-3) < 0 else 1.0
    a, b = scale * loop.a, scale * loop.b
    loop = EllipseLoop(theta0, a, b, _fastest(a, b, limits), loops, loop.turn_per_loop)
    period = 2 * math.pi / loop.omega
    acc_lim = np.where(np.isfinite(limits.acceleration), limits.acceleration, np.inf)
    vel_peak = loop.omega * np.hypot(a, b)
    ramp = float(max(0.25 * period, np.max(np.pi * vel_peak / np.minimum(acc_lim, 1e12))))
    total = loop.duration + ramp
    n = max(2, int(total * rate_hz) + 1)
    t = np.linspace(0.0, total, n)
    s, ds, dds = _rest_warp(loop.duration, ramp, t)
    fine = 8 * n
    grid = _loop_function(robot, theta0, grid=fine)
    body = np.vstack([[1.0, 0.0, 0.0, 0.0], np.asarray(grid(np.concatenate([a, b]), loops)).T])
    s_grid = np.linspace(0.0, loop.duration, fine + 1)
    body = np.column_stack([np.interp(s, s_grid, body[:, i]) for i in range(4)])
    body /= np.linalg.norm(body, axis=1, keepdims=True)
    quat = quat_multiply(np.broadcast_to(initial_quaternion, body.shape), body)
    theta, dtheta_s, ddtheta_s = loop.joint_state(s)
    dtheta = dtheta_s * ds[:, None]
    ddtheta = ddtheta_s * ds[:, None] ** 2 + dtheta_s * dds[:, None]
    return found, loop, t, quat, theta, dtheta, ddtheta
