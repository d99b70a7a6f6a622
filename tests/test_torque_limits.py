"""Torque limits as constraints of the OCP: the plan keeps them and verification confirms it."""

from __future__ import annotations

import numpy as np
import pytest

import ocp
from ocp.model.rotations import quat_from_euler_xyz
from ocp.transcription.nlp import build_nlp
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.problem.scenario import load_scenario
from ocp.solver.solve import SolverSettings, solve
from ocp.transcription import make_transcription

from adcheck import assert_assembled_equals_ad  # noqa: E402

# a 60 deg turn on a fixed 30-interval mesh, interpreted derivatives: seconds, no compile; the rows
# themselves are under test, so the plan is not re-solved on the export grid (tests/test_interpolation.py)
SETTINGS = SolverSettings(compile="never", nodes=30, controller_exact=False, interpolation="cubic")


def test_plan_keeps_torque_limits():
    problem = load_scenario("planar3-flip").replace(target_quaternion=quat_from_euler_xyz([0, 0, np.radians(60)]))
    free = solve(problem, SETTINGS)
    assert free.success
    peak = np.max(np.abs(free.torque), axis=0)
    limit = 0.6 * peak
    robot = problem.robot.with_limits(torque=limit)
    limits = Limits(problem.limits.position, problem.limits.velocity, problem.limits.acceleration, robot.torque_limits)
    limited = solve(problem.replace(robot=robot, limits=limits), SETTINGS)
    ver = limited.verification
    assert limited.success, ver.reasons
    assert ver.limit_excess["torque"] <= 1e-6
    used = np.max(np.abs(limited.torque), axis=0) / limit
    assert np.all(used <= 1 + 1e-6) and np.max(used) > 0.98     # the limits bind
    assert limited.duration > free.duration                      # and cost time
    np.testing.assert_array_equal(limited.limits.torque, limit)
    # the warm start stays under half the limits, so the rows come with the first solution, which
    # takes both joints there (ocp.transcription.nlp.WorkingTorques), and the plan is solved again with them
    labels = [h["label"] for h in limited.params["history"]]
    assert labels[-1].endswith("(+2 torque rows)") and len(labels) == len(free.params["history"]) + 1


def test_working_torques_take_the_joints_near_their_limits():
    from ocp.transcription.nlp import TORQUE_WORKING_FRACTION, WorkingTorques

    problem = load_scenario("planar3-flip").replace(target_quaternion=quat_from_euler_xyz([0, 0, np.radians(60)]))
    free = solve(problem, SETTINGS)
    peak = np.max(np.abs(free.torque), axis=0)
    # joint 1 limited at 1.5x its peak (its torque reaches 0.67 >= 0.5 of it), joint 2 at 3x (0.33 < 0.5)
    robot = problem.robot.with_limits(torque=np.array([1.5, 3.0]) * peak)
    limits = Limits(problem.limits.position, problem.limits.velocity, problem.limits.acceleration, robot.torque_limits)
    working = WorkingTorques(problem.replace(robot=robot, limits=limits))
    assert working.limited == 2 and working.joints.size == 0
    assert working.extend(free.theta, free.dtheta, free.ddtheta) == 1 and working.joints.tolist() == [0]
    assert working.extend(free.theta, free.dtheta, free.ddtheta) == 0    # joints never leave, none twice
    assert 1 / 1.5 >= TORQUE_WORKING_FRACTION > 1 / 3.0
    # the peak ratios, against the torques the result reports
    np.testing.assert_allclose(working.peak(free.theta, free.dtheta, free.ddtheta), [1 / 1.5, 1 / 3.0], rtol=1e-9)
    # ratios the caller computed already serve extend as its own would; a joint without a limit has 0
    fresh = WorkingTorques(problem.replace(robot=robot, limits=limits))
    assert fresh.extend(free.theta, free.dtheta, free.ddtheta, np.array([0.2, 0.9])) == 1 and fresh.joints.tolist() == [1]
    one = problem.robot.with_limits(torque=np.array([np.inf, 3.0]) * peak)
    only = WorkingTorques(problem.replace(robot=one, limits=Limits(problem.limits.position, problem.limits.velocity,
                                                                     problem.limits.acceleration, one.torque_limits)))
    np.testing.assert_allclose(only.peak(free.theta, free.dtheta, free.ddtheta), [0.0, 1 / 3.0], rtol=1e-9)


