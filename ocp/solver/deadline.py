"""Plans with a deadline: in time when any motion makes it, else the best effort and what would make it.

A falling robot must be done by touchdown (:class:`~ocp.problem.deadline.Deadline`). For a free
duration, :func:`solve_by_deadline` first solves the problem time-optimally without the deadline
(``T_min``, the *plain* plan):

* ``T_min <= deadline``: the deadline is met. With the time objective the plain plan is the answer
  (the deadline bound is inactive at its optimum); with another objective the problem is solved
  again with ``T <= deadline``.
* ``T_min > deadline``: no motion found makes it. The answer is the **best effort**: the same
  problem at the fixed duration of the deadline (rounded down to whole export samples), with the
  objective term ``attitude``: the terminal attitude rows become a penalty (weight
  :data:`BEST_EFFORT_WEIGHT`, next to a small acceleration regulariser), so the plan ends as close to
  the target as the time allows. It is verified like any plan; its verification fails on the
  attitude alone, and the result records ``min_deadline_s = T_min`` and the drop height that gives
  that long a fall (``min_drop_height_m``).

``params["deadline"]`` holds what happened (:func:`deadline_report`); the summary lifts its numbers
to the top level (:func:`ocp.plan.io.summary_dict`). A drifting robot (``initial_momentum``) whose
plan ends before the deadline keeps turning until touchdown: the report adds the attitude error at
the deadline, the verification's replay carried on with the joints held in their end shape
(:func:`touchdown_error_deg`). A fixed duration within the deadline (the
problem checks it) is solved as it is.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable

from ocp.plan.result import Result
from ocp.problem import ReorientationProblem

__all__ = ["solve_by_deadline", "best_effort_problem", "deadline_report", "touchdown_error_deg", "BEST_EFFORT_WEIGHT"]

Progress = Callable[[str], None]

BEST_EFFORT_WEIGHT = 1e4
"""Weight of ``sin^2(error / 2)`` in the best effort's objective, next to the regulariser (1e-6 times
the integral of the squared accelerations: 0.03 to 0.06 on planar3's flips near 3 s). The regulariser
trades attitude for smoothness where the attitude term is flat, near a small error: measured on
planar3's flip 8 ms short of its 3.000 s minimum (a 44 m drop, 2.992 s), weight 100 ended 0.54 deg
from the target, 1e4 0.022 deg; at 2.496 s nothing changes (41.18 deg either way)."""


def best_effort_problem(problem: ReorientationProblem, rate_hz: float) -> ReorientationProblem:
    """``problem`` at the fixed duration of its deadline, rounded down to whole samples at ``rate_hz``
    (an export aligned with the controller), minimising the final attitude error."""
    samples = max(1, math.floor(problem.deadline.seconds * rate_hz + 1e-9))
    return problem.replace(duration=samples / rate_hz,
                           objective={"attitude": BEST_EFFORT_WEIGHT, "acceleration": 1e-6})


def touchdown_error_deg(problem: ReorientationProblem, result: Result, touchdown: float) -> float:
    """The attitude error (deg) at ``touchdown`` (s) of ``result`` (verified): its replay's final attitude,
    carried on to ``touchdown`` with the joints held in their end shape. At zero momentum, or for a plan that
    ends at ``touchdown``, the verification's own error."""
    import numpy as np

    from ocp.check.simulate import JointMotion, simulate
    from ocp.model.rotations import attitude_error_deg

    ver = result.verification
    span = touchdown - result.duration
    if not problem.drifts or span <= 0:
        return float(ver.attitude_error_deg)
    theta = np.asarray(result.theta[-1], float)
    t = np.array([0.0, span])
    still = JointMotion.from_samples(t, np.tile(theta, (2, 1)), np.zeros((2, theta.size)))
    sim = simulate(problem.robot, still, ver.final_quaternion, t_eval=t, momentum=problem.initial_momentum)
    return float(attitude_error_deg(sim.final_quaternion, problem.target_quaternion))


def deadline_report(problem: ReorientationProblem, met: bool, min_duration: float | None,
                    plain: Result | None) -> dict[str, Any]:
    """``params["deadline"]``: the deadline (s, and the drop it comes from), whether it was met, and when
    not, the plain time-optimal duration (``min_deadline_s``) and the drop height that gives it."""
    deadline = problem.deadline
    report: dict[str, Any] = {"deadline_s": deadline.seconds, **{f"fall_{k}": v for k, v in deadline.to_dict().items()
                                                                  if k != "seconds"}, "met": met}
    if not met:
        report.update(best_effort=True, min_deadline_s=min_duration,
                      min_drop_height_m=None if min_duration is None else deadline.height_for(min_duration))
    if plain is not None:
        report["plain"] = {"duration_s": plain.duration, "success": plain.success, "iterations": plain.iterations,
                           "message": plain.message}
    return report


def solve_by_deadline(problem: ReorientationProblem, run: Callable[[ReorientationProblem], Result],
                      rate_hz: float, progress: Progress | None = None) -> Result:
    """Plan ``problem`` (which has a deadline) by the steps of the module docstring.

    ``run(problem) -> Result`` solves one problem (the planner's pipeline and its bound); the result
    carries ``params["deadline"]``.
    """
    result = _by_deadline(problem, run, rate_hz, progress or (lambda line: None))
    if problem.drifts and result.verification is not None:
        result.params["deadline"]["touchdown_attitude_error_deg"] = touchdown_error_deg(
            problem, result, problem.deadline.seconds)
    return result


def _by_deadline(problem: ReorientationProblem, run: Callable[[ReorientationProblem], Result], rate_hz: float,
                 say: Progress) -> Result:
    """The steps of :func:`solve_by_deadline`, without the touchdown attitude."""
    deadline = problem.deadline.seconds
    if problem.is_fixed_duration:
        result = run(problem)
        result.params["deadline"] = deadline_report(problem, True, None, None)
        return result
    plain_problem = problem.replace(deadline=None, objective={"time": 1.0})
    say(f"deadline {deadline:.4g} s: the time-optimal plan without it first")
    plain = run(plain_problem)
    t_min = plain.duration if plain.success else None
    if t_min is not None and t_min <= deadline * (1 + 1e-12):
        if set(problem.objective) == {"time"}:
            result = replace(plain, problem=problem)
            say(f"deadline {deadline:.4g} s met: the time-optimal plan takes {t_min:.4g} s")
        else:
            say(f"deadline {deadline:.4g} s met in {t_min:.4g} s; now the objective {problem.objective} within it")
            result = run(problem)
        result.params["deadline"] = deadline_report(problem, True, None, plain)
        return result
    why = (f"the time-optimal plan takes {t_min:.4g} s" if t_min is not None
           else f"the time-optimal plan without it did not succeed ({plain.message})")
    best = best_effort_problem(problem, rate_hz)
    say(f"deadline {deadline:.4g} s missed ({why}): the best effort, the smallest final attitude error at "
        f"{best.duration:.4g} s")
    result = run(best)
    result.params["deadline"] = deadline_report(problem, False, t_min, plain)
    missed = (f"missed the deadline of {deadline:.4g} s: the best effort ends "
              f"{result.verification.attitude_error_deg:.3g} deg from the target"
              + ("" if t_min is None else f"; the time-optimal plan needs {t_min:.4g} s "
                 f"(a drop of {problem.deadline.height_for(t_min):.3g} m)"))
    return replace(result, message=f"{result.message}; {missed}")
