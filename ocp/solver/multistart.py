"""Multi-start: several seeded warm starts screened in parallel, the best one or two refined.

Start ``k`` turns the way round ``k % 2`` (a 180 deg turn has two equally long ways, with
different local optima) from a warm start of one of several families, since a many-loop
landscape has many local optima and IPOPT keeps the number of cycles of its start:

* ``k`` = 0, 1: the elliptic-loop warm start (:mod:`ocp.warmstart.loops`), loop-search seed ``seed + k``;
* the starts a family claims (:attr:`ocp.warmstart.registry.Family.multistart_variants`, with the
  run's seed and the variant it names): ``k`` = 2 the gait warm start (:mod:`ocp.warmstart.repeated_gait`:
  the fastest gait repeated, solved as a gait transcription), where it applies; ``k`` = 3 to 8, when
  the thesis's methods are installed, their repeated sinusoids at 85 %, 100 % and 70 % of the
  amplitudes their search picks (more, smaller cycles, clear of the joint-range bounds);
* every other start, and a claimed start whose family finds nothing for the robot: loops with
  ``max(1, (k - 7) // 2)`` extra, smaller loops, seed ``seed + k``.

Measured on ``planar3-flip-limited`` (one start each, full solves): loops 36.2 / 35.5 s, sinusoids
at 100 % 31.3 s, at 93 % 25.9 s, at 85 % 24.0 s, at 70 % 25.7 s; loops with twice the loops 91 s;
the gait transcription 24.45 s.

Every start is first *screened*: solved on its coarse mesh only (:func:`ocp.solver.solve.screen`, one
IPOPT run, a task of :func:`ocp.solver.executor.run_tasks`: in this process, in local processes or on
a Dask cluster). Only the best :data:`REFINED` screened starts are then refined and verified by
a complete :func:`ocp.solver.solve.solve` from their coarse solutions (a gait start from its family
again). Results depend on the seeds only, not on the executor or the number of workers.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

from ocp.errors import InputError, ReorientError
from ocp.solver.executor import TaskDone, run_tasks
from ocp.warmstart.guess import Guess
from ocp.problem import ReorientationProblem
from ocp.plan.result import Result
from ocp.solver.solve import Screening, SolverSettings, screen, solve
from ocp.warmstart import Request, family, multistart_family

__all__ = ["start_guess", "solve_multistart", "REFINED"]

REFINED = 2  # screened starts refined into complete, verified plans


def start_guess(problem: ReorientationProblem, k: int, seed: int) -> Guess:
    """The warm start of start ``k`` (see the module docstring)."""
    angle = problem.turn_angle
    turn = angle if k % 2 == 0 or abs(angle) < 1e-12 else angle - 2 * math.pi
    guess = None
    claimed = multistart_family(k)
    if claimed is not None:
        fam, variant = claimed
        try:  # the run's seed, not seed + k: the variant is what differs between a family's starts
            guess = fam.build(Request(problem, turn if fam.both_ways else angle, seed, variant))
        except ReorientError:
            pass  # nothing from this family for the robot (e.g. no gait for it): loops instead
    if guess is None:
        guess = family("loops").build(Request(problem, turn, seed + k, 0 if k < 2 else max(1, (k - 7) // 2)))
    return replace(guess, source=f"start {k}: {guess.source}")


def _screen(args: tuple) -> Screening:
    problem, settings, k = args
    return screen(problem, settings, start_guess(problem, k, settings.seed))


def _refine(args: tuple) -> Result:
    problem, settings, k, screening = args
    guess = screening.guess if screening.guess is not None else start_guess(problem, k, settings.seed)
    result = solve(problem, settings, guess=guess)
    return replace(result, interpolant=None)  # closures do not cross process boundaries


def solve_multistart(problem: ReorientationProblem, settings: SolverSettings | None = None, starts: int = 4,
                     jobs: int = 1, progress: Callable[[str], None] | None = None,
                     scheduler: str | None = None) -> tuple[Result, list[dict]]:
    """Solve from ``starts`` seeded warm starts; return the best and the spread.

    Parameters
    ----------
    problem : ReorientationProblem
    settings : SolverSettings, optional
        Shared by every start; start ``k`` seeds its warm start with ``settings.seed + k``.
    starts : int
        Number of starts ``K >= 1``.
    jobs : int
        Local worker processes (see :func:`ocp.solver.executor.run_tasks`).
    progress : callable, optional
        One line per finished start (in the order they finish).
    scheduler : str, optional
        Dask scheduler address: run the starts on that cluster instead (``jobs`` is then ignored).

    Returns
    -------
    best : Result
        The shortest verified plan (lowest objective among verified ones, else lowest attitude
        error), without its interpolant; ``params["multistart"]`` summarises the run.
    spread : list of dict, length K
        Per start: its warm start, success, duration and objective (or its error).
    """
    if starts < 1 or jobs < 1:
        raise InputError(f"--starts and --jobs must be >= 1 (got {starts}, {jobs})", field="starts")
    if problem.deadline is not None:   # its best effort and min_deadline_s come from solve's steps
        raise InputError("a multi-start run does not take a deadline (a missed one needs the best effort of "
                         "ocp/solver/deadline.py); drop --starts", field="deadline")
    settings = settings or SolverSettings()
    say = progress or (lambda line: None)
    tasks = [(problem, settings, k) for k in range(starts)]

    def report(done: TaskDone) -> None:
        say(_screen_line(done.index, _failure(done.index, done.value), f"screened {done.done}/{done.total}: "))

    screened = [_failure(k, out) for k, out in
                enumerate(run_tasks(_screen, tasks, jobs=jobs, scheduler=scheduler, progress=report))]
    usable = sorted((k for k, out in enumerate(screened) if isinstance(out, Screening) and out.success),
                    key=lambda k: screened[k].cost)
    if not usable:
        raise ReorientError("no start converged on its coarse mesh: " + "; ".join(
            out if isinstance(out, str) else f"start {k}: {out.source}: did not converge" for k, out in enumerate(screened)))
    chosen = usable[:REFINED]

    def report_refined(done: TaskDone) -> None:
        k = chosen[done.index]
        say(_line(k, _failure(k, done.value), f"refined {done.done}/{done.total}: "))

    refined = run_tasks(_refine, [(problem, settings, k, screened[k]) for k in chosen], jobs=jobs, scheduler=scheduler,
                        progress=report_refined)
    outcomes = {k: _failure(k, out) for k, out in zip(chosen, refined)}
    spread = [_entry(k, screened[k], outcomes.get(k)) for k in range(starts)]
    results = [out for out in outcomes.values() if isinstance(out, Result)]
    if not results:
        raise ReorientError("every refined start failed: " + "; ".join(str(o) for o in outcomes.values()))
    verified = [r for r in results if r.success]
    pool_ = verified or results
    key = (lambda r: _objective(r)) if verified else (lambda r: r.verification.attitude_error_deg)
    best = min(pool_, key=key)
    best.params["multistart"] = {"starts": starts, "screened_converged": len(usable), "refined": chosen,
                                 "verified": len(verified), "spread": spread}
    return best, spread


def _objective(result: Result) -> float:
    weights = result.params.get("objective_weights", {"time": 1.0})
    return float(sum(w * result.objective.get(name, 0.0) for name, w in weights.items()))


def _failure(k: int, out):
    """A failed task as its one-line reason."""
    return f"start {k}: {out}" if isinstance(out, ReorientError) else out


def _entry(k: int, screened: Screening | str, out: Result | str | None) -> dict:
    if isinstance(screened, str):
        return {"start": k, "success": False, "error": screened}
    entry = {"start": k, "warm_start": screened.source, "screened": {
        "success": screened.success, "duration": screened.duration, "cost": screened.cost,
        "iterations": screened.iterations, "solve_time_s": screened.solve_time_s}}
    if isinstance(out, str):
        entry.update(success=False, error=out)
    elif out is not None:
        entry.update(success=out.success, duration=out.duration, objective=_objective(out), iterations=out.iterations,
                     attitude_error_deg=out.verification.attitude_error_deg)
    else:
        entry.update(success=None, note="screened only")
    return entry


def _screen_line(k: int, out: Screening | str, count: str = "") -> str:
    if isinstance(out, str):
        return f"multistart: {count}{out}"
    return (f"multistart: {count}start {k}: {'converged' if out.success else 'FAILED'} on its coarse mesh, "
            f"T = {out.duration:.4g} s, {out.iterations} iterations ({out.source})")


def _line(k: int, out: Result | str, count: str = "") -> str:
    if isinstance(out, str):
        return f"multistart: {count}{out}"
    return (f"multistart: {count}start {k}: {'verified' if out.success else 'FAILED'}, T = {out.duration:.4g} s, "
            f"{out.iterations} iterations ({out.params.get('warm_start')})")
