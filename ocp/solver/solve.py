"""Solving a :class:`~ocp.problem.ReorientationProblem`: guess, IPOPT, mesh refinement, verification.

``solve(problem)`` is the one entry point. It checks that the target is structurally reachable,
asks the warm-start registry (:mod:`ocp.warmstart`) for initial guesses, solves on a coarse mesh, refines the mesh to the solution's duration, and
verifies the exported samples by independent re-simulation, refining again while the
collocation error is what fails.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ocp.transcription.derivatives import assembled_options, cached_interval_derivatives
from ocp.errors import InputError
from ocp.solver.ipopt import (Ipopt, ProgressCallback, describe_status, evaluation_time, ipopt_options,
                              linear_solver_options, pick_linear_solver)
from ocp.warmstart.guess import Guess, guess_from_arrays, guess_to_w, wrap_turns_of
from ocp.model.inverse_dynamics import joint_torques
from ocp.transcription.nlp import NLP, WorkingTorques, build_nlp, sample_mesh
from ocp.problem import BIG_ROBOT_JOINTS, ReorientationProblem
from ocp.solver.resolve import WARM_IPOPT, WorkingSets, same_mesh_start
from ocp.check.reachability import check_reachable
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.transcription.separation import WorkingPairs
from ocp.check.simulate import INTERPOLATIONS
from ocp.transcription import make_transcription
from ocp.check.verify import DEFAULT_TOLERANCE_DEG, VerifySettings, verify
from ocp.warmstart import make_guesses

__all__ = ["SolverSettings", "solve", "solve_nlp", "screen", "Screening", "sample_solution", "verified_result", "coarse_nodes",
           "refined_nodes", "export_grid", "evaluation_time", "pick_linear_solver", "linear_solver_options",
           "NLPSolution", "describe_status", "check_controller_exact", "BIG_COARSE_MIN"]

Progress = Callable[[str], None]

POLISH_MAX_NODES = 400  # see SolverSettings.polish
WARM_MIN_ITER = 100
"""Iterations a re-solve from a solution and its multipliers (:mod:`ocp.solver.resolve`) may take at
least; at most it may take as many as the solve it follows, and then the planner starts over."""

BIG_COARSE_MIN = 24
"""Big robots (:data:`ocp.problem.BIG_ROBOT_JOINTS`, whose docstring lists every difference) are
solved differently from the small ones, whose benchmarks the defaults were tuned with. Here:

* the runs that start from a warm start rather than a solution use IPOPT's adaptive barrier
  update (``mu_strategy adaptive``, unless ``SolverSettings.ipopt`` sets ``mu_strategy``).
  Measured on solo12-righting (24 intervals, 20 capsule pairs): 196 iterations to T = 1.163 s
  instead of 325 to 1.199 s with the monotone default;
* the coarse mesh has about 2 intervals per joint stroke, at least this many, instead of 4
  (:func:`coarse_nodes`): solo12-righting's 7-loop warm start (15 strokes) gets 30 intervals
  instead of 60, at about 0.5 s per iteration instead of 1.2 s;
* with ``controller_exact`` there is no refined mesh: the controller-exact solve follows the
  coarse one directly (it re-meshes anyway);
