"""Self-collision geometry: capsules, the pairs to check, exact distances, clearance of a motion.

Links carry :class:`~ocp.model.tree.Capsule` s (a segment in the link frame about the CM plus a
radius). Two capsules are apart by ``|closest points of their segments| - r1 - r2`` (negative
when they overlap). This module owns

* :func:`collision_pairs`: which link pairs are checked. All pairs of links that have capsules,
  except those joined by a joint, and except those joined through massless links only (the
  intermediate frames of a multi-axis joint, e.g. a URDF shoulder made of three revolute joints:
  the upper arm and the torso touch at that joint by construction), and except the robot's
  ``allowed_collisions``;
* :func:`segment_distance`: the exact distance of two segments (numpy, vectorised over any
  number of pairs), with the closest-point parameters ``s, t`` in [0, 1];
* :func:`clearance_expression`: the same distance as a CasADi expression of the joint angles and
  *given* closest-point parameters ``(s, t)``. For any ``s, t`` in [0, 1] it is >= the true
  distance, with equality at the minimiser; so an optimiser that treats ``s, t`` as bounded
  decision variables and requires ``expression >= margin`` enforces the true distance (the
  inner minimum over ``s, t`` is what the constraint pushes against);
* :func:`min_clearance`: the smallest clearance over a sampled motion, at the samples and
  between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.model.dynamics import momentum_model
from ocp.model.tree import Capsule, Robot

__all__ = ["Capsule", "CapsulePairs", "collision_pairs", "capsule_pairs", "segment_distance", "capsule_points",
           "clearances", "clearance_expression", "clearance_function", "min_clearance", "ClearanceReport",
           "DEFAULT_MARGIN"]

DEFAULT_MARGIN = 0.005   # m


def collision_pairs(robot: Robot) -> list[tuple[int, int]]:
    """Link index pairs ``(a, b)``, ``a < b``, whose capsules are checked (module docstring)."""
    has = [bool(link.capsules) for link in robot.links]
    massless = [link.mass == 0.0 for link in robot.links]

    def path(a: int, b: int) -> list[int]:
        """Links strictly between a and b on the tree path."""
        up_a, up_b, meet = robot.tree_path(a, b)
        return [v for v in up_a + [meet] + up_b if v not in (a, b)]

    allowed = set(robot.allowed_collisions)
    pairs = []
    for a in range(robot.n_links):
        for b in range(a + 1, robot.n_links):
            if not (has[a] and has[b]) or (a, b) in allowed:
                continue
            if all(massless[v] for v in path(a, b)):
                continue  # adjacent: joined by a joint, or through massless frames only
            pairs.append((a, b))
    return pairs


@dataclass(frozen=True)
class CapsulePairs:
    """Every checked capsule pair, flattened.

    Attributes
    ----------
    links : ndarray of int, shape (P, 2)
        The two links of each capsule pair.
    a0, a1, b0, b1 : ndarray, shape (P, 3)
        Segment end points of the first and the second capsule, each in its link's frame.
    radii : ndarray, shape (P,)
        Sum of the two radii.
    radius_a, radius_b : ndarray, shape (P,)
        The two radii.
    """

    links: np.ndarray
    a0: np.ndarray
    a1: np.ndarray
    b0: np.ndarray
    b1: np.ndarray
    radii: np.ndarray
    radius_a: np.ndarray
    radius_b: np.ndarray

    def __len__(self) -> int:
        return len(self.radii)

    def select(self, keep) -> "CapsulePairs":
        """The pairs where ``keep`` (a boolean mask or indices) says so, in order."""
        return CapsulePairs(*(np.asarray(getattr(self, f))[keep] for f in
                              ("links", "a0", "a1", "b0", "b1", "radii", "radius_a", "radius_b")))


def capsule_pairs(robot: Robot) -> CapsulePairs:
    """The capsule pairs of :func:`collision_pairs` (every capsule of one link against every
    capsule of the other)."""
    rows = []
    for a, b in collision_pairs(robot):
        for ca_ in robot.links[a].capsules:
            for cb in robot.links[b].capsules:
                rows.append((a, b, ca_, cb))
    if not rows:
        z = np.zeros((0, 3))
        return CapsulePairs(np.zeros((0, 2), int), z, z, z, z, np.zeros(0), np.zeros(0), np.zeros(0))
    return CapsulePairs(np.array([(a, b) for a, b, _, _ in rows], int),
                        np.array([c.a for _, _, c, _ in rows]), np.array([c.b for _, _, c, _ in rows]),
                        np.array([c.a for _, _, _, c in rows]), np.array([c.b for _, _, _, c in rows]),
                        np.array([c.radius + d.radius for _, _, c, d in rows]),
                        np.array([c.radius for _, _, c, _ in rows]), np.array([d.radius for _, _, _, d in rows]))


def segment_distance(p0, p1, q0, q1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact distance between segments ``p0-p1`` and ``q0-q1`` (closest points, clamped).

    Parameters
    ----------
    p0, p1, q0, q1 : array_like, shape (..., 3)

    Returns
    -------
    distance, s, t : ndarray, shape (...)
        The distance and the parameters of the closest points ``p0 + s (p1 - p0)`` and
        ``q0 + t (q1 - q0)``, both in [0, 1] (degenerate segments, i.e. points, included).
    """
    p0, p1, q0, q1 = (np.asarray(v, float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    tiny = 1e-300
    denom = a * e - b * b
    # s on the infinite lines, clamped; parallel (or point) segments: s = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-14 * np.maximum(a * e, tiny), np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        s = np.where(e <= tiny, np.clip(-c / np.where(a > tiny, a, 1.0), 0.0, 1.0), s)  # second one a point
        s = np.where(a <= tiny, 0.0, s)
        t = np.where(e > tiny, (b * s + f) / np.where(e > tiny, e, 1.0), 0.0)
        # t outside [0, 1]: clamp it and recompute s for that t
        t_c = np.clip(t, 0.0, 1.0)
        s_c = np.where(a > tiny, np.clip((b * t_c - c) / np.where(a > tiny, a, 1.0), 0.0, 1.0), 0.0)
    out = (t < 0.0) | (t > 1.0)
    s = np.where(out, s_c, s)
    t = t_c
    diff = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.sqrt(np.einsum("...i,...i", diff, diff)), s, t


def capsule_points(pairs: CapsulePairs, rotations: np.ndarray, cms: np.ndarray) -> tuple[np.ndarray, ...]:
    """World end points of every pair's segments for configurations stacked along axis 0.

    ``rotations`` (M, n, 3, 3) and ``cms`` (M, n, 3) give each link's pose; returns
    ``a0, a1, b0, b1``, each (M, P, 3).
    """
    la, lb = pairs.links[:, 0], pairs.links[:, 1]
    ra, rb = rotations[:, la], rotations[:, lb]
    a0 = cms[:, la] + np.einsum("mpij,pj->mpi", ra, pairs.a0)
    a1 = cms[:, la] + np.einsum("mpij,pj->mpi", ra, pairs.a1)
    b0 = cms[:, lb] + np.einsum("mpij,pj->mpi", rb, pairs.b0)
    b1 = cms[:, lb] + np.einsum("mpij,pj->mpi", rb, pairs.b1)
    return a0, a1, b0, b1


def _poses(robot: Robot, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link rotations (M, n, 3, 3) and CMs (M, n, 3) in the root frame for theta (M, j)."""
    model = momentum_model(robot)
    m, n = len(theta), robot.n_links
    rot = np.asarray(model.rotations.map(m)(theta.T), float).reshape(3, m, n, 3).transpose(1, 2, 0, 3)
    pos = np.asarray(model.positions.map(m)(theta.T), float).reshape(3, m, n).transpose(1, 2, 0)
    return rot, pos


def clearances(robot: Robot, theta, pairs: CapsulePairs | None = None) -> np.ndarray:
    """Clearance (m) of every checked capsule pair, shape (M, P), for ``theta`` (M, j) or (j,).

    Clearance is the segment distance minus both radii: negative when the capsules overlap.
    """
    pairs = capsule_pairs(robot) if pairs is None else pairs
    theta = np.atleast_2d(np.asarray(theta, float))
    if len(pairs) == 0:
        return np.zeros((len(theta), 0))
    rot, pos = _poses(robot, theta)
    dist, _, _ = segment_distance(*capsule_points(pairs, rot, pos))
    return dist - pairs.radii


def clearance_expression(robot: Robot, theta, s, t, pairs: CapsulePairs | None = None):
    """CasADi clearance of every capsule pair for given closest-point parameters.

    Parameters
    ----------
    robot : Robot
    theta : casadi SX/MX, shape (j,)
    s, t : casadi SX/MX, shape (P,)
        Points ``a0 + s (a1 - a0)`` and ``b0 + t (b1 - b0)`` on each pair's two segments; keep
        them in [0, 1] (bounds).

    Returns
    -------
    casadi expression, shape (P,)
        ``|point_a - point_b| - r_a - r_b`` (m); >= the true clearance, equal at the closest
        points (module docstring). The norm is written as ``sqrt(|d|^2 + eps^2) - eps`` with
        eps = 1e-12 m so that its derivative exists where the points meet; that is never
        above the norm and at most eps below it.
    """
    pairs = capsule_pairs(robot) if pairs is None else pairs
    model = momentum_model(robot)
    rot = model.rotations(theta)
    pos = model.positions(theta)
    eps = 1e-12
    out = []
    for k in range(len(pairs)):
        a, b = int(pairs.links[k, 0]), int(pairs.links[k, 1])
        ra, rb = rot[:, 3 * a:3 * a + 3], rot[:, 3 * b:3 * b + 3]
        pa = pos[:, a] + ra @ ca.DM(pairs.a0[k] + 0.0) + s[k] * (ra @ ca.DM(pairs.a1[k] - pairs.a0[k]))
        pb = pos[:, b] + rb @ ca.DM(pairs.b0[k] + 0.0) + t[k] * (rb @ ca.DM(pairs.b1[k] - pairs.b0[k]))
        d = pa - pb
        out.append(ca.sqrt(ca.dot(d, d) + eps * eps) - eps - float(pairs.radii[k]))
    return ca.vertcat(*out) if out else ca.DM.zeros(0, 1)


def clearance_function(robot: Robot, pairs: CapsulePairs | None = None) -> ca.Function:
    """``clearance(theta[j], s[P], t[P]) -> (P,)`` as a ``casadi.Function`` (SX)."""
    pairs = capsule_pairs(robot) if pairs is None else pairs
    p = len(pairs)
    theta = ca.SX.sym("theta", robot.n_joints)
    s, t = ca.SX.sym("s", p), ca.SX.sym("t", p)
    return ca.Function("clearance", [theta, s, t], [clearance_expression(robot, theta, s, t, pairs)],
                       ["theta", "s", "t"], ["clearance"])


@dataclass(frozen=True)
class ClearanceReport:
    """The smallest clearance of a motion.

    Attributes
    ----------
    min_clearance_m : float
        Smallest clearance over the checked times (m); +inf when nothing is checked.
    time : float
        When it occurs (s).
    links : tuple of str
        The two links.
    checked_times : int
        How many configurations were evaluated.
    pairs : int
        Capsule pairs checked at each.
    """

    min_clearance_m: float
    time: float
    links: tuple[str, str]
    checked_times: int
    pairs: int


def min_clearance(robot: Robot, t, theta, dtheta=None, between: int = 3) -> ClearanceReport:
    """Smallest capsule clearance of a sampled motion, at the samples and ``between`` points
    inside every interval (C1 cubic Hermite through the samples when rates are given, else
    linear).

    Parameters
    ----------
    robot : Robot
    t : array_like, shape (N,)
    theta, dtheta : array_like, shape (N, j)
    between : int
        Extra evaluation points per interval.
    """
    pairs = capsule_pairs(robot)
    t = np.asarray(t, float)
    theta = np.asarray(theta, float).reshape(len(t), -1)
    if len(pairs) == 0:
        return ClearanceReport(float("inf"), float(t[0]), ("", ""), 0, 0)
    if len(t) > 1 and between > 0:
        frac = np.arange(1, between + 1) / (between + 1)
        fine = np.concatenate([t[:-1, None] + frac[None, :] * np.diff(t)[:, None], t[:-1, None]], axis=1).ravel()
        fine = np.sort(np.concatenate([fine, t[-1:]]))
        if dtheta is not None:
            from scipy.interpolate import CubicHermiteSpline
            th = CubicHermiteSpline(t, theta, np.asarray(dtheta, float).reshape(theta.shape), axis=0)(fine)
        else:
            th = np.column_stack([np.interp(fine, t, theta[:, k]) for k in range(theta.shape[1])])
    else:
        fine, th = t, theta
    values = np.empty((len(fine), len(pairs)))
    for lo in range(0, len(fine), 2000):  # bounded memory on long motions
        values[lo:lo + 2000] = clearances(robot, th[lo:lo + 2000], pairs)
    k, p = np.unravel_index(int(np.argmin(values)), values.shape)
    a, b = pairs.links[p]
    return ClearanceReport(float(values[k, p]), float(fine[k]), (robot.links[a].name, robot.links[b].name),
                           len(fine), len(pairs))
