"""The thesis's methods in the planner's method registry (:mod:`ocp.methods`).

:data:`METHODS` is what the ``reorient.methods`` entry point in ``pyproject.toml`` names, so that
``reorient compare`` (in this order), the studies and ``--methods`` find them by name. The algorithms load when a
method runs, not when it is registered. Every ``run`` returns an unverified result (the caller
verifies it, :func:`ocp.tools.compare.run_method`).

``gradient`` runs with the thesis's Table 2.1/2.2/2.3 parameters on its scenarios;
``gradient-search`` with our stored search result for the scenario
(:data:`baselines.gradient.FOUND_BY_SCENARIO`); ``adaptive`` starts from the thesis's table, as
the thesis does.

The thesis's methods turn the robot at zero angular momentum and bring it back to rest in its
start shape (its ``K dlambda = 0``, eq. 1.29): a problem with ``initial_momentum``, a landing shape
or a deadline is refused in one line (:meth:`ocp.problem.ReorientationProblem.check_zero_momentum_rest_to_rest`).
"""

from __future__ import annotations

from typing import Callable

from ocp.methods import Method, MethodSettings
from ocp.plan.result import Result
from ocp.problem import ReorientationProblem

__all__ = ["METHODS", "SINUSOID", "GRADIENT", "GRADIENT_SEARCH", "ADAPTIVE"]

Progress = Callable[[str], None]


def run_sinusoid(problem: ReorientationProblem, settings: MethodSettings, progress: Progress | None = None) -> Result:
    """Repeated sinusoids turning ``problem``'s turn (:func:`baselines.sinusoid.plan_sinusoid`).

    Options: ``amplitudes``, ``omega``, ``ratio``, ``starts``, ``max_cycles`` (searched or the
    function's defaults when absent).
    """
    from baselines.sinusoid import plan_sinusoid

    problem.check_zero_momentum_rest_to_rest("the sinusoid method")
    options = settings.options_for("sinusoid", ("amplitudes", "omega", "ratio", "starts", "max_cycles"))
    return plan_sinusoid(problem.robot, problem.limits, problem.initial_quaternion, problem.turn_axis_world,
                         problem.turn_angle, theta0=problem.joint_start, seed=settings.seed, rate_hz=settings.rate_hz,
                         progress=progress, **options)


def _run_gradient(name: str, problem: ReorientationProblem, settings: MethodSettings, search: bool) -> Result:
    from baselines import gradient

    problem.check_zero_momentum_rest_to_rest(f"the {name} method")
    options = settings.options_for(name, ("params", "initial_quaternion"))
    params = options.pop("params", None)
    if params is None:
        params = gradient.found_params(problem) if search else gradient.default_params(problem)
    return gradient.run_gradient(problem, params, rate_hz=settings.rate_hz, **options)


def run_gradient(problem: ReorientationProblem, settings: MethodSettings, progress: Progress | None = None) -> Result:
    """The offline gradient projection (:func:`baselines.gradient.run_gradient`) with the thesis's parameters.

    Options: ``params`` (default :func:`baselines.gradient.default_params`), ``initial_quaternion``.
    """
    return _run_gradient("gradient", problem, settings, search=False)


def run_gradient_search(problem: ReorientationProblem, settings: MethodSettings,
                        progress: Progress | None = None) -> Result:
    """The offline gradient projection with our search's parameters (:func:`baselines.gradient.found_params`).

    Options: ``params``, ``initial_quaternion``.
    """
    return _run_gradient("gradient-search", problem, settings, search=True)


def run_adaptive(problem: ReorientationProblem, settings: MethodSettings, progress: Progress | None = None) -> Result:
    """The adaptive method (:func:`baselines.adaptive.run_adaptive`), random targets seeded by ``settings.seed``.

    Options: ``params`` (default the thesis's table), ``t_lim``, ``initial_psi_offset``.
    """
    from baselines import gradient
    from baselines.adaptive import run_adaptive as adaptive

    problem.check_zero_momentum_rest_to_rest("the adaptive method")
    options = settings.options_for("adaptive", ("params", "t_lim", "initial_psi_offset"))
    params = options.pop("params", None)
    if params is None:
        params = gradient.default_params(problem)
    return adaptive(problem, params, seed=settings.seed, rate_hz=settings.rate_hz, **options)


SINUSOID = Method("sinusoid", "the thesis's repeated sinusoidal joint cycles (section 2.2)", run_sinusoid,
                  warm_start="sinusoid")
GRADIENT = Method("gradient", "the thesis's offline gradient projection on eta, its Table 2.1/2.2/2.3 parameters "
                              "(section 2.1.2)", run_gradient, warm_start="gradient")
GRADIENT_SEARCH = Method("gradient-search", "the offline gradient projection with our stored parameter search's "
                                            "result for the scenario", run_gradient_search)
ADAPTIVE = Method("adaptive", "the thesis's adaptive gradient method, from its table's parameters (section 2.1.3)",
                  run_adaptive, warm_start="adaptive")
METHODS = (SINUSOID, GRADIENT, GRADIENT_SEARCH, ADAPTIVE)
