"""One IPOPT run of the rest-to-rest NLP, and what is read from its solution.

:func:`solve_nlp` runs IPOPT (:mod:`ocp.solver.ipopt`) on an :class:`~ocp.transcription.nlp.NLP`
with the assembled derivatives; :class:`NLPSolution` is the run, :func:`sample_solution` its
collocation polynomials at given times.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ocp.problem import BIG_ROBOT_JOINTS, ReorientationProblem
from ocp.errors import InputError
from ocp.solver.ipopt import Fatrop, Ipopt, ProgressCallback, Progress, fatrop_options, ipopt_options, pick_nlp_solver
from ocp.solver.settings import SolverSettings
from ocp.transcription.derivatives import assembled_options, cached_interval_derivatives
from ocp.transcription.nlp import NLP, sample_mesh
from ocp.warmstart.guess import Guess, guess_from_arrays

__all__ = ["NLPSolution", "solve_nlp", "sample_solution", "guess_from_solution", "cost_of", "fixed_time_objective"]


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
        """Values of the objective terms ``time, energy, acceleration, jerk``, and ``attitude`` when the
        problem weighs it (a best effort; left out otherwise, so that other plans' summaries stay as
        they were)."""
        terms = dict(zip(("time", "energy", "acceleration", "jerk", "attitude"),
                         map(float, np.asarray(self.nlp.terms(self.w)).ravel())))
        if self.nlp.problem.objective.get("attitude", 0.0) <= 0:
            del terms["attitude"]
        return terms


def solve_nlp(nlp: NLP, w0: np.ndarray, settings: SolverSettings, progress: Progress | None = None,
              label: str = "", multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> NLPSolution:
    """Run the NLP solver of ``settings`` (:mod:`ocp.solver.ipopt`: IPOPT, or FATROP on the NLP ordered
    stage by stage) on ``nlp`` from ``w0`` (and, for IPOPT, from the multipliers ``(lam_x, lam_g)`` when
    given: pair them with ``warm_start_init_point``, :data:`ocp.solver.resolve.WARM_IPOPT`)."""
    if pick_nlp_solver(settings.nlp_solver) == "fatrop":
        return _solve_fatrop(nlp, w0, settings)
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


def _solve_fatrop(nlp: NLP, w0: np.ndarray, settings: SolverSettings) -> NLPSolution:
    """:func:`solve_nlp` with FATROP: the NLP ordered stage by stage (:mod:`ocp.transcription.stagewise`),
    CasADi's derivatives of it (the assembled ones follow the NLP's own order), from ``w0`` alone."""
    from ocp.transcription.stagewise import stagewise

    if "p" in nlp.nlp:
        raise InputError("FATROP takes the rest-to-rest NLP on equal intervals; this one has unequal interval "
                         "lengths as its parameter: use --solver ipopt", field="solver")
    setup_started = time.perf_counter()
    solver = Fatrop("reorient", stagewise(nlp), fatrop_options(settings.max_iter, settings.tol, settings.verbose,
                                                               settings.ipopt),
                    {"derivatives": "CasADi AD of the stagewise NLP", "derivatives_source": "CasADi AD"})
    setup = time.perf_counter() - setup_started
    run = solver(w0)
    return NLPSolution(nlp=nlp, w=run.x, success=run.success, status=run.status, iterations=run.iterations,
                       solve_time_s=run.solve_time_s, stats=run.stats, setup_time_s=setup, lam_x=run.lam_x,
                       lam_g=run.lam_g)


def sample_solution(solution: NLPSolution, times: np.ndarray) -> tuple[np.ndarray, ...]:
    """Evaluate the collocation polynomials at ``times`` (M,).

    Returns ``quaternion (M, 4), theta, dtheta, ddtheta (M, j)``.
    """
    nlp = solution.nlp
    duration, states, stages, controls = nlp.unpack(solution.w)
    return sample_mesh(nlp.transcription, nlp.dynamics, nlp.problem.control, duration, states, stages, controls, times)


def guess_from_solution(solution: NLPSolution, samples: int = 2000) -> Guess:
    duration = solution.duration
    t = np.linspace(0.0, duration, samples)
    q, th, dth, ddth = sample_solution(solution, t)
    return guess_from_arrays(t, q, th, dth, ddth, "previous solution")


def cost_of(sol) -> float:
    """The objective of a solved transcription (:class:`NLPSolution` or a gait plan)."""
    terms = sol.objective_terms()
    weights = sol.problem.objective
    return float(sum(weights.get(name, 0.0) * terms[name] for name in terms))


def fixed_time_objective(problem: ReorientationProblem) -> dict[str, float]:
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


