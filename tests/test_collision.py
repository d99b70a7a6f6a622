"""Capsule distances (ocp.model.collision) against coal and brute force, and clearance in verification.

coal (installed with Pinocchio) is the independent reference: ``coal.Capsule(radius, length)`` is
centred on its frame origin along z, so each of our capsules becomes one with the frame turned
to the segment. Brute force samples both segments densely for the degenerate cases (points,
parallel segments) where a closed form is easiest to get wrong.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import ocp
from ocp.model.collision import (DEFAULT_MARGIN, capsule_pairs, clearance_function, clearances, collision_pairs,
                                 min_clearance, segment_distance)
from ocp.model.tree import Capsule, Joint, Link, Robot
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.problem.limits import Limits
from ocp.check.verify import verify

coal = pytest.importorskip("coal")


def _coal_capsule(a: np.ndarray, b: np.ndarray, radius: float):
    """A coal capsule and its placement for the segment a-b."""
    d = b - a
    length = float(np.linalg.norm(d))
    z = d / length if length > 0 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    rot = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(radius, length), coal.Transform3s(rot, 0.5 * (a + b))


def _coal_distance(a0, a1, ra, b0, b1, rb) -> float:
    sa, ta = _coal_capsule(a0, a1, ra)
    sb, tb = _coal_capsule(b0, b1, rb)
    res = coal.DistanceResult()
    coal.distance(sa, ta, sb, tb, coal.DistanceRequest(), res)
    return float(res.min_distance)


def test_segment_distance_matches_coal_on_random_capsules():
    rng = np.random.default_rng(0)
    n = 400
    p = rng.normal(scale=0.3, size=(n, 4, 3))
    radii = rng.uniform(0.01, 0.05, size=(n, 2))
    dist, s, t = segment_distance(p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    assert np.all((0 <= s) & (s <= 1) & (0 <= t) & (t <= 1))
    ours = dist - radii.sum(axis=1)
    ref = np.array([_coal_distance(p[k, 0], p[k, 1], radii[k, 0], p[k, 2], p[k, 3], radii[k, 1]) for k in range(n)])
    apart = ours > 1e-3
    assert apart.sum() > 300
    np.testing.assert_allclose(ours[apart], ref[apart], rtol=0, atol=1e-9)
    # the closest points are where the distance says
    pa = p[:, 0] + s[:, None] * (p[:, 1] - p[:, 0])
    pb = p[:, 2] + t[:, None] * (p[:, 3] - p[:, 2])
    np.testing.assert_allclose(np.linalg.norm(pa - pb, axis=1), dist, rtol=0, atol=1e-15)


@pytest.mark.parametrize("case", ["point-point", "point-segment", "segment-point", "parallel", "crossing",
                                  "collinear"])
def test_segment_distance_degenerate_cases_by_brute_force(case):
    rng = np.random.default_rng(hash(case) % 2**32)
    grid = np.linspace(0.0, 1.0, 2001)
    for _ in range(50):
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        if case == "point-point":
            p1, q1 = p0.copy(), q0.copy()
        elif case == "point-segment":
            p1 = p0.copy()
        elif case == "segment-point":
            q1 = q0.copy()
        elif case == "parallel":
            q1 = q0 + rng.uniform(-2, 2) * (p1 - p0)
        elif case == "crossing":
            q0, q1 = 0.5 * (p0 + p1) + rng.normal(size=3) * [1, 1, 0], 0.5 * (p0 + p1) - rng.normal(size=3) * [1, 1, 0]
        elif case == "collinear":
            q0, q1 = p0 + 1.5 * (p1 - p0), p0 + rng.uniform(-1, 3) * (p1 - p0)
        d, _, _ = segment_distance(p0, p1, q0, q1)
        a = p0 + grid[:, None] * (p1 - p0)
        b = q0 + grid[:, None] * (q1 - q0)
        # brute force: the exact minimum of each sampled point's distance to the other segment
        da, _, _ = segment_distance(a, a, np.broadcast_to(q0, a.shape), np.broadcast_to(q1, a.shape))
        db, _, _ = segment_distance(b, b, np.broadcast_to(p0, b.shape), np.broadcast_to(p1, b.shape))
        brute = min(da.min(), db.min())
        step = np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)
        assert d <= brute + 1e-12 and brute - d <= step * (grid[1] - grid[0]) + 1e-12


def test_robot_clearances_match_coal_on_random_solo12_shapes():
    robot = ocp.load_robot("solo12")
    pairs = capsule_pairs(robot)
    assert len(pairs) > 50
    rng = np.random.default_rng(4)
    theta = rng.uniform(robot.position_limits[:, 0], robot.position_limits[:, 1], size=(6, robot.n_joints))
    values = clearances(robot, theta, pairs)
    model = ocp.momentum_model(robot)
    checked = 0
    for k, th in enumerate(theta):
        rot = np.asarray(model.rotations(th)).reshape(3, -1, 3)
        rho = np.asarray(model.positions(th))
        for p in range(len(pairs)):
            a, b = pairs.links[p]
            ra, rb = rot[:, a, :], rot[:, b, :]
            ref = _coal_distance(rho[:, a] + ra @ pairs.a0[p], rho[:, a] + ra @ pairs.a1[p], pairs.radius_a[p],
                                 rho[:, b] + rb @ pairs.b0[p], rho[:, b] + rb @ pairs.b1[p], pairs.radius_b[p])
            if values[k, p] > 1e-3:
                assert values[k, p] == pytest.approx(ref, abs=1e-9)
                checked += 1
    assert checked > 300


def test_casadi_clearance_is_exact_at_the_closest_points_and_above_elsewhere():
    robot = ocp.load_robot("solo12")
    pairs = capsule_pairs(robot)
    f = clearance_function(robot, pairs)
    rng = np.random.default_rng(8)
    model = ocp.momentum_model(robot)
    for _ in range(3):
        th = rng.uniform(-1.0, 1.0, robot.n_joints)
        rot = np.asarray(model.rotations(th)).reshape(3, -1, 3).transpose(1, 0, 2)[None]
        cms = np.asarray(model.positions(th)).T[None]
        from ocp.model.collision import capsule_points
        dist, s, t = segment_distance(*(x[0] for x in capsule_points(pairs, rot, cms)))
        exact = clearances(robot, th, pairs)[0]
        at_best = np.asarray(f(th, s, t)).ravel()
        np.testing.assert_allclose(at_best, exact, rtol=0, atol=2e-12)
        other = np.asarray(f(th, rng.uniform(0, 1, len(pairs)), rng.uniform(0, 1, len(pairs)))).ravel()
        assert np.all(other >= exact - 2e-12)
    # differentiable in theta, s and t (what a constraint in the NLP needs)
    jac = ca.Function("j", [f.mx_in(0), f.mx_in(1), f.mx_in(2)],
                      [ca.jacobian(f(*[f.mx_in(i) for i in range(3)]), ca.vertcat(*[f.mx_in(i) for i in range(3)]))])
    assert np.all(np.isfinite(np.asarray(jac(np.zeros(robot.n_joints), 0.5 * np.ones(len(pairs)),
                                              0.5 * np.ones(len(pairs))))))


def _fork() -> Robot:
    """A root with two arms (siblings, joined through the root, which has mass: checked), each a
    capsule along x.

    Arm 1 swings about z through the place where arm 2 lies (at +60 deg about z from the root).
    """
    inertia = np.diag([1e-4, 1e-3, 1e-3])
    u = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3), 0.0])
    cap1 = Capsule(np.array([-0.1, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), 0.01)   # from the root's CM out
    cap2 = Capsule(-0.1 * u, 0.1 * u, 0.01)                                       # 8 to 28 cm out along u
    links = (Link("root", 1.0, np.diag([1e-3, 1e-3, 1e-3])), Link("arm1", 0.3, inertia, (cap1,)),
             Link("arm2", 0.3, inertia, (cap2,)))
    joints = (Joint("j1", np.array([0.0, 0.0, 1.0]), 0, 1, np.zeros(3), np.array([-0.1, 0.0, 0.0])),
              Joint("j2", np.array([0.0, 0.0, 1.0]), 0, 2, 0.08 * u, -0.1 * u))
    return Robot("fork", links, joints)


def test_pairs_skip_joined_links_and_frames_without_geometry():
    robot = _fork()
    assert collision_pairs(robot) == [(1, 2)]
    solo = ocp.load_robot("solo12")
    pairs = collision_pairs(solo)
    names = {(solo.links[a].name, solo.links[b].name) for a, b in pairs}
    assert ("base_link", "FL_SHOULDER") not in names          # joined by FL_HAA
    assert ("base_link", "FL_UPPER_LEG") not in names         # allowed in the robot file
    assert ("base_link", "FL_LOWER_LEG") in names and ("FL_LOWER_LEG", "HL_LOWER_LEG") in names
    astronaut = ocp.load_robot("astronaut")
    names = {(astronaut.links[a].name, astronaut.links[b].name) for a, b in collision_pairs(astronaut)}
    # the torso and an upper arm are joined through the shoulder's two massless frames only
    assert ("middle_pelvis", "left_upperarm") not in names and ("left_upperarm", "right_upperarm") in names


def _fork_result(n: int, swing: float) -> Result:
    robot = _fork()
    t = np.linspace(0.0, 1.0, n)
    angle = -swing + 2 * swing * t             # arm 1 from -swing to +swing about z
    theta = np.column_stack([angle, np.zeros(n)])
    dtheta = np.column_stack([np.full(n, 2 * swing), np.zeros(n)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return Result(method="test", robot=robot, trajectory=Trajectory(t, q, theta, dtheta, np.zeros((n, 2))),
                  initial_quaternion=q[0], target_quaternion=q[0], converged=True, status="ok",
                  message="hand-made", limits=Limits.from_robot(robot))


def test_min_clearance_sees_a_collision_between_samples():
    robot = _fork()
    # two samples: arm 1 at -90 and +150 deg, both clear; it sweeps through arm 2 (+60 deg) between
    t = np.array([0.0, 1.0])
    theta = np.array([[-np.pi / 2, 0.0], [5 * np.pi / 6, 0.0]])
    at_samples = clearances(robot, theta).min()
    assert at_samples > 0.02
    report = min_clearance(robot, t, theta, between=15)
    assert report.min_clearance_m < 0.0 and report.links == ("arm1", "arm2") and report.pairs == 1
    assert 0.0 < report.time < 1.0


def test_verification_reports_clearance_and_fails_a_colliding_plan():
    colliding = verify(_fork_result(41, np.pi))
    ver = colliding.verification
    assert ver.extra["min_clearance_m"] < 0.0 and ver.extra["min_clearance_links"] == ["arm1", "arm2"]
    assert not colliding.success and any("come within" in r for r in ver.reasons)
    clear = verify(_fork_result(41, np.pi / 6))   # -30..+30 deg stays clear of arm 2 at +60 deg
    assert clear.verification.extra["min_clearance_m"] > DEFAULT_MARGIN
    assert not any("come within" in r for r in clear.verification.reasons)
    # robots without capsules report nothing about clearance
    assert "min_clearance_m" not in verify(_plain_result()).verification.extra


def _plain_result() -> Result:
    res = _fork_result(11, 0.1)
    robot = res.robot
    bare = Robot(robot.name, tuple(Link(l.name, l.mass, l.inertia) for l in robot.links), robot.joints)
    import dataclasses
    return dataclasses.replace(res, robot=bare)
