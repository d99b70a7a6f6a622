"""The thesis's offline gradient-projection reorientation (section 2.1.1-2.1.2) as a baseline.

State ``lambda = [beta; theta]`` (``j + 3`` entries): ``beta = [phi, rho, psi]``, the Euler XYZ
angles of link 1 (``Q1 = Rx(phi) Ry(rho) Rz(psi)``, eq. 1.5), then the ``j`` joint angles. The
momentum constraint is ``K(beta, theta) lambdadot = 0`` with ``K = [A S, -B]`` (eqs. 1.29-1.31,
world frame, ``ocp.momentum_model(robot).K``). Every step of length ``dt``:

1. ``eta = eta(beta, theta, s_i0)`` (eq. 2.4) and the moving-target update of ``gamma1``
   (eq. 2.13, with the clamp at 0). ``xi_mode = "step"`` reads eq. (2.13) literally
   (``gamma1 += -sign(gamma10) xi (eta_prev - eta)`` per step); ``"rate"`` (default) divides
   the decrease by ``dt`` (``dgamma1/dt = sign(gamma10) xi deta/dt``). The thesis does not say
   which. Read per step, the planar box ``xi <= 0.1`` of eq. (2.14) could move ``gamma1`` by
   0.3 rad at most (``eta`` falls by at most 3), so the target would stay put and Table 2.1
   stalls at a 90 degree turn (eta 2.16); read per second, the search of Fig. 2.7 finds
   ``eta = 0.05-0.06`` on planar3 and 0.084 on spatial4, the thesis's 0.0649 and 0.0805. Only
   Table 2.3's own values do better per step (0.118 against 0.182).
2. The moving potential ``eta~`` of eq. (2.10) toward ``s_it = Qy(gamma2) Qz(gamma1) s_i0``
   (eq. 2.11) and ``lambdadot = -alpha (1 - K^+ K) d eta~/d lambda`` (eq. 2.3). ``K^+ K`` is
   formed as ``K^T (K K^T)^-1 K``, which equals it while ``K`` has full row rank (``A S``
   invertible: everywhere but the Euler singularity ``rho = +-pi/2``).
3. The speed/acceleration box of 2.1.1.2: joint k may take rates in
   ``[max(-v_k, r_k - a_k dt), min(v_k, r_k + a_k dt)]`` (eqs. 2.7-2.8, ``r`` the previous rate),
   intersected with the joint-limit interval (step 4). If some factor ``c >= 0`` puts
   ``c dtheta`` in the box (the ray of Fig. 2.3 meets it) the factor closest to 1 is used: an
   inside vector is kept (``c = 1``; scaling every step up to the boundary would make ``alpha``
   irrelevant, yet the thesis tunes it), a too long one is shrunk onto the boundary, a too short
   one (deceleration limit) stretched just enough. A positive factor never changes a sign.
   Otherwise each rate is clipped to its interval (eq. 2.9); that changes a sign only where the
   acceleration limit excludes 0 (Fig. 2.4, right).
4. Joint limits (2.1.2.3): the thesis drops a joint's rate to 0 at its limit. ``limit_rule =
   "brake"`` (default) caps the rate toward a limit at distance ``d`` by
   ``v_stop = 2 d / (dt + sqrt(dt^2 + 2 d / a))`` (the rate from which braking at ``a`` still stops
   at the limit), so the joint comes to rest exactly at its limit without exceeding the
   acceleration limit; ``"stop"`` caps it by ``d / dt`` only (lands on the limit, then rate 0: the
   thesis's literal rule, which may exceed the acceleration limit on arrival).
5. ``dbeta`` is recomputed from the final ``dtheta`` by eq. (1.28), i.e. by solving
   ``K[:, :3] dbeta = -K[:, 3:] dtheta``, so ``K lambdadot = 0`` holds to round-off, and
   ``lambda += lambdadot dt`` (explicit Euler, eq. 2.5).

Stop rule: the run ends at a local minimum of ``eta``, detected when ``eta`` has not dropped more
than ``stall_tol`` below its best value for ``stall_window`` seconds; the trajectory is then cut
at the best sample (status ``"local_minimum"``). Otherwise it ends at ``t_cap`` (status
``"time_cap"``). The step is one SX function folded with ``mapaccum`` over chunks of 400 steps
(2 s), the stop rule checked between chunks: a full 60 s run (12000 steps) takes about 70 ms for
planar3 and 130 ms for spatial4 on one core, a run that stalls early a few milliseconds.

Exported samples (``Result``, :func:`descent_result`): the steps (rate held on each ``dt``, the
angles Euler-integrated) are exported at the controller rate (``rate_hz``, default 125 Hz) as rows
that a velocity-controlled motor interpolating the rates linearly follows exactly
(:mod:`ocp.check.resample`): angles the integral of the rates, each row's acceleration the one up to the
next row. The steps are first turned into linear rates on the method's own grid (the mean rate
over each step's window), which keeps the method's speed and acceleration limits, its start and
end angles, and its path within ``a dt^2 / 8``-ish of the steps (``params["export"]`` reports the
largest deviation). The attitude column is the replay of those rows by the independent
simulator, and ``eta`` is computed from it; the method's own explicit-Euler attitude differs from
that replay by ``params["export"]["method_attitude_gap_deg"]`` (0.03-0.6 deg on the built-in
scenarios), and ``params["eta_final"]`` keeps its own final eta.

The parameter search of Fig. 2.7 (:func:`search_gradient`) runs scipy's SLSQP (the analogue of
fmincon active-set) on the final ``eta`` from seeded random starts, with finite-difference
gradients (one extra run per parameter per iteration) and the thesis's ``nlcon`` as the
inequality ``max_k |dtheta_k(T)| <= rate_tol``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from typing import Callable, Literal

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from ocp.model.dynamics import momentum_model
from ocp.model.inverse_dynamics import joint_torques
from ocp.errors import InputError
from ocp.problem import ReorientationProblem
from ocp.check.resample import export_rows, stepped_angles
from ocp.plan.result import Result
from ocp.model.rotations import euler_xyz_from_quat, quat_from_euler_xyz, quat_multiply
from ocp.check.simulate import eta_series

__all__ = ["GradientParams", "GradientRun", "GradientSearch", "TABLE_2_1", "TABLE_2_2", "TABLE_2_3",
           "FOUND_PLANAR", "FOUND_LIMITED", "FOUND_SPATIAL", "PLANAR_BOUNDS", "SPATIAL_BOUNDS",
           "simulate_gradient", "run_gradient", "search_gradient", "descent_result", "offset_attitude",
           "initial_beta", "is_planar", "stall_index", "DescentModel", "descent_model"]

XiMode = Literal["step", "rate"]
LimitRule = Literal["brake", "stop"]
_CHUNK_STEPS = 400  # steps per compiled call; the stall rule is checked between calls
_BIG = 1e9  # stands in for an infinite limit inside the SX graph (inf * 0 would give NaN)


@dataclass(frozen=True)
class GradientParams:
    """Parameters of one offline gradient run.

    Attributes
    ----------
    gamma1 : float
        Initial ``gamma1`` (rad), eq. (2.11)-(2.12): ``-pi <= gamma1 <= pi``.
    gamma2 : float
        ``gamma2`` (rad), constant: ``0 <= gamma2 <= pi``.
    xi : float
        Gain of the ``gamma1`` update, eq. (2.13), ``>= 0``.
    alpha : float
        Step gain of eq. (2.3), ``>= 0``.
    dt : float
        Time step (s).
    t_cap : float
        Longest run (s).
    xi_mode : {"step", "rate"}
        How eq. (2.13) counts the decrease of ``eta`` (module docstring).
    limit_rule : {"brake", "stop"}
        How joints meet their position limits (module docstring).
    stall_window : float
        Seconds without progress that count as a local minimum.
    stall_tol : float
        Progress smaller than this (in ``eta``) does not count.
    """

    gamma1: float
    gamma2: float
    xi: float
    alpha: float
    dt: float = 0.005
    t_cap: float = 60.0
    xi_mode: XiMode = "rate"
    limit_rule: LimitRule = "brake"
    stall_window: float = 1.0
    stall_tol: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("gamma1", "gamma2", "xi", "alpha", "dt", "t_cap", "stall_window", "stall_tol"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"must be a finite number (got {value!r})", field=name)
        for name in ("xi", "alpha", "stall_tol"):
            if getattr(self, name) < 0:
                raise InputError(f"must be >= 0 (got {getattr(self, name)})", field=name)
        for name in ("dt", "t_cap", "stall_window"):
            if not getattr(self, name) > 0:
                raise InputError(f"must be > 0 (got {getattr(self, name)})", field=name)
        if self.t_cap < self.dt:
            raise InputError(f"must be >= dt = {self.dt} (got {self.t_cap})", field="t_cap")
        if self.xi_mode not in ("step", "rate"):
            raise InputError(f"must be \"step\" or \"rate\" (got {self.xi_mode!r})", field="xi_mode")
        if self.limit_rule not in ("brake", "stop"):
            raise InputError(f"must be \"brake\" or \"stop\" (got {self.limit_rule!r})", field="limit_rule")

    @property
    def n_steps(self) -> int:
        return int(round(self.t_cap / self.dt))

    def to_dict(self) -> dict:
        return asdict(self)


# The thesis's tuned values, with the reading of eq. (2.13) that brings each closest to the
# thesis's own run on our model (measured in tests/test_gradient.py). gamma1 keeps the thesis's
# sign: it turns a world-frame vector, and flipping it mirrors the planar runs (same eta) and
# worsens the spatial one (0.193 against 0.118).
TABLE_2_1 = GradientParams(gamma1=-1.5925, gamma2=0.0, xi=0.0084, alpha=6.6864, xi_mode="rate")
"""Table 2.1, planar3 without joint limits: thesis eta 0.0649; ours 0.715 (link 2 ends across)."""
TABLE_2_2 = GradientParams(gamma1=-2.8300, gamma2=0.0, xi=0.0043, alpha=5.7753, xi_mode="rate")
"""Table 2.2, planar3 with joints in +-pi/2: thesis eta 2.4082; ours 2.96 (stalls before the limits)."""
TABLE_2_3 = GradientParams(gamma1=-1.1941, gamma2=1.5519, xi=0.7997, alpha=39.113, xi_mode="step")
"""Table 2.3, spatial4: thesis eta 0.0805, ``beta(T) = [-3.153, -0.011, -1.582]``; ours 0.118,
``beta(T) = [-3.057, -0.013, -1.574]``."""

# Our own searches (search_gradient, default settings, budget 8, seeds as noted) on the three
# scenarios, for reproducible comparisons without re-running the search.
FOUND_PLANAR = GradientParams(gamma1=-2.184426929823508, gamma2=0.0, xi=0.003877425944634201,
                              alpha=8.149821550470985)
"""planar3-flip, seed 2, 320 runs: eta 0.0506 (thesis's best 0.0649)."""
FOUND_LIMITED = GradientParams(gamma1=-0.001967913427667334, gamma2=0.0, xi=0.066819921999598,
                               alpha=28.233008804000303)
"""planar3-flip-limited, seed 1, 871 runs: eta 2.694, joint 2 at its limit (thesis's best 2.4082)."""
FOUND_SPATIAL = GradientParams(gamma1=2.02298653639029, gamma2=1.600972473132184, xi=0.24525260387228418,
                               alpha=23.29307694145825)
"""spatial4-flip, seed 0, 1633 runs: eta 0.0846 (thesis's best 0.0805)."""

PLANAR_BOUNDS = {"gamma1": (-math.pi, math.pi), "xi": (0.0, 0.1), "alpha": (0.0, 30.0)}
"""Eq. (2.14): search box for a planar robot (gamma2 stays at 0)."""
SPATIAL_BOUNDS = {"gamma1": (-math.pi, math.pi), "gamma2": (0.0, math.pi), "xi": (0.0, 1.0),
                  "alpha": (0.0, 50.0)}
"""Eq. (2.15): search box for a spatial robot."""


# --------------------------------------------------------------------------------------------
# The step, as SX functions built once per problem.
# --------------------------------------------------------------------------------------------


def _rot_z(g):
    c, s = ca.cos(g), ca.sin(g)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _rot_y(g):
    c, s = ca.cos(g), ca.sin(g)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def _finite(values: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(values), values, _BIG)


@dataclass(frozen=True, eq=False)
class DescentModel:
    """The compiled step of eqs. (2.3)-(2.9) and (1.28) for one problem, ``dt`` and limit rule.

    Symbols: ``n`` links, ``j`` joints; ``x = [beta (3); theta (j); r (j); gamma1; eta_prev]`` is
    the offline fold's state (``r`` the previous rate).

    Attributes (``casadi.Function``)
    --------------------------------
    descent : (beta[3], theta[j], r[j], s_t (3, n), alpha) ->
        (rate[j], dbeta[3], raw[j], branch, residual, eta_t, eta, world (3, n))
        One step toward the targets ``s_t``: the applied and the raw (eq. 2.3) joint rates, the
        Euler-angle rates, the box branch (0 kept, 1 scaled, 2 clipped), ``|K lambdadot|_inf``,
        ``eta~``, ``eta`` and the current world-frame link vectors ``s_ir``.
    replay : (beta[3], theta[j], rate[j]) -> (dbeta[3], residual, eta, world (3, n))
        Eq. (1.28) for given joint rates.
    offline_step : (x, p[4]) -> (x_next, y)
        One offline step; ``p = [gamma2, xi per step, alpha, sign(gamma10)]``,
        ``y = [eta, eta_t, gamma1, branch, residual, raw (j)]``.
    """

    problem: ReorientationProblem
    dt: float
    limit_rule: str
    descent: ca.Function
    replay: ca.Function
    offline_step: ca.Function
    _folds: dict = field(default_factory=dict, repr=False)

    def fold(self, n_steps: int) -> ca.Function:
        """``offline_step`` folded over ``n_steps``: (x0, p) -> (X (nx, N), Y (ny, N))."""
        if n_steps not in self._folds:
            self._folds[n_steps] = self.offline_step.mapaccum("offline", n_steps)
        return self._folds[n_steps]


def _box(theta, r, dt: float, limits, limit_rule: str):
    """Per-joint rate interval: speed, acceleration (eqs. 2.7-2.8) and position limits."""
    vmax = ca.DM(_finite(limits.velocity))
    amax = ca.DM(_finite(limits.acceleration))
    lo_pos = ca.DM(np.where(np.isfinite(limits.position[:, 0]), limits.position[:, 0], -_BIG))
    hi_pos = ca.DM(np.where(np.isfinite(limits.position[:, 1]), limits.position[:, 1], _BIG))
    d_hi = ca.fmax(hi_pos - theta, 0)
    d_lo = ca.fmax(theta - lo_pos, 0)
    if limit_rule == "brake":
        def v_stop(d):  # braking at amax from this rate, taken for one more step, ends at the limit
            return 2 * d / (dt + ca.sqrt(dt ** 2 + 2 * d / amax))
    else:
        def v_stop(d):
            return d / dt
    lo = ca.fmax(ca.fmax(-vmax, r - amax * dt), -v_stop(d_lo))
    hi = ca.fmin(ca.fmin(vmax, r + amax * dt), v_stop(d_hi))
    return lo, hi


def _box_rule(d, lo, hi):
    """Fig. 2.3 scaling when the ray ``c d (c >= 0)`` meets ``[lo, hi]``, else eq. (2.9) clip.

    Returns the applied rates and the branch (0 kept, 1 scaled, 2 clipped).
    """
    j = d.shape[0]
    c_lo, c_hi = ca.SX(0), ca.SX(_BIG)
    for k in range(j):
        dk = d[k]
        safe = ca.if_else(dk == 0, 1, dk)
        low_k = ca.if_else(dk > 0, lo[k] / safe, ca.if_else(dk < 0, hi[k] / safe, 0))
        zero_ok = ca.logic_and(lo[k] <= 0, hi[k] >= 0)
        high_k = ca.if_else(dk > 0, hi[k] / safe,
                            ca.if_else(dk < 0, lo[k] / safe, ca.if_else(zero_ok, _BIG, -_BIG)))
        c_lo = ca.fmax(c_lo, low_k)
        c_hi = ca.fmin(c_hi, high_k)
    meets = c_lo <= c_hi
    c = ca.fmin(ca.fmax(1, c_lo), c_hi)
    scaled = c * d
    clipped = ca.fmin(ca.fmax(d, lo), hi)
    rate = ca.if_else(meets, scaled, clipped)
    branch = ca.if_else(meets, ca.if_else(c == 1, 0, 1), 2)
    return rate, branch


@lru_cache(maxsize=32)
def descent_model(problem: ReorientationProblem, dt: float = 0.005, limit_rule: str = "brake") -> DescentModel:
    """Build (once per problem, ``dt`` and rule) the SX step functions; see :class:`DescentModel`."""
    if problem.pointing is None:
        raise InputError("the gradient method needs pointing vectors (eq. 2.4)", field="pointing")
    robot = problem.robot
    model = momentum_model(robot)
    n, j = robot.n_links, robot.n_joints
    s_body = ca.DM(np.asarray(problem.pointing.body, float).T)
    s_zero = ca.DM(np.asarray(problem.pointing.target, float).T)

    beta = ca.SX.sym("beta", 3)
    theta = ca.SX.sym("theta", j)
    r = ca.SX.sym("r", j)
    s_t = ca.SX.sym("s_t", 3, n)
    alpha = ca.SX.sym("alpha")
    lam = ca.vertcat(beta, theta)

    k_mat = model.K(beta, theta)
    eta_t = model.eta(beta, theta, s_body, s_t)
    eta0 = model.eta(beta, theta, s_body, s_zero)
    grad = ca.gradient(eta_t, lam)
    k_grad = k_mat @ grad
    proj = grad - k_mat.T @ ca.solve(k_mat @ k_mat.T, k_grad)     # (1 - K^+ K) grad
    raw_lam = -alpha * proj                                          # eq. (2.3)
    raw = raw_lam[3:]
    lo, hi = _box(theta, r, dt, problem.limits, limit_rule)
    rate, branch = _box_rule(raw, lo, hi)
    dbeta = ca.solve(k_mat[:, :3], -k_mat[:, 3:] @ rate)            # eq. (1.28)
    residual = ca.mmax(ca.fabs(k_mat @ ca.vertcat(dbeta, rate)))
    rots = model.rotations(theta)
    q1 = model.Q1(beta)
    world = ca.horzcat(*[q1 @ rots[:, 3 * i:3 * i + 3] @ s_body[:, i] for i in range(n)])

    descent = ca.Function("descent", [beta, theta, r, s_t, alpha],
                          [rate, dbeta, raw, branch, residual, eta_t, eta0, world],
                          ["beta", "theta", "r", "s_t", "alpha"],
                          ["rate", "dbeta", "raw", "branch", "residual", "eta_t", "eta", "world"])
    given = ca.SX.sym("rate", j)
    dbeta_given = ca.solve(k_mat[:, :3], -k_mat[:, 3:] @ given)
    replay = ca.Function("replay", [beta, theta, given],
                         [dbeta_given, ca.mmax(ca.fabs(k_mat @ ca.vertcat(dbeta_given, given))), eta0, world],
                         ["beta", "theta", "rate"], ["dbeta", "residual", "eta", "world"])

    # The offline step: gamma1 update (eq. 2.13), moving targets (eq. 2.11), then descent.
    x = ca.SX.sym("x", 3 + 2 * j + 2)
    p = ca.SX.sym("p", 4)
    xb, xt, xr, gam, eta_prev = x[:3], x[3:3 + j], x[3 + j:3 + 2 * j], x[3 + 2 * j], x[4 + 2 * j]
    gamma2, xi_step, alpha_p, sgn = p[0], p[1], p[2], p[3]
    eta_now = model.eta(xb, xt, s_body, s_zero)
    gam_new = gam - sgn * xi_step * (eta_prev - eta_now)
    gam_new = sgn * ca.fmax(sgn * gam_new, 0)                       # never past 0 (eq. 2.13)
    targets = _rot_y(gamma2) @ _rot_z(gam_new) @ s_zero
    out = descent(xb, xt, xr, targets, alpha_p)
    x_next = ca.vertcat(xb + out[1] * dt, xt + out[0] * dt, out[0], gam_new, eta_now)
    y = ca.vertcat(eta_now, out[5], gam_new, out[3], out[4], out[2])
    offline_step = ca.Function("offline_step", [x, p], [x_next, y], ["x", "p"], ["x_next", "y"])
    return DescentModel(problem, float(dt), limit_rule, descent, replay, offline_step)


# --------------------------------------------------------------------------------------------
# Runs.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GradientRun:
    """Everything one run recorded, step by step (``N`` steps kept after the stop rule).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
    beta : ndarray, shape (N+1, 3)
        Euler XYZ angles of link 1 (rad), unwrapped by the integration itself.
    theta : ndarray, shape (N+1, j)
    rate : ndarray, shape (N, j)
        Joint rates applied on each step.
    raw_rate : ndarray, shape (N, j)
        Rates of eq. (2.3) before the box rule.
    branch : ndarray of int, shape (N,)
        0 kept, 1 scaled onto the box (Fig. 2.3), 2 clipped (eq. 2.9).
    residual : ndarray, shape (N,)
        ``max |K lambdadot|`` of every step.
    eta : ndarray, shape (N+1,)
        Eq. (2.4) at every sample.
    eta_tilde : ndarray, shape (N,)
        Eq. (2.10) at the start of every step.
    gamma1 : ndarray, shape (N,)
        ``gamma1`` used on every step.
    status : str
        ``"local_minimum"``, ``"time_cap"`` or ``"error"`` (non-finite state).
    elapsed_s : float
        Wall time of the simulation (without the one-off build).
    """

    t: np.ndarray
    beta: np.ndarray
    theta: np.ndarray
    rate: np.ndarray
    raw_rate: np.ndarray
    branch: np.ndarray
    residual: np.ndarray
    eta: np.ndarray
    eta_tilde: np.ndarray
    gamma1: np.ndarray
    status: str
    elapsed_s: float

    @property
    def eta_final(self) -> float:
        return float(self.eta[-1])

    @property
    def final_rate(self) -> np.ndarray:
        """Rates on the last step, shape (j,)."""
        return self.rate[-1] if len(self.rate) else np.zeros(self.theta.shape[1])


THESIS_TABLES = {"planar3-flip": TABLE_2_1, "planar3-flip-limited": TABLE_2_2, "spatial4-flip": TABLE_2_3}
"""The thesis's parameters for each built-in scenario it ran."""


FOUND_BY_SCENARIO = {"planar3-flip": FOUND_PLANAR, "planar3-flip-limited": FOUND_LIMITED, "spatial4-flip": FOUND_SPATIAL}
"""Our stored search results for each built-in scenario."""


def found_params(problem: ReorientationProblem) -> GradientParams:
    """Our stored search result for the scenario (or for that kind of robot)."""
    if problem.name in FOUND_BY_SCENARIO:
        return FOUND_BY_SCENARIO[problem.name]
    return FOUND_PLANAR if is_planar(problem.robot) else FOUND_SPATIAL


def default_params(problem: ReorientationProblem) -> GradientParams:
    """The thesis's table for its own scenarios, else our search's result for that kind of robot."""
    if problem.name in THESIS_TABLES:
        return THESIS_TABLES[problem.name]
    return FOUND_PLANAR if is_planar(problem.robot) else FOUND_SPATIAL


def is_planar(robot) -> bool:
    """True when every joint axis is parallel (the chain moves in one plane)."""
    axes = robot.axes
    return bool(np.all(np.linalg.norm(np.cross(axes, axes[0]), axis=1) < 1e-12))


def initial_beta(quaternion: np.ndarray) -> np.ndarray:
    """Euler XYZ angles (3,) of an attitude, the state the method integrates."""
    return np.asarray(euler_xyz_from_quat(quaternion, unwrap=False), float).ravel()


def offset_attitude(quaternion: np.ndarray, psi_offset: float) -> np.ndarray:
    """``quaternion`` turned by ``psi_offset`` rad about the world z axis (Fig. 2.27)."""
    half = 0.5 * psi_offset
    return quat_multiply(np.array([math.cos(half), 0.0, 0.0, math.sin(half)]), np.asarray(quaternion, float))


def stall_index(eta: np.ndarray, window_steps: int, tol: float) -> int | None:
    """First sample at which ``eta`` has spent ``window_steps`` without beating its best by ``tol``.

    Returns None when that never happens.
    """
    best = float(eta[0])
    best_k = 0
    for k in range(1, len(eta)):
        if eta[k] < best - tol:
            best, best_k = float(eta[k]), k
        elif k - best_k >= window_steps:
            return k
    return None


def simulate_gradient(problem: ReorientationProblem, params: GradientParams,
                      initial_quaternion: np.ndarray | None = None) -> GradientRun:
    """Run the offline method (module docstring) and keep the per-step record.

    Parameters
    ----------
    problem : ReorientationProblem
        Needs ``pointing``; ``joint_start`` and ``limits`` are used.
    params : GradientParams
    initial_quaternion : ndarray, shape (4,), optional
        Start attitude (default the problem's).

    Returns
    -------
    GradientRun
    """
    dm = descent_model(problem, params.dt, params.limit_rule)
    j = problem.robot.n_joints
    q0 = problem.initial_quaternion if initial_quaternion is None else np.asarray(initial_quaternion, float)
    beta0 = initial_beta(q0)
    theta0 = np.asarray(problem.joint_start, float)
    eta0 = float(momentum_model(problem.robot).eta(beta0, theta0, problem.pointing.body.T,
                                                   problem.pointing.target.T))
    x0 = np.concatenate([beta0, theta0, np.zeros(j), [params.gamma1, eta0]])
    xi_step = params.xi / params.dt if params.xi_mode == "rate" else params.xi
    sgn = float(np.sign(params.gamma1))
    p = np.array([params.gamma2, xi_step, params.alpha, sgn])
    n = params.n_steps
    window = max(1, int(round(params.stall_window / params.dt)))
    chunk = min(n, _CHUNK_STEPS)
    start = time.perf_counter()
    # Fold chunk by chunk and stop once the stall rule has fired: the record up to the stop
    # is the same as one fold over all n steps.
    xs_parts, ys_parts = [], []
    x = x0
    done = 0
    while done < n:
        steps = min(chunk, n - done)
        xs, ys = dm.fold(steps)(x, p)
        xs_parts.append(np.asarray(xs).T)
        ys_parts.append(np.asarray(ys).T)
        x = xs_parts[-1][-1]
        done += steps
        if not np.all(np.isfinite(x)):
            break
        eta_so_far = np.concatenate([part[:, 0] for part in ys_parts])
        if stall_index(eta_so_far, window, params.stall_tol) is not None:
            break
    xs, ys = np.vstack(xs_parts), np.vstack(ys_parts)
    n = len(xs)
    elapsed = time.perf_counter() - start
    states = np.vstack([x0, xs])                                     # (n+1, nx)
    eta = np.append(ys[:, 0], float(momentum_model(problem.robot).eta(
        states[-1, :3], states[-1, 3:3 + j], problem.pointing.body.T, problem.pointing.target.T)))

    status = "time_cap"
    keep = n                                                         # steps kept
    bad = ~np.all(np.isfinite(states), axis=1)
    if np.any(bad):
        keep = max(int(np.argmax(bad)) - 1, 0)
        status = "error"
    else:
        stop = stall_index(eta, window, params.stall_tol)
        if stop is not None:
            keep = int(np.argmin(eta[:stop + 1]))
            status = "local_minimum"
    t = np.arange(keep + 1) * params.dt
    return GradientRun(t=t, beta=states[:keep + 1, :3], theta=states[:keep + 1, 3:3 + j],
                       rate=states[1:keep + 1, 3 + j:3 + 2 * j],
                       raw_rate=ys[:keep, 5:5 + j], branch=ys[:keep, 3].astype(int),
                       residual=ys[:keep, 4], eta=eta[:keep + 1], eta_tilde=ys[:keep, 1],
                       gamma1=ys[:keep, 2], status=status, elapsed_s=elapsed)


def descent_result(problem: ReorientationProblem, t: np.ndarray, beta: np.ndarray, theta: np.ndarray,
                   rate: np.ndarray, eta: np.ndarray, method: str, converged: bool, status: str,
                   message: str, params: dict, initial_quaternion: np.ndarray,
                   solve_time_s: float = 0.0, rate_hz: float = 125.0) -> Result:
    """Package a stepped trajectory as a :class:`~ocp.plan.result.Result` at ``rate_hz`` (module docstring).

    Parameters
    ----------
    t : ndarray, shape (N+1,)
        Step times ``k dt``.
    beta : ndarray, shape (N+1, 3)
        The method's own Euler angles (for ``params["export"]["method_attitude_gap_deg"]``).
    theta : ndarray, shape (N+1, j)
    rate : ndarray, shape (N, j)
        Rate applied on each step (``theta[k+1] = theta[k] + rate[k] dt``).
    eta : ndarray, shape (N+1,)
        The method's own eta (its last value goes to ``params["eta_final"]`` when not set).
    initial_quaternion : ndarray, shape (4,)
        The attitude the run started from.
    rate_hz : float
        Export rate.
    """
    if len(t) < 2:  # a run stopped at once: keep one resting step so the grid is a grid
        dt = float(params.get("dt", 0.005))
        t = np.array([0.0, dt])
        beta, theta, eta = np.vstack([beta[:1]] * 2), np.vstack([theta[:1]] * 2), np.repeat(eta[:1], 2)
    q0 = np.asarray(initial_quaternion, float)
    linear, steps = stepped_angles(t, theta)
    rows = export_rows(problem.robot, linear, float(t[-1]), rate_hz, q0, reference=steps)
    info = dict(params)
    info.setdefault("eta_final", float(eta[-1]))
    info["export"] = {**rows.report(quat_from_euler_xyz(beta[-1])), "rate_hz": rate_hz,
                      "method_duration_s": float(t[-1])}
    eta_rows = None if problem.pointing is None else eta_series(problem.robot, rows.quaternion, rows.theta,
                                                                problem.pointing)
    trajectory = rows.trajectory.with_torque(joint_torques(problem.robot, rows.theta, rows.dtheta, rows.ddtheta))
    return Result(method=method, robot=problem.robot, trajectory=trajectory, initial_quaternion=q0,
                  target_quaternion=problem.target_quaternion, converged=converged, status=status,
                  message=message, limits=problem.limits, params=info, solve_time_s=solve_time_s,
                  eta=eta_rows)


def run_gradient(problem: ReorientationProblem, params: GradientParams,
                 initial_quaternion: np.ndarray | None = None, rate_hz: float = 125.0) -> Result:
    """The offline method as a :class:`~ocp.plan.result.Result` (method ``"gradient"``), exported at ``rate_hz``.

    ``converged`` is True when the run stopped at a local minimum or the time cap without a
    numerical failure; ``status`` says which. Unverified: call :func:`ocp.check.verify.verify`.
    """
    start = time.perf_counter()
    run = simulate_gradient(problem, params, initial_quaternion)
    q0 = problem.initial_quaternion if initial_quaternion is None else np.asarray(initial_quaternion, float)
    ok = run.status != "error"
    message = (f"eta {run.eta[0]:.4f} -> {run.eta_final:.4f} after {run.t[-1]:.3f} s "
               f"({run.status.replace('_', ' ')}); {int(np.sum(run.branch == 1))} steps scaled, "
               f"{int(np.sum(run.branch == 2))} clipped by the box")
    if not ok:
        message = f"non-finite state after {run.t[-1]:.3f} s (Euler singularity rho = +-pi/2?)"
    info = params.to_dict()
    info.update({"eta_final": run.eta_final, "momentum_residual_max": float(np.max(run.residual, initial=0.0)),
                 "steps": int(len(run.rate)), "simulation_time_s": run.elapsed_s})
    return descent_result(problem, run.t, run.beta, run.theta, run.rate, run.eta, "gradient", ok, run.status,
                          message, info, q0, solve_time_s=time.perf_counter() - start, rate_hz=rate_hz)


# --------------------------------------------------------------------------------------------
# Parameter search (Fig. 2.7).
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GradientSearch:
    """Outcome of :func:`search_gradient`.

    Attributes
    ----------
    params : GradientParams
        The best parameters found.
    eta : float
        Their final ``eta``.
    final_rate : float
        Their ``max_k |dtheta_k(T)|`` (rad/s).
    feasible : bool
        Whether they meet the end-rate constraint.
    history : list of dict
        One entry per start: start and end parameters, final eta and rate, SLSQP message.
    runs : int
        Simulations made.
    elapsed_s : float
    """

    params: GradientParams
    eta: float
    final_rate: float
    feasible: bool
    history: list[dict] = field(default_factory=list)
    runs: int = 0
    elapsed_s: float = 0.0


def search_gradient(problem: ReorientationProblem, bounds: dict | None = None, budget: int = 10,
                    eta_threshold: float = 0.1, seed: int = 0, base: GradientParams | None = None,
                    rate_tol: float = 0.05, maxiter: int = 20, fd_step: float = 1e-3,
                    progress: Callable[[str], None] | None = None) -> GradientSearch:
    """Fig. 2.7: seeded random starts, each refined by SLSQP on the final ``eta``.

    Parameters
    ----------
    problem : ReorientationProblem
    bounds : dict, optional
        ``{name: (lo, hi)}`` over ``gamma1``, ``gamma2``, ``xi``, ``alpha``; names left out keep
        ``base``'s value. Default :data:`PLANAR_BOUNDS` when every joint axis is parallel,
        else :data:`SPATIAL_BOUNDS`.
    budget : int
        Largest number of starts (restarts of SLSQP).
    eta_threshold : float
        Stop as soon as a feasible start reaches ``eta <= eta_threshold``.
    seed : int
    base : GradientParams, optional
        Source of ``dt``, ``t_cap``, ``xi_mode``, ... and of unsearched values (default: the
        :class:`GradientParams` defaults with ``gamma2 = 0``).
    rate_tol : float
        The thesis's ``nlcon``: ``max_k |dtheta_k(T)| <= rate_tol`` (rad/s).
    maxiter : int
        SLSQP iterations per start.
    fd_step : float
        Finite-difference step, as a fraction of each parameter's range (SLSQP works on the
        box scaled to ``[0, 1]``). Each SLSQP iteration costs one run per searched parameter
        for the gradient plus the line search; a run costs milliseconds (module docstring).
    progress : callable, optional
        Receives one line per start.
    """
    start_time = time.perf_counter()
    if base is None:
        base = GradientParams(gamma1=0.0, gamma2=0.0, xi=0.0, alpha=0.0)
    if bounds is None:
        bounds = PLANAR_BOUNDS if is_planar(problem.robot) else SPATIAL_BOUNDS
    names = [name for name in ("gamma1", "gamma2", "xi", "alpha") if name in bounds]
    unknown = set(bounds) - {"gamma1", "gamma2", "xi", "alpha"}
    if unknown:
        raise InputError(f"unknown parameter(s) {sorted(unknown)}; search gamma1, gamma2, xi, alpha",
                         field="bounds")
    if budget < 1:
        raise InputError(f"must be >= 1 (got {budget})", field="budget")
    lo = np.array([bounds[name][0] for name in names], float)
    hi = np.array([bounds[name][1] for name in names], float)
    if np.any(~(lo < hi)):
        raise InputError(f"each bound needs lo < hi (got {bounds})", field="bounds")
    width = hi - lo
    rng = np.random.default_rng(seed)
    runs = 0
    cache: dict[tuple, tuple[float, float]] = {}

    def evaluate(z: np.ndarray) -> tuple[float, float]:
        nonlocal runs
        key = tuple(np.round(z, 12))
        if key not in cache:
            runs += 1
            params = replace(base, **{name: float(v) for name, v in zip(names, z)})
            run = simulate_gradient(problem, params)
            value = run.eta_final if run.status != "error" else float(problem.robot.n_links)
            cache[key] = (value, float(np.max(np.abs(run.final_rate), initial=0.0)))
        return cache[key]

    def to_params(u: np.ndarray) -> np.ndarray:  # SLSQP works on [0, 1] per parameter
        return lo + np.clip(u, 0.0, 1.0) * width

    best = None
    history = []
    for k in range(budget):
        u0 = rng.uniform(size=len(names))
        z0 = to_params(u0)
        sol = minimize(lambda u: evaluate(to_params(u))[0], u0, method="SLSQP", bounds=[(0.0, 1.0)] * len(names),
                       constraints=[{"type": "ineq", "fun": lambda u: rate_tol - evaluate(to_params(u))[1]}],
                       options={"maxiter": maxiter, "eps": fd_step, "ftol": 1e-6})
        z = to_params(sol.x)
        eta, rate = evaluate(z)
        feasible = rate <= rate_tol
        history.append({"start": dict(zip(names, z0.tolist())), "end": dict(zip(names, z.tolist())),
                        "eta": eta, "final_rate": rate, "feasible": feasible, "message": str(sol.message)})
        if best is None or (feasible, -eta) > (best[2], -best[0]):
            best = (eta, rate, feasible, z)
        if progress:
            progress(f"gradient search: start {k + 1}/{budget}: eta {eta:.4f}, end rate {rate:.3g} rad/s"
                     f"{'' if feasible else ' (infeasible)'}; best {best[0]:.4f}")
        if best[2] and best[0] <= eta_threshold:
            break
    params = replace(base, **{name: float(v) for name, v in zip(names, best[3])})
    return GradientSearch(params=params, eta=best[0], final_rate=best[1], feasible=best[2], history=history,
                          runs=runs, elapsed_s=time.perf_counter() - start_time)
