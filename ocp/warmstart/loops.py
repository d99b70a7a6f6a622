"""Repeated closed joint loops: the default warm start of the planner.

A loop is a truncated Fourier series through the start shape::

    theta(t) = theta0 + sum_h a_h (1 - cos(h w t)) + b_h sin(h w t),   h = 1..H

(``a_h``, ``b_h`` of shape (j,)). One harmonic traces an ellipse; two also trace figure-eights
like the thesis's 2:1 sinusoids. Repeating a loop ``m`` times turns the base by ``m`` times its
geometric phase, so the search (scipy SLSQP, seeded random starts) maximises the turn *rate*:
the turn per loop about the target axis times ``w / 2 pi``, with ``w`` as fast as the speed and
acceleration limits allow for that loop, inside the position limits. Loops also tilt the body a
little each time (off-plane inertia; a geometric phase as well) and the tilt adds up over the
repetitions; IPOPT removes it (penalising the tilt in the search was tried: on planar3 it is
tied to the turn, and the search only got slower). The loop is then repeated, scaled to land on the target angle,
and given rest-to-rest ramps. Big loops where the robot's connection is strong are what
time-optimal solutions look like, so this start lands IPOPT near good optima.

For robots with collision capsules the loop must also keep its capsules apart: rows
``min over the checked pairs of the clearance >= margin`` at :data:`CLEARANCE_SAMPLES` points of
the loop (the repeated loop is the same path, shrunk toward the start shape). A start that
passes one link through another would have to be repaired by IPOPT, which cannot move a link
around another one continuously; it may only push it through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ocp.transcription.compiled import maybe_compiled
from ocp.errors import ReorientError
from ocp.warmstart.guess import Guess, guess_from_arrays
from ocp.model.collision import CapsulePairs, capsule_pairs, capsule_points, segment_distance
from ocp.model.dynamics import momentum_model
from ocp.model.robot import Robot
from ocp.model.rotations import quat_multiply, quat_to_matrix
from ocp.warmstart.periodic import cycle_integrator, cycle_rk4, twist_angle, twist_angle_sx
from ocp.problem.limits import Limits
from ocp.warmstart.registry import Request, register

__all__ = ["FourierLoop", "search_loop", "plan_loops", "loops_guess", "searched_loop"]

COEF_BOUND = math.pi   # |a_h,i|, |b_h,i| <= pi: loops wider than a turn repeat the connection
CLEARANCE_SAMPLES = 128  # points of one loop where its capsules must clear the margin


@dataclass(frozen=True)
class FourierLoop:
    """``loops`` repetitions of one closed joint loop.

    Attributes
    ----------
    theta0 : ndarray, shape (j,)
    a, b : ndarray, shape (H, j)
        Cosine and sine coefficients per harmonic.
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

    @property
    def params(self) -> np.ndarray:
        return _pack(self.a, self.b)

    def reversed(self) -> "FourierLoop":
        """The same loop traversed backwards: it turns the body back by exactly as much."""
        return FourierLoop(self.theta0, self.a, -self.b, self.omega, self.loops, -self.turn_per_loop)

    def joint_state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta, dtheta, ddtheta`` at ``t (N,)``, each (N, j)."""
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        theta = np.tile(self.theta0, (len(t), 1)).astype(float)
        dtheta = np.zeros_like(theta)
        ddtheta = np.zeros_like(theta)
        for k, (a, b) in enumerate(zip(self.a, self.b), start=1):
            w = k * self.omega
            c, s = np.cos(w * t), np.sin(w * t)
            theta += a * (1 - c) + b * s
            dtheta += w * (a * s + b * c)
            ddtheta += w * w * (a * c - b * s)
        return theta, dtheta, ddtheta


def _pack(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([np.ravel(a), np.ravel(b)])


def _unpack(p: np.ndarray, harmonics: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    n = harmonics * j
    return np.reshape(p[:n], (harmonics, j)), np.reshape(p[n:2 * n], (harmonics, j))


def _envelope(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per joint: centre offset, amplitude bound, and speed / acceleration bounds at w = 1."""
    r = np.hypot(a, b)                                    # (H, j)
    h = np.arange(1, len(a) + 1)[:, None]
    return a.sum(axis=0), r.sum(axis=0), (h * r).sum(axis=0), (h * h * r).sum(axis=0)


