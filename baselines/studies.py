"""The thesis's studies of its own methods: Fig. 2.27 (initial offset) and Fig. 2.33 (sinusoid amplitude).

They build on the planner's study pieces (:mod:`ocp.tools.studies`: :class:`~ocp.tools.studies.Sweep`,
the task runner, the open-loop replay, :func:`~ocp.tools.studies.write_sweep`), and run where
those run (``jobs`` local processes or a Dask ``scheduler``, the same numbers as one process).

* :func:`initial_offset_study` (Fig. 2.27): final ``eta`` against an initial turn about world z,
  offline gradient rates replayed open loop, the adaptive method, and any other trajectory (the
  planner's) replayed open loop;
* :func:`amplitude_study` (Fig. 2.33): turn per sinusoidal shape cycle against the amplitude.
"""

from __future__ import annotations

import time
from typing import Mapping, Sequence

import numpy as np

from baselines.adaptive import run_adaptive, run_offline_replay
from baselines.gradient import GradientParams, default_params, offset_attitude, run_gradient
from baselines.sinusoid import cycle_turn
from ocp.check.simulate import eta_series
from ocp.errors import InputError
from ocp.model.robot import Robot
from ocp.plan.result import Result
from ocp.problem import ReorientationProblem
from ocp.tools.studies import Progress, Sweep, portable_result, quiet, replay_final, run_sweep

__all__ = ["initial_offset_study", "amplitude_study"]


# --------------------------------------------------------------------------------------------
# Initial offset (Fig. 2.27)
# --------------------------------------------------------------------------------------------

def _offset_task(args: tuple) -> dict[str, float]:
    problem, offline, t_lim, seed, psi, replays = args
    eta = {"offline": run_offline_replay(problem, offline, psi).eta[-1],
           "adaptive": run_adaptive(problem, offline, t_lim=t_lim, seed=seed, initial_psi_offset=psi).eta[-1]}
    for name, res in replays.items():
        q_end, theta_end = replay_final(res, initial_quaternion=offset_attitude(problem.initial_quaternion, psi))
        eta[name] = eta_series(res.robot, q_end[None, :], theta_end[None, :], problem.pointing)[0]
    return eta


def initial_offset_study(problem: ReorientationProblem, offsets: Sequence[float],
                         params: GradientParams | None = None, seed: int = 0, t_lim: float = 10.0,
                         replays: Mapping[str, Result] | None = None,
                         progress: Progress | None = None, jobs: int = 1, scheduler: str | None = None) -> Sweep:
    """Fig. 2.27: final ``eta`` against an initial turn ``psi`` about world z.

    Parameters
    ----------
    problem : ReorientationProblem
        Needs ``pointing``.
    offsets : sequence of float, shape (N,)
        Initial offsets (rad).
    params : GradientParams, optional
        The offline gradient run's parameters (default :func:`baselines.gradient.default_params`,
        the thesis's Table 2.1 on planar3-flip). It is run once, from the nominal attitude.
    seed : int
        Seed of the adaptive method's random targets (the same at every offset).
    t_lim : float
        The adaptive method's longest random phase (s).
    replays : mapping of str to Result, optional
        Further trajectories (e.g. ``{"ocp": solve(problem)}``), each replayed open loop from
        the offset attitude with :func:`ocp.check.simulate.simulate`.
    progress : callable, optional
        One line per offset.
    jobs, scheduler
        Where the offsets run (:func:`ocp.solver.executor.run_tasks`); the offline run is made here, once.

    Returns
    -------
    Sweep
        Series ``offline``, ``adaptive`` and one per replay: final ``eta`` (eq. 2.4).
    """
    if problem.pointing is None:
        raise InputError("the initial-offset study needs pointing vectors (eq. 2.4)", field="pointing")
    say = progress or quiet
    started = time.perf_counter()
    offsets = np.asarray(offsets, float).ravel()
    params = default_params(problem) if params is None else params
    offline = run_gradient(problem, params)
    replays = {name: portable_result(res) for name, res in (replays or {}).items()}
    tasks = [(problem, portable_result(offline), t_lim, seed, float(psi), replays) for psi in offsets]
    values = run_sweep(_offset_task, tasks, jobs, scheduler,
                    lambda done: (f"study initial-offset: {done.done}/{done.total}: psi0 = {offsets[done.index]:.3g} "
                                  "rad -> eta " + ", ".join(f"{name} {v:.4f}" for name, v in done.value.items())), say)
    series = {name: np.array([v[name] for v in values], float).reshape(len(offsets))
              for name in ("offline", "adaptive", *replays)}
    return Sweep(study="initial-offset", x_name="psi_offset_rad", x=offsets, series=series,
                 plotted=tuple(series), x_label=r"initial offset $\psi_0$ (rad)", y_label=r"final $\eta$ (-)",
                 title=f"Final eta vs initial yaw offset: {problem.name} (Fig. 2.27)",
                 meta={"scenario": problem.name, "gradient": params.to_dict(), "seed": seed, "t_lim_s": t_lim,
                       "replays": sorted(replays)},
                 elapsed_s=time.perf_counter() - started)


