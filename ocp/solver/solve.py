"""Solving a :class:`~ocp.problem.ReorientationProblem`: the one entry point, :func:`solve`.

``solve(problem)`` runs the pipeline of :class:`ocp.solver.session.Session` (checks, warm starts,
coarse mesh, fitted mesh, refinement, controller-exact alignment, verification by independent
re-simulation) and adds the plan's lower bound and optimality gap (:mod:`ocp.solver.bound`).
:func:`screen` is the cheap first step of a multi-start (:mod:`ocp.solver.multistart`): one start on
its coarse mesh only.

The pieces live in the modules around it, and the names most callers use are re-exported here:
:mod:`ocp.solver.settings` (:class:`SolverSettings`), :mod:`ocp.solver.mesh` (the meshes),
:mod:`ocp.solver.nlpsolve` (one IPOPT run of the NLP, :class:`NLPSolution`), :mod:`ocp.solver.ipopt`
(the IPOPT seam) and :mod:`ocp.solver.session` (the pipeline).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

from ocp.plan.result import Result
from ocp.problem import ReorientationProblem
from ocp.solver.ipopt import Progress, describe_status, evaluation_time
from ocp.solver.mesh import BIG_COARSE_MIN, aligned_mesh, coarse_nodes, export_grid, refined_nodes
from ocp.solver.nlpsolve import NLPSolution, cost_of, guess_from_solution, sample_solution, solve_nlp
from ocp.solver.session import Session, check_controller_exact, verified_result
from ocp.solver.settings import SolverSettings
from ocp.transcription import make_transcription
from ocp.transcription.nlp import build_nlp
from ocp.warmstart.guess import Guess, guess_to_w, wrap_turns_of

__all__ = ["SolverSettings", "solve", "add_bound", "solve_nlp", "screen", "Screening", "sample_solution", "verified_result",
           "coarse_nodes", "refined_nodes", "export_grid", "aligned_mesh", "evaluation_time", "NLPSolution",
           "describe_status", "check_controller_exact", "BIG_COARSE_MIN", "Session"]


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
        With a deadline (:mod:`ocp.solver.deadline`): the plan within it, or when none makes it the
        best effort (``params["deadline"]``), whose ``success`` is false.
    """
    settings = settings or SolverSettings()

    def run(asked: ReorientationProblem) -> Result:
        result = replace(Session(asked, settings, progress).run(guess), problem=asked)  # the problem asked
        return add_bound(result, asked, progress)

    if problem.deadline is not None:
        from ocp.solver.deadline import solve_by_deadline
        return solve_by_deadline(problem, run, settings.rate_hz, progress)
    return run(problem)


def add_bound(result: Result, problem: ReorientationProblem, progress: Progress | None = None) -> Result:
    """``result`` with the lower bound and optimality gap of its duration in ``params["bound"]``
    (:func:`ocp.solver.bound.plan_bound`; a note where the duration is not minimised)."""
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
        return Screening(guess.source, plan.success, cost_of(plan), plan.duration, plan.solution.iterations,
                         plan.solution.solve_time_s, None)
    transcription = make_transcription(settings.transcription, settings.degree)
    nlp = build_nlp(problem, transcription, settings.nodes or coarse_nodes(guess, settings),
                    wrap_turns_of(guess, problem.end_joints, problem.wrap))
    sol = solve_nlp(nlp, guess_to_w(nlp, guess), settings)
    sampled = replace(guess_from_solution(sol), source=f"{guess.source}, screened")
    return Screening(guess.source, sol.success, cost_of(sol), sol.duration, sol.iterations, sol.solve_time_s, sampled)