def _fastest(a: np.ndarray, b: np.ndarray, limits: Limits) -> float:
    """Largest ``w`` with the loop's speed and acceleration bounds inside the limits."""
    _, _, v1, a1 = _envelope(a, b)
    with np.errstate(divide="ignore"):
        w = np.minimum(np.where(v1 > 0, limits.velocity / v1, np.inf), np.where(a1 > 0, np.sqrt(limits.acceleration / a1), np.inf))
    w_min = float(np.min(w))
    return w_min if math.isfinite(w_min) else 2 * math.pi  # no limits: one loop a second


def _inside(theta0: np.ndarray, a: np.ndarray, b: np.ndarray, limits: Limits, tol: float = 1e-6) -> bool:
    centre, amp, _, _ = _envelope(a, b)
    return bool(np.all(theta0 + centre + amp <= limits.position[:, 1] + tol)
                and np.all(theta0 + centre - amp >= limits.position[:, 0] - tol))


SEARCH_TOL = 1e-8  # integrator tolerance inside the searches: a warm start needs no more


def _loop_motion(theta0: np.ndarray, harmonics: int):
    """``(t, p) -> (theta, dtheta)`` of the loop ``p = [vec(a), vec(b)]`` as SX expressions."""
    j = len(theta0)
    start = ca.DM(theta0)

    def motion(t, p):
        theta, dtheta = start, ca.DM.zeros(j)
        for k in range(harmonics):
            a = p[k * j:(k + 1) * j]
            b = p[(harmonics + k) * j:(harmonics + k + 1) * j]
            h = k + 1
            theta = theta + a * (1 - ca.cos(h * t)) + b * ca.sin(h * t)
            dtheta = dtheta + h * (a * ca.sin(h * t) + b * ca.cos(h * t))
        return theta, dtheta

    return motion


def _loop_function(robot: Robot, theta0: np.ndarray, harmonics: int, grid: int = 0,
                   tol: float = SEARCH_TOL) -> ca.Function:
    """Attitude after ``loops`` loops of ``p = [vec(a), vec(b)]`` (see :func:`ocp.warmstart.periodic.cycle_integrator`)."""
    return cycle_integrator(robot, _loop_motion(theta0, harmonics), 2 * harmonics * robot.n_joints, 2 * math.pi,
                            grid=grid, tol=tol)


