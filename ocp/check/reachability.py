"""Structural answers to requests no joint motion can meet, given before any solve."""

from __future__ import annotations

import math

import numpy as np

from ocp.model.collision import capsule_pairs, clearances
from ocp.model.dynamics import momentum_model
from ocp.errors import InputError
from ocp.problem import ReorientationProblem
from ocp.model.rotations import attitude_error_deg, quat_conjugate, quat_multiply, quat_to_matrix
from ocp.check.simulate import simulate

__all__ = ["UnreachableError", "check_reachable", "check_shapes_clear", "planar_axis"]


class UnreachableError(InputError):
    """The target cannot be reached by any joint motion of this robot (a structural fact)."""


def planar_axis(robot, tol: float = 1e-9) -> np.ndarray | None:
    """The common joint axis when the robot can only turn about it, else None.

    That is the case when every joint axis is parallel to one unit vector ``a``, every CM offset
    is perpendicular to it, and ``a`` is a principal axis of every link's inertia: the angular
    momentum of every link's motion is then along ``a``, so the base turns about ``a`` only.
    """
    axes = robot.axes
    a = axes[0] / np.linalg.norm(axes[0])
    if np.any(np.linalg.norm(np.cross(axes, a), axis=1) > tol):
        return None
    vectors = [v for joint in robot.joints for v in (joint.at_parent, joint.at_child)]
    scale = max(np.linalg.norm(v) for v in vectors)
    if any(abs(float(np.dot(v, a))) > tol * scale for v in vectors):
        return None
    for link in robot.links:
        ia = link.inertia @ a
        if np.linalg.norm(ia - np.dot(a, ia) * a) > tol * np.linalg.norm(link.inertia):
            return None
    return a


def check_reachable(problem: ReorientationProblem, tolerance_deg: float = 0.01) -> None:
    """Raise :class:`UnreachableError` with the reason when the target is structurally out of reach."""
    robot = problem.robot
    q0, qt = problem.initial_quaternion, problem.target_quaternion
    turn_deg = float(attitude_error_deg(qt, q0))
    if turn_deg <= tolerance_deg:
        return
    if robot.n_joints == 1:
        # with angular momentum the attitude also drifts with time; a landing shape is another attitude
        if not problem.drifts and problem.returns:
            _check_single_joint(problem, turn_deg, tolerance_deg)
        return
    a = planar_axis(robot)
    if a is not None and problem.drifts:
        # the body still turns about a alone when the momentum is along that axis (world R0 a)
        along = quat_to_matrix(q0) @ a
        if np.linalg.norm(np.cross(problem.initial_momentum, along)) > 1e-12 * np.linalg.norm(problem.initial_momentum):
            a = None
    if a is not None:
        rel = quat_multiply(quat_conjugate(q0), qt)  # body-frame rotation from start to target
        if rel[0] < 0:
            rel = -rel
        tilt = 2 * math.degrees(math.atan2(np.linalg.norm(np.cross(rel[1:], a)), math.hypot(rel[0], np.dot(rel[1:], a))))
        if tilt > tolerance_deg:
            world = quat_to_matrix(q0) @ a
            raise UnreachableError(
                f"unreachable: every joint axis is parallel to {np.round(a, 6).tolist()} and the mass lies in "
                f"the plane across it, so the body can only turn about that axis (world "
                f"{np.round(world, 6).tolist()}); the target needs a {tilt:.3g} deg tilt out of that plane",
                field="target_attitude")
    _check_duration(problem, turn_deg)


