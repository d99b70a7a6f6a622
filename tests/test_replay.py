"""End to end: plan, export, and replay the exported file with an *independent* model.

The replay shares nothing with the planner but the robot's data: the base angular velocity
comes from Pinocchio's centroidal momentum map (free-flyer root at link 1's CM, one
``RevoluteUnaligned`` joint per joint, as in ``tests/test_dynamics.py``) under zero momentum,
the joint motion is a cubic Hermite interpolation (scipy) of the exported ``theta``/``dtheta``
samples, and the attitude is integrated here with ``dq/dt = 1/2 q (x) [0, w1]`` (scipy DOP853,
restarted at every sample, where the interpolated acceleration jumps).

Cases (joint start at zero, the robot's own limits, free duration in [0.1, 60] s, minimum
time, default :class:`~ocp.solver.solve.SolverSettings`): the planar prototype turned 180 deg about z
(the scenario), and seeded random spatial chains of 4 and 5 links turned 90 deg about x. Each
case is solved once (module-scoped fixture); most of its cost is the planner's own warm-start
search.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

import ocp
from ocp.model.chains import random_chain
from ocp.plan.io import read_trajectory, write_result
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.solver.solve import SolverSettings, solve

pin = pytest.importorskip("pinocchio")
from pinmodel import pin_model  # noqa: E402

REPLAY_TOL_DEG = 0.05
LIMIT_REL_TOL = 1e-6
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
QUARTER_X = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])

# name -> (robot factory, target quaternion)
CASES = {
    "planar3-180z": (lambda: ocp.load_robot("planar3"), np.array([0.0, 0.0, 0.0, 1.0])),
    "random4-s0-90x": (lambda: random_chain(4, seed=0), QUARTER_X),
    "random5-s4-90x": (lambda: random_chain(5, seed=4), QUARTER_X),
    "random4-s3-90x": (lambda: random_chain(4, seed=3), QUARTER_X),
}
# Wall time of one case on 1 core (solve and replay): a few seconds each. random4-s3 used to take
# 50-100 s in its warm-start loop search (SLSQP on CVODES adjoints) and ran only with
# REORIENT_SLOW_TESTS=1; with the compiled RK4 search its four tests take about 7 s.
SLOW_CASES: set[str] = set()      # cases that run only with REORIENT_SLOW_TESTS=1
RUN_SLOW = os.environ.get("REORIENT_SLOW_TESTS", "") not in ("", "0")


# --- the independent model --------------------------------------------------------------------

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product, scalar first."""
    return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])


def angle_between_deg(q: np.ndarray, r: np.ndarray) -> float:
    """Geodesic angle (deg) between two attitudes (unit quaternions, either sign)."""
    rel = quat_mul(np.concatenate([r[:1], -r[1:]]), q)      # conj(r) (x) q; atan2: accurate near 0
    return math.degrees(2.0 * math.atan2(float(np.linalg.norm(rel[1:])), abs(float(rel[0]))))


def replay(robot: ocp.Robot, t: np.ndarray, theta: np.ndarray, dtheta: np.ndarray, q0: np.ndarray,
           rtol: float = 1e-11, atol: float = 1e-12) -> np.ndarray:
    """Final attitude (4,) of link 1 after the sampled motion, from ``q0``."""
    model = pin_model(robot)
    data = model.createData()
    spline = CubicHermiteSpline(t, theta, dtheta, axis=0)
    rate = spline.derivative()

    def rhs(s: float, q: np.ndarray) -> np.ndarray:
        th, dth = spline(s), rate(s)
        qn = q / np.linalg.norm(q)
        config = np.concatenate([np.zeros(3), qn[1:], qn[:1], th])       # pinocchio: xyzw
        ag = pin.computeCentroidalMap(model, data, config)
        v_base = np.linalg.solve(ag[:, :6], -ag[:, 6:] @ dth)            # [v; w] local frame
        return 0.5 * quat_mul(q, np.concatenate([[0.0], v_base[3:6]]))

    q = np.asarray(q0, float)
    for a, b in zip(t[:-1], t[1:]):
        sol = solve_ivp(rhs, (a, b), q, method="DOP853", rtol=rtol, atol=atol)
        assert sol.success, sol.message
        q = sol.y[:, -1]
    return q / np.linalg.norm(q)


# --- one planned case per fixture instance -----------------------------------------------------

class Planned:
    def __init__(self, name: str, out_dir):
        make_robot, target = CASES[name]
        self.name = name
        self.robot = robot = make_robot()
        self.problem = ReorientationProblem(
            robot=robot, initial_quaternion=IDENTITY, target_quaternion=target,
            joint_start=np.zeros(robot.n_joints), limits=Limits.from_robot(robot),
            duration=(0.1, 60.0), objective={"time": 1.0}, name=name)
        self.settings = SolverSettings()
        started = time.perf_counter()
        self.result = solve(self.problem, self.settings)
        self.solve_wall_s = time.perf_counter() - started
        self.out_dir = out_dir
        write_result(out_dir, self.result)
        self.traj = read_trajectory(out_dir / "trajectory.csv", n_joints=robot.n_joints)


