"""Solving again on the same mesh after the working sets grow: the solution *and* its multipliers.

When a solution brings more capsule pairs near each other or more joints near their torque limits
(:class:`ocp.transcription.separation.WorkingPairs`, :class:`ocp.transcription.nlp.WorkingTorques`), the planner solves again
on the same mesh with the new planes and rows. The new NLP has the old one's variables and rows,
plus the new pairs' plane variables and the new rows. This module carries the old solution
across *exactly* (states, stages and controls copied, the old planes kept, the new ones from
:meth:`ocp.transcription.separation.Separation.initial`), and IPOPT's multipliers with it (zero for the new
rows), so that IPOPT can start where it stopped (``warm_start_init_point``, :data:`WARM_IPOPT`).

Why: an interior-point method started at an optimum without its multipliers leaves it. The
barrier pushes every active bound and row (a time-optimal plan has many: bang-bang accelerations,
planes at the margin) back into the interior. Measured on solo12-righting (30 intervals, 49 ->
53 pairs, +1 joint with torque rows, from the first solution at T = 1.0605 s):

* from the resampled solution without multipliers (``mu_init`` 1e-3): T climbed to 3.56 s and was
  still at 1.71 s after 100 iterations (75 s);
* from the exact transfer without multipliers, the bounds pushed 1e-6: T = 1.65 s after 100;
* from the exact transfer with the multipliers (this module): converged in 20 iterations (13.7 s),
  T = 1.06047 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.transcription.nlp import NLP, point_angles
from ocp.transcription.separation import ROWS_PER_PAIR
from ocp.warmstart.guess import Guess

__all__ = ["WorkingSets", "WarmStart", "PlanStart", "moved_start", "moved_attitudes", "mapped_multipliers",
           "same_mesh_start", "WARM_IPOPT"]

WARM_IPOPT = {"warm_start_init_point": "yes", "mu_init": 1e-6, "warm_start_bound_push": 1e-9,
              "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_push": 1e-9,
              "warm_start_slack_bound_frac": 1e-9, "warm_start_mult_bound_push": 1e-9}
"""IPOPT options for a start with multipliers: keep the point and its multipliers as given and
start with a small barrier parameter."""


@dataclass(frozen=True)
class WorkingSets:
    """Which capsule pairs have planes and which joints have torque rows in one NLP.

    Attributes
    ----------
    pairs : ndarray of bool, shape (checked pairs,)
        :attr:`ocp.transcription.separation.WorkingPairs.active` when the NLP was built.
    torque_joints : ndarray of int
        The joints given torque rows (:attr:`ocp.transcription.nlp.WorkingTorques.joints`) that have a limit.
    """

    pairs: np.ndarray
    torque_joints: np.ndarray


@dataclass(frozen=True)
class WarmStart:
    """A start for IPOPT: scaled ``w`` and the multipliers ``lam_x`` (w's size), ``lam_g`` (g's size)."""

    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


@dataclass(frozen=True)
class PlanStart:
    """A solved plan of a neighbouring problem of the same structure (the same robot, limits, target
    and objective; another initial attitude), to start :meth:`ocp.solver.session.Session.resume` from.

    Attributes
    ----------
    guess : Guess
        The plan's samples (its attitude path moved to the new start, :mod:`ocp.tools.library`).
    n_intervals : int
        The free-duration mesh the plan was solved on last, before the controller-exact step.
    point : WarmStart or None
        That mesh's solution (scaled ``w``) and its multipliers; None: start from ``guess`` alone.
    pairs : ndarray of bool, shape (checked pairs,), or None
        The capsule pairs that had planes in that solve.
    torque_joints : ndarray of int or None
        The joints that had torque rows.
    exact : WarmStart or None
        The plan's controller-exact solution and multipliers, on ``exact_intervals`` intervals: the
        multipliers the new controller-exact solve starts from (:func:`mapped_multipliers`).
    exact_intervals : int
    """

    guess: Guess
    n_intervals: int
    point: WarmStart | None = None
    pairs: np.ndarray | None = None
    torque_joints: np.ndarray | None = None
    exact: WarmStart | None = None
    exact_intervals: int = 0


def moved_attitudes(quaternion: np.ndarray, fraction: np.ndarray, q_start: np.ndarray,
                    q_from: np.ndarray | None = None) -> np.ndarray:
    """An attitude path (M, 4) moved to start at ``q_start`` (4,): the rotation from its first attitude
    (or ``q_from``) to ``q_start`` (world frame), applied in full at ``fraction`` 0 and fading linearly
    to none at 1 (``fraction`` (M,) in [0, 1]), so that the path still ends where it did.

    A neighbouring plan's path, as a start for another initial attitude with the same target: the
    attitude rates then miss the dynamics a little everywhere instead of by the whole difference in
    the first interval."""
    from ocp.model.rotations import axis_angle, normalize_quat, quat_conjugate, quat_from_rotvec, quat_multiply

    quaternion = np.asarray(quaternion, float)
    origin = quaternion[0] if q_from is None else np.asarray(q_from, float)
    delta = quat_multiply(normalize_quat(np.asarray(q_start, float)), quat_conjugate(normalize_quat(origin)))
    rotvec = axis_angle(delta)[0]
    fade = quat_from_rotvec((1.0 - np.asarray(fraction, float))[:, None] * rotvec[None, :])
    return normalize_quat(quat_multiply(fade, quaternion))


def moved_start(nlp: NLP, w: np.ndarray) -> np.ndarray:
    """A solution ``w`` (scaled) of an NLP of ``nlp``'s layout for another initial attitude, its attitude
    path moved to start at ``nlp``'s (:func:`moved_attitudes`); the rest unchanged."""
    layout = nlp.layout
    duration, states, stages, controls = nlp.unpack(w)
    n = layout.n_intervals
    planes = layout.planes(w) if layout.n_planes else None
    mesh = np.arange(n + 1) / n
    inside = ((np.arange(n)[None, :] + nlp.transcription.tau[:, None]) / n)     # (ns, N)
    q0, q_from = nlp.problem.initial_quaternion, states[0:4, 0].copy()
    states, stages = states.copy(), stages.copy()
    states[0:4] = moved_attitudes(states[0:4].T, mesh, q0, q_from).T
    path = stages[0:4].transpose(2, 1, 0).reshape(-1, 4)        # interval by interval, stage by stage
    moved = moved_attitudes(path, inside.T.ravel(), q0, q_from)
    stages[0:4] = moved.reshape(n, layout.n_stage, 4).transpose(2, 1, 0)
    return layout.pack(duration, states, stages, controls, planes)


