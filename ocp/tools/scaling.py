"""``reorient bench --scaling``: how the planner's cost grows with the mesh and with the robot.

This module owns the scaling study and the files it writes. Two sweeps:

* **intervals**: one fixed problem (default the scenario ``planar3-flip``), one warm start
  computed once with :func:`~ocp.warmstart.make_guesses` and shared by every point, and for each
  number of mesh intervals ``N`` a single IPOPT run on exactly ``N`` intervals (no coarse mesh,
  no refinement), then the usual sampling and verification;
* **links**: for each number of links ``n``, the seeded random physical 3D chain
  :func:`~ocp.model.chains.random_chain` ``(n, seed)`` turned by a fixed angle (default 90 deg) about a
  fixed world axis (default x), from rest in the straight shape, with the chain's own speed and
  acceleration limits, minimum time, solved by the default path :func:`~ocp.solver.solve.solve` (auto
  warm start, coarse mesh, mesh fitted to the duration, verification).

Each point is a :class:`ScalingPoint`; :func:`fit_power_law` fits ``y = c x^p`` by least
squares on ``log y`` against ``log x`` (:func:`numpy.polyfit`). A failed point is reported and
left out of the fits: in the intervals sweep a point fails when IPOPT does not converge (a
converged run on a coarse mesh may miss the 0.01 deg verification tolerance through
discretisation error alone; its timing still counts, and the table says it did not verify);
in the links sweep a point fails when the plan does not verify.

IPOPT's own split of time comes from the solver statistics: ``eval_s`` is the sum of the
``t_wall_nlp_*`` fields (the CasADi function evaluations: objective, constraints, their
derivatives and the Lagrangian Hessian), ``ipopt_internal_s`` is the rest of the IPOPT run,
mostly the factorisations of the KKT system. With several IPOPT runs (links sweep) both are
those of the run whose solution was kept (the final mesh's).

:func:`run_scaling` computes and reports through an optional ``progress`` callback; it never
prints. :func:`write_scaling` is the I/O leaf: ``scaling.csv`` (one table, a ``sweep`` column
says which sweep a row belongs to; columns in :data:`CSV_COLUMNS`), ``scaling.md`` (the tables,
the fitted slopes, the targets and the command) and ``scaling.png`` through :mod:`ocp.viz.plots`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import numbers
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Literal, Sequence

import numpy as np

from ocp.tools.bench import machine_description
from ocp.model.chains import random_chain
from ocp.errors import InputError, ReorientError
from ocp.problem import ReorientationProblem
from ocp.plan.result import Result
from ocp.problem.limits import Limits
from ocp.model.robot import Robot
from ocp.solver.ipopt import evaluation_time
from ocp.solver.solve import SolverSettings, solve
from ocp.warmstart import make_guesses

__all__ = ["ScalingConfig", "ScalingPoint", "PowerFit", "ScalingStudy", "CSV_COLUMNS", "SCHEMA_VERSION",
           "DEFAULT_INTERVALS", "DEFAULT_LINKS", "TARGET_SLOPE", "TARGET_LINKS", "TARGET_WALL_S",
           "chain_problem", "fit_power_law", "fit_points", "run_scaling", "write_scaling", "scaling_report"]

Progress = Callable[[str], None]
Sweep = Literal["intervals", "links"]

SCHEMA_VERSION = 1
DEFAULT_INTERVALS = (25, 50, 100, 200, 400, 800)
DEFAULT_LINKS = (3, 4, 5, 6, 7, 8, 9, 10)
# The benchmark goals (reported as met or missed; timings are noisy, so they never fail a run).
TARGET_SLOPE = 1.3       # fitted log-log slope of the solve time against N
TARGET_LINKS = 10        # the chain whose turn must solve and verify ...
TARGET_WALL_S = 60.0     # ... within this wall time (warm start, build, solve, verification)

CSV_COLUMNS = ("sweep", "problem", "n_links", "n_joints", "N", "degree", "guess_s", "build_s", "solve_s", "rest_s",
               "wall_s", "iterations", "ipopt_runs", "s_per_iteration", "eval_s", "ipopt_internal_s", "status",
               "converged", "verified", "duration_s", "attitude_error_deg", "fit", "note")


def _quiet(line: str) -> None:
    """The default progress callback: say nothing."""


def _int_tuple(values: Sequence[int], name: str, minimum: int, why: str) -> tuple[int, ...]:
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < minimum:
            raise InputError(f"each value must be an integer >= {minimum}{why} (got {v!r})", field=name)
        out.append(int(v))
    if len(set(out)) != len(out):
        raise InputError(f"values must be distinct (got {out})", field=name)
    return tuple(sorted(out))


@dataclass(frozen=True)
class ScalingConfig:
    """What the scaling study measures.

    Attributes
    ----------
    intervals : tuple of int
        Mesh intervals ``N`` of the intervals sweep (each >= 2; sorted; empty: skip the sweep).
    links : tuple of int
        Numbers of links of the links sweep (each >= 3; sorted; empty: skip the sweep).
    scenario : str
        Built-in scenario name or scenario TOML file of the intervals sweep.
    seed : int
        Seed of :func:`~ocp.model.chains.random_chain` (the same for every chain).
    turn_deg : float
        Turn of the chains' first link, deg, in (0, 180].
    axis : tuple of float, shape (3,)
        World axis of that turn (normalised here).
    max_duration_s : float
        Upper bound of the chains' free duration, s (the lower bound is 0.1 s).
    settings : SolverSettings
        Solver settings of both sweeps; the intervals sweep replaces ``nodes`` by each ``N`` and
        sets ``max_refinements = 0`` and ``controller_exact = False`` (one IPOPT run per point, verified by
        the C1 Hermite replay, as the planner judges a mesh before aligning it with the export grid).
    """

    intervals: tuple[int, ...] = DEFAULT_INTERVALS
    links: tuple[int, ...] = DEFAULT_LINKS
    scenario: str = "planar3-flip"
    seed: int = 0
    turn_deg: float = 90.0
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    max_duration_s: float = 60.0
    settings: SolverSettings = field(default_factory=SolverSettings)

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalise fields once, here
        set_(self, "intervals", _int_tuple(self.intervals, "intervals", 2, ""))
        set_(self, "links", _int_tuple(self.links, "links", 3, " (a 2-link chain cannot turn over a closed joint loop)"))
        if not self.intervals and not self.links:
            raise InputError("give at least one value for intervals or links", field="intervals")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise InputError(f"must be a non-negative integer (got {self.seed!r})", field="seed")
        if not (math.isfinite(self.turn_deg) and 0 < self.turn_deg <= 180):
            raise InputError(f"must be in (0, 180] deg (got {self.turn_deg})", field="turn_deg")
        axis = np.asarray(self.axis, float).ravel()
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
            raise InputError(f"must be a non-zero finite 3-vector (got {np.ravel(self.axis).tolist()})", field="axis")
        set_(self, "axis", tuple(float(v) for v in axis / np.linalg.norm(axis)))
        if not (math.isfinite(self.max_duration_s) and self.max_duration_s > 0.1):
            raise InputError(f"must be a finite number > 0.1 s (got {self.max_duration_s})", field="max_duration_s")
        if not isinstance(self.settings, SolverSettings):
            raise InputError(f"must be a SolverSettings (got {type(self.settings).__name__})", field="settings")


@dataclass(frozen=True)
class ScalingPoint:
    """One timed solve. Times in seconds of wall clock.

    Attributes
    ----------
    sweep : {"intervals", "links"}
    problem : str
        Scenario name (intervals sweep) or robot name (links sweep).
    n_links, n_joints, nodes, degree : int
        Robot size; mesh intervals ``N`` and collocation degree of the final mesh.
    guess_s, build_s, solve_s : float
        Warm start (``make_guesses``; about 0 in the intervals sweep, whose shared warm start is
        :attr:`ScalingStudy.guess_s`), NLP construction and IPOPT, summed over the IPOPT runs.
    rest_s : float
        ``wall_s`` minus the three above: reachability check, sampling and verification.
    wall_s : float
        The whole :func:`~ocp.solver.solve.solve` call.
    iterations, ipopt_runs : int
        IPOPT iterations summed over the runs, and the number of runs.
    eval_s, ipopt_internal_s : float
        Of the IPOPT run whose solution was kept (the final mesh's): time in function
        evaluations (``t_wall_nlp_*``), and the rest of that run.
    status : str
        IPOPT's return status of that run, or ``error`` when no plan came out.
    converged, verified : bool
    duration_s, attitude_error_deg : float
        The plan's duration and its verified final attitude error (NaN without a plan).
    note : str
        Why a point failed, in words (empty otherwise).
    """

    sweep: Sweep
    problem: str
    n_links: int
    n_joints: int
    nodes: int
    degree: int
    guess_s: float
    build_s: float
    solve_s: float
    rest_s: float
    wall_s: float
    iterations: int
    ipopt_runs: int
    eval_s: float
    ipopt_internal_s: float
    status: str
    converged: bool
    verified: bool
    duration_s: float
    attitude_error_deg: float
    note: str = ""

    @property
    def s_per_iteration(self) -> float:
        return self.solve_s / self.iterations if self.iterations > 0 else math.nan

    @property
    def usable(self) -> bool:
        """Counted in the fits: converged (intervals sweep) or verified (links sweep)."""
        return self.converged if self.sweep == "intervals" else self.verified

    @property
    def x(self) -> int:
        """The swept variable: ``N`` or the number of links."""
        return self.nodes if self.sweep == "intervals" else self.n_links

    def row(self) -> dict[str, object]:
        """The point as a ``scaling.csv`` row (keys :data:`CSV_COLUMNS`)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values["N"] = values.pop("nodes")
        values["s_per_iteration"] = self.s_per_iteration
        values["fit"] = self.usable
        return {k: values[k] for k in CSV_COLUMNS}


@dataclass(frozen=True)
class PowerFit:
    """A least-squares fit ``y = prefactor * x ** slope`` on log-log data.

    Attributes
    ----------
    name : str
        What was fitted, e.g. ``solve time vs N``.
    slope, prefactor : float
        NaN with fewer than 2 usable points.
    points : int
        Points used.
    excluded : tuple of str
        The failed points left out, each as ``x=value``.
    """

    name: str
    slope: float
    prefactor: float
    points: int
    excluded: tuple[str, ...] = ()


@dataclass(frozen=True)
class ScalingStudy:
    """Everything one scaling study measured.

    Attributes
    ----------
    config : ScalingConfig
    intervals, links : tuple of ScalingPoint
        One point per swept value, in order.
    fits : tuple of PowerFit
    guess_s : float
        Time of the intervals sweep's one shared warm start (0 without that sweep).
    guess_source : str
    elapsed_s : float
        The whole study.
    machine : str
    """

    config: ScalingConfig
    intervals: tuple[ScalingPoint, ...]
    links: tuple[ScalingPoint, ...]
    fits: tuple[PowerFit, ...]
    guess_s: float
    guess_source: str
    elapsed_s: float
    machine: str

    @property
    def points(self) -> tuple[ScalingPoint, ...]:
        return self.intervals + self.links

    @property
    def failures(self) -> tuple[ScalingPoint, ...]:
        """Points that failed (see :attr:`ScalingPoint.usable`)."""
        return tuple(p for p in self.points if not p.usable)

    def fit(self, name: str) -> PowerFit:
        """The fit called ``name``; raises KeyError if there is none."""
        for f in self.fits:
            if f.name == name:
                return f
        raise KeyError(name)

    def targets(self) -> list[tuple[str, str, str]]:
        """The benchmark goals as ``(goal, measured, verdict)``, verdict ``met``, ``missed`` or ``not measured``."""
        out = []
        slope = self.fit("solve time vs N").slope if self.intervals else math.nan
        out.append((f"solve time grows at most ~linearly with N (fitted slope <= {TARGET_SLOPE:g})",
                    "-" if math.isnan(slope) else f"slope {slope:.2f}",
                    "not measured" if math.isnan(slope) else ("met" if slope <= TARGET_SLOPE else "missed")))
        chain = [p for p in self.links if p.n_links == TARGET_LINKS]
        goal = f"a {TARGET_LINKS}-link 3D chain's {self.config.turn_deg:g} deg turn solves and verifies in <= {TARGET_WALL_S:g} s"
        if not chain:
            out.append((goal, "-", "not measured"))
        else:
            p = chain[0]
            ok = p.verified and p.wall_s <= TARGET_WALL_S
            out.append((goal, f"{p.wall_s:.1f} s, {'verified' if p.verified else 'not verified'}", "met" if ok else "missed"))
        return out


# --------------------------------------------------------------------------------------------
# Computation
# --------------------------------------------------------------------------------------------

def fit_power_law(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares power law through ``(x, y)``: ``y ~ prefactor * x ** slope``.

    Parameters
    ----------
    x, y : array_like, shape (m,)
        Positive values, ``m >= 2`` with at least two distinct ``x``.

    Returns
    -------
    slope, prefactor : float
        From :func:`numpy.polyfit` of degree 1 on ``(log x, log y)``.

    Raises
    ------
    InputError
        If the shapes differ, fewer than two distinct ``x`` are given, or a value is not
        finite and positive.
    """
    lx, ly = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    if lx.shape != ly.shape:
        raise InputError(f"x and y must have the same length (got {lx.size} and {ly.size})")
    if np.unique(lx).size < 2:
        raise InputError(f"a power-law fit needs at least 2 distinct x (got {lx.tolist()})")
    if not (np.all(np.isfinite(lx)) and np.all(np.isfinite(ly)) and np.all(lx > 0) and np.all(ly > 0)):
        raise InputError("a log-log fit needs finite positive x and y")
    slope, intercept = np.polyfit(np.log(lx), np.log(ly), 1)
    return float(slope), float(math.exp(intercept))


def fit_points(name: str, points: Sequence[ScalingPoint], value: Callable[[ScalingPoint], float]) -> PowerFit:
    """Fit ``value(point)`` against each point's swept variable over the usable points.

    Parameters
    ----------
    name : str
    points : sequence of ScalingPoint, length m
    value : callable
        The fitted quantity of one point (s, or a count); non-positive or NaN values are skipped.

    Returns
    -------
    PowerFit
        NaN slope and prefactor with fewer than 2 distinct usable ``x``; ``excluded`` lists
        the failed points.
    """
    used = [p for p in points if p.usable and value(p) > 0 and math.isfinite(value(p))]
    excluded = tuple(f"{'N' if p.sweep == 'intervals' else 'n'}={p.x}" for p in points if not p.usable)
    if len({p.x for p in used}) < 2:
        return PowerFit(name, math.nan, math.nan, len(used), excluded)
    slope, prefactor = fit_power_law([p.x for p in used], [value(p) for p in used])
    return PowerFit(name, slope, prefactor, len(used), excluded)


def chain_problem(robot: Robot, turn_deg: float = 90.0, axis: Sequence[float] = (1.0, 0.0, 0.0),
                  max_duration_s: float = 60.0) -> ReorientationProblem:
    """The links sweep's problem for ``robot``: turn link 1 by ``turn_deg`` about the world ``axis``.

    From the identity attitude, at rest in the straight shape (every joint at 0, which is also
    the end shape), with the robot's own limits, free duration in ``[0.1, max_duration_s]`` s,
    minimum time.

    Parameters
    ----------
    robot : Robot
    turn_deg : float
    axis : array_like, shape (3,)
        World axis (normalised here).
    max_duration_s : float

    Returns
    -------
    ReorientationProblem
        Named after the robot.
    """
    u = np.asarray(axis, float)
    u = u / np.linalg.norm(u)
    half = math.radians(turn_deg) / 2.0
    target = np.concatenate([[math.cos(half)], math.sin(half) * u])
    return ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0.0, 0.0, 0.0]),
                                target_quaternion=target, joint_start=np.zeros(robot.n_joints),
                                limits=Limits.from_robot(robot), duration=(0.1, max_duration_s),
                                objective={"time": 1.0}, name=robot.name)


def _point(sweep: Sweep, problem: ReorientationProblem, result: Result, wall: float) -> ScalingPoint:
    params = result.params
    history = params.get("history", [])
    # the statistics are those of the run whose solution was kept: with two warm starts on the
    # coarse mesh that need not be the last run; its entry has the result's mesh and duration
    kept = [h for h in history if h["nodes"] == params["nodes"] and h["duration"] == result.duration]
    kept_solve = float(kept[-1]["solve_time_s"]) if kept else math.nan
    evals = evaluation_time(params.get("ipopt_stats", {}))
    guess = float(params.get("guess_time_s", 0.0))
    ver = result.verification
    note = ""
    if not result.converged:
        note = result.message
    elif not result.success and ver is not None and ver.reasons:
        note = "; ".join(ver.reasons)
    return ScalingPoint(
        sweep=sweep, problem=problem.name, n_links=problem.robot.n_links, n_joints=problem.n_joints,
        nodes=int(params["nodes"]), degree=int(params["degree"]), guess_s=guess, build_s=result.build_time_s,
        solve_s=result.solve_time_s, rest_s=max(0.0, wall - guess - result.build_time_s - result.solve_time_s),
        wall_s=wall, iterations=int(result.iterations), ipopt_runs=max(1, len(history)), eval_s=evals,
        ipopt_internal_s=max(0.0, kept_solve - evals) if kept else math.nan, status=result.status,
        converged=bool(result.converged), verified=bool(result.success), duration_s=float(result.duration),
        attitude_error_deg=float(ver.attitude_error_deg) if ver is not None else math.nan, note=note)


def _failed_point(problem: ReorientationProblem, wall: float, message: str) -> ScalingPoint:
    nan = math.nan
    return ScalingPoint(sweep="links", problem=problem.name, n_links=problem.robot.n_links, n_joints=problem.n_joints,
                        nodes=0, degree=0, guess_s=nan, build_s=nan, solve_s=nan, rest_s=nan, wall_s=wall,
                        iterations=0, ipopt_runs=0, eval_s=nan, ipopt_internal_s=nan, status="error",
                        converged=False, verified=False, duration_s=nan, attitude_error_deg=nan, note=message)


def _verdict(p: ScalingPoint) -> str:
    if not p.converged:
        return f"FAILED ({p.note})"
    return "verified" if p.verified else f"not verified ({p.note})"


def _intervals_sweep(config: ScalingConfig, say: Progress) -> tuple[list[ScalingPoint], float, str]:
    from ocp.problem.scenario import load_scenario
    problem = load_scenario(config.scenario)
    started = time.perf_counter()
    guess = make_guesses(problem, "auto", config.settings.seed)[0]
    guess_s = time.perf_counter() - started
    say(f"scaling: intervals sweep on {problem.name} ({problem.robot.name}): warm start {guess.source} "
        f"in {guess_s:.1f} s, the same for every N")
    points = []
    for k, n in enumerate(config.intervals, start=1):
        settings = dataclasses.replace(config.settings, nodes=n, max_refinements=0, controller_exact=False,
                                       interpolation="cubic")
        started = time.perf_counter()
        result = solve(problem, settings, guess=guess)
        p = _point("intervals", problem, result, time.perf_counter() - started)
        points.append(p)
        share = p.eval_s / p.solve_s if p.solve_s > 0 else math.nan
        say(f"scaling: N={n} ({k}/{len(config.intervals)}): {result.message}, {p.iterations} iterations, "
            f"solve {p.solve_s:.2f} s ({p.s_per_iteration * 1e3:.1f} ms/iteration, evaluations {100 * share:.0f} %), "
            f"T = {p.duration_s:.4g} s, {_verdict(p)}; {p.wall_s:.1f} s")
    return points, guess_s, guess.source


def _links_sweep(config: ScalingConfig, say: Progress) -> list[ScalingPoint]:
    points = []
    say(f"scaling: links sweep: random_chain(n, seed={config.seed}), {config.turn_deg:g} deg about "
        f"{np.round(config.axis, 6).tolist()}, default solve")
    for k, n in enumerate(config.links, start=1):
        problem = chain_problem(random_chain(n, config.seed), config.turn_deg, config.axis, config.max_duration_s)
        started = time.perf_counter()
        try:
            result = solve(problem, config.settings)
        except ReorientError as exc:  # e.g. a warm start that found nothing: a failed point, not a failed study
            p = _failed_point(problem, time.perf_counter() - started, str(exc))
        else:
            p = _point("links", problem, result, time.perf_counter() - started)
        points.append(p)
        if p.status == "error":
            say(f"scaling: n={n} ({k}/{len(config.links)}): {problem.name}: FAILED ({p.note}); {p.wall_s:.1f} s")
            continue
        say(f"scaling: n={n} ({k}/{len(config.links)}): {problem.name}, {p.n_joints} joints: {p.iterations} "
            f"iterations in {p.ipopt_runs} IPOPT runs, final N = {p.nodes}, T = {p.duration_s:.4g} s, {_verdict(p)}; "
            f"{p.wall_s:.1f} s (warm start {p.guess_s:.1f}, solve {p.solve_s:.1f})")
    return points


def run_scaling(config: ScalingConfig | None = None, progress: Progress | None = None) -> ScalingStudy:
    """Run both sweeps of ``config`` and fit the slopes.

    Parameters
    ----------
    config : ScalingConfig, optional
    progress : callable, optional
        Receives one line per point (``scaling: N=200 (4/6): ...``).

    Returns
    -------
    ScalingStudy
        Fits: ``solve time vs N``, ``time per iteration vs N``, ``iterations vs N``,
        ``solve time vs links`` and ``wall time vs links``, each over the usable points only.

    Raises
    ------
    InputError
        If the intervals sweep's scenario cannot be loaded or is unreachable.
    """
    config = config or ScalingConfig()
    say = progress or _quiet
    started = time.perf_counter()
    intervals, guess_s, guess_source = _intervals_sweep(config, say) if config.intervals else ([], 0.0, "")
    links = _links_sweep(config, say) if config.links else []
    fits = []
    if intervals:
        fits += [fit_points("solve time vs N", intervals, lambda p: p.solve_s),
                 fit_points("time per iteration vs N", intervals, lambda p: p.s_per_iteration),
                 fit_points("iterations vs N", intervals, lambda p: float(p.iterations))]
    if links:
        fits += [fit_points("solve time vs links", links, lambda p: p.solve_s),
                 fit_points("wall time vs links", links, lambda p: p.wall_s)]
    return ScalingStudy(config=config, intervals=tuple(intervals), links=tuple(links), fits=tuple(fits),
                        guess_s=guess_s, guess_source=guess_source, elapsed_s=time.perf_counter() - started,
                        machine=machine_description())


# --------------------------------------------------------------------------------------------
# Reports and files (leaves)
# --------------------------------------------------------------------------------------------

_INTERVAL_TABLE = (("N", "N"), ("iterations", "iterations"), ("build_s", "build s"), ("solve_s", "solve s"),
                   ("s_per_iteration", "s/iteration"), ("eval_s", "evals s"), ("ipopt_internal_s", "IPOPT rest s"),
                   ("duration_s", "T s"), ("attitude_error_deg", "error deg"), ("verified", "verified"),
                   ("wall_s", "wall s"))
_LINKS_TABLE = (("n_links", "links"), ("n_joints", "joints"), ("N", "N"), ("iterations", "iterations"),
                ("guess_s", "warm start s"), ("build_s", "build s"), ("solve_s", "solve s"), ("eval_s", "final evals s"),
                ("ipopt_internal_s", "final IPOPT rest s"), ("duration_s", "T s"),
                ("attitude_error_deg", "error deg"), ("verified", "verified"), ("wall_s", "wall s"))


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.3g}" if (abs(value) < 1e-2 and value != 0) else f"{value:.3f}" if abs(value) < 100 else f"{value:.1f}"
    return str(value)


def _table(points: Sequence[ScalingPoint], columns) -> str:
    head = "| " + " | ".join(title for _, title in columns) + " |\n|" + "---|" * len(columns) + "\n"
    rows = [p.row() for p in points]
    return head + "".join("| " + " | ".join(_cell(r[key]) for key, _ in columns) + " |\n" for r in rows)


def _slope_line(f: PowerFit) -> str:
    text = f"{f.name}: " + ("not fitted (fewer than 2 usable points)" if math.isnan(f.slope)
                            else f"slope {f.slope:.2f} ({f.points} points)")
    if f.excluded:
        text += "; left out (failed): " + ", ".join(f.excluded)
    return text


def scaling_report(study: ScalingStudy) -> str:
    """The tables, slopes and targets as plain markdown lines (what ``reorient bench --scaling`` prints)."""
    cfg = study.config
    parts = []
    if study.intervals:
        sx = cfg.settings
        intro = (f"One warm start for every N ({study.guess_source}, {study.guess_s:.2f} s, not included below). "
                 f"Transcription {sx.transcription}, degree {sx.degree}. evals = IPOPT's function evaluations "
                 "(`t_wall_nlp_*`), IPOPT rest = the rest of the run (mostly the KKT factorisations); verified = "
                 f"re-simulated within {sx.tolerance_deg:g} deg (a coarse mesh may miss it by discretisation error "
                 "alone; only a run that does not converge is left out of the fits).")
        parts.append(f"## Intervals: {study.intervals[0].problem}, one IPOPT run per N\n\n{intro}\n\n"
                     + _table(study.intervals, _INTERVAL_TABLE))
    if study.links:
        intro = ("From rest in the straight shape, the chains' own limits (7 rad/s, 300 rad/s^2), minimum time in "
                 f"[0.1, {cfg.max_duration_s:g}] s; verified = re-simulated within {cfg.settings.tolerance_deg:g} deg "
                 "(a chain that does not verify is left out of the fits). wall = warm start + build + solve + "
                 "verification; solve sums every IPOPT run (both warm starts on the coarse mesh, the fitted mesh, "
                 "refinements); final evals / IPOPT rest split the run whose solution was kept.")
        parts.append(f"## Links: `random_chain(n, seed={cfg.seed})`, {cfg.turn_deg:g} deg about "
                     f"{np.round(cfg.axis, 6).tolist()}, default `solve`\n\n{intro}\n\n" + _table(study.links, _LINKS_TABLE))
    slopes = "\n".join(f"- {_slope_line(f)}" for f in study.fits)
    parts.append("## Fitted log-log slopes\n\n" + slopes + "\n")
    targets = "\n".join(f"- {goal}: {measured}: **{verdict}**" for goal, measured, verdict in study.targets())
    parts.append("## Targets\n\n" + targets + "\n")
    return "\n".join(parts)


def _csv_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def write_scaling(study: ScalingStudy, out_dir: str | Path, command: str = "reorient bench --scaling") -> list[Path]:
    """Write ``scaling.csv``, ``scaling.md`` and ``scaling.png`` into ``out_dir``; return their paths.

    ``scaling.csv`` has one row per point and the columns :data:`CSV_COLUMNS`; ``sweep`` is
    ``intervals`` or ``links``, ``fit`` says whether the row entered the fits, empty cells are
    values without meaning for that row (a failed point's times). Times in s, booleans
    ``true``/``false``.
    """
    from ocp.viz.plots import plot_scaling  # local: the computations above never need matplotlib

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, png_path = out / "scaling.csv", out / "scaling.md", out / "scaling.png"
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for p in study.points:
            row = p.row()
            writer.writerow([_csv_value(row[k]) for k in CSV_COLUMNS])
    md_path.write_text(
        f"# reorient bench --scaling\n\nGenerated by `{command}` on a {study.machine} in {study.elapsed_s:.0f} s "
        f"(schema {SCHEMA_VERSION}). Times are wall-clock seconds of single runs; the machine may have been busy, so "
        "read the slopes, not the last digit. Data: `scaling.csv`; figure: `scaling.png`.\n\n"
        + scaling_report(study), encoding="utf-8")
    plot_scaling(study, png_path, target=(TARGET_LINKS, TARGET_WALL_S))
    return [csv_path, md_path, png_path]
