"""The sinusoid baseline (thesis section 2.2): cycles, repetition, search, limits, verification."""

import math

import numpy as np
import pytest

import ocp
from baselines.sinusoid import (apply_ratio_rule, cycle_turn, max_omega, plan_sinusoid,
                                shape_cycle_period)
from ocp.problem import Limits, Pointing, ReorientationProblem
from ocp.check.verify import verify

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def planar3():
    return ocp.load_robot("planar3")


def test_ratio_rule_eq_2_22():
    assert apply_ratio_rule(1.7) == 2.0
    assert apply_ratio_rule(2.4) == 2.0
    assert apply_ratio_rule(0.45) == 0.5
    assert apply_ratio_rule(0.3) == pytest.approx(1 / 3)


def test_shape_cycle_period():
    assert shape_cycle_period(2.0433, [1, 2]) == pytest.approx(2 * math.pi / 2.0433)
    assert shape_cycle_period(2.0, [1, 0.5]) == pytest.approx(math.pi / 2.0)
    assert shape_cycle_period(1.0, [1, 2, 4]) == pytest.approx(4 * math.pi)


def test_cycle_turn_thesis_values(planar3):
    # Table 2.4 (0.178-0.181 rad) and Fig. 2.33 (about 0.07 rad at pi/2), via the CVODES path.
    assert abs(abs(cycle_turn(planar3, [1.9971, 1.9971], 2.0)) - 0.180) <= 0.002
    assert abs(abs(cycle_turn(planar3, [math.pi / 2] * 2, 2.0)) - 0.070) <= 0.002


def test_repeated_cycles_add_up(planar3):
    # The motion continues the sinusoid; the mirrored second lobe turns the same way.
    one = cycle_turn(planar3, [1.9971, 1.9971], 2.0, cycles=1)
    four = cycle_turn(planar3, [1.9971, 1.9971], 2.0, cycles=4)
    assert four == pytest.approx(4 * one, rel=0.02)


def test_max_omega_respects_limits():
    limits = Limits(np.full((2, 2), [-np.inf, np.inf]), np.array([7.0, 7.0]), np.array([300.0, 300.0]))
    w = max_omega(np.array([2.0, 2.0]), np.array([1.0, 2.0]), limits)
    assert w == pytest.approx(3.5)  # |A_1| w_1 = 7
    limits_acc = Limits(limits.position, np.array([70.0, 70.0]), np.array([8.0, 8.0]))
    assert max_omega(np.array([2.0, 2.0]), np.array([1.0, 2.0]), limits_acc) == pytest.approx(2.0)


@pytest.fixture(scope="module")
def planned(planar3):
    res = plan_sinusoid(planar3, Limits.from_robot(planar3), IDENTITY, [0, 0, 1], math.pi, starts=2, seed=1)
    problem = ReorientationProblem(robot=planar3, initial_quaternion=IDENTITY, target_quaternion=res.target_quaternion,
                                   joint_start=np.zeros(2), limits=Limits.from_robot(planar3), pointing=Pointing.uniform(3))
    return verify(res, problem)


def test_search_finds_thesis_optimum_and_hits_turn_exactly(planned):
    p = planned.params
    # eq. 2.24 search: amplitudes at the 2 rad bound, ratio 2, about 0.181 rad per cycle
    assert abs(p["turn_per_cycle_rad"]) == pytest.approx(0.181, abs=0.002)
    assert np.allclose(np.abs(p["search_amplitudes"]), 2.0, atol=1e-6)
    assert p["cycles"] == 18  # pi / 0.181 -> 18 cycles, as the thesis says
    ver = planned.verification
    # the turn about z lands exactly; the prototype's off-plane inertia terms tilt it a few degrees
    assert abs(ver.extra["turn_error_deg"]) < 1e-3
    assert 1.0 < ver.extra["tilt_error_deg"] < 8.0
    assert not ver.success and "attitude" in ver.reasons[0]
    assert ver.eta_final < 0.01
    assert ver.max_limit_excess <= 1e-9
    assert ver.shape_error < 1e-9


def test_export_grid_and_limits(planned):
    t = planned.t
    # the motion is slowed to a whole number of 125 Hz samples (at most one sample longer)
    duration = planned.params["cycles"] * planned.params["cycle_period"]
    assert t[0] == 0.0 and duration <= t[-1] < duration + 1 / 125
    assert t[-1] * 125 == pytest.approx(round(t[-1] * 125), abs=1e-9)
    assert np.allclose(np.diff(t), 1 / 125, rtol=0, atol=1e-12)
    assert np.max(np.abs(planned.dtheta)) <= 7.0 * (1 + 1e-12)
    # the speed limit is what sets w_1: |A_1| w_1 = 7 rad/s
    assert np.max(np.abs(planned.dtheta[:, 0])) == pytest.approx(7.0, rel=1e-3)


def test_own_attitude_prediction_matches_resimulation(planned):
    ver = planned.verification
    assert ocp.model.rotations.attitude_error_deg(planned.quaternion[-1], ver.final_quaternion) < 1e-4


def test_joint_limit_pi_over_2_needs_about_45_cycles(planar3):
    # Section 2.2.2: with +-pi/2 limits about 0.07 rad per cycle, about 45 cycles.
    limits = Limits.from_robot(planar3).with_position(np.array([[-math.pi / 2, math.pi / 2]] * 2))
    res = plan_sinusoid(planar3, limits, IDENTITY, [0, 0, 1], math.pi, starts=1, seed=0, ratio=2.0)
    assert 43 <= res.params["cycles"] <= 46
    assert np.max(np.abs(res.theta)) <= math.pi / 2 + 1e-12


def test_fixed_amplitude_beyond_limits_is_rejected(planar3):
    limits = Limits.from_robot(planar3).with_position(np.array([[-1.0, 1.0]] * 2))
    with pytest.raises(ocp.InputError, match="amplitude"):
        plan_sinusoid(planar3, limits, IDENTITY, [0, 0, 1], math.pi, amplitudes=[1.5, 1.5])


def test_omega_beyond_speed_limit_is_rejected(planar3):
    with pytest.raises(ocp.InputError, match="omega"):
        plan_sinusoid(planar3, Limits.from_robot(planar3), IDENTITY, [0, 0, 1], math.pi,
                      amplitudes=[2.0, 2.0], omega=5.0, ratio=2.0)
