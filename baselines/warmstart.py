"""The thesis's methods as warm-start families of the planner.

:data:`FAMILIES` is what the ``reorient.warmstarts`` entry point in ``pyproject.toml`` names, so
that the planner's warm-start registry (:mod:`ocp.warmstart.registry`) finds them by name.

``sinusoid``: repeated sinusoids (:mod:`baselines.sinusoid`); variant ``v`` re-plans them at
``SINUSOID_SCALES[v]`` of the searched amplitudes (more, smaller cycles). It makes starts 3 to 8 of
a multi-start run (:data:`SINUSOID_VARIANTS`) and is ``auto``'s first fallback after the loops.
``gradient`` and ``adaptive``: the gradient-projection runs (:mod:`baselines.gradient`,
:mod:`baselines.adaptive`) with the thesis's parameters on its scenarios and our search's elsewhere.
"""

from __future__ import annotations

import math

import numpy as np

from ocp.errors import ReorientError
from ocp.warmstart.guess import Guess, guess_from_arrays
from ocp.warmstart.registry import Family, Request

__all__ = ["FAMILIES", "sinusoid_guess", "gradient_guess", "adaptive_guess", "SINUSOID_SCALES", "SINUSOID_VARIANTS"]

SINUSOID_SCALES = (1.0, 0.85, 0.7)
"""Amplitude factor per variant. Measured on ``planar3-flip-limited`` (one start each): 100 %
31.3 s, 93 % 25.9 s, 85 % 24.0 s, 70 % 25.7 s."""


SINUSOID_MAX_CYCLE_GROWTH = 5
"""A scaled-down variant may take at most this many times the full amplitude's cycles, else it is no
start (multi-start takes loops instead). Measured: planar3-flip 18 cycles at 100 %, 35 at 85 %, 71 at
70 % (3.9x); planar3-flip-limited 45, 82 (its best multi-start plan) and 160 (3.6x); spatial4-flip
12 at 100 % but 227 at 85 % (19x, a 2740 s start)."""

SINUSOID_VARIANTS = {3: 1, 4: 1, 5: 0, 6: 0, 7: 2, 8: 2}
"""Multi-start start -> variant: 85, 100 and 70 % amplitude, both ways round
(:func:`ocp.solver.multistart.start_guess`: one amplitude search with the run's seed, the start
picks the scale). The scales' times above beat the loop starts' 36.2 / 35.5 s there."""


def sinusoid_guess(request: Request) -> Guess:
    """Sinusoids turning ``request.turn``; :class:`ReorientError` when none turns the robot that way."""
    from baselines.sinusoid import plan_sinusoid  # the methods load when asked for, not when registered

    problem, turn = request.problem, request.turn
    scale = SINUSOID_SCALES[request.variant % len(SINUSOID_SCALES)]
    args = (problem.robot, problem.limits, problem.initial_quaternion, problem.turn_axis_world, turn)
    res = plan_sinusoid(*args, theta0=problem.joint_start, starts=1, seed=request.seed, progress=request.progress)
    if res.status == "ok" and scale != 1.0:
        res = plan_sinusoid(*args, theta0=problem.joint_start, amplitudes=scale * np.ravel(res.params["amplitudes"]),
                            ratio=float(np.ravel(res.params["ratios"])[-1]),
                            max_cycles=SINUSOID_MAX_CYCLE_GROWTH * int(res.params["cycles"]))
    if res.status != "ok":
        raise ReorientError(res.message)
    return guess_from_arrays(res.t, res.quaternion, res.theta, res.dtheta, res.ddtheta,
                             f"sinusoid ({math.degrees(turn):+.0f} deg, {scale:.0%} amplitude, {res.params['cycles']} cycles, "
                             f"{res.duration:.3g} s)")


def _from_result(res, method: str) -> Guess:
    eta = "" if res.eta is None else f", eta {res.eta[-1]:.3g}"
    return guess_from_arrays(res.t, res.quaternion, res.theta, res.dtheta, res.ddtheta,
                             f"{method} ({res.duration:.3g} s{eta})")


def gradient_guess(request: Request) -> Guess:
    """One offline gradient run with the scenario's parameters."""
    from baselines import gradient

    problem = request.problem
    return _from_result(gradient.run_gradient(problem, gradient.default_params(problem)), "gradient")


def adaptive_guess(request: Request) -> Guess:
    """One adaptive run (random targets seeded by ``request.seed``)."""
    from baselines import gradient
    from baselines.adaptive import run_adaptive

    problem = request.problem
    return _from_result(run_adaptive(problem, gradient.default_params(problem), seed=request.seed), "adaptive")


FAMILIES = (
    Family("sinusoid", sinusoid_guess, "the thesis's repeated sinusoids (section 2.2, baselines/sinusoid.py)",
           fallback=1, multistart_variants=SINUSOID_VARIANTS),
    Family("gradient", gradient_guess, "the thesis's offline gradient projection on eta (section 2.1.2)",
           both_ways=False),
    Family("adaptive", adaptive_guess, "the thesis's adaptive gradient method (section 2.1.3)", both_ways=False),
)