def check_shapes_clear(problem: ReorientationProblem) -> None:
    """Raise :class:`UnreachableError` naming the pair and its clearance when the shape the motion starts
    from, or the one it ends in, brings two checked capsules within the collision margin: no motion
    that starts or ends there keeps the margin."""
    robot = problem.robot
    pairs = capsule_pairs(robot)
    if len(pairs) == 0:
        return
    shapes = [("start", problem.start_joints, "joint_start"),
              ("end", problem.end_joints, "joint_start" if problem.joint_end is None else "joint_end")]
    for which, theta, name in shapes:
        clear = clearances(robot, theta, pairs)[0]
        k = int(np.argmin(clear))
        if clear[k] < problem.collision_margin:
            a, b = (robot.links[int(i)].name for i in pairs.links[k])
            what = "overlap by" if clear[k] < 0 else "are"
            size = abs(clear[k]) * 1000
            raise UnreachableError(
                f"the {which} shape puts links {a} and {b} inside the collision margin: their capsules {what} "
                f"{size:.3g} mm{'' if clear[k] < 0 else ' apart'} (margin {1000 * problem.collision_margin:g} mm); "
                f"move {name}, lower collision_margin, or allow the pair (allowed_collisions = [[\"{a}\", \"{b}\"]])",
                field=name)


def _check_single_joint(problem: ReorientationProblem, turn_deg: float, tolerance_deg: float) -> None:
    if not problem.wrap[0]:
        raise UnreachableError(
            f"unreachable: a 2-link chain's attitude is a function of its one joint angle, so a motion "
            f"that returns to the start shape returns to the start attitude (the target is {turn_deg:.4g} deg "
            "away); only whole turns of a continuous joint (wrap = true) change it", field="target_attitude")
    # One full turn of the joint rotates the base by a fixed holonomy G: reachable are q0 G^n.
    start = problem.joint_start

    def motion(t):
        return start + np.array([t]), np.array([1.0])

    g = simulate(problem.robot, motion, np.array([1.0, 0.0, 0.0, 0.0]), t_span=(0.0, 2 * math.pi),
                 t_eval=np.array([0.0, 2 * math.pi])).final_quaternion
    per_turn = float(attitude_error_deg(g, [1.0, 0.0, 0.0, 0.0]))
    q_plus = q_minus = problem.initial_quaternion
    g_inv = quat_conjugate(g)
    for _ in range(1000):  # whole revolutions either way: q0 G^n, q0 G^-n
        q_plus, q_minus = quat_multiply(q_plus, g), quat_multiply(q_minus, g_inv)
        if min(attitude_error_deg(q_plus, problem.target_quaternion),
               attitude_error_deg(q_minus, problem.target_quaternion)) <= tolerance_deg:
            return
    raise UnreachableError(
        f"unreachable: a 2-link chain with a continuous joint only reaches the start attitude turned by "
        f"whole joint revolutions ({per_turn:.4g} deg each, about a fixed axis); the target is not among them",
        field="target_attitude")


def _check_duration(problem: ReorientationProblem, turn_deg: float) -> None:
    """Reject a duration bound clearly too short: |w1| <= sigma_max(A^-1 B) |dtheta|."""
    v = problem.limits.velocity
    if not np.all(np.isfinite(v)):
        return
    model = momentum_model(problem.robot)
    rng = np.random.default_rng(0)
    thetas = rng.uniform(-math.pi, math.pi, (400, problem.n_joints))
    j = problem.n_joints
    # all samples in one mapped call each: (3, 3 * 400) and (3, j * 400) -> stacks of matrices
    a = np.asarray(model.A.map(len(thetas))(thetas.T)).reshape(3, len(thetas), 3).transpose(1, 0, 2)
    b = np.asarray(model.B.map(len(thetas))(thetas.T)).reshape(3, len(thetas), j).transpose(1, 0, 2)
    gains = np.linalg.norm(np.linalg.solve(a, b), ord=2, axis=(1, 2))
    fastest = 2.0 * float(np.max(gains)) * float(np.linalg.norm(v))  # factor 2: margin over the sampled maximum
    if problem.drifts:   # |A^-1 R1^T L| <= |L| / (A's smallest eigenvalue)
        fastest += 2.0 * float(np.linalg.norm(problem.initial_momentum)) / float(np.min(np.linalg.eigvalsh(a)))
    t_min = math.radians(turn_deg) / fastest
    hi = problem.duration_bounds[1]
    if hi < t_min:
        raise UnreachableError(
            f"unreachable in time: turning {turn_deg:.4g} deg needs at least {t_min:.3g} s even with every joint at "
            f"its speed limit, but the duration is at most {hi:g} s; allow a longer duration", field="duration")
