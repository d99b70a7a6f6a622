"""Parameter studies: the thesis's sensitivity figures, extended to the planner.

This module owns the computations behind ``reorient study`` and the files they write:

* :func:`delay_study` (thesis Fig. 2.14): one joint's rate profile started ``d`` seconds late,
  final yaw ``psi`` against ``d``;
* :func:`parameters_study`: Monte-Carlo over link mass and inertia errors, nominal plans (any
  registered method's, :func:`nominal_plans`) replayed open loop on perturbed robots;
* :func:`robustness_study`: Monte-Carlo over mass and inertia (and CM) errors, the planner's plan
  executed open loop and in closed loop (:mod:`ocp.execute.track`: re-plans from measurements, with a
  delay and measurement noise).

The studies of the thesis's own methods (Fig. 2.27's initial offset, Fig. 2.33's sinusoid
amplitude) come with those methods, as do their ``reorient study`` commands; they build on the
pieces here (:class:`Sweep`, :func:`run_sweep`, :func:`replay_final`, :func:`write_sweep`).

The compute functions take and return numpy data (:class:`Sweep`, :class:`MonteCarlo`), report
through an optional ``progress`` callback and never print. Their grid points (and Monte-Carlo
samples) are independent tasks of :func:`ocp.solver.executor.run_tasks`: ``jobs`` local processes or a
Dask ``scheduler`` give the same numbers as one process (random draws are made here, in order).
:func:`write_sweep` and :func:`write_monte_carlo` are the I/O leaves (CSV, and PNG through
:mod:`ocp.viz.plots`, imported lazily), so the computations stay importable without it.

Every re-simulation uses :func:`ocp.check.simulate.simulate` on the exported samples (C1 cubic Hermite
through ``theta`` and ``dtheta``), i.e. the same reading of a trajectory as
:func:`ocp.check.verify.verify`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from ocp.errors import InputError
from ocp.solver.executor import TaskDone, raise_failure, run_tasks
from ocp.problem import ReorientationProblem
from ocp.plan.result import Result
from ocp.model.perturb import perturbed_robot as model_perturbed_robot
from ocp.model.robot import Robot
from ocp.model.rotations import attitude_error_deg, euler_xyz_from_quat
from ocp.check.simulate import JointMotion, simulate

__all__ = ["Sweep", "MonteCarlo", "Robustness", "robustness_study", "write_robustness", "robustness_stem",
           "delay_study", "delayed_final_attitude", "parameters_study", "perturbed_robot", "replay_final",
           "nominal_plans", "write_sweep", "write_monte_carlo", "run_sweep", "portable_result", "quiet"]

Progress = Callable[[str], None]
_KNOT_MERGE = 1e-9  # s: knots closer than this are one knot (shifted grids coincide up to round-off)


def quiet(line: str) -> None:
    """The default progress callback: say nothing."""


@dataclass(frozen=True)
class Sweep:
    """A one-dimensional study: ``x (N,)`` and named series ``(N,)`` over it.

    Attributes
    ----------
    study : str
        ``"delay"``, ``"initial-offset"``, ``"amplitude"``.
    x_name : str
        CSV column of ``x`` (with its unit, e.g. ``"delay_s"``).
    x : ndarray, shape (N,)
    series : dict of str to ndarray, shape (N,)
        CSV columns after ``x``, in order.
    plotted : tuple of str
        The series drawn in the figure (the rest are CSV only).
    x_label, y_label, title : str
        Figure text.
    references : dict of str to float
        Horizontal reference lines for the figure (label -> y value).
    meta : dict
        What the study ran with (method, parameters, reference values).
    elapsed_s : float
    """

    study: str
    x_name: str
    x: np.ndarray
    series: dict[str, np.ndarray]
    plotted: tuple[str, ...]
    x_label: str
    y_label: str
    title: str
    references: dict[str, float] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    elapsed_s: float = 0.0


@dataclass(frozen=True)
class MonteCarlo:
    """Outcome of :func:`parameters_study`.

    Attributes
    ----------
    errors : dict of str to ndarray, shape (S,)
        Final attitude error (deg, geodesic to the target) of each method on each sample robot.
    nominal : dict of str to float
        The same replay on the nominal robot (equals the method's own verification error).
    factors : ndarray, shape (S, n, 2)
        Per sample and link: the mass factor and the inertia factor applied.
    relative_error : float
        Half-width of the uniform factor distribution (0.05 = +-5 %).
    seed : int
    elapsed_s : float
    """

    errors: dict[str, np.ndarray]
    nominal: dict[str, float]
    factors: np.ndarray
    relative_error: float
    seed: int
    elapsed_s: float = 0.0

    def percentile(self, method: str, q: float) -> float:
        """``q``-th percentile (0-100) of ``method``'s errors (deg)."""
        return float(np.percentile(self.errors[method], q))


# --------------------------------------------------------------------------------------------
# Replays
# --------------------------------------------------------------------------------------------

def _motion(result: Result) -> JointMotion:
    return JointMotion.from_samples(result.t, result.theta, result.dtheta)


def portable_result(result: Result) -> Result:
    """``result`` without its interpolant (a closure: it does not cross process boundaries).

    The studies replay the exported samples only, so nothing they compute changes.
    """
    return dataclasses.replace(result, interpolant=None)


def run_sweep(fn: Callable, tasks: list, jobs: int, scheduler: str | None,
              line: Callable[[TaskDone], str], say: Progress) -> list:
    """Run a study's tasks (:func:`ocp.solver.executor.run_tasks`), one progress line each; any failure is raised."""
    def report(done: TaskDone) -> None:
        if not done.failed:
            say(line(done))

    values = run_tasks(fn, tasks, jobs=jobs, scheduler=scheduler, progress=report)
    raise_failure(values)
    return values


def replay_final(result: Result, robot: Robot | None = None,
                 initial_quaternion: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Final attitude (4,) and joint angles (j,) of ``result``'s samples replayed open loop.

    Parameters
    ----------
    result : Result
    robot : Robot, optional
        The robot the samples are played on (default the one they were planned for).
    initial_quaternion : ndarray, shape (4,), optional
        Start attitude (default the result's).
    """
    q0 = result.initial_quaternion if initial_quaternion is None else np.asarray(initial_quaternion, float)
    sim = simulate(result.robot if robot is None else robot, _motion(result), q0, t_eval=result.t[[0, -1]])
    return sim.final_quaternion, sim.theta[-1]


# --------------------------------------------------------------------------------------------
# Delay (Fig. 2.14)
# --------------------------------------------------------------------------------------------

def _merge_knots(values: np.ndarray) -> np.ndarray:
    values = np.sort(values)
    keep = np.concatenate([[True], np.diff(values) > _KNOT_MERGE])
    return values[keep]


def delayed_final_attitude(result: Result, delay: float, joint: int = 2) -> tuple[np.ndarray, float]:
    """Replay ``result`` with joint ``joint``'s profile started ``delay`` s late.

    The delayed joint rests at its start angle on ``[0, d]`` and then follows its own profile,
    ending at ``T + d``; every other joint follows its profile on ``[0, T]`` and then rests at
    its final angle. The motion is integrated segment by segment between the breakpoints
    ``0, d, T, T + d``, each segment a cubic Hermite through exact samples of every joint's
    own interpolant (so a rate step at a breakpoint, e.g. a profile that starts or ends moving,
    is kept as a step rather than smoothed). With ``d = 0`` this is exactly the undelayed
    replay.

    Parameters
    ----------
    result : Result
    delay : float
        ``d >= 0`` (s).
    joint : int
        The delayed joint, counted from 1.

    Returns
    -------
    quaternion : ndarray, shape (4,)
        Final attitude of link 1.
    psi : float
        Final yaw (rad): Euler XYZ ``psi``, unwrapped along the whole replay.
    """
    j = result.n_joints
    if not 1 <= joint <= j:
        raise InputError(f"must be a joint number from 1 to {j} (got {joint})", field="joint")
    if not (math.isfinite(delay) and delay >= 0):
        raise InputError(f"must be a finite number >= 0 s (got {delay})", field="delay")
    t = np.asarray(result.t, float)
    t0, t1 = float(t[0]), float(t[-1])
    splines = [CubicHermiteSpline(t, result.theta[:, k], result.dtheta[:, k]) for k in range(j)]
    rates = [s.derivative() for s in splines]
    shift = np.zeros(j)
    shift[joint - 1] = delay
    breaks = _merge_knots(np.array([t0, t0 + delay, t1, t1 + delay]))
    q = np.asarray(result.initial_quaternion, float)
    quats = [q[None, :]]
    for a, b in zip(breaks[:-1], breaks[1:]):
        # Every joint is in one state on [a, b]: resting before its profile, on it, or resting after.
        state = ["before" if b <= t0 + s + _KNOT_MERGE else "after" if a >= t1 + s - _KNOT_MERGE else "on"
                 for s in shift]
        inner = [t + s for s, st in zip(shift, state) if st == "on"]
        knots = _merge_knots(np.concatenate([[a, b], *[v[(v > a) & (v < b)] for v in inner]]))
        knots[0], knots[-1] = a, b
        theta = np.empty((len(knots), j))
        dtheta = np.zeros((len(knots), j))
        for k, (s, st) in enumerate(zip(shift, state)):
            if st == "on":
                local = np.clip(knots - s, t0, t1)
                theta[:, k], dtheta[:, k] = splines[k](local), rates[k](local)
            else:
                theta[:, k] = result.theta[0 if st == "before" else -1, k]
        sim = simulate(result.robot, JointMotion.from_samples(knots, theta, dtheta), q, t_eval=knots)
        q = sim.final_quaternion
        quats.append(sim.quaternion[1:])
    psi = euler_xyz_from_quat(np.vstack(quats))[:, 2]
    return q, float(psi[-1])


def _delay_task(args: tuple) -> tuple[float, float]:
    result, d, joint = args
    q_end, psi = delayed_final_attitude(result, d, joint)
    return psi, float(attitude_error_deg(q_end, result.target_quaternion))


def delay_study(result: Result, delays: Sequence[float], joint: int = 2,
                progress: Progress | None = None, jobs: int = 1, scheduler: str | None = None) -> Sweep:
    """Fig. 2.14: final yaw ``psi`` (rad) against the delay of one joint's rate profile.

    Parameters
    ----------
    result : Result
        The trajectory to delay (any method's exported samples).
    delays : sequence of float, shape (N,)
        Delays ``d >= 0`` (s).
    joint : int
        The delayed joint, counted from 1 (the thesis delays joint 2).
    progress : callable, optional
        One line per delay.
    jobs, scheduler
        Where the delays run (:func:`ocp.solver.executor.run_tasks`).

    Returns
    -------
    Sweep
        Series ``final_psi_rad`` (plotted) and ``attitude_error_deg`` (to the result's target).
        ``meta["psi_undelayed_rad"]`` is the plain replay of the samples.
    """
    say = progress or quiet
    started = time.perf_counter()
    delays = np.asarray(delays, float).ravel()
    q_ref = simulate(result.robot, _motion(result), result.initial_quaternion, t_eval=result.t).quaternion
    psi_ref = float(euler_xyz_from_quat(q_ref)[-1, 2])
    portable = portable_result(result)
    values = run_sweep(_delay_task, [(portable, float(d), joint) for d in delays], jobs, scheduler,
                    lambda done: (f"study delay: {done.done}/{done.total}: d = {delays[done.index]:.3g} s -> "
                                  f"psi {done.value[0]:.4f} rad, error {done.value[1]:.3g} deg"), say)
    psi = np.array([v[0] for v in values], float).reshape(len(delays))
    err = np.array([v[1] for v in values], float).reshape(len(delays))
    target_psi = float(euler_xyz_from_quat(np.vstack([result.initial_quaternion, result.target_quaternion]))[-1, 2])
    # psi is only defined modulo 2 pi: show the target's value nearest the undelayed end (a flip
    # may be planned either way round, ending at +pi or -pi).
    target_psi += 2 * math.pi * round((psi_ref - target_psi) / (2 * math.pi))
    return Sweep(study="delay", x_name="delay_s", x=delays,
                 series={"final_psi_rad": psi, "attitude_error_deg": err}, plotted=("final_psi_rad",),
                 x_label=f"delay of joint {joint} (s)", y_label=r"final $\psi$ (rad)",
                 title=f"Final yaw vs delay of joint {joint} ({result.method}, Fig. 2.14)",
                 references={"undelayed": psi_ref, "target": target_psi},
                 meta={"method": result.method, "joint": joint, "duration_s": result.duration,
                       "psi_undelayed_rad": psi_ref, "psi_target_rad": target_psi},
                 elapsed_s=time.perf_counter() - started)


# --------------------------------------------------------------------------------------------
# Mass and inertia errors (Monte-Carlo)
# --------------------------------------------------------------------------------------------

def perturbed_robot(robot: Robot, rng: np.random.Generator, relative_error: float) -> tuple[Robot, np.ndarray]:
    """``robot`` with every link's mass and inertia tensor scaled by its own random factor
    (:func:`ocp.model.perturb.perturbed_robot` without CM errors).

    Returns
    -------
    Robot
    factors : ndarray, shape (n, 2)
        Mass and inertia factor of every link.
    """
    perturbed, factors = model_perturbed_robot(robot, rng, relative_error)
    return perturbed, factors[:, :2]


def _replay_error(res: Result, robot: Robot) -> float:
    """Final attitude error (deg) of ``res``'s samples replayed open loop on ``robot``."""
    return float(attitude_error_deg(replay_final(res, robot)[0], res.target_quaternion))


def _sample_task(args: tuple) -> dict[str, float]:
    robot, nominal = args
    return {name: _replay_error(res, robot) for name, res in nominal.items()}


def parameters_study(problem: ReorientationProblem, nominal: Mapping[str, Result], relative_error: float = 0.05,
                     samples: int = 20, seed: int = 0, progress: Progress | None = None, jobs: int = 1,
                     scheduler: str | None = None) -> MonteCarlo:
    """Monte-Carlo: nominal plans replayed open loop on robots with wrong masses and inertias.

    Sample ``k`` draws one perturbed robot (:func:`perturbed_robot`) that every method is played
    on, so the methods are compared on the same robots.

    Parameters
    ----------
    problem : ReorientationProblem
        The nominal robot is ``problem.robot``.
    nominal : mapping of str to Result
        Each method's plan on the nominal robot (e.g. from :func:`ocp.tools.compare.run_method`).
    relative_error : float
        ``e`` in ``[0, 1)``: factors uniform in ``[1 - e, 1 + e]``.
    samples : int
        Number of perturbed robots ``S >= 1``.
    seed : int
    progress : callable, optional
        One line per sample.
    jobs, scheduler
        Where the samples' replays run (:func:`ocp.solver.executor.run_tasks`); every perturbed robot
        is drawn here first, in sample order, so the numbers do not depend on it.

    Returns
    -------
    MonteCarlo
    """
    if not (math.isfinite(relative_error) and 0.0 <= relative_error < 1.0):
        raise InputError(f"must be in [0, 1) (got {relative_error})", field="relative_error")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError(f"must be an integer >= 1 (got {samples!r})", field="samples")
    if not nominal:
        raise InputError("needs at least one nominal plan", field="nominal")
    say = progress or quiet
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    base = {name: _replay_error(res, problem.robot) for name, res in nominal.items()}
    factors = np.empty((samples, problem.robot.n_links, 2))
    robots = []
    for k in range(samples):
        robot, factors[k] = perturbed_robot(problem.robot, rng, relative_error)
        robots.append(robot)
    plans = {name: portable_result(res) for name, res in nominal.items()}
    values = run_sweep(_sample_task, [(robot, plans) for robot in robots], jobs, scheduler,
                    lambda done: (f"study parameters: {done.done}/{done.total}: error "
                                  + ", ".join(f"{name} {v:.3g}" for name, v in done.value.items()) + " deg"), say)
    errors = {name: np.array([v[name] for v in values], float).reshape(samples) for name in nominal}
    return MonteCarlo(errors=errors, nominal=base, factors=factors, relative_error=relative_error, seed=seed,
                      elapsed_s=time.perf_counter() - started)


def _plan_task(args: tuple) -> Result:
    problem, method, seed, progress = args
    from ocp.tools import compare  # local: compare writes files; looked up at call time

    return portable_result(compare.run_method(problem, method, seed, progress=progress))


def nominal_plans(problem: ReorientationProblem, methods: Sequence[str], seed: int = 0,
                  progress: Progress | None = None, jobs: int = 1, scheduler: str | None = None) -> dict[str, Result]:
    """Each method's verified plan on the nominal robot (:func:`ocp.tools.compare.run_method`), as independent tasks.

    Parameters
    ----------
    problem : ReorientationProblem
    methods : sequence of str
        Method names (``"ocp"``, ``"sinusoid"``, ``"gradient"``, ...).
    seed : int
        Seed of the randomised methods.
    progress : callable, optional
        One line per finished plan; run in this process (``jobs == 1``, no scheduler), the methods'
        own progress lines too.
    jobs, scheduler
        Where the plans run (:func:`ocp.solver.executor.run_tasks`).

    Returns
    -------
    dict of str to Result
        In the order of ``methods``, without interpolants.
    """
    say = progress or quiet
    inner = progress if jobs == 1 and scheduler is None else None  # other processes' lines would be lost or mixed
    methods = list(methods)
    plans = run_sweep(_plan_task, [(problem, m, seed, inner) for m in methods], jobs, scheduler,
                   lambda done: (f"study: nominal plan {done.done}/{done.total}: {methods[done.index]}: "
                                 f"{done.value.message}"), say)
    return dict(zip(methods, plans))


# --------------------------------------------------------------------------------------------
# Robustness: open against closed loop (Monte-Carlo)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Robustness:
    """Outcome of :func:`robustness_study`.

    Attributes
    ----------
    scenario : str
    errors : dict of str to ndarray, shape (S,)
        Final attitude error (deg) of each sample robot: ``"open loop"`` and, when run,
        ``"closed loop"`` (at the plan's end time) and ``"closed loop + corrections"``.
    replan_median_s, replan_max_s : ndarray, shape (S,)
        Each closed-loop run's median and longest re-plan time (NaN open loop only).
    replans, failed, best_effort : ndarray of int, shape (S,)
        Each run's re-plans, those that kept the plan and those that could only come closest.
    replan_times_s : ndarray, shape (R,)
        Every re-plan's time, all runs together.
    factors : ndarray, shape (S, n, 5)
        Per sample and link: mass and inertia factors and the CM offset (m).
    settings : dict
        What the runs were made with (relative and CM errors, delay, noise, re-plan rate, seed).
    plan : dict
        The nominal plan: duration (s), its verification error (deg), its time margin.
    overrun_s : ndarray, shape (S,)
        Time the corrections took after the plan's end (0 without).
    elapsed_s : float
    """

    scenario: str
    errors: dict[str, np.ndarray]
    replan_median_s: np.ndarray
    replan_max_s: np.ndarray
    replans: np.ndarray
    failed: np.ndarray
    best_effort: np.ndarray
    replan_times_s: np.ndarray
    factors: np.ndarray
    settings: dict
    plan: dict
    overrun_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    elapsed_s: float = 0.0

    def percentile(self, loop: str, q: float) -> float:
        """``q``-th percentile (0-100) of ``loop``'s final errors (deg)."""
        return float(np.percentile(self.errors[loop], q))


def _robust_task(args: tuple) -> dict:
    from ocp.execute.track import track

    problem, rows, per, robot, settings, nominal = args
    run = track(problem, rows, settings, samples_per_interval=per, plant_robot=robot)
    times = [r["replan_s"] for r in run.replans]
    out = {"open": run.open_loop_error_deg, "closed": run.end_error_deg, "corrected": run.final_error_deg,
           "overrun": run.overrun_s, "times": times,
           "failed": sum(not r["success"] for r in run.replans),
           "best_effort": sum(r["success"] and not r["landed"] for r in run.replans)}
    if nominal is not None:
        out["closed_nominal"] = track(problem, rows, nominal, samples_per_interval=per, plant_robot=robot).end_error_deg
    return out


def robustness_study(problem: ReorientationProblem, plan: Result, relative_error: float = 0.05,
                     cm_error: float = 0.0, samples: int = 50, seed: int = 0, closed_loop: bool = True,
                     delay_s: float = 0.0, noise_deg: float = 0.0, replan_hz: float = 10.0, corrections: int = 0,
                     correct_above_deg: float = 0.01, progress: Progress | None = None, jobs: int = 1,
                     scheduler: str | None = None, estimate: bool = True, model_uncertainty: float = 0.05,
                     also_nominal: bool = False) -> Robustness:
    """Monte-Carlo: the plan on robots with wrong masses and inertias (and CMs), open and closed loop.

    Sample ``k`` draws one perturbed robot (:func:`ocp.model.perturb.perturbed_robot`, factors in
    ``[1 - e, 1 + e]``, CM offsets up to ``cm_error`` of each link's size); the plan is executed on
    it open loop (its rows followed as exported) and, with ``closed_loop``, by :func:`ocp.execute.track.track`
    (re-plans at ``replan_hz`` from measurements ``delay_s`` old, attitude noise ``noise_deg`` seeded
    ``seed + k``). Every robot is drawn here first, in sample order, so the numbers do not depend on
    the executor.

    Parameters
    ----------
    problem : ReorientationProblem
    plan : Result
        The planner's plan on the nominal robot, exported for linear rate interpolation (the
        default of :func:`ocp.solver.solve.solve`).
    relative_error, cm_error : float
        ``e`` in ``[0, 1)``; ``cm_error`` (a fraction of each link's size) defaults to 0: masses and
        inertias only, CM errors are an explicit extra.
    samples : int
        ``S >= 1``.
    seed : int
    closed_loop : bool
        Also run the closed loop (else open loop only).
    delay_s, noise_deg, replan_hz : float
        See :class:`ocp.execute.track.TrackSettings`.
    corrections, correct_above_deg
        Correction manoeuvres after the plan's end (:class:`ocp.execute.track.TrackSettings`); with any,
        ``errors`` also has ``"closed loop + corrections"``.
    estimate, model_uncertainty
        The closed loop's online fit of the model error (:class:`ocp.execute.track.TrackSettings`).
    also_nominal : bool
        With ``estimate``, also run each sample's closed loop on the nominal model: ``errors`` then
        has ``"closed loop, nominal model"`` beside ``"closed loop"`` (the estimate's lever, measured).
    progress : callable, optional
        One line per sample.
    jobs, scheduler
        Where the samples run (:func:`ocp.solver.executor.run_tasks`).
    """
    from ocp.execute.track import TrackSettings, plan_rows

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError(f"must be an integer >= 1 (got {samples!r})", field="samples")
    say = progress or quiet
    started = time.perf_counter()
    rows = plan_rows(plan.trajectory, source="the nominal plan")
    per = int(plan.params.get("samples_per_interval") or 4)
    per = 4 if per == 1 else per
    rng = np.random.default_rng(seed)
    robots, factors = [], np.empty((samples, problem.robot.n_links, 5))
    for k in range(samples):
        robot, factors[k] = model_perturbed_robot(problem.robot, rng, relative_error, cm_error=cm_error)
        robots.append(robot)
    settings = [TrackSettings(plant="perturbed", perturb=relative_error, cm_error=cm_error, delay_s=delay_s,
                              noise_deg=noise_deg, replan_hz=replan_hz if closed_loop else 0.0, seed=seed + k,
                              corrections=corrections if closed_loop else 0, correct_above_deg=correct_above_deg,
                              estimate=estimate, model_uncertainty=model_uncertainty)
                for k in range(samples)]
    nominal = closed_loop and estimate and also_nominal
    tasks = [(problem, rows, per, robot, s, dataclasses.replace(s, estimate=False, corrections=0) if nominal else None)
             for robot, s in zip(robots, settings)]
    values = run_sweep(_robust_task, tasks, jobs, scheduler,
                    lambda done: (f"study robustness: {done.done}/{done.total}: open loop {done.value['open']:.3g} deg"
                                  + (f", closed loop {done.value['closed']:.3g} deg" if closed_loop else "")), say)
    errors = {"open loop": np.array([v["open"] for v in values], float)}
    if nominal:
        errors["closed loop, nominal model"] = np.array([v["closed_nominal"] for v in values], float)
    if closed_loop:
        errors["closed loop"] = np.array([v["closed"] for v in values], float)
    if closed_loop and corrections:
        errors["closed loop + corrections"] = np.array([v["corrected"] for v in values], float)
    med = np.array([np.median(v["times"]) if v["times"] else np.nan for v in values], float)
    top = np.array([np.max(v["times"]) if v["times"] else np.nan for v in values], float)
    ver = plan.verification
    return Robustness(scenario=problem.name, errors=errors, replan_median_s=med, replan_max_s=top,
                      replans=np.array([len(v["times"]) for v in values], int),
                      failed=np.array([v["failed"] for v in values], int),
                      best_effort=np.array([v["best_effort"] for v in values], int),
                      replan_times_s=np.array([t for v in values for t in v["times"]], float), factors=factors,
                      overrun_s=np.array([v["overrun"] for v in values], float),
                      settings={"relative_error": relative_error, "cm_error": cm_error, "delay_s": delay_s,
                                "noise_deg": noise_deg, "replan_hz": replan_hz if closed_loop else 0.0,
                                "corrections": corrections if closed_loop else 0, "seed": seed, "samples": samples,
                                "estimate": bool(closed_loop and estimate),
                                "deadline_s": None if problem.deadline is None else problem.deadline.seconds},
                      plan={"duration_s": plan.duration,
                            "attitude_error_deg": None if ver is None else ver.attitude_error_deg,
                            "controller_exact": plan.params.get("controller_exact")},
                      elapsed_s=time.perf_counter() - started)


# --------------------------------------------------------------------------------------------
# Files (leaves): CSV + PNG
# --------------------------------------------------------------------------------------------

def _fmt(value: float) -> str:
    return f"{value:.10g}"


def write_sweep(sweep: Sweep, out: str | Path, stem: str) -> tuple[Path, Path]:
    """Write ``OUT/STEM.csv`` (``x`` then every series) and ``OUT/STEM.png``; return both paths."""
    from ocp.viz.plots import plot_sweep  # local: the computations above never need matplotlib

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow([sweep.x_name, *sweep.series])
        for k, x in enumerate(sweep.x):
            writer.writerow([_fmt(x), *(_fmt(v[k]) for v in sweep.series.values())])
    plot_sweep(sweep, png_path)
    return csv_path, png_path


def write_monte_carlo(mc: MonteCarlo, out: str | Path, stem: str = "parameters") -> tuple[Path, Path, Path]:
    """Write ``STEM.csv`` (sample, method, error_deg), ``STEM_summary.csv`` and a box/strip ``STEM.png``."""
    from ocp.viz.plots import plot_monte_carlo  # local: the computations above never need matplotlib

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, summary_path, png_path = out / f"{stem}.csv", out / f"{stem}_summary.csv", out / f"{stem}.png"
    methods = list(mc.errors)
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["sample", "method", "error_deg"])
        for name in methods:
            for k, value in enumerate(mc.errors[name]):
                writer.writerow([k, name, _fmt(value)])
    with summary_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "nominal_error_deg", "median_error_deg", "p90_error_deg", "max_error_deg",
                         "samples", "relative_error", "seed"])
        for name in methods:
            writer.writerow([name, _fmt(mc.nominal[name]), _fmt(mc.percentile(name, 50)),
                             _fmt(mc.percentile(name, 90)), _fmt(float(np.max(mc.errors[name]))),
                             len(mc.errors[name]), _fmt(mc.relative_error), mc.seed])
    plot_monte_carlo(mc, png_path)
    return csv_path, summary_path, png_path


NOMINAL_LOOPS = ("open loop", "closed loop, nominal model")
"""The loops of a robustness study that do not fit the model error."""


def robustness_stem(study: Robustness) -> str:
    """``robustness_SCENARIO``, with ``_deadline`` when the plan had one and ``_corrections`` when the closed
    loop corrected after the end."""
    return (f"robustness_{study.scenario}" + ("_deadline" if study.settings.get("deadline_s") else "")
            + ("_corrections" if study.settings.get("corrections") else ""))


def write_robustness(study: Robustness, out: str | Path, stem: str | None = None) -> tuple[Path, Path, Path]:
    """Write ``STEM.csv`` (one row per sample), ``STEM_summary.csv`` (per loop: median, 90th percentile,
    max; re-plan times) and ``STEM.png``; ``STEM`` defaults to :func:`robustness_stem`."""
    from ocp.viz.plots import plot_robustness  # local: the computations above never need matplotlib

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stem = stem or robustness_stem(study)
    csv_path, summary_path, png_path = out / f"{stem}.csv", out / f"{stem}_summary.csv", out / f"{stem}.png"
    loops = list(study.errors)
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["sample", *(f"{loop.replace(' + ', '_').replace(', ', '_').replace(' ', '_')}_error_deg" for loop in loops),
                         "replans", "failed", "best_effort", "replan_median_s", "replan_max_s", "overrun_s"])
        for k in range(len(study.factors)):
            writer.writerow([k, *(_fmt(study.errors[loop][k]) for loop in loops), study.replans[k], study.failed[k],
                             study.best_effort[k], _fmt(study.replan_median_s[k]), _fmt(study.replan_max_s[k]),
                             _fmt(study.overrun_s[k])])
    times = study.replan_times_s
    with summary_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["loop", "median_error_deg", "p90_error_deg", "max_error_deg", "samples", "relative_error",
                         "cm_error", "delay_s", "noise_deg", "replan_hz", "replan_median_s", "replan_max_s", "seed",
                         "estimate", "deadline_s", "plan_duration_s"])
        for loop in loops:
            closed = loop != "open loop" and times.size
            writer.writerow([loop, _fmt(study.percentile(loop, 50)), _fmt(study.percentile(loop, 90)),
                             _fmt(float(np.max(study.errors[loop]))), len(study.errors[loop]),
                             _fmt(study.settings["relative_error"]), _fmt(study.settings["cm_error"]),
                             _fmt(study.settings["delay_s"]), _fmt(study.settings["noise_deg"]),
                             _fmt(study.settings["replan_hz"] if loop != "open loop" else 0.0),
                             _fmt(float(np.median(times))) if closed else "", _fmt(float(np.max(times))) if closed else "",
                             study.settings["seed"],
                             str(bool(study.settings.get("estimate")) and loop not in NOMINAL_LOOPS).lower(),
                             "" if study.settings.get("deadline_s") is None else _fmt(study.settings["deadline_s"]),
                             _fmt(study.plan["duration_s"])])
    plot_robustness(study, png_path)
    return csv_path, summary_path, png_path
