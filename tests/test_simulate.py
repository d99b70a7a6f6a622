"""The independent simulator: thesis numbers, agreement of its two integrators, conservation."""

import math

import numpy as np
import pytest

import ocp
from ocp.model.rotations import attitude_error_deg, euler_xyz_from_quat
from ocp.check.simulate import JointMotion, simulate
from ocp.problem.limits import Pointing

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def thesis_sinusoid(amplitude: float, omega: float = 2.0433):
    """Table 2.4: theta_1 = A sin(w t), theta_2 = A sin(w t / 2) (ratio s_1 = 2)."""
    w = np.array([omega, omega / 2])

    def motion(t):
        return amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)

    return motion, 2 * math.pi / omega


@pytest.fixture(scope="module")
def planar3():
    return ocp.load_robot("planar3")


def test_thesis_table_2_4_turn_per_cycle(planar3):
    # Thesis Table 2.4 / section 2.2.2: |delta psi| = 0.178-0.181 rad over one shape cycle.
    motion, period = thesis_sinusoid(1.9971)
    sim = simulate(planar3, motion, IDENTITY, t_span=(0.0, period), pointing=Pointing.uniform(3))
    assert np.allclose(sim.theta[-1], 0.0, atol=1e-12)  # both joints back at zero
    assert abs(abs(sim.euler_xyz[-1, 2]) - 0.180) <= 0.002
    # eta after one cycle (thesis: 2.9889) and at the start (3 links aligned, flipped target).
    assert sim.eta[0] == pytest.approx(3.0, abs=1e-12)
    assert sim.eta[-1] == pytest.approx(2.9889, abs=0.002)


def test_thesis_fig_2_33_amplitude_half_pi(planar3):
    motion, period = thesis_sinusoid(math.pi / 2)
    sim = simulate(planar3, motion, IDENTITY, t_span=(0.0, period))
    assert abs(abs(sim.euler_xyz[-1, 2]) - 0.070) <= 0.002


def test_turn_is_geometric_speed_does_not_matter(planar3):
    slow, t_slow = thesis_sinusoid(1.5, omega=1.0)
    fast, t_fast = thesis_sinusoid(1.5, omega=3.0)
    a = simulate(planar3, slow, IDENTITY, t_span=(0.0, t_slow)).final_quaternion
    b = simulate(planar3, fast, IDENTITY, t_span=(0.0, t_fast)).final_quaternion
    assert attitude_error_deg(a, b) < 1e-7


def test_sampled_motion_cvodes_and_dop853_agree_with_exact(planar3):
    motion, period = thesis_sinusoid(1.9971)
    exact = simulate(planar3, motion, IDENTITY, t_span=(0.0, 2 * period), rtol=1e-13, atol=1e-14)
    t = np.linspace(0.0, 2 * period, 770)
    theta, dtheta = (np.array(v) for v in zip(*(motion(s) for s in t)))
    sampled = JointMotion.from_samples(t, theta, dtheta)
    cv = simulate(planar3, sampled, IDENTITY, t_eval=t, method="cvodes")
    dp = simulate(planar3, sampled, IDENTITY, t_eval=t, method="dop853")
    assert np.max(np.abs(cv.quaternion - dp.quaternion)) < 1e-8
    # Hermite interpolation at 125 Hz-like spacing: final attitude within 1e-5 deg of exact.
    assert attitude_error_deg(cv.final_quaternion, exact.final_quaternion) < 1e-5
    # off-knot output times go through the partial-piece path
    mid = np.linspace(0.0, 2 * period, 333)
    cv_mid = simulate(planar3, sampled, IDENTITY, t_eval=mid)
    dp_mid = simulate(planar3, sampled, IDENTITY, t_eval=mid, method="dop853")
    assert np.max(np.abs(cv_mid.quaternion - dp_mid.quaternion)) < 1e-8


def test_momentum_stays_zero_and_quaternion_unit(planar3):
    motion, period = thesis_sinusoid(1.9971)
    sim = simulate(planar3, motion, IDENTITY, t_span=(0.0, period))
    assert np.max(np.linalg.norm(sim.angular_momentum, axis=1)) < 1e-12
    assert np.max(np.linalg.norm(sim.linear_momentum, axis=1)) < 1e-12
    assert np.allclose(np.linalg.norm(sim.quaternion, axis=1), 1.0, atol=1e-12)