* at a fixed duration the acceleration regulariser is scaled (:func:`_fixed_time_objective`)."""


@dataclass(frozen=True)
class SolverSettings:
    """How to solve (not what): transcription, mesh, IPOPT options, verification.

    Attributes
    ----------
    transcription : str
        ``radau`` (default), ``legendre`` or ``trapezoidal``.
    degree : int
        Collocation degree (default 3).
    nodes : int or None
        Number of mesh intervals; None picks it from the duration (``interval_s``) and refines.
    interval_s : float
        Target interval length (s) when ``nodes`` is None.
    min_nodes, max_nodes : int
    max_refinements : int
        Mesh refinements allowed when verification fails on the attitude error.
    tolerance_deg : float
        Final attitude error counted as success.
    rate_hz : float
        Export (controller) sample rate.
    interpolation : {"linear", "cubic", "quintic"}
        What the robot's controller does between samples (:data:`ocp.check.simulate.INTERPOLATIONS`):
        ``linear`` (default) interpolates the rates linearly, as a velocity-controlled motor at
        the export rate does; ``cubic`` follows the C1 Hermite through angles and rates;
        ``quintic`` the C2 Hermite through angles, rates and accelerations (needs jerk control).
        Verification replays the samples the same way.
    controller_exact : bool
        Make the export exact under ``interpolation`` (default True): the plan is re-solved on a
        mesh aligned with the export grid, the duration rounded up to whole samples, so that
        each joint's motion between two samples is one polynomial piece the interpolation
        reproduces (constant accelerations for ``linear``). The summary reports its cost
        (``params["controller_exact"]``). ``linear`` needs acceleration control (jerk control
        makes the rates quadratic between samples).
    time_margin : float
        Extra duration (fraction of the optimum) of the controller-exact plan of a free-duration
        problem before it is rounded up to whole samples: 0 by default (when the aligned mesh's own
        minimum time does not fit in the rounded duration, it is solved again with
        :data:`ALIGN_RETRY_MARGIN`); more leaves a closed-loop controller room to correct model
        errors (:mod:`ocp.execute.track`: the re-plans keep the end time), at that cost in duration.
    max_iter : int
    tol : float
        IPOPT ``tol``.
    ipopt : mapping
        Extra IPOPT options, passed through (``{"linear_solver": "ma57"}``, ...).
    verbose : bool
        Show IPOPT's own log instead of the compact progress line.
    seed : int
        Seed of any randomised guess.
    derivatives : {"assembled", "casadi"}
        ``assembled`` (default): the constraint Jacobian and Lagrangian Hessian are summed from
        per-interval blocks (:mod:`ocp.transcription.derivatives`); ``casadi``: CasADi differentiates the
        whole NLP graph (the reference; same numbers, slower).
    compile : {"auto", "always", "never"}
        Compile the per-interval derivative functions to C (cached on disk, :mod:`ocp.transcription.compiled`).
        ``auto``: when a C compiler is found, unless the environment variable
        ``REORIENT_COMPILE`` says ``never``; ``always``: fail without a compiler.
    linear_solver : str
        IPOPT's linear solver; ``auto`` picks HSL's MA57 when an HSL library is installed
        (``libhsl``/``libcoinhsl``), else MUMPS (with its QAMD ordering,
        ``mumps_pivot_order = 6``, unless ``ipopt`` sets another).
    refine_mu_init : float or None
        IPOPT ``mu_init`` for the runs that start from a previous solution (mesh refinement,
        controller-exact): the start is nearly optimal, and the default 0.1 would push it back
        into the interior first. Measured: 38 -> 22 iterations on planar3-flip, 84 -> 42 on
        spatial4-flip, same durations to 0.03 %. None: IPOPT's default.
    polish : {"auto", "always", "never"}
        When the warm start is a solved gait transcription (:mod:`ocp.warmstart.gaitplan`): re-solve it as
        the rest-to-rest NLP on the fitted mesh, and keep the better verified plan. ``auto``: when
        that mesh has at most :data:`POLISH_MAX_NODES` intervals (or the plan does not verify).
    """

    transcription: str = "radau"
    degree: int = 3
    nodes: int | None = None
    interval_s: float = 0.05
    min_nodes: int = 40
    max_nodes: int = 2000
    max_refinements: int = 3
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG
    rate_hz: float = 125.0
    interpolation: str = "linear"
    controller_exact: bool = True
    time_margin: float = 0.0
    max_iter: int = 3000
    tol: float = 1e-8
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    verbose: bool = False
    seed: int = 0
    derivatives: str = "assembled"
    compile: str = "auto"
    linear_solver: str = "auto"
    refine_mu_init: float | None = 1e-3
    polish: str = "auto"

    @property
    def verify_settings(self) -> VerifySettings:
        """How verification judges the plans of these settings (tolerance, controller interpolation)."""
        return VerifySettings(tolerance_deg=self.tolerance_deg, interpolation=self.interpolation)

    def __post_init__(self) -> None:
        make_transcription(self.transcription, self.degree)  # validates both
        if self.derivatives not in ("assembled", "casadi"):
            raise InputError(f"must be assembled or casadi (got {self.derivatives!r})", field="derivatives")
        if self.compile not in ("auto", "always", "never"):
            raise InputError(f"must be auto, always or never (got {self.compile!r})", field="compile")
        if self.nodes is not None and not (isinstance(self.nodes, int) and self.nodes >= 2):
            raise InputError(f"must be an integer >= 2 (got {self.nodes!r})", field="nodes")
        if not self.rate_hz > 0:
            raise InputError(f"must be > 0 Hz (got {self.rate_hz})", field="rate")
        if not self.tolerance_deg > 0:
            raise InputError(f"must be > 0 deg (got {self.tolerance_deg})", field="tolerance")
        if self.polish not in ("auto", "always", "never"):
            raise InputError(f"must be auto, always or never (got {self.polish!r})", field="polish")
        if not (math.isfinite(self.time_margin) and 0.0 <= self.time_margin < 1.0):
            raise InputError(f"must be in [0, 1) (got {self.time_margin})", field="time_margin")
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(f"must be one of {', '.join(INTERPOLATIONS)} (got {self.interpolation!r})",
                             field="interpolation")


@dataclass(frozen=True)
class NLPSolution:
    """One IPOPT run: the solution vector, its status and IPOPT's statistics."""

    nlp: NLP
    w: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    stats: dict
    setup_time_s: float = 0.0   # derivative functions (compiling or loading them) and IPOPT's setup
    lam_x: np.ndarray | None = None   # IPOPT's bound multipliers (w's size), for a warm start
    lam_g: np.ndarray | None = None   # its constraint multipliers (g's size)

    @property
    def duration(self) -> float:
        """The duration T of this solution (s)."""
        return self.nlp.unpack(self.w)[0]

    @property
    def problem(self) -> ReorientationProblem:
        return self.nlp.problem

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """:func:`sample_solution` of this solution."""
        return sample_solution(self, times)

    def objective_terms(self) -> dict[str, float]:
        """Values of the objective terms ``time, energy, acceleration, jerk``."""
        terms = np.asarray(self.nlp.terms(self.w)).ravel()
        return dict(zip(("time", "energy", "acceleration", "jerk"), map(float, terms)))