_PLANNED: dict[str, Planned] = {}


@pytest.fixture(scope="module", params=[
    pytest.param(name, marks=pytest.mark.skipif(name in SLOW_CASES and not RUN_SLOW,
                                                reason="slow case (50-100 s); set REORIENT_SLOW_TESTS=1"))
    for name in CASES])
def planned(request, tmp_path_factory) -> Planned:
    name = request.param
    if name not in _PLANNED:
        _PLANNED[name] = Planned(name, tmp_path_factory.mktemp(name))
    return _PLANNED[name]


def test_planner_converges_and_its_own_verification_passes(planned):
    res = planned.result
    ver = res.verification
    print(f"{planned.name}: T = {res.duration:.4f} s, verification error {ver.attitude_error_deg:.2e} deg, "
          f"nodes {res.params['nodes']}, warm start {res.params['warm_start']}, "
          f"guess {res.params['guess_time_s']:.1f} s, IPOPT {res.solve_time_s:.1f} s, "
          f"wall {planned.solve_wall_s:.1f} s")
    assert res.converged, f"{planned.name}: {res.status} ({res.message})"
    assert res.success, f"{planned.name}: verification failed: {ver.reasons}"
    assert ver.attitude_error_deg <= planned.settings.tolerance_deg
    assert 0.1 <= res.duration <= 60.0


def test_exported_file_header_rows_and_round_trip(planned):
    j = planned.robot.n_joints
    path = planned.out_dir / "trajectory.csv"
    header = path.read_text(encoding="utf-8").splitlines()[0]
    expected = ",".join(["t", "qw", "qx", "qy", "qz"] + [f"theta_{i}" for i in range(1, j + 1)]
                        + [f"dtheta_{i}" for i in range(1, j + 1)] + [f"ddtheta_{i}" for i in range(1, j + 1)]
                        + [f"tau_{i}" for i in range(1, j + 1)])
    assert header == expected
    assert (planned.out_dir / "summary.json").is_file()
    traj, res = planned.traj, planned.result
    # the file carries the result's samples exactly (%.17g)
    for got, want in ((traj.t, res.t), (traj.quaternion, res.quaternion), (traj.theta, res.theta),
                      (traj.dtheta, res.dtheta), (traj.ddtheta, res.ddtheta), (traj.torque, res.torque)):
        assert np.array_equal(got, want)
    # first row: t = 0, at rest in the start shape and attitude; last row: t = T, at rest, same shape
    dt = 1.0 / planned.settings.rate_hz
    assert traj.t[0] == 0.0 and traj.t[-1] == res.duration
    steps = np.diff(traj.t)
    np.testing.assert_allclose(steps[:-1], dt, rtol=0, atol=1e-12)
    assert 0 < steps[-1] <= dt + 1e-12
    np.testing.assert_allclose(traj.quaternion[0], IDENTITY, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.theta[0], planned.problem.joint_start, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.dtheta[0], 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.theta[-1], planned.problem.joint_start, rtol=0, atol=1e-6)
    np.testing.assert_allclose(traj.dtheta[-1], 0.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(traj.quaternion, axis=1), 1.0, rtol=0, atol=1e-12)
    # the planner's own attitude prediction ends on the target
    assert angle_between_deg(traj.quaternion[-1], planned.problem.target_quaternion) <= REPLAY_TOL_DEG


def test_exported_samples_respect_speed_and_acceleration_limits(planned):
    traj, robot = planned.traj, planned.robot
    vmax, amax = robot.velocity_limits, robot.acceleration_limits
    speed = np.max(np.abs(traj.dtheta) / vmax, axis=0)
    accel = np.max(np.abs(traj.ddtheta) / amax, axis=0)
    print(f"{planned.name}: peak speed / limit {np.round(speed, 6)}, peak acceleration / limit {np.round(accel, 6)}")
    assert np.all(speed <= 1.0 + LIMIT_REL_TOL), speed
    assert np.all(accel <= 1.0 + LIMIT_REL_TOL), accel
    lo, hi = robot.position_limits.T
    assert np.all(traj.theta >= lo - LIMIT_REL_TOL) and np.all(traj.theta <= hi + LIMIT_REL_TOL)


def test_independent_replay_lands_on_target(planned):
    traj = planned.traj
    started = time.perf_counter()
    q_end = replay(planned.robot, traj.t, traj.theta, traj.dtheta, traj.quaternion[0])
    elapsed = time.perf_counter() - started
    error = angle_between_deg(q_end, planned.problem.target_quaternion)
    versus_package = angle_between_deg(q_end, planned.result.verification.final_quaternion)
    print(f"{planned.name}: independent replay error {error:.3e} deg (package simulator "
          f"{planned.result.verification.attitude_error_deg:.3e} deg, the two differ by {versus_package:.1e} deg), "
          f"replay {elapsed:.1f} s")
    assert error <= REPLAY_TOL_DEG, f"{planned.name}: replay ends {error:.4f} deg from the target"
    # same interpolated motion, two independent models and integrators: they must agree closely
    assert versus_package <= 1e-4