@pytest.mark.parametrize("control", ["acceleration", "jerk"])
def test_torque_rows_derivatives_equal_casadi_ad(control):
    """The torque rows go through the per-interval assembly like every row: same numbers as CasADi's AD."""
    robot = ocp.load_robot("planar3").with_limits(torque=np.array([0.05, 0.02]))
    problem = ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0, 0, 0]),
                                   target_quaternion=quat_from_euler_xyz([0.3, -0.2, 0.5]),
                                   joint_start=np.zeros(2), limits=Limits.from_robot(robot), control=control,
                                   objective={"time": 1.0}, jerk_limit=np.full(2, 5e3) if control == "jerk" else None)
    nlp = build_nlp(problem, make_transcription("radau", 3), 5)
    # +-, 2 joints, 4 points (mesh point and 3 stages), 5 intervals; jerk control adds its speed rows
    speed_rows = 2 * 2 * 5 if control == "jerk" else 0
    assert nlp.lbg.size - int(np.sum(nlp.lbg == nlp.ubg)) == 2 * 2 * 4 * 5 + speed_rows
    assert_assembled_equals_ad(nlp)


def test_torque_rows_inside_intervals_follow_the_constant_acceleration_motion():
    """Rows at a fraction s of an interval: the torque of theta0 + s h dtheta0 + (s h)^2 u / 2."""
    from ocp.model.inverse_dynamics import joint_torques
    from ocp.transcription.nlp import interval_function

    robot = ocp.load_robot("planar3").with_limits(torque=np.array([0.05, 0.02]))
    problem = ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0, 0, 0]),
                                   target_quaternion=quat_from_euler_xyz([0.0, 0.0, 0.5]),
                                   joint_start=np.zeros(2), limits=Limits.from_robot(robot), objective={"time": 1.0})
    radau = make_transcription("radau", 3)
    plain = interval_function(problem, radau)
    inside = interval_function(problem, radau, torque_fractions=(1 / 3, 2 / 3))
    rng = np.random.default_rng(3)
    x0 = np.concatenate([[1.0, 0, 0, 0], rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 2)])
    xc, u, h = rng.uniform(-1, 1, 8 * 3), rng.uniform(-50, 50, 2), 0.04
    rows_plain = np.asarray(plain(x0, xc, u, h)[5]).ravel()
    rows = np.asarray(inside(x0, xc, u, h)[5]).ravel()
    assert rows.size == rows_plain.size + 2 * 2 * 2
    np.testing.assert_array_equal(rows[:rows_plain.size], rows_plain)
    for k, s in enumerate((1 / 3, 2 / 3)):
        dt = s * h
        th, dth = x0[4:6] + dt * x0[6:8] + 0.5 * dt ** 2 * u, x0[6:8] + dt * u
        tau = joint_torques(robot, th[None], dth[None], u[None])[0] / robot.torque_limits
        got = rows[rows_plain.size + 4 * k: rows_plain.size + 4 * (k + 1)]
        np.testing.assert_allclose(got, np.concatenate([1 - tau, 1 + tau]), rtol=0, atol=1e-12)


def test_controller_exact_plan_keeps_torque_limits_at_every_exported_sample():
    # intervals of several samples (not one sample each): the rows inside them bound the samples
    problem = load_scenario("planar3-flip").replace(target_quaternion=quat_from_euler_xyz([0, 0, np.radians(60)]))
    free = solve(problem, SETTINGS)
    limit = 0.6 * np.max(np.abs(free.torque), axis=0)
    robot = problem.robot.with_limits(torque=limit)
    limits = Limits(problem.limits.position, problem.limits.velocity, problem.limits.acceleration, robot.torque_limits)
    exact = solve(problem.replace(robot=robot, limits=limits), SolverSettings(compile="never", nodes=30))
    assert exact.success, exact.verification.reasons
    assert exact.params["samples_per_interval"] > 1
    assert exact.verification.limit_excess["torque"] <= 1e-6
    used = np.max(np.abs(exact.torque), axis=0) / limit
    assert np.all(used <= 1 + 1e-6) and np.max(used) > 0.98
