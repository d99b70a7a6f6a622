"""The ``gait`` warm-start family: repetitions of the fastest gait, solved as a gait transcription.

The fastest gait (:func:`ocp.warmstart.gait.cached_gait`, without the off-axis constraint: the transcription
lands the attitude itself) is repeated to make the turn, entered from the start shape at rest and
left back to it (:func:`ocp.warmstart.gaitplan.plan_gait`, which also pairs the gait with its mirror image
when the gait tilts). One way round only, the shorter: the cycle is the same loop either way, and
the way round from the same start costs a second solve for no better plan (measured on
``planar3-flip-limited``: 24.45 s one way, 45.4 s after 449 iterations the other). The guess carries the solved plan: a verified candidate answer in its own
right, and a start that already lands the attitude for the rest-to-rest NLP. Variant ``v`` moves
``v`` cycles from the first repeated cycle to the second (or adds ``v`` cycles to a single one).
"""

from __future__ import annotations

import math
from dataclasses import replace

from ocp.errors import InputError, ReorientError
from ocp.warmstart.gait import cached_gait
from ocp.warmstart.gaitplan import GaitPlanSettings, plan_gait
from ocp.warmstart.guess import Guess
from ocp.transcription.separation import checked_pairs
from ocp.warmstart.registry import Request, register

__all__ = ["gait_guess", "gait_cycles", "prefers_gait", "AUTO_GAIT_LOOPS"]

AUTO_GAIT_LOOPS = 8
"""``auto`` takes the gait family for turns that need at least this many of the ``loops`` family's
searched loops (a cheap count: that search runs anyway, the gait search only when it is chosen).
Measured (default settings): planar3-flip-limited needs 40 loops, gait 24.45 s against loops
36.01 s; planar3-flip and spatial4-flip 2.1 and 2.0 (loops: 2.999 s and 4.546 s); the random
chains of ``reorient bench --scaling`` at most 4.8."""


GAIT_PLAN_MAX_RATIO = 3.0
"""A gait plan longer than this many times its estimate (the turn over the gait's rate) plus an entry
and an exit cycle is no start: a poor local optimum of the gait transcription, whose controller-exact
alignment would then cost one interval per export sample. Measured on a random 3-link chain
(corpus chain03, 90 deg): the gait turns 0.221 rad/s (7.1 s for the turn), the transcription
converged to T = 88.7 s, and its alignment (11,000 samples) did not finish in 15 minutes."""


def gait_cycles(problem) -> float:
    """How many cycles of the problem's fastest gait the turn takes (cached gait search)."""
    return problem.turn_angle / cached_gait(problem, constrain_axis=False).turn


def prefers_gait(problem) -> bool:
    """Whether ``auto`` should use the gait family: acceleration control, and a turn of many cycles.

    Not for robots with capsule pairs to keep apart: deciding needs the fastest-gait search
    (six starts of a periodic NLP), whose separating planes cover every checked pair (the
    rest-to-rest planner keeps only the pairs that come near, :class:`ocp.transcription.separation.WorkingPairs`).
    Measured on solo12's first run: about 10 minutes without any planes, and unfinished after 19
    minutes with planes on its 120 capsule pairs. The loops family (whose loops keep the capsules
    apart) is ``auto`` there; ``--warm-start gait`` still works.
    """
    from ocp.warmstart.loops import searched_loop

    if problem.control != "acceleration" or problem.fall_fields():
        return False
    if len(checked_pairs(problem.robot, problem.limits.position, problem.collision_margin)):
        return False
    try:
        loop = searched_loop(problem)
    except (InputError, ReorientError):
        return False
    return problem.turn_angle / abs(loop.turn_per_loop) >= AUTO_GAIT_LOOPS


@register("gait", "repetitions of the fastest gait, solved as a gait transcription (ocp/warmstart/gaitplan.py)",
          both_ways=False, prefer=prefers_gait, fallback=2, multistart_variants={2: 0})
def gait_guess(request: Request) -> Guess:
    """The gait plan turning ``request.turn`` (a :class:`ReorientError` when the turn is under two cycles)."""
    problem = request.problem
    if problem.fall_fields():
        raise ReorientError("the gait transcription repeats cycles at zero angular momentum back to rest in the "
                            f"start shape (the problem sets {', '.join(problem.fall_fields())})")
    gait = cached_gait(problem, constrain_axis=False, progress=request.progress)
    _check_duration_bound(problem, gait, request.turn)
    plan = plan_gait(problem, gait, request.turn, GaitPlanSettings(shift=request.variant), progress=request.progress)
    if not plan.success:
        raise ReorientError(f"the gait transcription did not converge ({plan.status})")
    estimate = abs(request.turn) / abs(gait.rate)
    if plan.duration > GAIT_PLAN_MAX_RATIO * (estimate + 2 * gait.period):
        raise ReorientError(f"the gait transcription converged to T = {plan.duration:.4g} s, "
                            f"{plan.duration / estimate:.3g} times its gait estimate {estimate:.3g} s (a poor local optimum)")
    return replace(plan.to_guess(), plan=plan)


def _check_duration_bound(problem, gait, turn: float) -> None:
    """Refuse, before solving, a turn whose gait estimate (the turn over the fastest gait's rate, which
    a rest-to-rest motion can only approach: :mod:`ocp.solver.bound`) is longer than the duration's
    upper bound: the transcription would only run into that bound."""
    from ocp.check.reachability import UnreachableError

    hi = problem.duration_bounds[1]
    estimate = abs(turn) / abs(gait.rate)
    if estimate > hi:
        raise UnreachableError(
            f"too slow for the duration bound: the fastest joint loop found turns the body {math.degrees(abs(gait.rate)):.3g} "
            f"deg/s about the target axis, so {math.degrees(abs(turn)):.4g} deg takes about {estimate:.4g} s, more than "
            f"the {hi:g} s the duration allows; raise duration = [lo, hi] (or widen the joint limits)", field="duration")
