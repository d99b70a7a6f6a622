"""The thesis's adaptive reorientation (section 2.1.3) and the open-loop replay it is compared with.

Phase 1 replays the joint rates of an offline gradient run (:mod:`baselines.gradient`) until the
*measured* ``eta`` (eq. 2.4, from the actual attitude) falls to ``eta_threshold`` (the thesis's
``eta_seuil = 0.8``). Phase 2, for at most ``t_lim`` seconds, runs the descent step of eq. (2.3)
with the speed/acceleration box and the joint-limit rule toward random targets (eqs. 2.16-2.17)

    s_it = nu_i s_i0 + (1 - nu_i) s_ia / |s_ia|,    nu_i = 1 - |s_ir - s_i0| / 2,

with ``s_ir`` the current world-frame link vector computed from the actual attitude (the thesis
runs this phase in real time with attitude measurements). Fresh ``s_ia`` are drawn every step
from a seeded generator: unit vectors in the plane normal to the joint axes (``z = 0`` for the
planar prototype) when all joint axes are parallel, uniform on the sphere otherwise. A link that
points at its target (``nu_i = 1``) gets its true target; one that points away gets a random one.
When the replay ends before ``eta`` reaches the threshold, phase 2 starts at the end of the replay.

The "actual" attitude is simulated like the offline method's: ``dbeta`` from eq. (1.28) for the
applied joint rates, explicit Euler at the same ``dt``. :func:`run_offline_replay` is phase 1 alone,
without a switch: the offline rates open loop, which is what Fig. 2.27 compares with.

Both return :class:`~ocp.plan.result.Result` exported like :func:`baselines.gradient.run_gradient`'s
(rows at ``rate_hz`` consistent under linear rate interpolation, the attitude and ``eta`` replayed
from them; ``params["eta_final"]`` is the method's own). Phase 1 replays the offline run's own
steps (re-run from its parameters), not its exported rows.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache

import casadi as ca
import numpy as np

from baselines.gradient import (DescentModel, GradientParams, descent_model, descent_result,
                                initial_beta, is_planar, offset_attitude, simulate_gradient)
from ocp.errors import InputError
from ocp.problem import ReorientationProblem
from ocp.plan.result import Result
from ocp.model.rotations import quat_to_matrix

__all__ = ["run_adaptive", "run_offline_replay", "ETA_THRESHOLD"]

ETA_THRESHOLD = 0.8
"""The thesis's ``eta_seuil`` (section 2.1.3.2)."""


def _offline(problem: ReorientationProblem, offline: Result | GradientParams) -> tuple[np.ndarray, GradientParams]:
    """The offline run's own step rates (N, j) and its parameters."""
    if isinstance(offline, GradientParams):
        return simulate_gradient(problem, offline).rate, offline
    if not isinstance(offline, Result) or offline.method != "gradient":
        raise InputError("needs the Result of run_gradient or the GradientParams to run it with",
                         field="offline")
    known = {name: offline.params[name] for name in GradientParams.__dataclass_fields__ if name in offline.params}
    params = GradientParams(**known)
    # the exported rows are resampled; the replay needs the steps themselves (deterministic re-run)
    return simulate_gradient(problem, params, offline.initial_quaternion).rate, params


def _plane_normal(problem: ReorientationProblem) -> np.ndarray | None:
    """World normal of the motion plane when every joint axis is parallel, else None."""
    if not is_planar(problem.robot):
        return None
    return quat_to_matrix(problem.initial_quaternion) @ problem.robot.axes[0]


def _random_units(rng: np.random.Generator, n: int, normal: np.ndarray | None) -> np.ndarray:
    """``n`` random unit vectors (3, n): in the plane normal to ``normal``, or on the sphere."""
    if normal is None:
        v = rng.normal(size=(3, n))
    else:
        u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(normal, u)
        phase = rng.uniform(0.0, 2 * math.pi, size=n)
        v = np.outer(u, np.cos(phase)) + np.outer(w, np.sin(phase))
    return v / np.linalg.norm(v, axis=0, keepdims=True)