class _LoopSearch:
    """SLSQP pieces over ``x = [vec(a), vec(b), w]``: the loop's turn and the limit rows (and the
    clearance rows when ``margin`` is given and the robot has capsule pairs)."""

    def __init__(self, robot: Robot, limits: Limits, theta0: np.ndarray, axis_body: np.ndarray, harmonics: int,
                 margin: float | None = None):
        self.robot = robot
        self.j, self.harmonics = robot.n_joints, harmonics
        self.limits, self.theta0 = limits, theta0
        self.axis = np.asarray(axis_body, float) / np.linalg.norm(axis_body)
        # fixed-step RK4 for the search (the chosen loop is then scaled with CVODES): its turn
        # and gradient cost 2-4x less than a CVODES adjoint sweep, at ~1e-6 relative accuracy
        f = cycle_rk4(robot, _loop_motion(theta0, harmonics), 2 * harmonics * self.j, 2 * math.pi)
        p = ca.MX.sym("p", 2 * harmonics * self.j)
        twist = twist_angle_sx(f(p), self.axis)
        # compiled (and cached on disk) when a C compiler is found: 5-10x faster evaluations
        self.fun = maybe_compiled(ca.Function("loop_turn", [p], [twist, ca.jacobian(twist, p)]))
        self.n = 2 * harmonics * self.j
        self._cache: tuple[bytes, tuple[float, np.ndarray]] | None = None
        self.bounds = [(-COEF_BOUND, COEF_BOUND)] * self.n + [(1e-3, 1e3)]
        self.rows = self._limit_rows()
        self.pairs: CapsulePairs | None = None
        self.margin = margin
        if margin is not None and len(capsule_pairs(robot)):
            self._clearance_setup(robot)
            self.rows.append({"type": "ineq", "fun": lambda x: self.clearance(x)[0] - margin,
                              "jac": lambda x: self.clearance(x)[1]})

    def _clearance_setup(self, robot: Robot) -> None:
        self.pairs = capsule_pairs(robot)
        k = CLEARANCE_SAMPLES
        model = momentum_model(robot)
        self._poses = (model.rotations.map(k), model.positions.map(k))
        self._moves = np.array([robot.subtree(i) for i in range(self.j)]).reshape(self.j, robot.n_links)
        phase = np.linspace(0.0, 2 * math.pi, k, endpoint=False)
        h = np.arange(1, self.harmonics + 1)[None, :]
        self._basis = (1 - np.cos(h * phase[:, None]), np.sin(h * phase[:, None]))       # (K, H) each
        self._clear_cache: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None

    def clearance(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest capsule clearance (m) at each of :data:`CLEARANCE_SAMPLES` points of the loop ``x``
        (K,), and its Jacobian (K, len(x)): that of the closest pair at each point, whose distance
        changes with joint ``i`` as the closest points move about its axis (the closest-point
        parameters stay put to first order)."""
        key = x[:self.n].tobytes()
        if self._clear_cache is not None and self._clear_cache[0] == key:
            return self._clear_cache[1]
        a, b = _unpack(x[:self.n], self.harmonics, self.j)
        cos_b, sin_b = self._basis
        theta = self.theta0 + cos_b @ a + sin_b @ b                                         # (K, j)
        k, n_links = len(theta), self.robot.n_links
        rot = np.asarray(self._poses[0](theta.T), float).reshape(3, k, n_links, 3).transpose(1, 2, 0, 3)
        pos = np.asarray(self._poses[1](theta.T), float).reshape(3, k, n_links).transpose(1, 2, 0)
        a0, a1, b0, b1 = capsule_points(self.pairs, rot, pos)
        dist, s, t = segment_distance(a0, a1, b0, b1)
        values = dist - self.pairs.radii                                                    # (K, P)
        rows = np.arange(k)
        worst = np.argmin(values, axis=1)
        pa = a0[rows, worst] + s[rows, worst, None] * (a1[rows, worst] - a0[rows, worst])   # (K, 3)
        pb = b0[rows, worst] + t[rows, worst, None] * (b1[rows, worst] - b0[rows, worst])
        d = dist[rows, worst]
        u = (pa - pb) / np.where(d > 1e-12, d, np.inf)[:, None]
        la, lb = self.pairs.links[worst, 0], self.pairs.links[worst, 1]
        grad = np.zeros((k, self.j))
        for i, jt in enumerate(self.robot.joints):
            axis = rot[:, jt.parent] @ jt.axis                                              # (K, 3), body frame
            pivot = pos[:, jt.parent] + rot[:, jt.parent] @ jt.at_parent
            grad[:, i] = (np.einsum("ki,ki->k", u, np.cross(axis, pa - pivot)) * self._moves[i, la]
                          - np.einsum("ki,ki->k", u, np.cross(axis, pb - pivot)) * self._moves[i, lb])
        # theta_i = theta0_i + sum_h a_hi (1 - cos h phi) + b_hi sin h phi
        jac = np.zeros((k, len(x)))
        jac[:, :self.n] = np.concatenate([(cos_b[:, :, None] * grad[:, None, :]).reshape(k, -1),
                                          (sin_b[:, :, None] * grad[:, None, :]).reshape(k, -1)], axis=1)
        out = (values[rows, worst], jac)
        self._clear_cache = (key, out)
        return out

    def turn(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Turn of one loop about the axis (rad) and its gradient w.r.t. ``[vec(a), vec(b)]``."""
        key = x[:self.n].tobytes()
        if self._cache is None or self._cache[0] != key:
            twist, grad = self.fun(x[:self.n])
            self._cache = (key, (float(twist), np.asarray(grad).ravel()))
        return self._cache[1]

    def _limit_rows(self) -> list[dict]:
        """Smooth rows: speed and acceleration bounds of the loop, and the position envelope."""
        j, hs, lim = self.j, self.harmonics, self.limits
        vmax = np.where(np.isfinite(lim.velocity), lim.velocity, 1e3)
        amax = np.where(np.isfinite(lim.acceleration), lim.acceleration, 1e5)
        h = np.arange(1, hs + 1)[:, None]

        def env(x):
            a, b = _unpack(x, hs, j)
            r = np.sqrt(a ** 2 + b ** 2 + 1e-12)
            return a.sum(axis=0), r.sum(axis=0), (h * r).sum(axis=0), (h * h * r).sum(axis=0)

        rows = [{"type": "ineq", "fun": lambda x: vmax - x[-1] * env(x)[2]},
                {"type": "ineq", "fun": lambda x: amax - x[-1] ** 2 * env(x)[3]}]
        hi = lim.position[:, 1] - self.theta0
        lo = lim.position[:, 0] - self.theta0
        up, dn = np.isfinite(hi), np.isfinite(lo)
        if np.any(up):
            rows.append({"type": "ineq", "fun": lambda x: (hi - env(x)[0] - env(x)[1])[up]})
        if np.any(dn):
            rows.append({"type": "ineq", "fun": lambda x: (env(x)[0] - env(x)[1] - lo)[dn]})
        return rows


def search_loop(robot: Robot, limits: Limits, theta0: np.ndarray, axis_body: np.ndarray, direction: float,
                harmonics: int = 1, starts: int = 4, seed: int = 0, margin: float | None = None) -> FourierLoop:
    """Best single loop (``loops = 1``) for turning toward ``direction`` about ``axis_body``.

    Maximises the turn rate ``w * turn`` within the limits; with ``margin`` (m), on a robot with
    capsules, among the loops whose capsules stay that far apart (module docstring), when any
    start finds one.
    """
    from scipy.optimize import minimize  # here, not at import: a cached loop (searched_loop) needs no SciPy

    j = robot.n_joints
    rng = np.random.default_rng(seed)
    ls = _LoopSearch(robot, limits, theta0, axis_body, harmonics, margin)

    def objective(x):
        twist, d_twist = ls.turn(x)
        return -direction * x[-1] * twist, -direction * np.append(x[-1] * d_twist, twist)

    room = np.minimum(np.where(np.isfinite(limits.position[:, 1]), limits.position[:, 1] - theta0, COEF_BOUND),
                      np.where(np.isfinite(limits.position[:, 0]), theta0 - limits.position[:, 0], COEF_BOUND))
    room = np.minimum(room, COEF_BOUND)
    best = None
    for _ in range(starts):
        a = rng.uniform(-0.3, 0.3, (harmonics, j)) * room
        b = rng.uniform(-0.3, 0.3, (harmonics, j)) * room
        x0 = np.append(_pack(a, b), 0.5 * _fastest(a, b, limits))
        try:
            # a warm start needs no precision: few iterations, loose tolerance
            sol = minimize(objective, x0, jac=True, method="SLSQP", bounds=ls.bounds, constraints=ls.rows,
                           options={"maxiter": 60, "ftol": 1e-7})
        except (RuntimeError, ValueError):
            continue  # an integrator failure at a wild iterate: try the next start
        if not np.all(np.isfinite(sol.x)):
            continue
        a, b = _unpack(sol.x, harmonics, j)
        w = _fastest(a, b, limits)
        twist = ls.turn(sol.x)[0] * direction
        # clear loops first (a colliding one only when no start found a clear one), then the rate
        score = (ls.pairs is None or bool(np.min(ls.clearance(sol.x)[0]) >= ls.margin - 1e-6), w * twist)
        if _inside(theta0, a, b, limits) and twist > 1e-9 and (best is None or score > best[0]):
            best = (score, a, b, w, twist)
    if best is None:
        raise ReorientError("no closed joint loop turns the body toward the target")
    _, a, b, w, twist = best
    return FourierLoop(theta0, a, b, w, 1, twist * direction)


def _root(fun, lo: float, hi: float, xtol: float = 1e-12, max_iter: int = 100) -> float:
    """A root of ``fun`` in ``[lo, hi]`` where it changes sign (Illinois regula falsi, superlinear)."""
    f_lo, f_hi = fun(lo), fun(hi)
    side = 0
    for _ in range(max_iter):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        fx = fun(x)
        if fx == 0.0 or hi - lo < xtol:
            return x
        if (fx > 0) == (f_hi > 0):
            hi, f_hi = x, fx
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = x, fx
            if side == -1:
                f_hi *= 0.5
            side = -1
        if abs(hi - lo) < xtol:
            break
    return x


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
               theta0: np.ndarray, harmonics: int = 1, starts: int = 4, seed: int = 0, rate_hz: float = 125.0,
               loop: FourierLoop | None = None, extra_loops: int = 0):
    """Repeat and scale the best loop to turn ``angle`` (rad) about ``axis_world``, from rest to rest.

    The loop is scaled so that the repetitions turn exactly ``angle`` about the axis (their
    small tilt remains for the planner). Ramps at both ends (a smooth time warp) start and stop
    the motion at rest, at no cost in attitude: the turn is geometric. ``loop``: one found
    before (e.g. for the other way round), reversed when it turns the wrong way; the search is
    then skipped. ``extra_loops`` adds that many repetitions (each loop then shrinks).

    Returns ``(found, loop, t, quaternion, theta, dtheta, ddtheta)`` sampled at ``rate_hz``:
    ``found`` is the single loop searched (before scaling, for reuse), ``loop`` the repeated one.
    """
    axis_world = np.asarray(axis_world, float) / np.linalg.norm(axis_world)
    axis_body = quat_to_matrix(initial_quaternion).T @ axis_world
    direction = 1.0 if angle >= 0 else -1.0
    if loop is None:
        loop = search_loop(robot, limits, theta0, axis_body, direction, harmonics, starts, seed)
    found = loop
    if loop.turn_per_loop * direction < 0:
        loop = loop.reversed()
    hs = len(loop.a)
    # extra_loops > 0: more, smaller loops (a different start for multi-start searches)
    loops = max(1, math.ceil(abs(angle) / abs(loop.turn_per_loop) - 1e-9)) + max(0, int(extra_loops))
    f = _loop_function(robot, theta0, hs)

    def miss(c: float) -> float:
        q = np.asarray(f(c * loop.params, loops)).ravel()
        return twist_angle(q, axis_body) * direction - abs(angle)

    # the turn grows with the loop's area: shrink the loop until the repetitions land on the angle
    scale = _root(miss, 1e-3, 1.0) if miss(1.0) > 0 and miss(1e-3) < 0 else 1.0
    a, b = scale * loop.a, scale * loop.b
    loop = FourierLoop(theta0, a, b, _fastest(a, b, limits), loops, loop.turn_per_loop)
    _, _, v1, _ = _envelope(a, b)
    acc_lim = np.where(np.isfinite(limits.acceleration), limits.acceleration, 1e12)
    ramp = float(max(0.25 * 2 * math.pi / loop.omega, np.max(np.pi * loop.omega * v1 / acc_lim)))
    total = loop.duration + ramp
    n = max(2, int(total * rate_hz) + 1)
    t = np.linspace(0.0, total, n)
    s, ds, dds = _rest_warp(loop.duration, ramp, t)
    fine = 8 * n
    body = np.vstack([[1.0, 0.0, 0.0, 0.0], np.asarray(_loop_function(robot, theta0, hs, grid=fine)(loop.params, loops)).T])
    s_grid = np.linspace(0.0, loop.duration, fine + 1)
    body = np.column_stack([np.interp(s, s_grid, body[:, i]) for i in range(4)])
    body /= np.linalg.norm(body, axis=1, keepdims=True)
    quat = quat_multiply(np.broadcast_to(initial_quaternion, body.shape), body)
    theta, dtheta_s, ddtheta_s = loop.joint_state(s)
    dtheta = dtheta_s * ds[:, None]
    ddtheta = ddtheta_s * ds[:, None] ** 2 + dtheta_s * dds[:, None]
    return found, loop, t, quat, theta, dtheta, ddtheta


