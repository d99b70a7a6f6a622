"""The one registry of warm-start families, and the planner's single call for its guesses.

A *family* builds an initial trajectory (a :class:`~ocp.warmstart.guess.Guess`) for a problem from a
:class:`Request`: which way round to turn, a seed, and a variant number (what the variant
changes is the family's own business: more loops, another amplitude, one more gait cycle).
Each built-in family is one module that registers itself with :func:`register`; the registry
imports the modules listed in :data:`PROVIDERS` the first time a family is looked up, then the
families of installed plugins (the ``reorient.warmstarts`` entry points, :mod:`ocp.plugins`:
the thesis's methods register theirs that way, from their own package). So the planner asks for
a family by name and never imports the module that provides it.

``make_guesses(problem, strategy)`` is what :func:`ocp.solver.solve.solve` calls: a family name, a
path to a ``trajectory.csv``, an existing :class:`~ocp.warmstart.guess.Guess`, or ``"auto"``.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ocp import plugins
from ocp.errors import InputError, PluginError, ReorientError
from ocp.warmstart.guess import Guess
from ocp.problem import BIG_ROBOT_JOINTS, ReorientationProblem

__all__ = ["Request", "Family", "register", "family", "family_names", "make_guesses", "fitted_guess", "ways_round",
           "auto_family",
           "multistart_family", "PROVIDERS", "GROUP", "Progress"]

Progress = Callable[[str], None]

PROVIDERS = ("ocp.warmstart.loops", "ocp.warmstart.repeated_gait", "ocp.warmstart.file")
"""The built-in families' modules (each registers its family when imported)."""
GROUP = "reorient.warmstarts"
"""The entry-point group of the plugins' families: each names a :class:`Family` or a tuple of them."""


@dataclass(frozen=True)
class Request:
    """What a family is asked for.

    Attributes
    ----------
    problem : ReorientationProblem
    turn : float
        Signed turn (rad) about the problem's target axis: the turn angle, or the same attitude
        the other way round (``angle - 2 pi``).
    seed : int
        Seed of any randomised search.
    variant : int
        0 for the family's best guess; 1, 2, ... for different starts of a multi-start run.
    effort : int
        0 for the family's usual search; 1 for a wider one, asked for when the usual search found
        nothing (:func:`make_guesses`: more starts, more harmonics; a family may ignore it).
    path : Path or None
        The trajectory file, for the ``file`` family.
    progress : callable or None
        Receives one line per report of a long search.
    """

    problem: ReorientationProblem
    turn: float
    seed: int = 0
    variant: int = 0
    effort: int = 0
    path: Path | None = None
    progress: Progress | None = None


@dataclass(frozen=True)
class Family:
    """A registered warm-start family.

    Attributes
    ----------
    name : str
    build : callable
        ``build(request) -> Guess``; raises :class:`~ocp.errors.ReorientError` when the family
        has nothing to offer for this request (e.g. no sinusoid turns the robot that way).
    description : str
        One line for ``--help`` and the docs.
    both_ways : bool
        Whether the guess depends on :attr:`Request.turn` (False: one guess whichever way).
    prefer : callable or None
        ``prefer(problem) -> bool``: whether ``auto`` should use this family for ``problem``.
    fallback : int or None
        Rank among the families ``auto`` falls back to when its choice finds nothing (lower first;
        None: never a fallback, e.g. a file, or a method that takes minutes).
    wider : bool
        Whether the family has a wider search (:attr:`Request.effort` 1) to try when its usual one
        finds nothing.
    multistart_variants : mapping of int to int
        The starts of a multi-start run (:func:`ocp.solver.multistart.start_guess`) this family
        makes: start ``k`` -> the variant it asks for (with the run's seed; the way round of start
        ``k`` when :attr:`both_ways`). No two families claim the same start; starts nobody claims,
        or whose family finds nothing, are loops.
    """

    name: str
    build: Callable[[Request], Guess]
    description: str
    both_ways: bool = True
    prefer: Callable[[ReorientationProblem], bool] | None = None
    fallback: int | None = None
    wider: bool = False
    multistart_variants: Mapping[int, int] = field(default_factory=dict)