# --------------------------------------------------------------------------------------------
# Amplitude (Fig. 2.33)
# --------------------------------------------------------------------------------------------

def _amplitude_task(args: tuple) -> float:
    robot, a, ratio, axis, theta0 = args
    return float(cycle_turn(robot, np.full(robot.n_joints, a), ratio, axis=axis, theta0=theta0))


def amplitude_study(robot: Robot, amplitudes: Sequence[float], ratio: float = 2.0, axis=(0.0, 0.0, 1.0),
                    theta0=None, progress: Progress | None = None, jobs: int = 1,
                    scheduler: str | None = None) -> Sweep:
    """Fig. 2.33: turn of link 1 over one sinusoidal shape cycle against the amplitude.

    Every joint gets the same amplitude ``A`` (``theta_i = theta0_i + A sin(w_i t)``, frequency
    ratio ``ratio``), as in the thesis's Table 2.4.

    Parameters
    ----------
    robot : Robot
    amplitudes : sequence of float, shape (N,)
        Amplitudes (rad).
    ratio : float
        ``s_1 = w_1 / w_2``.
    axis : array_like, shape (3,)
        Turn axis in link 1's frame at the start.
    theta0 : array_like, shape (j,), optional
        Centre shape (default zeros).
    progress : callable, optional
    jobs, scheduler
        Where the amplitudes run (:func:`ocp.solver.executor.run_tasks`).

    Returns
    -------
    Sweep
        Series ``turn_per_cycle_rad`` (``|delta psi|``, plotted) and ``signed_turn_rad``.
    """
    say = progress or quiet
    started = time.perf_counter()
    amplitudes = np.asarray(amplitudes, float).ravel()
    tasks = [(robot, float(a), ratio, axis, theta0) for a in amplitudes]
    signed = np.array(run_sweep(_amplitude_task, tasks, jobs, scheduler,
                             lambda done: (f"study amplitude: {done.done}/{done.total}: A = {amplitudes[done.index]:.4g} "
                                           f"rad -> |delta psi| {abs(done.value):.4f} rad"), say),
                      float).reshape(len(amplitudes))
    return Sweep(study="amplitude", x_name="amplitude_rad", x=amplitudes,
                 series={"turn_per_cycle_rad": np.abs(signed), "signed_turn_rad": signed},
                 plotted=("turn_per_cycle_rad",), x_label="amplitude A (rad)",
                 y_label=r"turn per cycle $|\Delta\psi|$ (rad)",
                 title=f"Turn per sinusoid cycle vs amplitude: {robot.name}, ratio {ratio:g} (Fig. 2.33)",
                 meta={"robot": robot.name, "ratio": ratio, "axis": list(map(float, axis))},
                 elapsed_s=time.perf_counter() - started)