@lru_cache(maxsize=32)
def _random_step(dm: DescentModel) -> ca.Function:
    """(beta[3], theta[j], r[j], s_a (3, n), alpha) -> (rate[j], dbeta[3], residual, eta).

    Eqs. (2.16)-(2.17) around :attr:`DescentModel.descent`, in one compiled call.
    """
    problem = dm.problem
    j, n = problem.robot.n_joints, problem.robot.n_links
    beta, theta, r = ca.SX.sym("beta", 3), ca.SX.sym("theta", j), ca.SX.sym("r", j)
    s_a, alpha = ca.SX.sym("s_a", 3, n), ca.SX.sym("alpha")
    targets = ca.DM(np.asarray(problem.pointing.target, float).T)
    world = dm.replay(beta, theta, ca.DM.zeros(j))[3]
    cols = []
    for i in range(n):
        nu = 1 - 0.5 * ca.norm_2(world[:, i] - targets[:, i])                  # eq. (2.17)
        cols.append(nu * targets[:, i] + (1 - nu) * s_a[:, i] / ca.norm_2(s_a[:, i]))  # eq. (2.16)
    out = dm.descent(beta, theta, r, ca.horzcat(*cols), alpha)
    return ca.Function("random_step", [beta, theta, r, s_a, alpha], [out[0], out[1], out[4], out[6]],
                       ["beta", "theta", "r", "s_a", "alpha"], ["rate", "dbeta", "residual", "eta"])


def _simulate(problem: ReorientationProblem, replay_rates: np.ndarray, params: GradientParams, psi_offset: float,
              switch: bool, eta_threshold: float, t_lim: float, seed: int,
              alpha: float) -> tuple[dict, float]:
    dm = descent_model(problem, params.dt, params.limit_rule)
    j = problem.robot.n_joints
    n = problem.robot.n_links
    q0 = offset_attitude(problem.initial_quaternion, psi_offset)
    beta = initial_beta(q0)
    theta = np.asarray(problem.joint_start, float).copy()
    dt = params.dt
    rng = np.random.default_rng(seed)
    normal = _plane_normal(problem)
    rec = {"beta": [beta.copy()], "theta": [theta.copy()], "rate": [], "eta": [], "residual": []}

    def advance(rate: np.ndarray, dbeta, eta, residual) -> None:
        nonlocal beta, theta
        rec["eta"].append(float(eta))
        rec["residual"].append(float(residual))
        beta = beta + np.asarray(dbeta).ravel() * dt
        theta = theta + rate * dt
        rec["beta"].append(beta.copy())
        rec["theta"].append(theta.copy())
        rec["rate"].append(rate.copy())

    start = time.perf_counter()
    k = 0
    while k < len(replay_rates):                                     # phase 1: replay
        dbeta, residual, eta, _ = dm.replay(beta, theta, replay_rates[k])
        if switch and float(eta) <= eta_threshold:
            break
        advance(replay_rates[k], dbeta, eta, residual)
        k += 1
    switch_time = k * dt
    if switch:                                                       # phase 2: random targets
        step = _random_step(dm)
        prev = replay_rates[k - 1] if k > 0 else np.zeros(j)
        for _ in range(int(round(t_lim / dt))):
            rate, dbeta, residual, eta = step(beta, theta, prev, _random_units(rng, n, normal), alpha)
            prev = np.asarray(rate).ravel()
            advance(prev, dbeta, eta, residual)
    last = dm.replay(beta, theta, np.zeros(j))
    rec["eta"].append(float(last[2]))
    rec["elapsed"] = time.perf_counter() - start
    rec["q0"] = q0
    return rec, switch_time


def _package(problem: ReorientationProblem, rec: dict, method: str, info: dict, message: str,
             solve_time: float, rate_hz: float) -> Result:
    j = problem.robot.n_joints
    steps = len(rec["rate"])
    t = np.arange(steps + 1) * info["dt"]
    rate = np.array(rec["rate"]).reshape(steps, j)
    eta = np.array(rec["eta"])
    finite = bool(np.all(np.isfinite(rec["beta"])) and np.all(np.isfinite(eta)))
    info.update({"eta_final": float(eta[-1]), "steps": steps,
                 "momentum_residual_max": float(np.max(rec["residual"], initial=0.0)),
                 "simulation_time_s": rec["elapsed"]})
    status = "ok" if finite else "error"
    return descent_result(problem, t, np.array(rec["beta"]), np.array(rec["theta"]), rate, eta, method,
                          finite, status, message, info, rec["q0"], solve_time_s=solve_time, rate_hz=rate_hz)