LOOP_CACHE_VERSION = 2  # 2: searched with BLAS on one thread (ocp.cache); version 1 entries depend on who wrote them


def _loop_entry(loop: FourierLoop) -> dict:
    return {"theta0": loop.theta0.tolist(), "a": loop.a.tolist(), "b": loop.b.tolist(), "omega": loop.omega,
            "turn_per_loop": loop.turn_per_loop}


def _loop_of(entry: dict, theta0: np.ndarray) -> FourierLoop:
    """The loop of a cache entry; ValueError when it is not one for ``theta0`` (j,)."""
    start, a, b = (np.array(entry[name], float) for name in ("theta0", "a", "b"))
    omega, turn = float(entry["omega"]), float(entry["turn_per_loop"])
    if not (np.array_equal(start, theta0) and a.ndim == 2 and a.shape[0] >= 1 and a.shape[1] == len(theta0)
            and b.shape == a.shape and np.all(np.isfinite(a)) and np.all(np.isfinite(b))
            and math.isfinite(omega) and omega > 0 and math.isfinite(turn)):
        raise ValueError("not a loop for this start shape")
    return FourierLoop(start, a, b, omega, 1, turn)

WIDER_SEARCH = ((1, 12), (2, 12))
"""``(harmonics, starts)`` of the wider searches (``Request.effort`` 1), in order, when the usual one
(one harmonic, 4 starts) finds no loop turning the body toward the target: more random starts, then
figure-eights too."""