def mapped_multipliers(old: WarmStart, n_old: int, nlp: NLP) -> tuple[np.ndarray, np.ndarray] | None:
    """IPOPT's multipliers of a solution on ``n_old`` intervals, carried to ``nlp``'s mesh of the same
    problem structure (states, controls and rows per interval) by time: each new interval takes those of
    the old interval its middle falls in, each mesh point those of the nearest old one; the terminal
    rows' unchanged. None when the structures differ.

    A controller-exact solve (fixed duration, :meth:`ocp.solver.session.Session.controller_exact`) of a
    neighbouring initial attitude, started from the multipliers of the neighbour's own: measured on
    planar3-flip (+5 deg from a plan at +10 deg), 21 iterations instead of 32."""
    layout = nlp.layout
    n, nx, ns, nu = layout.n_intervals, layout.nx, layout.n_stage, layout.nu
    size_old = int(layout.free_time) + nx * (n_old + 1) + nx * ns * n_old + nu * n_old
    n_eq_new = int(np.sum(nlp.lbg == nlp.ubg))
    rows = (len(nlp.lbg) - n_eq_new) / n if n else 0
    n_eq_old = nx * ns * n_old + nx * n_old + 3
    if old.lam_x.size != size_old or n_eq_new != nx * ns * n + nx * n + 3 or \
            old.lam_g.size != n_eq_old + rows * n_old or rows != int(rows):
        return None
    rows = int(rows)
    inside = np.minimum(((np.arange(n) + 0.5) * n_old / n).astype(int), n_old - 1)
    points = np.rint(np.arange(n + 1) * n_old / n).astype(int)
    i = int(layout.free_time)
    lx = np.asarray(old.lam_x, float)
    parts = [lx[:i]]
    for count, width, pick in ((n_old + 1, nx, points), (n_old, nx * ns, inside), (n_old, nu, inside)):
        parts.append(lx[i:i + count * width].reshape(width, count, order="F")[:, pick].ravel(order="F"))
        i += count * width
    lg = np.asarray(old.lam_g, float)
    defects, continuity = nx * ns * n_old, nx * n_old
    blocks = [lg[:defects].reshape(nx * ns, n_old, order="F")[:, inside].ravel(order="F"),
              lg[defects:defects + continuity].reshape(nx, n_old, order="F")[:, inside].ravel(order="F"),
              lg[n_eq_old - 3:n_eq_old],
              lg[n_eq_old:].reshape(rows, n_old, order="F")[:, inside].ravel(order="F")]
    return np.concatenate(parts), np.concatenate(blocks)


def _controls(layout, zu: np.ndarray, plane_map: np.ndarray, fresh: np.ndarray) -> np.ndarray:
    """The new NLP's scaled controls (nu, N): joint controls, the old planes at their new places,
    ``fresh`` (scaled, (np_new, N)) for the others."""
    j = layout.n_joint_controls
    n = zu.shape[1]
    g = layout.separation.n_planes if layout.separation is not None else 0
    old = zu[j:].reshape(g, -1, 4, n) if g else np.zeros((0, 0, 4, n))
    new = fresh.reshape(g, -1, 4, n).copy() if g else np.zeros((0, 0, 4, n))
    if old.size:
        new[:, plane_map] = old
    return np.vstack([zu[:j], new.reshape(-1, n)])