def run_offline_replay(problem: ReorientationProblem, offline: Result | GradientParams,
                       initial_psi_offset: float = 0.0, rate_hz: float = 125.0) -> Result:
    """Replay an offline run's joint rates open loop from an attitude turned about world z.

    Parameters
    ----------
    problem : ReorientationProblem
    offline : Result or GradientParams
        A :func:`~baselines.gradient.run_gradient` result, or the parameters to compute it with
        (from the problem's nominal attitude).
    initial_psi_offset : float
        Rotation (rad) of the initial attitude about the world z axis (Fig. 2.27).
    rate_hz : float
        Export rate.

    Returns
    -------
    Result
        Method ``"offline_replay"``.
    """
    start = time.perf_counter()
    rates, params = _offline(problem, offline)
    rec, _ = _simulate(problem, rates, params, initial_psi_offset, switch=False, eta_threshold=0.0,
                       t_lim=0.0, seed=0, alpha=params.alpha)
    info = {"dt": params.dt, "initial_psi_offset": initial_psi_offset, "offline": params.to_dict()}
    message = (f"offline rates replayed open loop from psi offset {initial_psi_offset:g} rad: "
               f"eta {rec['eta'][0]:.4f} -> {rec['eta'][-1]:.4f}")
    return _package(problem, rec, "offline_replay", info, message, time.perf_counter() - start, rate_hz)


def run_adaptive(problem: ReorientationProblem, offline: Result | GradientParams, t_lim: float = 10.0,
                 seed: int = 0, initial_psi_offset: float = 0.0, eta_threshold: float = ETA_THRESHOLD,
                 alpha: float | None = None, rate_hz: float = 125.0) -> Result:
    """Section 2.1.3: offline rates until ``eta <= eta_threshold``, then random targets (module doc).

    Parameters
    ----------
    problem : ReorientationProblem
    offline : Result or GradientParams
        The offline run to start with (or its parameters).
    t_lim : float
        Longest random phase (s).
    seed : int
        Seed of the random targets.
    initial_psi_offset : float
        Rotation (rad) of the initial attitude about the world z axis (Fig. 2.27).
    eta_threshold : float
        ``eta_seuil``.
    alpha : float, optional
        Gain of eq. (2.3) in the random phase (default the offline run's).
    rate_hz : float
        Export rate.

    Returns
    -------
    Result
        Method ``"adaptive"``; ``params["switch_time_s"]`` is when the random phase began.
    """
    if not t_lim >= 0:
        raise InputError(f"must be >= 0 s (got {t_lim})", field="t_lim")
    if not eta_threshold >= 0:
        raise InputError(f"must be >= 0 (got {eta_threshold})", field="eta_threshold")
    start = time.perf_counter()
    rates, params = _offline(problem, offline)
    gain = params.alpha if alpha is None else float(alpha)
    rec, switch_time = _simulate(problem, rates, params, initial_psi_offset, switch=True,
                                 eta_threshold=eta_threshold, t_lim=t_lim, seed=seed, alpha=gain)
    info = {"dt": params.dt, "t_lim": t_lim, "seed": seed, "initial_psi_offset": initial_psi_offset,
            "eta_threshold": eta_threshold, "alpha": gain, "switch_time_s": switch_time,
            "offline": params.to_dict()}
    message = (f"replay until {switch_time:.3f} s (eta {rec['eta'][int(round(switch_time / params.dt))]:.4f}), "
               f"random targets for {len(rec['rate']) * params.dt - switch_time:.3f} s: eta -> {rec['eta'][-1]:.4f}")
    return _package(problem, rec, "adaptive", info, message, time.perf_counter() - start, rate_hz)