@lru_cache(maxsize=16)
def _cached_search(robot: Robot, limits_key: bytes, theta0: tuple, axis_body: tuple, seed: int,
                   margin: float | None = None, harmonics: int = 1, starts: int = 4) -> FourierLoop:
    """:func:`search_loop` toward positive turns (capsules ``margin`` apart when given), memoised in
    the process and on disk (:mod:`ocp.cache`): the other way round reuses it reversed, and a later
    run skips the search (it is deterministic, BLAS on one thread). A new search is used as read
    back from its entry, so every process starts from the same bits."""
    from ocp.cache import cache_key, cached_json

    j = robot.n_joints
    search = (LOOP_CACHE_VERSION, seed, margin) + (() if (harmonics, starts) == (1, 4) else (harmonics, starts))
    key = cache_key(robot.key(), np.frombuffer(limits_key), theta0, axis_body, repr(search))
    lim = np.frombuffer(limits_key)
    limits = Limits(lim[:2 * j].reshape(j, 2).copy(), lim[2 * j:3 * j].copy(), lim[3 * j:].copy())
    start = np.array(theta0, float)
    loop, _ = cached_json("loops", key,
                          lambda: search_loop(robot, limits, start, np.array(axis_body), 1.0, harmonics, starts, seed,
                                              margin),
                          _loop_entry, lambda entry: _loop_of(entry, start))
    return loop


