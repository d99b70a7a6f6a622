"""Meshes: the export grid, the coarse mesh that follows a warm start, the mesh fitted to a
solution's duration, and the mesh aligned with the export grid (controller-exact)."""

from __future__ import annotations

import math

import numpy as np

from ocp.problem import BIG_ROBOT_JOINTS
from ocp.solver.settings import SolverSettings
from ocp.warmstart.guess import Guess

__all__ = ["export_grid", "coarse_nodes", "refined_nodes", "aligned_mesh", "BIG_COARSE_MIN", "ALIGN_MAX_GROWTH",
           "ALIGN_RETRY_MARGIN"]

BIG_COARSE_MIN = 24
"""Big robots (:data:`ocp.problem.BIG_ROBOT_JOINTS`, whose docstring lists every difference) are
solved differently from the small ones, whose benchmarks the defaults were tuned with. Here:

* the runs that start from a warm start rather than a solution use IPOPT's adaptive barrier
  update (``mu_strategy adaptive``, unless ``SolverSettings.ipopt`` sets ``mu_strategy``).
  Measured on solo12-righting (24 intervals, 20 capsule pairs): 196 iterations to T = 1.163 s
  instead of 325 to 1.199 s with the monotone default;
* the coarse mesh has about 2 intervals per joint stroke, at least this many, instead of 4
  (:func:`coarse_nodes`): solo12-righting's 7-loop warm start (15 strokes) gets 30 intervals
  instead of 60, at about 0.5 s per iteration instead of 1.2 s;
* with ``controller_exact`` there is no fitted mesh (:meth:`ocp.solver.session.Session.fitted`): the
  controller-exact solve follows the coarse one directly (it re-meshes anyway), and refines after
  it where the collocation error fails;
* at a fixed duration the acceleration regulariser is scaled
  (:func:`ocp.solver.nlpsolve.fixed_time_objective`)."""


def export_grid(duration: float, rate_hz: float) -> np.ndarray:
    """Sample times (M,): every ``1 / rate_hz`` from 0, and ``duration`` itself last."""
    n = int(math.floor(duration * rate_hz + 1e-9))
    t = np.arange(n + 1) / rate_hz
    if duration - t[-1] > 1e-9:
        t = np.append(t, duration)
    t[-1] = duration
    return t


def refined_nodes(duration: float, n0: int, settings: SolverSettings) -> int:
    """The mesh fitted to ``duration``: about ``duration / interval_s`` intervals, a multiple of the
    coarse ``n0`` (so the old mesh points stay mesh points, and the transfer is exact)."""
    want = int(np.clip(math.ceil(duration / settings.interval_s), settings.min_nodes, settings.max_nodes))
    return n0 * max(1, round(want / n0))


def coarse_nodes(guess: Guess, settings: SolverSettings) -> int:
    """Intervals enough to follow the guess: about 4 per stroke, at most one per 20 ms (2 per
    stroke, at least :data:`BIG_COARSE_MIN`, for robots of :data:`~ocp.problem.BIG_ROBOT_JOINTS` joints).

    A stroke is a reversal of a joint rate between +-10 % of its peak (hysteresis). A jumpy
    guess (the gradient baseline's rates chatter) would otherwise ask for thousands of
    intervals; no stroke shorter than the cap is worth following on the coarse mesh.
    """
    strokes = 1
    for rate in guess.dtheta.T:
        threshold = 0.1 * float(np.max(np.abs(rate), initial=0.0))
        signs = np.sign(rate[np.abs(rate) > threshold]) if threshold > 0 else np.zeros(0)
        strokes = max(strokes, 1 + int(np.sum(signs[1:] != signs[:-1])))
    cap = max(settings.min_nodes, math.ceil(guess.duration / 0.02))
    if guess.theta.shape[1] >= BIG_ROBOT_JOINTS:
        return int(np.clip(2 * strokes, min(BIG_COARSE_MIN, settings.min_nodes), min(settings.max_nodes, cap)))
    return int(np.clip(4 * strokes, settings.min_nodes, min(settings.max_nodes, cap)))


ALIGN_MAX_GROWTH = 2.0
"""The aligned mesh may have up to this many times the solved mesh's intervals (:func:`aligned_mesh`)."""

ALIGN_RETRY_MARGIN = 0.002
"""Extra duration (fraction) of a second aligned solve when the first, at the duration rounded up to
whole samples only, does not converge: the aligned mesh's own minimum time may be a little longer."""


def aligned_mesh(duration: float, rate_hz: float, n_intervals: int, longest: int | None = None,
                 most: int | None = None, exact: bool = False) -> tuple[int, int]:
    """``(samples, per)``: the fewest whole samples covering ``duration`` that split into intervals of
    ``per`` samples, each no longer than the solved mesh's (``duration / n_intervals``) nor ``longest``
    samples, with at most :data:`ALIGN_MAX_GROWTH` times ``n_intervals`` intervals; and at most ``most``
    samples (a deadline) when given, counting down from there when none above ``duration`` fits.

    ``exact``: ``duration`` is a fixed whole number of samples, which the mesh must keep (another count
    would put the mesh points off the controller's samples: a fixed 2.992 s of 374 samples became 375,
    intervals of 39.9 ms for 5 samples of 8 ms, and the linear replay ended 0.044 deg off the plan).
    ``per`` is then its largest divisor within the length bound, however many intervals that makes.

    The samples count up from ``ceil(duration * rate_hz)``; for each, ``per`` is its largest divisor
    within the length bound. Measured: planar3-flip (2.9988 s, 80 intervals, 125 Hz) gets 375 samples
    of 3 (3.000 s, where rounding up to intervals of 4 samples gave 376, 3.008 s); spatial4-flip
    (4.361 s) 546 of 6 (4.368 s, where that rounding gave 552, 4.416 s).
    """
    need = max(1, math.ceil(duration * rate_hz - 1e-9))
    per_max = max(1, min(need // n_intervals, longest or need))
    if exact:
        return need, next(p for p in range(per_max, 0, -1) if need % p == 0)
    cap = max(n_intervals, int(ALIGN_MAX_GROWTH * n_intervals))
    if most is not None:
        need = min(need, most)
    for samples in range(need, need + per_max):
        if most is not None and samples > most:
            break
        per = next(p for p in range(per_max, 0, -1) if samples % p == 0)
        if samples // per <= cap:
            return samples, per
    if most is not None:
        for samples in range(need, 0, -1):
            per = next(p for p in range(per_max, 0, -1) if samples % p == 0)
            if samples // per <= cap:
                return samples, per
    return math.ceil(need / per_max) * per_max, per_max
