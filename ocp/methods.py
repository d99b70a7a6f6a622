"""The one registry of methods: what ``reorient compare``, the studies and ``--methods`` ask for by name.

A :class:`Method` turns a problem into a :class:`~ocp.plan.result.Result`::

    chosen, settings = method("ocp"), MethodSettings(seed=0)
    result = chosen.run(problem, settings, progress)
    if not chosen.verified:
        result = verify(result, problem, settings.verify_settings())

This package registers one method, the planner ``ocp`` (:func:`ocp.solver.solve.solve`). Every
other comes from an installed plugin: an entry point of the ``reorient.methods`` group that names
a :class:`Method` or a tuple of them (:mod:`ocp.plugins`), loaded the first time the registry is
asked. The thesis's methods register themselves that way, from their own package; the planner
never imports them.

``run`` returns the method's plan unverified, unless :attr:`Method.verified` (the planner checks its
own plans with ``settings.verify_settings()``); :func:`ocp.tools.compare.run_method` is the caller
that verifies the others alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Callable, Iterable, Mapping

from ocp import plugins
from ocp.check.verify import DEFAULT_TOLERANCE_DEG, VerifySettings
from ocp.errors import InputError, PluginError
from ocp.plan.result import Result
from ocp.problem import ReorientationProblem

__all__ = ["Method", "MethodSettings", "register", "unregister", "method", "method_names", "methods", "PLANNER"]

Progress = Callable[[str], None]
GROUP = "reorient.methods"


@dataclass(frozen=True)
class MethodSettings:
    """What every method is run with.

    Attributes
    ----------
    seed : int
        Seed of the method's randomised parts (searches, random targets). The planner's plan does
        not depend on it: its warm-start seed is its ``seed`` option (:class:`~ocp.solver.solve.SolverSettings`).
    rate_hz : float
        Export sample rate of the trajectory (Hz).
    tolerance_deg : float
        Largest final attitude error counted as success (:meth:`verify_settings`).
    options : mapping of str to object
        The method's own options by name (e.g. the planner's ``nodes``); a method refuses names it
        does not take (:meth:`options_for`).
    """

    seed: int = 0
    rate_hz: float = 125.0
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise InputError(f"must be an integer (got {self.seed!r})", field="seed")
        if not self.rate_hz > 0:
            raise InputError(f"must be > 0 Hz (got {self.rate_hz})", field="rate")
        if not self.tolerance_deg > 0:
            raise InputError(f"must be > 0 deg (got {self.tolerance_deg})", field="tolerance")

    def verify_settings(self) -> VerifySettings:
        """How the caller verifies a plan made with these settings."""
        return VerifySettings(tolerance_deg=self.tolerance_deg)

    def options_for(self, method: str, known: Iterable[str]) -> dict[str, Any]:
        """:attr:`options` as keyword arguments of ``method``, which takes the names ``known``.

        Raises
        ------
        InputError
            An option ``method`` does not take (the message lists those it does).
        """
        known = tuple(known)
        unknown = sorted(set(self.options) - set(known))
        if unknown:
            raise InputError(f"the {method} method takes no option {', '.join(unknown)} "
                             f"(it takes {', '.join(known) or 'none'})", field="options")
        return dict(self.options)


@dataclass(frozen=True)
class Method:
    """A registered method.

    Attributes
    ----------
    name : str
        What compare, the studies and ``--methods`` call it.
    description : str
        One line for listings and ``--help``.
    run : callable
        ``run(problem, settings, progress=None) -> Result``: ``settings`` a :class:`MethodSettings`,
        ``progress`` a callable that receives one line per report.
    verified : bool
        Whether ``run``'s results are already verified with ``settings.verify_settings()`` (the
        planner's are); else they are unverified and the caller verifies them.
    warm_start : str or None
        The warm-start family (:func:`ocp.warmstart.family`) that starts the planner from this
        method's plans, if it can serve as one.
    """

    name: str
    description: str
    run: Callable[..., Result]
    verified: bool = False
    warm_start: str | None = None


_METHODS: dict[str, Method] = {}
_loaded = False


def register(method: Method) -> Method:
    """Add ``method`` to the registry (after the planner and the plugins' methods); returns it.

    Raises
    ------
    PluginError
        A method of that name is registered already.
    """
    if not isinstance(method, Method):
        raise PluginError(f"can only register a Method (got a {type(method).__name__})")
    if method.name in _METHODS:
        raise PluginError(f"two methods are called {method.name!r}")
    _METHODS[method.name] = method
    return method


def unregister(name: str) -> None:
    """Remove the method ``name`` (e.g. one a test registered); nothing if there is none."""
    _METHODS.pop(name, None)


def _load_plugins() -> None:
    global _loaded
    if _loaded:
        return
    found = plugins.load(GROUP, Method)
    taken = set(_METHODS)
    for plugin, obj in found:
        if obj.name in taken:
            raise PluginError(f"{GROUP} plugin {plugin!r} registers a second method called {obj.name!r}")
        taken.add(obj.name)
    _loaded = True
    for _, obj in found:
        register(obj)


def methods() -> list[Method]:
    """Every registered method: the planner, then the plugins' in the order they were found."""
    _load_plugins()
    return list(_METHODS.values())


def method_names() -> list[str]:
    """The names of :func:`methods`, in their order."""
    return [m.name for m in methods()]


def method(name: str) -> Method:
    """The method registered as ``name``; :class:`~ocp.errors.InputError` naming the choices otherwise."""
    _load_plugins()
    if name not in _METHODS:
        raise InputError(f"unknown method {name!r}; choose from {', '.join(_METHODS)}", field="methods")
    return _METHODS[name]


def _plan(problem: ReorientationProblem, settings: MethodSettings, progress: Progress | None = None) -> Result:
    """The planner: :func:`ocp.solver.solve.solve` with ``SolverSettings(rate_hz, tolerance_deg, **options)``."""
    from ocp.solver.solve import SolverSettings, solve

    names = [f.name for f in fields(SolverSettings) if f.name not in ("rate_hz", "tolerance_deg")]
    options = settings.options_for("ocp", names)
    solver = SolverSettings(rate_hz=settings.rate_hz, tolerance_deg=settings.tolerance_deg, **options)
    return solve(problem, solver, progress=progress)


PLANNER = register(Method("ocp", "the planner: direct collocation solved by IPOPT, verified (ocp.solver.solve)", _plan,
                          verified=True))