def searched_loop(problem, seed: int = 0, effort: int = 0) -> FourierLoop:
    """The loop the ``loops`` family repeats for ``problem`` (one search, memoised); with ``effort`` 1,
    the first of the :data:`WIDER_SEARCH` searches that finds one."""
    lim = problem.limits
    key = np.concatenate([lim.position.ravel(), lim.velocity, lim.acceleration]).tobytes()
    axis_body = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
    args = (problem.robot, key, tuple(problem.joint_start), tuple(axis_body), seed, problem.collision_margin)
    if effort <= 0:
        return _cached_search(*args)
    for harmonics, starts in WIDER_SEARCH:
        try:
            return _cached_search(*args, harmonics, starts)
        except ReorientError:
            continue
    raise ReorientError("no closed joint loop turns the body toward the target (also searched "
                        + ", ".join(f"{starts} starts of {h} harmonic{'s' if h > 1 else ''}" for h, starts in WIDER_SEARCH)
                        + ")")


@register("loops", "repeated elliptic joint loops with the fastest turn rate (ocp/warmstart/loops.py)", fallback=0,
          wider=True)
def loops_guess(request: Request) -> Guess:
    """Loops turning ``request.turn``; variant ``v`` adds ``v`` more, smaller loops.

    One loop search per robot, limits, start shape, axis and seed: the loop that turns one way
    is reversed for the other (:func:`plan_loops` reverses a loop that turns the wrong way).
    """
    problem, turn = request.problem, request.turn
    lim = problem.limits
    loop = searched_loop(problem, request.seed, request.effort)

    def planned(angle: float):
        return plan_loops(problem.robot, lim, problem.initial_quaternion, problem.turn_axis_world, angle,
                          problem.joint_start, seed=request.seed, loop=loop, extra_loops=request.variant)

    _, repeated, t, q, th, dth, ddth = planned(turn)
    drift = ""
    if problem.drifts:
        # the drift turns the body too: the loops turn what it leaves, over their own duration
        # (a fixed point, a few steps; the rate is the start shape's, the loops change it a little)
        rate = drift_rate(problem)
        for _ in range(DRIFT_STEPS):
            _, repeated, t, q, th, dth, ddth = planned(turn - rate * t[-1])
        drift = f", {math.degrees(rate * t[-1]):+.0f} deg of drift"
    return guess_from_arrays(t, q, th, dth, ddth, f"loops ({math.degrees(turn):+.0f} deg, {repeated.loops} loops, "
                                                  f"{repeated.duration:.3g} s{drift})")


DRIFT_STEPS = 3
"""Fixed-point steps of the loops' turn with angular momentum: ``turn - drift rate * duration``."""


def drift_rate(problem) -> float:
    """The body's turn rate (rad/s) about the problem's turn axis with the joints still in the start shape:
    ``u . R0 A^-1 R0^T L`` (world frame), the drift the angular momentum ``L`` gives."""
    model = momentum_model(problem.robot)
    r0 = quat_to_matrix(problem.initial_quaternion)
    w_body = np.linalg.solve(np.asarray(model.A(problem.joint_start), float), r0.T @ problem.initial_momentum)
    return float(problem.turn_axis_world @ (r0 @ w_body))
