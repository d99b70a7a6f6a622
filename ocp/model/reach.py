"""Which capsule pairs can come within a margin of each other, given the joint ranges.

A capsule pair needs a constraint in the planner only if some joint angles within the ranges
bring it within the margin. The distance of two capsules depends only on the joints on the tree
path between their links (the joints above the path move both rigidly), so each pair is a
problem in a few angles (2 to 6 on the built-in robots), decided by a branch and bound that
either *finds* a configuration within the margin (the pair is kept), or *proves* that none
exists (the pair is dropped), or runs out of its budget (the pair is kept: undecided pairs are
treated as reachable, so dropping is always certified).

The bound. For a box of angles with centre ``c`` and half-widths ``h``, turning joint ``k`` by
``delta`` moves a point by at most ``|delta|`` times its distance from the joint's pivot, and
that distance is at most ``L_k``, the sum of the link offsets from the pivot to the point along
the chain (triangle inequality, any shape). The segment distance is 1-Lipschitz in each segment's
end points (every point of a segment is a convex combination of its ends), so over the box

    clearance(theta) >= clearance(c) - sum_k L_k h_k

with ``L_k`` the larger over the two end points of the capsule that joint ``k`` moves. A box
whose bound is at least the margin is clear; otherwise it is split in half along the joint with
the largest ``L_k h_k``. Boxes are processed in batches, and the centres of every box evaluated
double as samples that find reachable pairs; a first batch of random samples finds most of them
at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ocp.model.collision import CapsulePairs, capsule_pairs, segment_distance
from ocp.model.tree import Robot

__all__ = ["PairReach", "reachable_pairs", "DEFAULT_BUDGET"]

DEFAULT_BUDGET = 20000   # boxes per pair before it is kept as undecided


@dataclass(frozen=True)
class PairReach:
    """The outcome for every capsule pair of :func:`~ocp.model.collision.capsule_pairs`.

    Attributes
    ----------
    status : tuple of str, length P
        ``reachable`` (a configuration within the margin was found), ``clear`` (proved never
        within the margin) or ``undecided`` (budget spent; treated as reachable).
    closest : ndarray, shape (P,)
        Smallest clearance (m) seen at the evaluated configurations.
    boxes : int
        Boxes evaluated in all.
    """

    status: tuple[str, ...]
    closest: np.ndarray
    boxes: int

    @property
    def keep(self) -> np.ndarray:
        """Boolean mask (P,) of the pairs that need a constraint (all but the ``clear`` ones)."""
        return np.array([s != "clear" for s in self.status], bool)


def _path(robot: Robot, a: int, b: int) -> tuple[list[int], list[int]]:
    """Joints from link ``a`` (and ``b``) up to their meeting link, nearest the link first."""
    up_a, up_b, _ = robot.tree_path(a, b)
    return [v - 1 for v in up_a], [v - 1 for v in up_b]


def _lipschitz(robot: Robot, chain: list[int], points: np.ndarray) -> np.ndarray:
    """``L_k`` (len(chain),): the largest along-chain distance from each joint's pivot to ``points``
    (m, in the chain's last link frame, about its CM)."""
    out = np.zeros(len(chain))
    joints = robot.joints
    for p in points:
        length = 0.0
        for t, k in enumerate(chain):
            if t == 0:
                length = float(np.linalg.norm(p - joints[k].at_child))
            else:
                length += float(np.linalg.norm(joints[chain[t - 1]].at_parent - joints[k].at_child))
            out[t] = max(out[t], length)
    return out


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (M, 3, 3) about a unit ``axis`` by ``angle`` (M,)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _pose(robot: Robot, chain: list[int], angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R (M, 3, 3), p (M, 3)) of the chain's last link in the frame of the meeting link."""
    m = len(angles)
    rot = np.tile(np.eye(3), (m, 1, 1))
    pos = np.zeros((m, 3))
    for t, k in enumerate(reversed(chain)):          # from the meeting link down
        jt = robot.joints[k]
        pos = pos + rot @ jt.at_parent
        rot = rot @ _rodrigues(jt.axis, angles[:, len(chain) - 1 - t])
        pos = pos - rot @ jt.at_child
    return rot, pos


def _clearance(robot: Robot, pairs: CapsulePairs, k: int, chain_a: list[int], chain_b: list[int],
               angles: np.ndarray) -> np.ndarray:
    """Clearance (M,) of capsule pair ``k`` at path angles (M, len(a) + len(b))."""
    na = len(chain_a)
    ra, pa = _pose(robot, chain_a, angles[:, :na])
    rb, pb = _pose(robot, chain_b, angles[:, na:])
    a0, a1 = pa + ra @ pairs.a0[k], pa + ra @ pairs.a1[k]
    b0, b1 = pb + rb @ pairs.b0[k], pb + rb @ pairs.b1[k]
    return segment_distance(a0, a1, b0, b1)[0] - pairs.radii[k]


def _decide(robot: Robot, pairs: CapsulePairs, k: int, ranges: np.ndarray, margin: float, budget: int,
            rng: np.random.Generator) -> tuple[str, float, int]:
    a, b = (int(v) for v in pairs.links[k])
    chain_a, chain_b = _path(robot, a, b)
    joints = chain_a + chain_b
    lip = np.concatenate([_lipschitz(robot, chain_a, np.array([pairs.a0[k], pairs.a1[k]])),
                          _lipschitz(robot, chain_b, np.array([pairs.b0[k], pairs.b1[k]]))])
    lo_all, hi_all = ranges[joints, 0], ranges[joints, 1]
    samples = rng.uniform(lo_all, hi_all, size=(512, len(joints)))
    seen = _clearance(robot, pairs, k, chain_a, chain_b, samples)
    closest = float(seen.min())
    if closest < margin:
        return "reachable", closest, 0
    lo, hi = lo_all[None, :], hi_all[None, :]
    boxes = 0
    while len(lo):
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        value = _clearance(robot, pairs, k, chain_a, chain_b, centre)
        boxes += len(lo)
        closest = min(closest, float(value.min()))
        if closest < margin:
            return "reachable", closest, boxes
        open_ = value - half @ lip < margin
        if not open_.any():
            return "clear", closest, boxes
        if boxes >= budget:
            return "undecided", closest, boxes
        lo, hi, half = lo[open_], hi[open_], half[open_]
        rows = np.arange(len(lo))
        dim = np.argmax(half * lip, axis=1)
        mid = 0.5 * (lo[rows, dim] + hi[rows, dim])
        upper_lo, lower_hi = lo.copy(), hi.copy()
        lower_hi[rows, dim] = mid
        upper_lo[rows, dim] = mid
        lo, hi = np.concatenate([lo, upper_lo]), np.concatenate([lower_hi, hi])
    return "clear", closest, boxes


def reachable_pairs(robot: Robot, position_limits: np.ndarray, margin: float, budget: int = DEFAULT_BUDGET,
                    pairs: CapsulePairs | None = None) -> PairReach:
    """Decide for every capsule pair whether the joint ranges let it come within ``margin`` (module
    docstring).

    Parameters
    ----------
    robot : Robot
    position_limits : ndarray, shape (j, 2)
        Joint ranges (rad); infinite ends mean a full turn.
    margin : float
        m.
    budget : int
        Boxes per pair before it is kept as undecided.
    pairs : CapsulePairs, optional
        Default :func:`~ocp.model.collision.capsule_pairs` of ``robot``.
    """
    limits = np.asarray(position_limits, float)
    return _reachable(robot, tuple(map(tuple, limits.tolist())), float(margin), int(budget)) if pairs is None \
        else _run(robot, pairs, limits, float(margin), int(budget))


REACH_CACHE_VERSION = 2  # 2: computed with BLAS on one thread (ocp.cache)
STATUSES = ("reachable", "clear", "undecided")


def _reach_of(entry: dict, n_pairs: int) -> PairReach:
    """The verdicts of a cache entry; ValueError when they are not ``n_pairs`` ones (another pair list)."""
    status = tuple(entry["status"])
    closest = np.array(entry["closest"], float)
    if len(status) != n_pairs or not set(status) <= set(STATUSES) or closest.shape != (n_pairs,):
        raise ValueError("not the verdicts of these pairs")
    return PairReach(status, closest, int(entry["boxes"]))


@lru_cache(maxsize=16)
def _reachable(robot: Robot, limits: tuple, margin: float, budget: int) -> PairReach:
    """:func:`_run` on every capsule pair, memoised in the process and on disk (:mod:`ocp.cache`,
    kind ``reach``): the search is deterministic (seeded) and takes 1.7 s on solo12. An entry only
    decides which pairs get planes; verification still checks every pair, so a stale one could
    fail a plan but never pass a colliding one."""
    from ocp.cache import cache_key, cached_json

    pairs = capsule_pairs(robot)
    key = cache_key(robot.key(), np.array(limits, float), margin, budget, float(REACH_CACHE_VERSION))
    found, _ = cached_json("reach", key, lambda: _run(robot, pairs, np.array(limits, float), margin, budget),
                           lambda r: {"status": list(r.status), "closest": r.closest.tolist(), "boxes": r.boxes},
                           lambda entry: _reach_of(entry, len(pairs)))
    return found


def _run(robot: Robot, pairs: CapsulePairs, limits: np.ndarray, margin: float, budget: int) -> PairReach:
    # a joint with an open end turns all the way round
    ranges = np.where(np.isfinite(limits).all(axis=1)[:, None], limits, np.array([-np.pi, np.pi]))
    rng = np.random.default_rng(0)
    status, closest, boxes = [], np.empty(len(pairs)), 0
    for k in range(len(pairs)):
        s, c, b = _decide(robot, pairs, k, ranges, margin, budget, rng)
        status.append(s)
        closest[k] = c
        boxes += b
    return PairReach(tuple(status), closest, boxes)