def _pack(layout, t, zs, zc, zu) -> np.ndarray:
    parts = ([np.atleast_1d(float(t))] if layout.free_time else []) + \
        [np.asarray(zs).ravel(order="F"), np.asarray(zc).ravel(order="F"), np.asarray(zu).ravel(order="F")]
    return np.concatenate(parts)


def _positions(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Where each element of sorted ``old`` sits in sorted ``new`` (``old`` must be a subset)."""
    pos = np.searchsorted(new, old)
    if old.size and (np.any(pos >= new.size) or np.any(new[np.minimum(pos, new.size - 1)] != old)):
        raise ValueError("the new working sets must contain the old ones")
    return pos


def same_mesh_start(nlp_old: NLP, w: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray, old: WorkingSets,
                    nlp_new: NLP, new: WorkingSets, n_torque_points: int) -> WarmStart:
    """Carry a solution of ``nlp_old`` and its multipliers to ``nlp_new``: the same problem, mesh
    and transcription, with working sets grown from ``old`` to ``new``.

    Parameters
    ----------
    nlp_old, nlp_new : NLP
    w, lam_x, lam_g : ndarray
        The old solution (scaled) and IPOPT's multipliers for it.
    old, new : WorkingSets
    n_torque_points : int
        Points per interval with torque rows (collocation points plus interval fractions), the
        same in both NLPs.

    Returns
    -------
    WarmStart
        ``w`` clipped to the new bounds; zero multipliers for the new planes and rows.
    """
    lo, ln = nlp_old.layout, nlp_new.layout
    if (lo.n_intervals, lo.n_stage, lo.nx, lo.free_time) != (ln.n_intervals, ln.n_stage, ln.nx, ln.free_time):
        raise ValueError("same_mesh_start needs the same mesh and states")
    n = ln.n_intervals
    plane_map = _positions(np.flatnonzero(old.pairs), np.flatnonzero(new.pairs))
    torque_map = _positions(np.asarray(old.torque_joints, int), np.asarray(new.torque_joints, int))

    # the point: old values, the new pairs' planes from the configurations
    t, zs, zc, zu = lo.split(ca.DM(w))
    _, states, stages, _ = nlp_old.unpack(w)
    fresh = np.zeros((0, n))
    if ln.separation is not None:
        fresh = ln.separation.initial(point_angles(states, stages, ln.n_joint_controls)) / ln.su[ln.n_joint_controls:, None]
    w_new = _pack(ln, t, zs, zc, _controls(ln, np.asarray(zu), plane_map, fresh))
    w_new = np.clip(w_new, nlp_new.lbx, nlp_new.ubx)

    # bound multipliers: the same structure as w, zero for the new planes
    t, zs, zc, zu = lo.split(ca.DM(lam_x))
    lx_new = _pack(ln, t, zs, zc, _controls(ln, np.asarray(zu), plane_map, np.zeros_like(fresh)))

    # row multipliers: equalities unchanged; per interval [range, torque, planes] rows
    n_eq = int(np.sum(nlp_old.lbg == nlp_old.ubg))
    if n_eq != int(np.sum(nlp_new.lbg == nlp_new.ubg)):
        raise ValueError("same_mesh_start needs the same equality rows")
    r_old, r_new = (len(nlp_old.lbg) - n_eq) // n, (len(nlp_new.lbg) - n_eq) // n
    k_old, k_new = len(old.torque_joints), len(new.torque_joints)
    g = ln.separation.n_planes if ln.separation is not None else 0
    p_old, p_new = int(np.sum(old.pairs)), int(np.sum(new.pairs))
    n_range = r_old - 2 * n_torque_points * k_old - ROWS_PER_PAIR * g * p_old
    if n_range < 0 or n_range != r_new - 2 * n_torque_points * k_new - ROWS_PER_PAIR * g * p_new:
        raise ValueError("same_mesh_start: the row counts do not match the working sets")
    blk_old = np.asarray(lam_g[n_eq:], float).reshape(n, r_old)
    blk_new = np.zeros((n, r_new))
    blk_new[:, :n_range] = blk_old[:, :n_range]
    if k_old:
        tq = blk_old[:, n_range:n_range + 2 * n_torque_points * k_old].reshape(n, n_torque_points, 2, k_old)
        tq_new = np.zeros((n, n_torque_points, 2, k_new))
        tq_new[..., torque_map] = tq
        blk_new[:, n_range:n_range + 2 * n_torque_points * k_new] = tq_new.reshape(n, -1)
    if p_old:
        pl = blk_old[:, r_old - ROWS_PER_PAIR * g * p_old:].reshape(n, g, p_old, ROWS_PER_PAIR)
        pl_new = np.zeros((n, g, p_new, ROWS_PER_PAIR))
        pl_new[:, :, plane_map] = pl
        blk_new[:, r_new - ROWS_PER_PAIR * g * p_new:] = pl_new.reshape(n, -1)
    lg_new = np.concatenate([np.asarray(lam_g[:n_eq], float), blk_new.ravel()])
    return WarmStart(w_new, lx_new, lg_new)
