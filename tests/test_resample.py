"""Baseline exports are what a velocity-controlled motor does (ocp.check.resample).

Every baseline exports rows at 125 Hz that are consistent under linear rate interpolation:
uniform steps h = 1/125, angles the integral of the linearly interpolated rates
(``theta[k+1] = theta[k] + h (dtheta[k] + dtheta[k+1]) / 2``, to 1e-12 rad), each row's
acceleration the one on the interval that follows it. Their attitude column must be what those
rows produce: it is checked against an independent replay (DOP853 on a cubic Hermite through the
rows' angles and rates, which reproduces a piecewise quadratic exactly) to ``ATTITUDE_TOL_DEG``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ocp
from baselines.adaptive import run_adaptive, run_offline_replay
from baselines.gradient import FOUND_PLANAR, TABLE_2_1, TABLE_2_3, run_gradient
from baselines.sinusoid import plan_sinusoid
from ocp.model.rotations import attitude_error_deg
from ocp.check.resample import export_rows, linear_rate_rows, stepped_angles
from ocp.problem.limits import Limits
from ocp.problem.scenario import load_scenario
from ocp.check.simulate import JointMotion, simulate
from ocp.check.verify import limit_excess

RATE = 125.0
CONSISTENCY_TOL = 1e-12     # rad, angles against the integral of the rates
ATTITUDE_TOL_DEG = 1e-6     # attitude column against the independent replay


def _assert_consistent(res) -> None:
    t, th, dth, ddth = res.t, res.theta, res.dtheta, res.ddtheta
    h = np.diff(t)
    np.testing.assert_allclose(h, 1 / RATE, rtol=0, atol=1e-12)
    integral = th[0] + np.vstack([np.zeros((1, th.shape[1])),
                                  np.cumsum(0.5 * h[:, None] * (dth[:-1] + dth[1:]), axis=0)])
    assert np.max(np.abs(th - integral)) <= CONSISTENCY_TOL
    np.testing.assert_allclose(ddth[:-1], np.diff(dth, axis=0) / h[:, None], rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(ddth[-1], ddth[-2])


def _assert_attitude_is_replay(res) -> float:
    sim = simulate(res.robot, JointMotion.from_samples(res.t, res.theta, res.dtheta), res.initial_quaternion,
                   t_eval=res.t, method="dop853")
    gap = float(np.max(attitude_error_deg(res.quaternion, sim.quaternion)))
    assert gap <= ATTITUDE_TOL_DEG, f"{res.method}: attitude column {gap:.3g} deg from the replay"
    return gap


@pytest.fixture(scope="module")
def planar():
    return load_scenario("planar3-flip")


@pytest.mark.parametrize("scenario, params", [("planar3-flip", FOUND_PLANAR), ("planar3-flip", TABLE_2_1),
                                              ("spatial4-flip", TABLE_2_3)])
def test_gradient_export_is_consistent(scenario, params):
    problem = load_scenario(scenario)
    res = run_gradient(problem, params)
    _assert_consistent(res)
    _assert_attitude_is_replay(res)
    assert max(limit_excess(problem.limits, res.theta, res.dtheta, res.ddtheta).values()) <= 1e-12
    report = res.params["export"]
    # the method's own explicit-Euler attitude is what used to be exported; it drifts from the replay
    assert report["method_attitude_gap_deg"] > 0.02
    assert report["max_angle_deviation_rad"] < 0.01
    assert res.t[-1] - report["method_duration_s"] < 1 / RATE


def test_adaptive_and_replay_exports_are_consistent(planar):
    for res in (run_adaptive(planar, FOUND_PLANAR, t_lim=2.0, seed=0, initial_psi_offset=1.0),
                run_offline_replay(planar, FOUND_PLANAR, 1.0)):
        _assert_consistent(res)
        _assert_attitude_is_replay(res)
        assert max(limit_excess(planar.limits, res.theta, res.dtheta, res.ddtheta).values()) <= 1e-12
        # eta is that of the exported attitude
        assert res.eta[-1] == pytest.approx(ocp.simulate(res.robot, JointMotion.from_samples(res.t, res.theta, res.dtheta),
                                                         res.initial_quaternion, t_eval=res.t[[0, -1]],
                                                         pointing=planar.pointing).eta[-1], abs=1e-9)


def test_sinusoid_export_is_consistent():
    robot = ocp.load_robot("planar3")
    res = plan_sinusoid(robot, Limits.from_robot(robot), np.array([1.0, 0, 0, 0]), [0, 0, 1], math.radians(-20.6),
                        amplitudes=[1.9971, 1.9971], omega=2.0433, ratio=2.0)
    _assert_consistent(res)
    _assert_attitude_is_replay(res)
    assert np.max(np.abs(res.theta[-1] - res.theta[0])) < 1e-12   # two whole cycles: back to the start


def test_rows_of_a_smooth_motion():
    """Start and end angles exact, the interior within h^2/8 max|theta''|, a cubic's rates exact in the mean."""
    t = np.arange(0, 51) / RATE
    angles = lambda s: np.column_stack([np.asarray(s) ** 3, np.sin(3 * np.asarray(s))])   # noqa: E731
    theta, dtheta, ddtheta = linear_rate_rows(angles, t)
    ref = angles(t)
    np.testing.assert_allclose(theta[[0, -1]], ref[[0, -1]], rtol=0, atol=1e-15)
    bound = (1 / RATE) ** 2 / 8 * np.array([6 * t[-1], 9.0])
    assert np.all(np.max(np.abs(theta - ref), axis=0) <= bound * (1 + 1e-9))
    assert np.max(np.abs(theta - ref)) > 0   # a real smoothing, not a copy


def test_stepped_motion_keeps_its_acceleration_limit():
    """Rates stepped at 200 Hz by up to a dt: the export at 125 Hz keeps |acc| <= a.

    Window means of the raw steps would not (up to a (1 + 3/32)): the check can fail.
    """
    a, dt = 300.0, 0.005
    rng = np.random.default_rng(5)
    steps = np.cumsum(rng.choice([-1.0, 1.0], size=(800, 2)) * a * dt, axis=0)
    steps = np.clip(steps, -7.0, 7.0)
    t = np.arange(801) * dt
    theta = np.vstack([np.zeros((1, 2)), np.cumsum(steps * dt, axis=0)])
    robot = ocp.load_robot("planar3")
    linear, raw = stepped_angles(t, theta)
    rows = export_rows(robot, linear, float(t[-1]), RATE, np.array([1.0, 0, 0, 0]), reference=raw)
    assert np.max(np.abs(rows.ddtheta)) <= a * (1 + 1e-9)
    assert np.max(np.abs(rows.dtheta)) <= 7.0 * (1 + 1e-12)
    np.testing.assert_allclose(rows.theta[-1], theta[-1], rtol=0, atol=1e-12)
    _, _, direct = linear_rate_rows(raw, rows.t)
    assert np.max(np.abs(direct)) > 1.02 * a