_FAMILIES: dict[str, Family] = {}
_loaded = False


def _add(fam: Family, source: str, into: dict[str, Family] | None = None) -> None:
    """Register ``fam`` (in ``into``, default the registry); a :class:`~ocp.errors.PluginError`
    naming ``source`` when its name or one of its multi-start starts is taken."""
    into = _FAMILIES if into is None else into
    if fam.name in into:
        raise PluginError(f"{source}: a second warm-start family called {fam.name!r}")
    for other in into.values():
        shared = sorted(set(fam.multistart_variants) & set(other.multistart_variants))
        if shared:
            raise PluginError(f"{source}: the {fam.name} family claims multi-start start {shared[0]}, "
                              f"which the {other.name} family makes")
    into[fam.name] = fam


def register(name: str, description: str, both_ways: bool = True,
             prefer: Callable[[ReorientationProblem], bool] | None = None,
             fallback: int | None = None, wider: bool = False,
             multistart_variants: Mapping[int, int] | None = None) -> Callable[[Callable[[Request], Guess]], Callable]:
    """Decorator: register ``build(request) -> Guess`` as the family ``name`` (see :class:`Family`)."""
    def decorate(build: Callable[[Request], Guess]) -> Callable[[Request], Guess]:
        _add(Family(name, build, description, both_ways, prefer, fallback, wider, dict(multistart_variants or {})),
             build.__module__)
        return build
    return decorate


def _load_providers() -> None:
    global _loaded
    if _loaded:
        return
    for module in PROVIDERS:
        importlib.import_module(module)
    families = dict(_FAMILIES)  # a plugin that fails leaves the registry as it was
    for plugin, fam in plugins.load(GROUP, Family):
        _add(fam, f"{GROUP} plugin {plugin!r}", families)
    _FAMILIES.update(families)
    _loaded = True


def family_names() -> list[str]:
    """Names of every registered family (``auto`` is not one: it is a policy over them)."""
    _load_providers()
    return sorted(_FAMILIES)


def family(name: str) -> Family:
    """The family registered as ``name``; :class:`~ocp.errors.InputError` naming the choices otherwise."""
    _load_providers()
    if name not in _FAMILIES:
        raise InputError(f"unknown warm start {name!r}; choose auto, {', '.join(sorted(_FAMILIES))} or a "
                         "trajectory.csv path", field="warm_start")
    return _FAMILIES[name]


def ways_round(problem: ReorientationProblem) -> list[float]:
    """The signed turns that reach the target: the angle and, within a turn, the other way round."""
    angle = problem.turn_angle
    return [turn for turn in (angle, angle - 2 * math.pi) if abs(turn) <= math.radians(359.0)]


AUTO_EXTRA_SEEDS = 2
AUTO_EXTRA_SEEDS_JOINTS = (3,)
"""With ``auto`` and the loops family, robots with this many joints, not all parallel, get loop
searches with ``AUTO_EXTRA_SEEDS`` more seeds, both ways round: each start costs one coarse-mesh
IPOPT run, and the solver keeps the best and refines it. Measured (default settings, warm caches):

* 3 joints: spatial4-flip 4.55 -> 4.36 s (seeds 0-3 range from 4.31 to 5.51 s after refinement),
  random4-s0 (``bench --scaling``) 1.517 -> 1.343 s, for about 2-3 s more wall time;
* 2 joints: a two-dimensional loop space, where more seeds find the same loops: random3-s0 took
  1631 instead of 866 IPOPT iterations (49 s instead of 20 s) for the same duration;
* parallel axes (planar3-flip): the six starts of seeds 0-2 end within 0.3 % of each other on the
  coarse mesh, so ``auto`` takes one seed and one way round there;
* 4 joints and more: each coarse run costs seconds; not enabled."""