def test_world_rate_matches_attitude_derivative():
    robot = ocp.load_robot("spatial4")
    w = np.array([1.3, 2.1, 0.7])

    def motion(t):
        return np.array([math.pi / 2, 0.0, math.pi / 2]) + np.sin(w * t), w * np.cos(w * t)

    t = np.linspace(0.0, 2.0, 2001)
    sim = simulate(robot, motion, ocp.model.rotations.quat_from_euler_xyz([0.0, 0.0, -math.pi / 2]),
                   t_span=(0.0, 2.0), t_eval=t)
    # finite-difference the attitude: w_world = 2 dq q* (vector part)
    q = sim.quaternion
    dq = np.gradient(q, t, axis=0)
    conj = q * np.array([1, -1, -1, -1])
    prod = np.array([ocp.model.rotations.quat_multiply(a, b) for a, b in zip(dq, conj)])  # dq (x) q*
    w_fd = 2 * prod[:, 1:]
    assert np.max(np.abs(w_fd[5:-5] - sim.omega_world[5:-5])) < 1e-4


def test_initial_attitude_is_checked(planar3):
    motion, period = thesis_sinusoid(1.0)
    with pytest.raises(ocp.InputError, match="unit quaternion"):
        simulate(planar3, motion, [1.0, 1.0, 0.0, 0.0], t_span=(0.0, period))
    with pytest.raises(ocp.InputError, match="t_span"):
        simulate(planar3, motion, IDENTITY)


def test_euler_convention_matches_thesis_q1(planar3):
    model = ocp.momentum_model(planar3)
    beta = np.array([0.3, -0.4, 1.1])
    q = ocp.model.rotations.quat_from_euler_xyz(beta)
    assert np.allclose(np.asarray(model.Q1(beta)), ocp.model.rotations.quat_to_matrix(q), atol=1e-15)
    assert np.allclose(euler_xyz_from_quat(q, unwrap=False)[0], beta, atol=1e-12)


def test_thesis_joint_sign_matches_ours_on_its_3d_example():
    # Section 2.1.2.5: start shape [pi/2, 0, pi/2], attitude [0, 0, -90] deg, eta(0) = 4.
    # Our convention reproduces it; with the angles negated eta would start at 2.
    from ocp.problem.scenario import load_scenario
    from ocp.check.simulate import eta_series
    problem = load_scenario("spatial4-flip")
    q0 = problem.initial_quaternion[None]
    assert eta_series(problem.robot, q0, problem.joint_start[None], problem.pointing)[0] == pytest.approx(4.0, abs=1e-12)
    assert eta_series(problem.robot, q0, -problem.joint_start[None], problem.pointing)[0] == pytest.approx(2.0, abs=1e-9)


def test_auto_takes_dop853_when_cvodes_gives_up(planar3, monkeypatch):
    import sys

    sim_module = sys.modules["ocp.check.simulate"]   # ``ocp.simulate`` the attribute is the function
    motion, period = thesis_sinusoid(1.9971)
    t = np.linspace(0.0, period, 200)
    theta, dtheta = (np.array(v) for v in zip(*(motion(s) for s in t)))
    sampled = JointMotion.from_samples(t, theta, dtheta)
    reference = simulate(planar3, sampled, IDENTITY, t_eval=t, method="dop853")

    def gives_up(*args, **kwargs):
        raise RuntimeError('CVode returned "CV_TOO_MUCH_WORK"')

    monkeypatch.setattr(sim_module, "_integrate_pieces_cvodes", gives_up)
    fallback = simulate(planar3, sampled, IDENTITY, t_eval=t)
    np.testing.assert_array_equal(fallback.quaternion, reference.quaternion)
    assert fallback.nfev > 0    # the DOP853 path counts its evaluations; CVODES reports -1
    with pytest.raises(RuntimeError, match="CV_TOO_MUCH_WORK"):
        simulate(planar3, sampled, IDENTITY, t_eval=t, method="cvodes")
