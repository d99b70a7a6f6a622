"""Peer comparison: the same discretised reorientation solved by reorient and by rockit.

rockit (PyPI ``rockit-meco``, KU Leuven's MECO group) is the CasADi-based optimal-control
toolkit a user would otherwise pick. :func:`rockit_ocp` writes our problem in rockit's terms,
from the :class:`~ocp.problem.ReorientationProblem` itself (not from our NLP):

- states ``q`` (4), ``theta`` (j), ``dtheta`` (j); control ``ddtheta`` (j), constant per interval;
  free final time (or the fixed one);
- dynamics from the same :func:`~ocp.model.dynamics.momentum_model` (``qdot``) and joint integrators;
- the objective ``time T + energy int |dtheta|^2 + acceleration int |ddtheta|^2`` with the
  problem's weights; rockit's ``integral`` uses the collocation quadrature, as ours does;
- the start state, the end shape and rest, and the terminal attitude as the 3 equations of
  :mod:`ocp.transcription.nlp` (vector part of ``conj(q_target) q(T)``);
- speed, acceleration and (tightened, :data:`~ocp.transcription.nlp.RANGE_MARGIN`) position limits and the loose
  quaternion box at every mesh and collocation point, and the exact position rows between the
  points (written with ``ocp.next``);
- ``DirectCollocation(N, degree=3, scheme="radau")`` on a uniform grid, our per-row variable
  scales, and our start: the first warm start of :func:`~ocp.warmstart.make_guesses` sampled at the
  same mesh and collocation points (within 1e-12), the same duration guess;
- the same IPOPT options (``tol``, ``max_iter``, print level 0); rockit's side also asks CasADi
  to record the solver's wall time (``record_time``), which is how its solve time is measured.

So both sides hand IPOPT the same variables, the same start and the same feasible set: the
same discretised problem. What we could not make identical changes IPOPT's path, not the problem:

- rockit passes every bound (start and end values, limits, the duration's range) to IPOPT as
  a constraint row (CasADi's ``Opti`` does); ours are bounds on the variables. On
  ``planar3-flip`` at N = 40 that is 2343 rows against our 1283, for the same 1369 variables.
  IPOPT also moves a start that sits on a bound (a rate at its limit) inside it, but not one
  that sits on a constraint row;
- rockit writes a collocation equation as ``x'(tau_j) - f = 0`` (divided by a scale), ours as
  ``h x'(tau_j) - h f = 0`` divided by the same per-row scale: the rows differ by the factor h;
- the variables and rows come in a different order (only round-off in the linear algebra).

IPOPT is not invariant to these, so the iterates and iteration counts differ. When both reach
the same local optimum the solutions agree to IPOPT's tolerance (``planar3-flip`` at N = 40:
durations within 1e-13 relative). On finer meshes there are many nearby bang-bang optima, and
the two paths can end at different ones (``results/peers.md`` gives the ratio of durations).

:func:`compare_peers` times both in one process, alternating which goes first, and verifies both
solutions with the same independent re-simulation (:func:`~ocp.check.verify.verify`).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

import casadi as ca
import numpy as np

from ocp.model.collision import capsule_pairs
from ocp.model.dynamics import momentum_model
from ocp.errors import InputError
from ocp.warmstart.guess import Guess, guess_to_w
from ocp.transcription.nlp import NLP, Q_BOUND, RANGE_MARGIN, build_nlp  # Q_BOUND: the loose quaternion box
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.plan.result import Result
from ocp.solver.ipopt import describe_status, ipopt_options
from ocp.solver.solve import NLPSolution, SolverSettings, coarse_nodes, refined_nodes, solve_nlp, verified_result
from ocp.transcription import make_transcription
from ocp.warmstart import make_guesses

__all__ = ["PEER_SCENARIOS", "MISSING_ROCKIT", "StartPoint", "PeerRun", "PeerComparison", "require_rockit",
           "start_point", "default_nodes", "rockit_ocp", "run_ours", "run_rockit", "compare_peers", "peers_table",
           "run_peers"]

PEER_SCENARIOS = ("planar3-flip", "planar3-flip-limited")
MISSING_ROCKIT = "comparing with rockit needs the optional 'peers' extra: pip install 'reorient[peers]'"
DEGREE = 3
# Default meshes above this are left out: rockit's side grows faster than linearly with N (about
# 7 minutes at N = 332 on 2 cores, against 36 s for ours), and the bench has to finish.
MAX_PEER_NODES = 400

Progress = Callable[[str], None]


def require_rockit() -> ModuleType:
    """The ``rockit`` module, or an :class:`InputError` naming the fix when it is missing."""
    try:
        import rockit
    except ImportError:
        raise InputError(MISSING_ROCKIT, field="--peers") from None
    return rockit


@dataclass(frozen=True)
class StartPoint:
    """The common start of both solvers: our warm start on the N-interval Radau mesh.

    Attributes
    ----------
    guess : Guess
        The warm start (the first of :func:`~ocp.warmstart.make_guesses`).
    nlp : NLP
        Our NLP at this mesh (its layout packs and samples both sides' solutions).
    duration : float
        The duration guess T0 (s).
    states : ndarray, shape (nx, N + 1)
        At the mesh points ``k T0 / N``.
    stages : ndarray, shape (nx, 3, N)
        At the Radau collocation points of each interval.
    controls : ndarray, shape (nu, N)
    """

    guess: Guess
    nlp: NLP
    duration: float
    states: np.ndarray
    stages: np.ndarray
    controls: np.ndarray

    @property
    def n_intervals(self) -> int:
        return self.nlp.n_intervals


def _check_supported(problem: ReorientationProblem) -> None:
    if problem.control != "acceleration":
        raise InputError("the rockit comparison covers acceleration control only", field="control")
    if np.any(problem.wrap):
        raise InputError("the rockit comparison does not cover wrapping joints", field="wrap")
    if len(capsule_pairs(problem.robot)):
        raise InputError("the rockit comparison does not cover self-collision constraints (a robot with capsules)",
                         field="robot")


def start_point(problem: ReorientationProblem, guess: Guess, n_intervals: int) -> StartPoint:
    """Sample ``guess`` onto the ``n_intervals`` mesh exactly as :func:`~ocp.solver.solve.solve` would."""
    _check_supported(problem)
    nlp = build_nlp(problem, make_transcription("radau", DEGREE), n_intervals)
    w0 = guess_to_w(nlp, guess)
    duration, states, stages, controls = nlp.unpack(w0)
    return StartPoint(guess, nlp, duration, states, stages, controls)


def default_nodes(guess: Guess, settings: SolverSettings | None = None) -> list[int]:
    """The meshes :func:`~ocp.solver.solve.solve` uses from ``guess``: ``[coarse]`` or ``[coarse, refined]``.

    Coarse: about 4 intervals per joint stroke (``coarse_nodes``), its first IPOPT run;
    refined: the multiple of it nearest ``duration / interval_s``, its second.
    """
    settings = settings or SolverSettings()
    n0 = coarse_nodes(guess, settings)   # the solver's own rules, so the two never drift apart
    refined = refined_nodes(guess.duration, n0, settings)
    return [n0] + ([refined] if refined > n0 else [])


@dataclass
class RockitOcp:
    """A rockit ``Ocp`` of a reorientation, with its signals (for sampling the solution)."""

    ocp: Any
    q: ca.MX
    theta: ca.MX
    dtheta: ca.MX
    ddtheta: ca.MX
    n_intervals: int


def _ipopt_options(settings: SolverSettings) -> dict[str, Any]:
    """The options :func:`~ocp.solver.solve.solve_nlp` gives IPOPT (``record_time``: rockit's solve time)."""
    # the same options, linear solver and ordering as ours (ocp.solver.ipopt)
    opts = ipopt_options(settings.max_iter, settings.tol, False, settings.linear_solver, settings.ipopt)
    opts["record_time"] = True
    return opts


def rockit_ocp(problem: ReorientationProblem, start: StartPoint, settings: SolverSettings | None = None) -> RockitOcp:
    """Write ``problem`` as a rockit ``Ocp`` on ``start``'s mesh, started from ``start``.

    The formulation is spelled out in the module docstring. The start enters through
    ``set_initial`` with a piecewise-linear interpolant in time through the start's mesh and
    collocation values, which rockit evaluates at its own mesh and collocation points (rockit
    0.6.7's ``set_initial`` with per-grid-point values fails for ``DirectCollocation`` states,
    and would put the interval's first value at every collocation point).
    """
    rockit = require_rockit()
    _check_supported(problem)
    settings = settings or SolverSettings()
    peer = _declare(rockit, problem, start)
    _boundary_rows(peer, problem)
    lo, hi = _tightened_range(problem.limits.position)
    _point_limits(peer, problem.limits, lo, hi)
    _between_points(peer, lo, hi)
    ocp = peer.ocp
    if not problem.is_fixed_duration:
        t_lo, t_hi = problem.duration_bounds
        ocp.subject_to(t_lo <= (ocp.T <= t_hi))
    ocp.add_objective(_objective(peer, problem))
    ocp.method(rockit.DirectCollocation(N=peer.n_intervals, degree=DEGREE, scheme="radau"))
    ocp.solver("ipopt", _ipopt_options(settings))
    _set_start(peer, start)
    return peer


def _declare(rockit: ModuleType, problem: ReorientationProblem, start: StartPoint) -> RockitOcp:
    """The ``Ocp`` (free final time from the start's duration, or the fixed one), its states and
    control with our scales, and the dynamics."""
    j = problem.n_joints
    sx, su = start.nlp.layout.sx, start.nlp.layout.su[:j]
    free = not problem.is_fixed_duration
    ocp = rockit.Ocp(T=rockit.FreeTime(start.duration) if free else problem.duration)
    q = ocp.state(4, scale=ca.DM(sx[0:4]))
    theta = ocp.state(j, scale=ca.DM(sx[4:4 + j]))
    dtheta = ocp.state(j, scale=ca.DM(sx[4 + j:4 + 2 * j]))
    ddtheta = ocp.control(j, scale=ca.DM(su))
    ocp.set_der(q, momentum_model(problem.robot).qdot(q, theta, dtheta))
    ocp.set_der(theta, dtheta)
    ocp.set_der(dtheta, ddtheta)
    return RockitOcp(ocp, q, theta, dtheta, ddtheta, start.n_intervals)


def _boundary_rows(peer: RockitOcp, problem: ReorientationProblem) -> None:
    """The start state, rest in the start shape at the end, and the terminal attitude (3 equations)."""
    ocp, theta, dtheta = peer.ocp, peer.theta, peer.dtheta
    ocp.subject_to(ocp.at_t0(peer.q) == ca.DM(problem.initial_quaternion))
    ocp.subject_to(ocp.at_t0(theta) == ca.DM(problem.joint_start))
    ocp.subject_to(ocp.at_t0(dtheta) == 0)
    ocp.subject_to(ocp.at_tf(theta) == ca.DM(problem.joint_start))
    ocp.subject_to(ocp.at_tf(dtheta) == 0)
    q_end, target = ocp.at_tf(peer.q), problem.target_quaternion
    tw, tv = float(target[0]), ca.DM(target[1:])
    ocp.subject_to(tw * q_end[1:4] - q_end[0] * tv - ca.cross(tv, q_end[1:4]) == 0)


def _tightened_range(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint ranges ``lo, hi`` (j,) tightened by :data:`RANGE_MARGIN` of their width, as ours."""
    width = pos[:, 1] - pos[:, 0]
    margin = np.where(np.isfinite(width), RANGE_MARGIN * width, 0.0)
    return pos[:, 0] + margin, pos[:, 1] - margin


def _point_limits(peer: RockitOcp, lim: Limits, lo: np.ndarray, hi: np.ndarray) -> None:
    """The quaternion box, speed and position limits at every mesh and every collocation point, as
    ours, and the acceleration limits on every interval."""
    ocp, theta, dtheta, ddtheta = peer.ocp, peer.theta, peer.dtheta, peer.ddtheta
    j = len(lo)
    for grid in ("control", "integrator_roots"):
        ocp.subject_to(-Q_BOUND <= (peer.q <= Q_BOUND), grid=grid)
        for i in range(j):
            if np.isfinite(lim.velocity[i]):
                ocp.subject_to(-lim.velocity[i] <= (dtheta[i] <= lim.velocity[i]), grid=grid)
            if np.isfinite(lo[i]) and np.isfinite(hi[i]):
                ocp.subject_to(lo[i] <= (theta[i] <= hi[i]), grid=grid)
            elif np.isfinite(lo[i]):
                ocp.subject_to(theta[i] >= lo[i], grid=grid)
            elif np.isfinite(hi[i]):
                ocp.subject_to(theta[i] <= hi[i], grid=grid)
    for i in range(j):
        if np.isfinite(lim.acceleration[i]):
            # a control has N values: the row at t_f would repeat the last interval's
            ocp.subject_to(-lim.acceleration[i] <= (ddtheta[i] <= lim.acceleration[i]), include_last=False)


def _between_points(peer: RockitOcp, lo: np.ndarray, hi: np.ndarray) -> None:
    """Between the points: the exact quadratic position rows of ``ocp.transcription.nlp._range_rows``."""
    ocp, theta, dtheta = peer.ocp, peer.theta, peer.dtheta
    h = ocp.T / peer.n_intervals
    for i in range(len(lo)):
        mid = theta[i] + dtheta[i] * h / 2
        nxt = ocp.next(theta[i])
        if np.isfinite(hi[i]):
            ocp.subject_to((hi[i] - theta[i]) * (hi[i] - nxt) - ca.fmin(hi[i] - mid, 0) ** 2 >= 0, include_last=False)
        if np.isfinite(lo[i]):
            ocp.subject_to((theta[i] - lo[i]) * (nxt - lo[i]) - ca.fmin(mid - lo[i], 0) ** 2 >= 0, include_last=False)


def _objective(peer: RockitOcp, problem: ReorientationProblem):
    """``time T + energy int |dtheta|^2 + acceleration int |ddtheta|^2`` with the problem's weights."""
    ocp = peer.ocp
    weights = problem.objective
    cost = 0
    if not problem.is_fixed_duration and weights.get("time", 0.0) > 0:
        cost = weights["time"] * ocp.T
    if weights.get("energy", 0.0) > 0:
        cost = cost + weights["energy"] * ocp.integral(ca.sumsqr(peer.dtheta))
    if weights.get("acceleration", 0.0) > 0:
        cost = cost + weights["acceleration"] * ocp.integral(ca.sumsqr(peer.ddtheta))
    return cost


def _set_start(peer: RockitOcp, start: StartPoint) -> None:
    """The start: a piecewise-linear interpolant in time through its mesh and collocation values
    (states), and its controls."""
    ocp = peer.ocp
    times, values = _start_samples(start)
    guess = ca.interpolant("start", "linear", [times], values.ravel(order="F").tolist())(ocp.t)
    ocp.set_initial(ocp.x, guess)
    ocp.set_initial(peer.ddtheta, ca.DM(start.controls))


def _start_samples(start: StartPoint) -> tuple[np.ndarray, np.ndarray]:
    """Times (M,) and states (nx, M) of the start at every mesh and collocation point, in order.

    Radau's last collocation point is the interval's end, the next mesh point: kept once.
    """
    n, nx = start.n_intervals, start.states.shape[0]
    h = start.duration / n
    tau = start.nlp.transcription.tau
    inner = tau[:-1]
    local = np.concatenate([[0.0], inner])
    times = np.concatenate([((np.arange(n)[:, None] + local[None, :]) * h).ravel(), [start.duration]])
    per = np.concatenate([start.states[:, :n, None], start.stages[:, :len(inner), :].transpose(0, 2, 1)], axis=2)
    values = np.concatenate([per.reshape(nx, -1), start.states[:, n:]], axis=1)
    return times, values


@dataclass(frozen=True)
class PeerRun:
    """One timed solve by one side.

    Attributes
    ----------
    side : {"reorient", "rockit"}
    n_intervals : int
    build_s : float
        From problem construction to IPOPT ready: our ``build_nlp``, start sampling and
        ``nlpsol``; rockit's ``Ocp`` declarations, ``set_initial``, transcription and ``nlpsol``.
    solve_s : float
        The IPOPT call itself (function evaluations included).
    total_s : float
    status : str
        IPOPT's return status.
    iterations : int
    duration : float
        The duration T found (s).
    result : Result
        The solution sampled at the export rate and verified by re-simulation.
    w : ndarray, shape (n_w,)
        The solution as a decision vector of *our* NLP (:class:`ocp.transcription.nlp.Layout`).
    """

    side: str
    n_intervals: int
    build_s: float
    solve_s: float
    total_s: float
    status: str
    iterations: int
    duration: float
    result: Result
    w: np.ndarray

    @property
    def converged(self) -> bool:
        return self.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")

    @property
    def verified(self) -> bool:
        return self.result.success


def _verified_result(side: str, start: StartPoint, w: np.ndarray, status: str, iterations: int,
                     build_s: float, solve_s: float, settings: SolverSettings) -> Result:
    """Sample a solution vector ``w`` (our layout) at the export rate and verify it."""
    ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    sol = NLPSolution(nlp=start.nlp, w=w, success=ok, status=status, iterations=iterations, solve_time_s=solve_s,
                      stats={})
    params = {"nodes": start.n_intervals, "degree": DEGREE, "warm_start": start.guess.source,
              "scenario": start.nlp.problem.name}
    # one IPOPT run on a mesh not aligned with the export grid: judged, as solve judges such meshes,
    # by how well the samples follow the collocation polynomials (C1 Hermite replay)
    return verified_result(sol, replace(settings, interpolation="cubic"), side, params, iterations, build_s, solve_s)


def run_ours(problem: ReorientationProblem, start: StartPoint, settings: SolverSettings | None = None) -> PeerRun:
    """Our side: ``build_nlp`` + ``guess_to_w`` + one ``solve_nlp`` at ``start``'s mesh (no refinement)."""
    settings = settings or SolverSettings()
    started = time.perf_counter()
    nlp = build_nlp(problem, start.nlp.transcription, start.n_intervals)
    w0 = guess_to_w(nlp, start.guess)
    sol = solve_nlp(nlp, w0, settings)
    total = time.perf_counter() - started
    result = _verified_result("reorient", start, sol.w, sol.status, sol.iterations, total - sol.solve_time_s,
                              sol.solve_time_s, settings)
    return PeerRun("reorient", start.n_intervals, total - sol.solve_time_s, sol.solve_time_s, total, sol.status,
                   sol.iterations, result.duration, result, sol.w)


def run_rockit(problem: ReorientationProblem, start: StartPoint, settings: SolverSettings | None = None) -> PeerRun:
    """rockit's side: :func:`rockit_ocp` and ``ocp.solve()`` from the same start."""
    settings = settings or SolverSettings()
    require_rockit()
    started = time.perf_counter()
    formulation = rockit_ocp(problem, start, settings)
    ocp = formulation.ocp
    try:
        sol = ocp.solve()
    except RuntimeError:  # rockit (CasADi's Opti) raises when IPOPT does not converge
        sol = ocp.non_converged_solution
    total = time.perf_counter() - started
    stats = sol.stats
    solve_s = float(stats.get("t_wall_total", float("nan")))
    w = _rockit_to_w(formulation, sol, start)
    result = _verified_result("rockit", start, w, str(stats.get("return_status", "unknown")),
                              int(stats.get("iter_count", 0)), total - solve_s, solve_s, settings)
    return PeerRun("rockit", start.n_intervals, total - solve_s, solve_s, total, result.status,
                   result.iterations or 0, result.duration, result, w)


def _rockit_to_w(formulation: RockitOcp, sol, start: StartPoint) -> np.ndarray:
    """rockit's mesh, collocation and control values, packed in our layout (scaled ``w``)."""
    layout = start.nlp.layout
    n, ns = formulation.n_intervals, layout.n_stage
    x = ca.vertcat(formulation.q, formulation.theta, formulation.dtheta)
    states = np.asarray(sol.sample(x, grid="control")[1], float).reshape(n + 1, -1).T               # (nx, N+1)
    roots = np.asarray(sol.sample(x, grid="integrator_roots")[1], float).reshape(n, ns, -1)         # (N, ns, nx)
    controls = np.asarray(sol.sample(formulation.ddtheta, grid="control")[1], float).reshape(n + 1, -1)[:n].T
    duration = float(sol.value(formulation.ocp.T))
    return layout.pack(duration, states, roots.transpose(2, 1, 0), controls)


@dataclass(frozen=True)
class PeerComparison:
    """Both sides on one scenario: medians over the repeats, and the last run of each."""

    scenario: str
    n_intervals: int
    repeat: int
    ours: PeerRun
    rockit: PeerRun
    ours_times: tuple[float, float, float]       # median build, solve, total (s)
    rockit_times: tuple[float, float, float]

    @property
    def wall_ratio(self) -> float:
        """rockit's total wall time over ours."""
        return self.rockit_times[2] / self.ours_times[2]

    @property
    def duration_ratio(self) -> float:
        """rockit's duration T over ours."""
        return self.rockit.duration / self.ours.duration


def _medians(runs: list[PeerRun]) -> tuple[float, float, float]:
    return (statistics.median(r.build_s for r in runs), statistics.median(r.solve_s for r in runs),
            statistics.median(r.total_s for r in runs))


def compare_peers(problem: ReorientationProblem, n_intervals: int, repeat: int = 1,
                  settings: SolverSettings | None = None, progress: Progress | None = None,
                  guess: Guess | None = None) -> PeerComparison:
    """Solve ``problem`` with reorient and with rockit, side by side, ``repeat`` times each.

    Parameters
    ----------
    n_intervals : int
        Mesh intervals N of both.
    repeat : int
        Runs per side; they alternate (ours first on odd runs, rockit first on even ones) and
        the times reported are medians.
    guess : Guess, optional
        The common warm start (default: the first of :func:`~ocp.warmstart.make_guesses`).
    """
    require_rockit()
    _check_supported(problem)
    settings = settings or SolverSettings()
    say = progress or (lambda line: None)
    if not (isinstance(repeat, int) and repeat >= 1):
        raise InputError(f"must be an integer >= 1 (got {repeat!r})", field="repeat")
    n = int(n_intervals)
    if n < 2:
        raise InputError(f"must be an integer >= 2 (got {n})", field="nodes")
    guess = guess or make_guesses(problem, "auto", settings.seed)[0]
    start = start_point(problem, guess, n)
    ours: list[PeerRun] = []
    peer: list[PeerRun] = []
    for k in range(repeat):
        order = ("reorient", "rockit") if k % 2 == 0 else ("rockit", "reorient")
        for side in order:
            run = run_ours(problem, start, settings) if side == "reorient" else run_rockit(problem, start, settings)
            (ours if side == "reorient" else peer).append(run)
            say(f"peers: {problem.name} N={n} run {k + 1}/{repeat} {side}: {describe_status(run.status)} after "
                f"{run.iterations} iterations, T = {run.duration:.6g} s, build {run.build_s:.2f} s, "
                f"solve {run.solve_s:.2f} s")
    return PeerComparison(problem.name, n, repeat, ours[-1], peer[-1], _medians(ours), _medians(peer))


COLUMNS = ("scenario", "N", "ours build s", "ours solve s", "ours total s", "rockit build s", "rockit solve s",
           "rockit total s", "wall ratio rockit/ours", "T ours s", "T rockit s", "T ratio rockit/ours",
           "iterations ours", "iterations rockit", "ms/iteration ours", "ms/iteration rockit", "verified ours",
           "verified rockit")


def _row(c: PeerComparison) -> list[str]:
    def per_iteration(solve_s: float, run: PeerRun) -> str:
        return f"{1e3 * solve_s / run.iterations:.0f}" if run.iterations else "-"

    def verified(run: PeerRun) -> str:
        if run.verified:
            return "yes"
        return "NO: " + ("; ".join(run.result.verification.reasons) if run.converged else run.result.message)
    return [c.scenario, str(c.n_intervals), *(f"{v:.2f}" for v in c.ours_times), *(f"{v:.2f}" for v in c.rockit_times),
            f"{c.wall_ratio:.1f}", f"{c.ours.duration:.6f}", f"{c.rockit.duration:.6f}", f"{c.duration_ratio:.6f}",
            str(c.ours.iterations), str(c.rockit.iterations), per_iteration(c.ours_times[1], c.ours),
            per_iteration(c.rockit_times[1], c.rockit), verified(c.ours), verified(c.rockit)]


def peers_table(comparisons: list[PeerComparison]) -> str:
    """Markdown table, one row per scenario."""
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    return head + "".join("| " + " | ".join(_row(c)) + " |\n" for c in comparisons)


def run_peers(scenarios: list[str] | None, repeat: int, nodes: list[int] | None, out: Path, progress: Progress) -> int:
    """``reorient bench --peers``: compare, print and write the table.

    Each scenario runs at every N in ``nodes``, by default at :func:`default_nodes` of its
    warm start (the meshes ``reorient solve`` uses; a refined one only up to
    :data:`MAX_PEER_NODES` intervals). Returns exit code 1 if IPOPT failed on either side
    (a coarse mesh's solution need not verify: ``reorient solve`` refines it).
    """
    require_rockit()
    from importlib.metadata import PackageNotFoundError, version

    from ocp.tools.bench import machine_description
    from ocp.problem.scenario import load_scenario
    settings = SolverSettings()
    comparisons, skipped = [], []
    for name in scenarios or PEER_SCENARIOS:
        problem = load_scenario(name)
        _check_supported(problem)
        guess = make_guesses(problem, "auto", settings.seed)[0]
        meshes = nodes or default_nodes(guess, settings)
        if not nodes:
            skipped += [f"{name} at N = {n}" for n in meshes[1:] if n > MAX_PEER_NODES]
            meshes = [meshes[0]] + [n for n in meshes[1:] if n <= MAX_PEER_NODES]
        comparisons += [compare_peers(problem, n, repeat, settings, progress, guess) for n in meshes]
    table = peers_table(comparisons)
    print(table)
    command = "reorient bench --peers" + (f" --repeat {repeat}" if repeat > 1 else "") + \
        (f" --nodes {','.join(map(str, nodes))}" if nodes else "") + \
        (f" --scenarios {' '.join(scenarios)}" if scenarios else "")
    try:
        rockit_version = version("rockit-meco")
    except PackageNotFoundError:  # importable from a source tree, not installed
        rockit_version = "(source tree)"
    note = (f"Generated by `{command}` on a {machine_description()}, CasADi {ca.__version__}, rockit {rockit_version}. "
            f"Both sides solve the same discretised problem (Radau collocation, degree {DEGREE}, N intervals) "
            "from the same warm start, one IPOPT run each, in one process, alternating; times are medians of "
            f"{repeat} run(s) per side. N is the coarse mesh `reorient solve` starts from and the mesh it "
            f"refines to, up to {MAX_PEER_NODES} intervals"
            + (f" (left out: {', '.join(skipped)}, too slow for rockit's side)" if skipped else "")
            + "; a coarse mesh's plan need not verify (`reorient solve` refines it). Build = problem construction to IPOPT ready, solve = the IPOPT call; ratios are rockit's over ours; "
            "verified = the same independent re-simulation as `reorient solve` (0.01 deg). `ocp/tools/peers.py` says "
            "what differs between the two formulations.\n\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# reorient vs rockit\n\n" + note + table, encoding="utf-8")
    return 0 if all(c.ours.converged and c.rockit.converged for c in comparisons) else 1