# Why big robots (ocp.problem.BIG_ROBOT_JOINTS) get a warm start one way round only, with ``auto``
# (the shorter; at 180 deg, the angle's own sign): each start costs a whole coarse-mesh IPOPT run,
# the bulk of their solve (solo12-righting: about 150 s), and at 180 deg the other way round offers
# no other optimum. A rest-to-rest motion played backwards returns the shape path's inverse
# rotation, Rot(u, pi)^-1 = Rot(u, pi), within the same limits, in the same time, so both ways
# round have the same optimal duration. The second start only lands elsewhere because IPOPT's path
# and the Radau mesh are not time-symmetric: on spatial4-flip the two ways of one loop end
# 0.7-4.6 % apart on the coarse mesh, either way the better, which is what ``--starts K`` offers.


def _parallel_axes(problem: ReorientationProblem) -> bool:
    axes = problem.robot.axes
    return bool(np.all(np.linalg.norm(np.cross(axes, axes[0]), axis=1) < 1e-9))


def multistart_family(k: int) -> tuple[Family, int] | None:
    """The family that makes start ``k`` of a multi-start run and the variant it asks for
    (:attr:`Family.multistart_variants`), or None: loops."""
    _load_providers()
    for fam in _FAMILIES.values():
        if k in fam.multistart_variants:
            return fam, fam.multistart_variants[k]
    return None


def auto_family(problem: ReorientationProblem, progress: Progress | None = None) -> str:
    """The family ``auto`` picks: the first family (the built-ins in :data:`PROVIDERS` order, then
    the plugins') whose ``prefer`` hook claims the problem, else ``loops``."""
    _load_providers()
    for fam in _FAMILIES.values():
        if fam.prefer is not None and fam.prefer(problem):
            return fam.name
    return "loops"


def make_guesses(problem: ReorientationProblem, strategy: str | Path | Guess = "auto", seed: int = 0,
                 progress: Progress | None = None) -> list[Guess]:
    """Initial guesses to try, shortest first.

    A turn of ``phi`` about ``u`` is also one of ``phi - 2 pi``; at 180 deg both ways round are
    equally long and IPOPT lands on different local optima from them, so families that depend
    on the way round are asked for both and the solver keeps the better solution; with ``auto``,
    robots whose joints are all parallel, or that have :data:`~ocp.problem.BIG_ROBOT_JOINTS` joints or more,
    get the shorter way only.

    Parameters
    ----------
    problem : ReorientationProblem
    strategy : str, path or Guess
        ``auto`` (:func:`auto_family`), a family name (:func:`family_names`), a path to a
        ``trajectory.csv`` (the ``file`` family), or a :class:`~ocp.warmstart.guess.Guess` (used as is).
    seed : int
    progress : callable, optional

    Raises
    ------
    InputError
        Unknown strategy.
    ReorientError
        The family found nothing turning the body toward the target.
    """
    if isinstance(strategy, Guess):
        return [strategy]
    name = str(strategy)
    path = None
    seeds = [seed]
    parallel = _parallel_axes(problem)
    if name == "auto":
        name = auto_family(problem, progress)
        if name == "loops" and problem.n_joints in AUTO_EXTRA_SEEDS_JOINTS and not parallel:
            seeds = [seed + k for k in range(1 + AUTO_EXTRA_SEEDS)]
    elif name not in family_names():
        name, path = "file", Path(name)
    fam = family(name)
    one_way = strategy == "auto" and (name == "loops" and parallel or problem.n_joints >= BIG_ROBOT_JOINTS)
    found, failures = _build(fam, problem, seeds, one_way, 0, path, progress)
    if not found and name != "file":
        # nothing from the usual search: a wider search of the same family, then (with auto) the other
        # families that offer themselves as fallbacks, in their rank order, until one turns the body
        others = [f for f in _FAMILIES.values() if f.fallback is not None and f.name != name] if strategy == "auto" else []
        wider = [(fam, 1)] if fam.wider else []
        for fallback, effort in wider + [(f, 0) for f in sorted(others, key=lambda f: f.fallback)]:
            found, more = _build(fallback, problem, seeds, one_way, effort, path, progress)
            failures += more
            if found:
                if progress is not None:
                    progress(f"warm start: {name} found nothing ({'; '.join(failures[:1])}); "
                             f"{fallback.name}{' with a wider search' if fallback is fam else ''} did")
                break
    if not found:
        raise ReorientError(f"the {name} warm start found nothing turning the body toward the target "
                            f"({'; '.join(dict.fromkeys(failures))}); give a warm start trajectory "
                            "(--warm-start FILE.csv)")
    found.sort(key=lambda g: g.duration)
    return [fitted_guess(problem, g) for g in found]


