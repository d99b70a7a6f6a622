"""Initial guesses: turning any sampled trajectory into a starting point for the NLP."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ocp.transcription.nlp import NLP
from ocp.model.rotations import normalize_quat

__all__ = ["Guess", "guess_to_w", "guess_from_arrays"]


@dataclass(frozen=True)
class Guess:
    """A trajectory to start from: samples with the time grid first.

    Attributes
    ----------
    t : (M,), theta, dtheta, ddtheta : (M, j), quaternion : (M, 4)
    source : str
        Where it came from (for the result's report).
    plan : object or None
        A solved transcription the guess was sampled from (:class:`ocp.warmstart.gaitplan.GaitPlan`), which
        the planner may keep as its answer: it has ``duration``, ``success``, ``status``,
        ``sample(times)`` and ``objective_terms()``.
    """

    t: np.ndarray
    quaternion: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    source: str
    plan: Any = field(default=None, repr=False, compare=False)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def guess_from_arrays(t, quaternion, theta, dtheta, ddtheta, source: str) -> Guess:
    t = np.asarray(t, float)
    return Guess(t - t[0], np.asarray(quaternion, float), np.asarray(theta, float),
                 np.asarray(dtheta, float), np.asarray(ddtheta, float), source)


def _sample(guess: Guess, times: np.ndarray, scale: float) -> np.ndarray:
    """Physical state at ``times`` of the NLP's clock; the guess runs ``scale`` times slower."""
    tg = np.clip(times * scale, 0.0, guess.duration)
    cols = [np.column_stack([np.interp(tg, guess.t, guess.quaternion[:, i]) for i in range(4)])]
    cols[0] = normalize_quat(cols[0])
    for arr, power in ((guess.theta, 0), (guess.dtheta, 1), (guess.ddtheta, 2)):
        cols.append(np.column_stack([np.interp(tg, guess.t, arr[:, i]) for i in range(arr.shape[1])]) * scale ** power)
    return np.column_stack(cols)  # (M, 4 + 3j)


def guess_to_w(nlp: NLP, guess: Guess, duration: float | None = None) -> np.ndarray:
    """Interpolate ``guess`` onto the mesh and stage points of ``nlp``; returns scaled ``w``.

    ``duration`` is the NLP's duration to start from (default: the guess's own, clipped to the
    problem's bounds); the guess is stretched in time to fit it (a geometric path: the attitude
    is unchanged, rates scale by the stretch factor).
    """
    problem = nlp.problem
    lo, hi = problem.duration_bounds
    total = float(np.clip(guess.duration if duration is None else duration, lo, hi))
    scale = guess.duration / total
    layout = nlp.layout
    n, j = layout.n_intervals, problem.n_joints
    h = total / n
    mesh = np.arange(n + 1) * h
    stage_t = (np.arange(n)[None, :] + nlp.transcription.tau[:, None]) * h       # (ns, N)
    full_mesh = _sample(guess, mesh, scale)
    full_stage = _sample(guess, stage_t.ravel(order="F"), scale)
    keep = slice(0, layout.nx)
    states = full_mesh[:, keep].T
    stages = full_stage[:, keep].T.reshape(layout.nx, layout.n_stage, n, order="F")
    mid = _sample(guess, (np.arange(n) + 0.5) * h, scale)
    if problem.control == "jerk":
        acc = _sample(guess, mesh, scale)[:, 4 + 2 * j:4 + 3 * j]
        controls = (np.diff(acc, axis=0) / h).T
    else:
        controls = mid[:, 4 + 2 * j:4 + 3 * j].T
    # respect the bounds the guess may break (limits, start and end values)
    w = layout.pack(total, states, stages, controls)
    return np.clip(w, nlp.lbx, nlp.ubx)


def wrap_turns_of(guess: Guess, joint_start: np.ndarray, wrap: np.ndarray) -> np.ndarray:
    """Whole turns the guess makes on each wrap joint (0 elsewhere)."""
    turns = np.round((guess.theta[-1] - joint_start) / (2 * math.pi)).astype(int)
    return np.where(wrap, turns, 0)