def solve_nlp(nlp: NLP, w0: np.ndarray, settings: SolverSettings, progress: Progress | None = None,
              label: str = "", multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> NLPSolution:
    """Run IPOPT (:mod:`ocp.solver.ipopt`) on ``nlp`` from ``w0`` (and from the multipliers
    ``(lam_x, lam_g)`` when given: pair them with ``warm_start_init_point``, :data:`ocp.solver.resolve.WARM_IPOPT`)."""
    opts = ipopt_options(settings.max_iter, settings.tol, settings.verbose, settings.linear_solver)
    if progress is not None and not settings.verbose:
        n_eq = int(np.sum(nlp.lbg == nlp.ubg))
        opts["iteration_callback"] = ProgressCallback(nlp.layout.size, len(nlp.lbg), n_eq, progress, label)
    setup_started = time.perf_counter()
    notes = {"derivatives": "CasADi AD of the NLP graph", "derivatives_source": "CasADi AD"}
    if settings.derivatives == "assembled":
        derivs = cached_interval_derivatives(nlp.interval, settings.compile)
        opts.update(assembled_options(nlp, nlp.interval, derivs))
        notes = {"derivatives": f"assembled per interval, {derivs.note}", "derivatives_source": derivs.source}
    opts.update({f"ipopt.{k}": v for k, v in settings.ipopt.items()})
    solver = Ipopt("reorient", nlp.nlp, opts, notes)
    setup = time.perf_counter() - setup_started
    lam_x0, lam_g0 = (None, None) if multipliers is None else multipliers
    run = solver(w0, nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg, lam_x0=lam_x0, lam_g0=lam_g0)
    return NLPSolution(nlp=nlp, w=run.x, success=run.success, status=run.status, iterations=run.iterations,
                       solve_time_s=run.solve_time_s, stats=run.stats, setup_time_s=setup, lam_x=run.lam_x,
                       lam_g=run.lam_g)


def export_grid(duration: float, rate_hz: float) -> np.ndarray:
    """Sample times (M,): every ``1 / rate_hz`` from 0, and ``duration`` itself last."""
    n = int(math.floor(duration * rate_hz + 1e-9))
    t = np.arange(n + 1) / rate_hz
    if duration - t[-1] > 1e-9:
        t = np.append(t, duration)
    t[-1] = duration
    return t


def sample_solution(solution: NLPSolution, times: np.ndarray) -> tuple[np.ndarray, ...]:
    """Evaluate the collocation polynomials at ``times`` (M,).

    Returns ``quaternion (M, 4), theta, dtheta, ddtheta (M, j)``.
    """
    nlp = solution.nlp
    duration, states, stages, controls = nlp.unpack(solution.w)
    return sample_mesh(nlp.transcription, nlp.dynamics, nlp.problem.control, duration, states, stages, controls, times)


def _guess_from_solution(solution: NLPSolution, samples: int = 2000) -> Guess:
    duration = solution.duration
    t = np.linspace(0.0, duration, samples)
    q, th, dth, ddth = sample_solution(solution, t)
    return guess_from_arrays(t, q, th, dth, ddth, "previous solution")


def solve(problem: ReorientationProblem, settings: SolverSettings | None = None,
          guess: str | Path | Guess = "auto", progress: Progress | None = None) -> Result:
    """Plan ``problem``: an optimal, verified joint trajectory.

    Parameters
    ----------
    problem : ReorientationProblem
    settings : SolverSettings, optional
    guess : str, path or Guess
        ``auto``, a warm-start family (:func:`ocp.warmstart.family_names`), a ``trajectory.csv``
        path, or a :class:`~ocp.warmstart.guess.Guess` (see :func:`ocp.warmstart.make_guesses`).
    progress : callable, optional
        Receives one line per report (IPOPT iterations, mesh refinements).

    Returns
    -------
    Result
        Verified (``result.verification``); ``result.success`` says whether it converged and
        verified. Structural impossibilities raise :class:`~ocp.check.reachability.UnreachableError`.
    """
    settings = settings or SolverSettings()
    result = replace(_solve(problem, settings, guess, progress), problem=problem)   # the problem asked, not a re-solve's
    started = time.perf_counter()
    result.params["bound"] = _bound_of(problem, result, progress)
    result.params["bound_time_s"] = time.perf_counter() - started
    return result


def _bound_of(problem: ReorientationProblem, result: Result, progress: Progress | None) -> dict:
    """The lower bound and gap of a time-optimal plan (:func:`ocp.solver.bound.plan_bound`)."""
    from ocp.solver.bound import plan_bound

    if problem.objective.get("time", 0.0) <= 0 or problem.is_fixed_duration:
        return {"lower_bound_s": None, "lower_bound_kind": None, "optimality_gap": None,
                "lower_bound_note": "no bound: the duration is not minimised"}
    return plan_bound(problem, result.duration, progress)


def _solve(problem: ReorientationProblem, settings: SolverSettings, guess: str | Path | Guess,
           progress: Progress | None) -> Result:
    say = progress or (lambda line: None)
    check_controller_exact(problem, settings)
    check_reachable(problem, settings.tolerance_deg)
    final = settings
    # until the plan is final (aligned with the export grid), judge and refine it by how well its
    # samples follow its own polynomials (C1 Hermite), not by what a controller would make of them:
    # a finer mesh cannot fix what interpolation does between samples
    settings = replace(settings, interpolation="cubic")
    transcription = make_transcription(settings.transcription, settings.degree)
    started = time.perf_counter()
    guesses = make_guesses(problem, guess, settings.seed, progress)
    working = WorkingPairs(problem)     # capsule pairs with separating planes (ocp/transcription/separation.py)
    torques = WorkingTorques(problem)   # joints with torque rows (ocp/transcription/nlp.py)
    for candidate in guesses:
        working.extend(candidate.theta)
        torques.extend(candidate.theta, candidate.dtheta, candidate.ddtheta)
    guess_time = time.perf_counter() - started

    build_time, solve_time, iterations = 0.0, 0.0, 0
    history: list[dict[str, Any]] = []

    def run(n: int, start: Guess, duration: float | None, label: str, fixed: float | None = None,
            turns: np.ndarray | None = None, fractions: tuple[float, ...] = (),
            warm: tuple[NLPSolution, WorkingSets] | None = None,
            carried: np.ndarray | None = None) -> NLPSolution:
        """Solve on ``n`` intervals from ``start`` (or, with ``warm``, from that solution of an NLP on
        the same mesh with smaller working sets and its multipliers: :mod:`ocp.solver.resolve`). The
        working sets grow with what the solution brings near; solve again on this mesh while the
        solution breaks a new pair's margin or a torque limit of a joint without rows.

        ``carried``: the working pairs this solve gives planes (a mask over the checked pairs;
        default every working pair). The controller-exact solve carries only those near the plan
        it re-meshes (:meth:`WorkingPairs.near`): on astronaut-turn 14 of 44 pairs, 29
        iterations and 13 s where all of them took 44 and 26 s, to the same plan. A working pair
        left out that its solution brings near counts as a new one."""
        nonlocal build_time, solve_time, iterations
        prob = problem if fixed is None else problem.replace(duration=fixed, objective=_fixed_time_objective(problem))
        if turns is None:
            turns = wrap_turns_of(start, problem.joint_start, problem.wrap)
        carry = working.active.copy() if carried is None else carried & working.active
        sets = WorkingSets(carry, torques.joints.copy())
        nlp = build_nlp(prob, transcription, n, turns, pairs=working.checked.select(carry),
                        torque_joints=torques.joints, torque_fractions=fractions)
        build_time += nlp.build_time_s
        multipliers = None
        run_settings = settings
        if warm is not None:
            # the same mesh, grown working sets: the solution and its multipliers carry over exactly;
            # at most as many iterations as the solve it follows (at least WARM_MIN_ITER)
            before, before_sets = warm
            ws = same_mesh_start(before.nlp, before.w, before.lam_x, before.lam_g, before_sets, nlp, sets,
                                 transcription.n_stage + 1 + len(fractions))
            w0, multipliers = ws.w, (ws.lam_x, ws.lam_g)
            run_settings = replace(settings, ipopt={**WARM_IPOPT, **settings.ipopt},
                                   max_iter=min(settings.max_iter, max(WARM_MIN_ITER, before.iterations)))
        else:
            w0 = guess_to_w(nlp, start, duration)
            if duration is not None and settings.refine_mu_init is not None and "mu_init" not in settings.ipopt:
                # warm-started from a solution: start with a small barrier parameter
                run_settings = replace(settings, ipopt={**settings.ipopt, "mu_init": settings.refine_mu_init})
            elif duration is None and problem.n_joints >= BIG_ROBOT_JOINTS and "mu_strategy" not in settings.ipopt:
                run_settings = replace(settings, ipopt={**settings.ipopt, "mu_strategy": "adaptive"})
        sol = solve_nlp(nlp, w0, run_settings, progress, label, multipliers)
        build_time += sol.setup_time_s
        solve_time += sol.solve_time_s
        iterations += sol.iterations
        history.append({"nodes": n, "status": sol.status, "iterations": sol.iterations,
                        "solve_time_s": sol.solve_time_s, "evaluations_s": evaluation_time(sol.stats),
                        "setup_time_s": sol.setup_time_s, "duration": sol.duration, "label": label})
        say(f"{label}: {describe_status(sol.status)} after {sol.iterations} iterations, "
            f"T = {sol.duration:.4g} s ({sol.solve_time_s:.2f} s)")
        if warm is not None and not sol.success:
            # the warm start did not converge (solo12-righting with a 15 cm first net: from a
            # solution that passed through a pair, T climbed to its 20 s bound): start over from
            # the warm start, with the grown working sets
            say(f"{label}: no convergence from the previous solution within {run_settings.max_iter} iterations; "
                "starting over from the warm start with the same pairs and torque rows")
            return run(n, start, duration, f"{label} (started over)", fixed, turns, fractions, carried=carry)
        added = added_torques = 0
        clearance = float("inf")
        before = working.active.copy()
        nearest = None            # every checked pair's clearance along the solution (one evaluation)
        peak = np.zeros(problem.n_joints)    # every joint's |tau| / limit along it (0 without a limit)
        if len(working.checked) or torques.limited:
            _, th, dth, ddth = sol.sample(np.linspace(0.0, sol.duration, 2000))
            nearest = working.nearest(th) if len(working.checked) else None
            added, clearance = working.update(th, nearest=nearest)
            peak = torques.peak(th, dth, ddth)
            added_torques = torques.extend(th, dth, ddth, peak)
            if carried is not None and nearest is not None:
                # working pairs this solve left out and its solution brings near: new ones for it
                added += int(np.sum(before & ~carry & (nearest < working.threshold)))
        if not sol.success or not (added or added_torques):
            return sol
        clear = not added or clearance >= problem.collision_margin
        # a joint that had no rows in this solve and went past its limit
        broken = bool(np.any(np.delete(peak, sets.torque_joints) > 1.0))
        near = _grown(added, working, added_torques, torques)
        if clear and not broken:
            # every new plane and row would be inactive here, so this solution is their optimum
            # too: they join the next solves (a finer or the controller-exact mesh)
            say(f"{label}: {near}; they join the next solves (this solution keeps them)")
            return sol
        if not clear:
            # give the next solve every pair this solution brings within the warm start's wider net
            # too, not only the near ones, so that it cannot pass through the next pair it did not
            # see (astronaut-turn: +2 pairs, then +7, each one more solve)
            wider = working.update(th, working.start_threshold, nearest)[0]
            added += wider
            near += f" (and {wider} more pairs within {1000 * working.start_threshold:.0f} mm)" if wider else ""
        why = "it passes through a pair" if not clear else "it breaks a torque limit"
        say(f"{label}: {near}; solving again with {len(working)} of {len(working.checked)} pairs and torque rows "
            f"on {len(torques.joints)} of {torques.limited} joints, from this solution ({why})")
        tag = f"{label} (" + ", ".join(([f"+{added} pairs"] if added else [])
                                       + ([f"+{added_torques} torque rows"] if added_torques else [])) + ")"
        # from this solution and its multipliers (ocp/solver/resolve.py), also when it passes a link
        # through a new pair: astronaut-turn, 133 iterations to T = 0.993 s from its first
        # solution (0.989 s); starting over took 467 (a whole solve) to 0.939 s
        grown = None
        if carried is not None:     # the carried pairs, those new to the working set and those near
            grown = carry | (working.active & ~before)
            if nearest is not None:
                grown |= working.active & (nearest < working.threshold)
        return run(n, start, duration, tag, fixed, turns, fractions, warm=(sol, sets), carried=grown)

    sol, start_guess = None, guesses[0]
    k = 0
    while k < len(guesses):
        candidate = guesses[k]
        if candidate.plan is not None:  # already solved by a structured transcription (ocp.warmstart.gaitplan)
            trial = candidate.plan
            b, s_, i = _record_plan(history, trial, "gait transcription")
            build_time, solve_time, iterations = build_time + b, solve_time + s_, iterations + i
        else:
            n0 = settings.nodes or coarse_nodes(candidate, settings)
            label = f"mesh {n0}" + (f" (start {k + 1}/{len(guesses)}: {candidate.source})" if len(guesses) > 1 else "")
            trial = run(n0, candidate, None, label)
        if sol is None or (trial.success and (not sol.success or _cost(trial) < _cost(sol))):
            sol, start_guess = trial, candidate
        k += 1
    if start_guess.plan is not None and sol is start_guess.plan:
        result = _finish(problem, sol, settings, start_guess, history, build_time, solve_time, iterations, guess_time)
        if not (settings.polish == "always" or not result.success
                or (settings.polish == "auto" and refined_nodes(sol.duration, 1, settings) <= POLISH_MAX_NODES)):
            return _aligned_gait(problem, sol, result, final, start_guess, history,
                                 (build_time, solve_time, iterations), guess_time, say)
        plan_result = result
        n = settings.nodes or refined_nodes(sol.duration, 1, settings)
        sol = run(n, start_guess, sol.duration, f"mesh {n} (from the gait transcription)")
        result = _finish(problem, sol, settings, start_guess, history, build_time, solve_time, iterations, guess_time)
        if plan_result.success and not (result.success and _objective_of(result) < _objective_of(plan_result)):
            return _aligned_gait(problem, start_guess.plan, plan_result, final, start_guess, history,
                                 (build_time, solve_time, iterations), guess_time, say)
    else:
        n0 = sol.nlp.n_intervals
        # big robots: the controller-exact solve re-meshes anyway (intervals no longer than these),
        # and a finer mesh started without multipliers leaves the optimum (astronaut-turn: T = 0.99
        # s on 24 intervals, 4.27 s after 50 iterations on 48); verification still refines on error
        big = final.controller_exact and problem.n_joints >= BIG_ROBOT_JOINTS
        if settings.nodes is None and sol.success and not big:
            want = refined_nodes(sol.duration, n0, settings)
            if want > n0:
                sol = run(want, _guess_from_solution(sol), sol.duration, f"mesh {want}")
        result = _finish(problem, sol, settings, start_guess, history, build_time, solve_time, iterations, guess_time)
    refinements = 0
    while (sol.success and not result.verification.success and refinements < settings.max_refinements
           and result.verification.attitude_error_deg > settings.tolerance_deg
           and sol.nlp.n_intervals < settings.max_nodes):
        refinements += 1
        err = result.verification.attitude_error_deg
        factor = max(2, math.ceil(1.3 * (err / settings.tolerance_deg) ** (1.0 / (2 * settings.degree - 1))))
        n = int(min(settings.max_nodes, sol.nlp.n_intervals * factor))
        say(f"verification: attitude error {err:.3g} deg > {settings.tolerance_deg:g}: refining the mesh to {n} intervals")
        sol = run(n, _guess_from_solution(sol), sol.duration, f"mesh {n}")
        result = _finish(problem, sol, settings, start_guess, history, build_time, solve_time, iterations, guess_time)
    if final.controller_exact and sol.success:
        sol, result = _controller_exact(problem, sol, result, final, run, start_guess, history,
                                        lambda: (build_time, solve_time, iterations), guess_time, working.near)
    return _verified_as(result, problem, final)


def _verified_as(result: Result, problem: ReorientationProblem, settings: SolverSettings) -> Result:
    """``result``, verified with ``settings.interpolation`` when it was not already."""
    if result.verification is not None and result.verification.extra.get("interpolation") == settings.interpolation:
        return result
    result.params["interpolation"] = settings.interpolation
    return verify(result, problem, settings.verify_settings)


@dataclass(frozen=True)
class Screening:
    """A start solved on its coarse mesh only (one IPOPT run), as multi-start screens it.

    Attributes
    ----------
    source : str
        The warm start's description.
    success : bool
        IPOPT converged (or the gait transcription did).
    cost : float
        The objective reached.
    duration : float
    iterations : int
    solve_time_s : float
    guess : Guess or None
        The coarse solution, sampled (a warm start for the refinement); None when the start was a
        solved gait transcription (its refinement solves it again, from its family).
    """

    source: str
    success: bool
    cost: float
    duration: float
    iterations: int
    solve_time_s: float
    guess: Guess | None


def screen(problem: ReorientationProblem, settings: SolverSettings, guess: Guess) -> Screening:
    """Solve ``problem`` from ``guess`` on the guess's coarse mesh only (no refinement, no verification)."""
    if guess.plan is not None:
        plan = guess.plan
        return Screening(guess.source, plan.success, _cost(plan), plan.duration, plan.solution.iterations,
                         plan.solution.solve_time_s, None)
    transcription = make_transcription(settings.transcription, settings.degree)
    nlp = build_nlp(problem, transcription, settings.nodes or coarse_nodes(guess, settings),
                    wrap_turns_of(guess, problem.joint_start, problem.wrap))
    sol = solve_nlp(nlp, guess_to_w(nlp, guess), settings)
    sampled = replace(_guess_from_solution(sol), source=f"{guess.source}, screened")
    return Screening(guess.source, sol.success, _cost(sol), sol.duration, sol.iterations, sol.solve_time_s, sampled)


def refined_nodes(duration: float, n0: int, settings: SolverSettings) -> int:
    """The mesh fitted to ``duration``: about ``duration / interval_s`` intervals, a multiple of the
    coarse ``n0`` (so the old mesh points stay mesh points, and the transfer is exact)."""
    want = int(np.clip(math.ceil(duration / settings.interval_s), settings.min_nodes, settings.max_nodes))
    return n0 * max(1, round(want / n0))


def coarse_nodes(guess: Guess, settings: SolverSettings) -> int:
    """Intervals enough to follow the guess: about 4 per stroke, at most one per 20 ms (2 per
    stroke, at least :data:`BIG_COARSE_MIN`, for robots of :data:`~ocp.problem.BIG_ROBOT_JOINTS` joints).

    A stroke is a reversal of a joint rate between +-10 % of its peak (hysteresis). A jumpy
    guess (the gradient baseline's rates chatter) would otherwise ask for thousands of
    intervals; no stroke shorter than the cap is worth following on the coarse mesh.
    """
    strokes = 1
    for rate in guess.dtheta.T:
        threshold = 0.1 * float(np.max(np.abs(rate), initial=0.0))
        signs = np.sign(rate[np.abs(rate) > threshold]) if threshold > 0 else np.zeros(0)
        strokes = max(strokes, 1 + int(np.sum(signs[1:] != signs[:-1])))
    cap = max(settings.min_nodes, math.ceil(guess.duration / 0.02))
    if guess.theta.shape[1] >= BIG_ROBOT_JOINTS:
        return int(np.clip(2 * strokes, min(BIG_COARSE_MIN, settings.min_nodes), min(settings.max_nodes, cap)))
    return int(np.clip(4 * strokes, settings.min_nodes, min(settings.max_nodes, cap)))


def _grown(added: int, working: WorkingPairs, added_torques: int, torques: WorkingTorques) -> str:
    """What a solution added to the working sets, for the progress line."""
    parts = []
    if added:
        parts.append(f"{added} more capsule pairs come within {1000 * working.threshold:.0f} mm")
    if added_torques:
        parts.append(f"{added_torques} more joints reach {100 * torques.fraction:.0f} % of their torque limit")
    return " and ".join(parts)


def _cost(sol) -> float:
    """The objective of a solved transcription (:class:`NLPSolution` or a gait plan)."""
    terms = sol.objective_terms()
    weights = sol.problem.objective
    return float(sum(weights.get(name, 0.0) * terms[name] for name in terms))


def _objective_of(result: Result) -> float:
    weights = result.params.get("objective_weights", {"time": 1.0})
    return float(sum(w * result.objective.get(name, 0.0) for name, w in weights.items()))


def _fixed_time_objective(problem: ReorientationProblem) -> dict[str, float]:
    """The objective at a given duration: the problem's other terms, else a small acceleration
    term that makes the solution unique. On big robots (:data:`~ocp.problem.BIG_ROBOT_JOINTS`)
    that term is divided by the sum of the squared acceleration limits (so it is at most the
    duration times 1e-6): at 1e-6 alone it was O(1) on solo12 (12 joints up to 400 rad/s^2),
    and IPOPT spent 110+ iterations reducing it after the plan was feasible."""
    weights = {k: v for k, v in problem.objective.items() if k != "time" and v > 0}
    if weights:
        return weights
    acc = np.asarray(problem.limits.acceleration, float)
    if problem.n_joints >= BIG_ROBOT_JOINTS and np.all(np.isfinite(acc)) and np.all(acc > 0):
        return {"acceleration": 1e-6 / float(np.sum(acc ** 2))}
    return {"acceleration": 1e-6}


def check_controller_exact(problem: ReorientationProblem, settings: SolverSettings) -> None:
    """Raise :class:`InputError` before solving when the export cannot be made exact under
    ``settings.interpolation`` (:attr:`SolverSettings.controller_exact`)."""
    if not settings.controller_exact:
        return
    if settings.interpolation == "linear" and problem.control == "jerk":
        raise InputError("linear rate interpolation cannot follow a jerk-controlled plan exactly (its rates are "
                         "quadratic between samples); use --interpolation quintic or cubic, or --control acceleration",
                         field="interpolation")
    if settings.interpolation == "quintic" and problem.control != "jerk":
        raise InputError("quintic interpolation needs continuous accelerations; plan with --control jerk, or use "
                         "--interpolation linear or cubic", field="interpolation")
    if problem.is_fixed_duration:
        samples = problem.duration * settings.rate_hz
        if abs(samples - round(samples)) > 1e-6:
            raise InputError(f"a fixed duration of {problem.duration:g} s is {samples:.6g} samples at "
                             f"{settings.rate_hz:g} Hz: an export exact under {settings.interpolation} interpolation "
                             f"needs a whole number of samples; give a multiple of 1/{settings.rate_hz:g} s, or "
                             "--no-controller-exact", field="duration")


ALIGN_MAX_GROWTH = 2.0
"""The aligned mesh may have up to this many times the solved mesh's intervals (:func:`aligned_mesh`)."""

ALIGN_RETRY_MARGIN = 0.002
"""Extra duration (fraction) of a second aligned solve when the first, at the duration rounded up to
whole samples only, does not converge: the aligned mesh's own minimum time may be a little longer."""


def aligned_mesh(duration: float, rate_hz: float, n_intervals: int, longest: int | None = None) -> tuple[int, int]:
    """``(samples, per)``: the fewest whole samples covering ``duration`` that split into intervals of
    ``per`` samples, each no longer than the solved mesh's (``duration / n_intervals``) nor ``longest``
    samples, with at most :data:`ALIGN_MAX_GROWTH` times ``n_intervals`` intervals.

    The samples count up from ``ceil(duration * rate_hz)``; for each, ``per`` is its largest divisor
    within the length bound. Measured: planar3-flip (2.9988 s, 80 intervals, 125 Hz) gets 375 samples
    of 3 (3.000 s, where rounding up to intervals of 4 samples gave 376, 3.008 s); spatial4-flip
    (4.361 s) 546 of 6 (4.368 s, where that rounding gave 552, 4.416 s).
    """
    need = max(1, math.ceil(duration * rate_hz - 1e-9))
    per_max = max(1, min(need // n_intervals, longest or need))
    cap = max(n_intervals, int(ALIGN_MAX_GROWTH * n_intervals))
    for samples in range(need, need + per_max):
        per = next(p for p in range(per_max, 0, -1) if samples % p == 0)
        if samples // per <= cap:
            return samples, per
    return math.ceil(need / per_max) * per_max, per_max


def _controller_exact(problem, sol, result, settings, run, start_guess, history, totals, guess_time, near):
    """Re-solve on a mesh aligned with the export grid (duration rounded up to whole samples),
    with planes for the capsule pairs ``near(theta)`` selects along the plan (the working pairs
    near it: :meth:`ocp.transcription.separation.WorkingPairs.near`)."""
    started = time.perf_counter()
    before_totals = totals()
    rate = settings.rate_hz
    # a little slack over the optimum, and intervals no longer than the solved mesh's: the aligned
    # mesh's own minimum time must fit in the rounded duration
    slack = 0.0 if problem.is_fixed_duration else settings.time_margin
    margins = [slack] if problem.is_fixed_duration or slack >= ALIGN_RETRY_MARGIN else [slack, ALIGN_RETRY_MARGIN]
    for margin in margins:
        # every exported row's torque must be one the NLP bounds: with torque rows and acceleration
        # control they also hold at the samples inside each interval (exact there: constant
        # acceleration); with jerk control every sample is a mesh point (solo12-righting: 46
        # intervals of three samples instead of 138 of one)
        jerk = problem.control == "jerk"
        samples, per = aligned_mesh(sol.duration * (1.0 + margin), rate, sol.nlp.n_intervals,
                                    1 if jerk and problem.limits.has_torque_limits else None)
        duration = samples / rate
        n = samples // per
        fixed = None if problem.is_fixed_duration else duration
        # (no rows for joints without torque rows, whichever fractions)
        fractions = () if jerk else tuple(k / per for k in range(1, per))
        start = _guess_from_solution(sol)
        aligned = run(n, start, duration, f"controller-exact mesh {n} x {per} samples", fixed=fixed,
                      fractions=fractions, carried=near(start.theta))
        if aligned.success:
            break
    build_time, solve_time, iterations = totals()
    report = _exact_report(result, settings.interpolation, sol.duration, duration, time.perf_counter() - started,
                           iterations - before_totals[2], f"{n} intervals of {per} samples", aligned.success)
    if not aligned.success:
        # keep the plan that converged; its summary says the export is not exact
        result.params["controller_exact"] = report
        return sol, _verified_as(result, problem, settings)
    result = _finish(problem, aligned, settings, start_guess, history, build_time, solve_time, iterations, guess_time,
                     extra={"controller_exact": report, "samples_per_interval": per})
    return aligned, result


def _exact_report(before: Result, interpolation: str, duration_before: float, duration_after: float, seconds: float,
                  iterations: int, mesh: str, converged: bool) -> dict[str, Any]:
    """``params["controller_exact"]``: what aligning the plan with the export grid cost."""
    ver = before.verification
    return {"applied": bool(converged), "interpolation": interpolation,
            "mesh": mesh, "duration_before_s": duration_before, "duration_after_s": duration_after,
            "duration_increase": duration_after / duration_before - 1.0, "extra_solve_s": seconds,
            "extra_iterations": iterations,
            "error_before_deg": None if ver is None else ver.attitude_error_deg,
            "replay_error_before_deg": None if ver is None else ver.extra.get("replay_error_deg")}


def _record_plan(history: list, plan, label: str) -> tuple[float, float, int]:
    """Append a gait-transcription plan's mesh row to ``history``; its build time, solve time and iterations."""
    history.append({"nodes": plan.n_intervals, "status": plan.status, "iterations": plan.solution.iterations,
                    "solve_time_s": plan.solution.solve_time_s, "evaluations_s": evaluation_time(plan.solution.stats),
                    "setup_time_s": plan.build_time_s, "duration": plan.duration,
                    "label": f"{label}: {plan.description}"})
    return plan.build_time_s, plan.solution.solve_time_s, plan.solution.iterations


def _aligned_gait(problem, plan, result, settings, start_guess, history, totals, guess_time, say):
    """The gait plan ``plan`` (verified as ``result``) aligned with the export grid (:func:`ocp.warmstart.gaitplan.align_gait_plan`)."""
    if not settings.controller_exact or not result.success:
        return _verified_as(result, problem, settings)
    from ocp.warmstart.gaitplan import align_gait_plan

    started = time.perf_counter()
    build_time, solve_time, iterations = totals
    aligned = align_gait_plan(plan, settings.rate_hz, progress=say, compile=settings.compile)
    b, s_, i = _record_plan(history, aligned, "controller-exact gait transcription")
    build_time, solve_time, iterations = build_time + b, solve_time + s_, iterations + i
    report = _exact_report(result, settings.interpolation, plan.duration, aligned.duration, time.perf_counter() - started,
                           aligned.solution.iterations, f"gait phases of whole samples ({aligned.n_intervals} "
                           "intervals of one sample)", aligned.success)
    if not aligned.success:
        say(f"controller-exact gait transcription: {describe_status(aligned.status)}; keeping the plan as it was")
        result.params["controller_exact"] = report
        return _verified_as(result, problem, settings)
    return _finish(problem, aligned, settings, start_guess, history, build_time, solve_time, iterations, guess_time,
                   extra={"controller_exact": report, "samples_per_interval": 1})


def _finish(problem: ReorientationProblem, sol: NLPSolution, settings: SolverSettings, start_guess: Guess,
            history: list, build_time: float, solve_time: float, iterations: int, guess_time: float,
            extra: dict | None = None) -> Result:
    """Sample, package and verify one solution of :func:`solve`."""
    if isinstance(sol, NLPSolution):
        scheme, nodes, turns = sol.nlp.transcription.describe(), sol.nlp.n_intervals, sol.nlp.wrap_turns.tolist()
    else:
        scheme = f"gait transcription ({sol.description}), {sol.nlp.transcription.describe()}"
        nodes, turns = sol.n_intervals, [0] * problem.n_joints
    params = {"transcription": scheme, "degree": settings.degree,
              "nodes": nodes, "control": problem.control, "objective_weights": dict(problem.objective),
              "warm_start": start_guess.source, "warm_start_duration": start_guess.duration,
              "guess_time_s": guess_time, "rate_hz": settings.rate_hz, "interpolation": settings.interpolation,
              "wrap_turns": turns,
              "history": list(history), "ipopt_stats": sol.stats, "scenario": problem.name}
    params.update(extra or {})
    return verified_result(sol, settings, "ocp", params, iterations, build_time, solve_time)


def verified_result(sol, settings: SolverSettings, method: str, params: dict, iterations: int,
                    build_time_s: float, solve_time_s: float) -> Result:
    """``sol`` sampled at ``settings.rate_hz``, packaged as a :class:`Result` and verified by re-simulation.

    ``sol`` is any solved transcription with ``problem``, ``duration``, ``success``, ``status``,
    ``sample(times)`` and ``objective_terms()``: an :class:`NLPSolution` or a
    :class:`ocp.warmstart.gaitplan.GaitPlan`.
    """
    problem = sol.problem
    t = export_grid(sol.duration, settings.rate_hz)
    q, th, dth, ddth = sol.sample(t)
    objective = sol.objective_terms()

    def interpolant(s):
        out = sol.sample(np.atleast_1d(s))
        return out[1][0], out[2][0], out[3][0]

    trajectory = Trajectory(t, q, th, dth, ddth, joint_torques(problem.robot, th, dth, ddth))
    result = Result(method=method, robot=problem.robot, trajectory=trajectory,
                    initial_quaternion=problem.initial_quaternion, target_quaternion=problem.target_quaternion,
                    converged=sol.success, status=sol.status, message=describe_status(sol.status),
                    limits=problem.limits, params=params, iterations=iterations, build_time_s=build_time_s,
                    solve_time_s=solve_time_s, objective=objective, interpolant=interpolant)
    return verify(result, problem, settings.verify_settings)