def fitted_guess(problem: ReorientationProblem, guess: Guess) -> Guess:
    """``guess`` made to fit what the families do not know of (they plan zero-momentum motions back to
    the start shape): with a landing shape, the joints carried to it along the way by a smooth blend
    ``theta + (1 - cos(pi t / T)) / 2 (end - start)``; with angular momentum or a landing shape, the
    attitude re-simulated from the joint motion (under the problem's momentum: the drift adds to the
    turn). Unchanged otherwise, and for a solved transcription (it carries its own attitude)."""
    if guess.plan is not None or not (problem.drifts or not problem.returns):
        return guess
    from dataclasses import replace

    from ocp.check.simulate import JointMotion, simulate

    theta, dtheta, ddtheta, source = guess.theta, guess.dtheta, guess.ddtheta, guess.source
    if not problem.returns:
        span = guess.duration
        phase = np.pi * guess.t / span
        shift = problem.end_joints - problem.joint_start
        theta = theta + 0.5 * (1 - np.cos(phase))[:, None] * shift
        dtheta = dtheta + (0.5 * np.pi / span * np.sin(phase))[:, None] * shift
        ddtheta = ddtheta + (0.5 * (np.pi / span) ** 2 * np.cos(phase))[:, None] * shift
        source += ", blended to the end shape"
    motion = JointMotion.from_samples(guess.t, theta, dtheta)
    sim = simulate(problem.robot, motion, problem.initial_quaternion, t_eval=guess.t, rtol=1e-8, atol=1e-9,
                   momentum=problem.initial_momentum)
    return replace(guess, quaternion=sim.quaternion, theta=theta, dtheta=dtheta, ddtheta=ddtheta,
                   source=source + (", drifting" if problem.drifts else ""))


def _build(fam: Family, problem: ReorientationProblem, seeds: list[int], one_way: bool, effort: int,
           path: Path | None, progress: Progress | None) -> tuple[list[Guess], list[str]]:
    """``fam``'s guesses for every seed and way round (the shorter only with ``one_way``), and the
    reasons of the requests that found nothing."""
    turns = ways_round(problem) if fam.both_ways else [problem.turn_angle]
    # one way round: the shorter at zero momentum (both ways then take as long, see above); a drift
    # helps one way and opposes the other, so with angular momentum both guesses are built (cheap) and
    # the shorter guess is kept (planar3-spin from -10 deg: 170 deg against the drift needed 283 deg of
    # loops, 6.4 s, and IPOPT found it locally infeasible; the 190 deg with it verifies)
    shortest_guess = one_way and problem.drifts and len(turns) > 1
    if one_way and not shortest_guess:
        turns = sorted(turns, key=abs)[:1]
    found: list[Guess] = []
    failures = []
    for s in seeds:
        built = []
        for turn in turns:
            try:
                built.append(fam.build(Request(problem, turn, s, 0, effort, path, progress)))
            except ReorientError as exc:
                if isinstance(exc, InputError):
                    raise
                failures.append(str(exc))
        found += sorted(built, key=lambda g: g.duration)[:1] if shortest_guess else built
    return found, failures
