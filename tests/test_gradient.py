"""The thesis's gradient-projection baselines (section 2.1): offline method, search, adaptive.

Measured on our model (default settings, dt = 0.005 s) beside the thesis's final eta:

=========================  ==============  ===========================================
run                        thesis          ours
=========================  ==============  ===========================================
Table 2.1, planar3-flip    0.0649          0.7146 (link 2 ends across, local minimum)
our search, planar3-flip   0.0649          0.0506 (FOUND_PLANAR; 3 starts reach < 0.0649)
Table 2.2, limited +-pi/2  2.4082          2.9598 (stalls before the limits)
our search, limited        2.4082          2.694 (FOUND_LIMITED, joint 2 at its limit)
Table 2.3, spatial4-flip   0.0805          0.1182 (beta(T) within 0.1 rad of the thesis's)
our search, spatial4-flip  0.0805          0.0846 (FOUND_SPATIAL)
=========================  ==============  ===========================================
"""

import math
from dataclasses import replace

import numpy as np
import pytest

import ocp
from baselines.adaptive import run_adaptive, run_offline_replay
from baselines.gradient import (FOUND_LIMITED, FOUND_PLANAR, FOUND_SPATIAL, TABLE_2_1, TABLE_2_2,
                                TABLE_2_3, GradientParams, descent_model, initial_beta, run_gradient,
                                search_gradient, simulate_gradient, stall_index)
from ocp.errors import InputError
from ocp.model.rotations import attitude_error_deg
from ocp.problem.scenario import load_scenario
from ocp.check.verify import verify

RESIDUAL_TOL = 1e-10
LIMIT_TOL = 1e-9


@pytest.fixture(scope="module")
def planar():
    return load_scenario("planar3-flip")


@pytest.fixture(scope="module")
def limited():
    return load_scenario("planar3-flip-limited")


@pytest.fixture(scope="module")
def spatial():
    return load_scenario("spatial4-flip")


@pytest.fixture(scope="module")
def table_2_1(planar):
    return simulate_gradient(planar, TABLE_2_1)


@pytest.fixture(scope="module")
def found_planar(planar):
    return run_gradient(planar, FOUND_PLANAR)


def _assert_rates_within_limits(limits, dtheta: np.ndarray, dt: float) -> None:
    """The method's step rates and their differences / dt (eq. 2.6, from rest) within the limits."""
    assert np.all(np.abs(dtheta) <= limits.velocity * (1 + LIMIT_TOL))
    acc = np.diff(np.vstack([np.zeros((1, dtheta.shape[1])), dtheta]), axis=0) / dt
    assert np.all(np.abs(acc) <= limits.acceleration * (1 + LIMIT_TOL))


def _assert_rows_within_limits(limits, res) -> None:
    """Exported rates and their accelerations (differences / step, the rows' own) within the limits."""
    assert np.all(np.abs(res.dtheta) <= limits.velocity * (1 + LIMIT_TOL))
    acc = np.diff(res.dtheta, axis=0) / np.diff(res.t)[:, None]
    np.testing.assert_allclose(res.ddtheta[:-1], acc, rtol=0, atol=1e-9)
    assert np.all(np.abs(acc) <= limits.acceleration * (1 + LIMIT_TOL))


def _assert_sign_rule(run, limits, dt: float) -> None:
    """Scaling keeps every sign; a clip flips one only where the acceleration box excludes 0."""
    prev = np.vstack([np.zeros((1, run.rate.shape[1])), run.rate[:-1]])
    flipped = run.rate * run.raw_rate < 0
    kept_or_scaled = run.branch[:, None] < 2
    assert not np.any(flipped & kept_or_scaled)
    forced = np.abs(prev) > limits.acceleration * dt * (1 - 1e-12)
    assert np.all(forced[flipped])


# ---------------------------------------------------------------------------------------------
# The step: momentum, box rule, joint limits.
# ---------------------------------------------------------------------------------------------


def test_momentum_constraint_holds_every_step(table_2_1, spatial):
    # K lambdadot = 0 (eq. 1.29) after the box rule, because dbeta is re-solved from dtheta.
    assert len(table_2_1.residual) == len(table_2_1.rate) > 100
    assert np.max(table_2_1.residual) < RESIDUAL_TOL
    run3 = simulate_gradient(spatial, TABLE_2_3)
    assert np.max(run3.residual) < RESIDUAL_TOL


def test_box_rule_respects_speed_and_acceleration(planar, table_2_1):
    # Table 2.1 hits the box often: hundreds of scaled and clipped steps.
    counts = np.bincount(table_2_1.branch, minlength=3)
    assert counts[1] > 100 and counts[2] > 100
    _assert_rates_within_limits(planar.limits, table_2_1.rate, TABLE_2_1.dt)
    _assert_sign_rule(table_2_1, planar.limits, TABLE_2_1.dt)


def test_box_rule_under_tight_limits(planar):
    # Much tighter motors: the box binds almost everywhere, still no excess, no free sign flip.
    tight = replace(planar.limits, velocity=np.array([1.5, 1.0]), acceleration=np.array([20.0, 8.0]))
    problem = replace(planar, limits=tight)
    run = simulate_gradient(problem, replace(TABLE_2_1, t_cap=10.0))
    assert np.sum(run.branch > 0) > 0.3 * len(run.branch)
    _assert_rates_within_limits(tight, run.rate, TABLE_2_1.dt)
    _assert_sign_rule(run, tight, TABLE_2_1.dt)
    assert np.max(run.residual) < RESIDUAL_TOL


def test_box_rule_on_random_states(planar):
    # The compiled step alone, on seeded random states, previous rates and targets.
    dm = descent_model(planar, 0.005, "brake")
    lim = planar.limits
    rng = np.random.default_rng(3)
    for _ in range(200):
        beta = rng.uniform(-0.5, 0.5, 3)
        theta = rng.uniform(-3, 3, 2)
        prev = rng.uniform(-7, 7, 2)
        s_t = rng.normal(size=(3, 3))
        alpha = rng.uniform(0, 60)
        rate, dbeta, raw, branch, residual, *_ = (np.asarray(v).ravel() for v in
                                                  dm.descent(beta, theta, prev, s_t, alpha))
        lo = np.maximum(-lim.velocity, prev - lim.acceleration * 0.005)
        hi = np.minimum(lim.velocity, prev + lim.acceleration * 0.005)
        assert np.all(rate >= lo - 1e-9) and np.all(rate <= hi + 1e-9)
        if branch[0] < 2:  # a non-negative multiple of the raw rates
            c = np.dot(rate, raw) / np.dot(raw, raw) if np.dot(raw, raw) > 0 else 0.0
            assert c >= 0 and np.allclose(rate, c * raw, atol=1e-12)
        if branch[0] == 0:
            assert np.array_equal(rate, raw)
        assert residual[0] < RESIDUAL_TOL


def test_joints_stop_at_their_limits(limited):
    # Brake rule (default): the rate toward a limit is capped so that the joint comes to rest on
    # it without exceeding the acceleration limit. FOUND_LIMITED parks joint 2 at +pi/2.
    run = simulate_gradient(limited, FOUND_LIMITED)
    lo, hi = limited.limits.position[:, 0], limited.limits.position[:, 1]
    assert np.all(run.theta >= lo - LIMIT_TOL) and np.all(run.theta <= hi + LIMIT_TOL)
    at_limit = np.minimum(hi - run.theta[-1], run.theta[-1] - lo) < 1e-6
    assert at_limit.any()
    assert np.all(np.abs(run.final_rate[at_limit]) < 1e-6)
    _assert_rates_within_limits(limited.limits, run.rate, FOUND_LIMITED.dt)
    # Table 2.1's parameters drive joint 2 onto its limit under both rules; the thesis's literal
    # rule (rate to 0 on arrival) then brakes harder than the motor can (348 > 300 rad/s^2).
    for rule, max_acc in (("brake", 300.0), ("stop", np.inf)):
        run = simulate_gradient(limited, replace(TABLE_2_1, limit_rule=rule))
        assert np.all(run.theta >= lo - LIMIT_TOL) and np.all(run.theta <= hi + LIMIT_TOL)
        assert run.theta[-1, 1] == pytest.approx(math.pi / 2, abs=1e-9)
        acc = np.abs(np.diff(run.rate, axis=0)) / TABLE_2_1.dt
        assert np.max(acc) <= max_acc * (1 + LIMIT_TOL)
        if rule == "stop":
            assert np.max(acc) > 300.0


# ---------------------------------------------------------------------------------------------
# The thesis's runs (Tables 2.1-2.3) and our search.
# ---------------------------------------------------------------------------------------------


def test_table_2_1_lowers_eta(table_2_1):
    # Thesis: 3 -> 0.0649. Ours: 3 -> 0.7146, a local minimum with link 2 across (theta ~ -+3pi/2)
    # after a full 180 deg turn of link 1.
    assert table_2_1.eta[0] == pytest.approx(3.0, abs=1e-9)
    assert table_2_1.status == "local_minimum"
    assert table_2_1.eta_final == pytest.approx(0.7146, abs=0.01)
    assert table_2_1.beta[-1, 2] == pytest.approx(math.pi, abs=0.02)
    # Read literally per step, eq. (2.13) barely moves gamma1 and the run stops at 90 deg.
    literal = simulate_gradient(load_scenario("planar3-flip"), replace(TABLE_2_1, xi_mode="step"))
    assert literal.eta_final == pytest.approx(2.161, abs=0.01)
    assert literal.beta[-1, 2] == pytest.approx(math.pi / 2, abs=0.03)


def test_found_planar_beats_the_thesis(planar, found_planar):
    assert found_planar.status == "local_minimum" and found_planar.converged
    assert found_planar.eta[-1] == pytest.approx(0.0506, abs=0.002)
    assert found_planar.eta[-1] < 0.0649
    assert np.max(np.abs(found_planar.dtheta[-1])) < 1e-3  # ends at rest (the thesis's nlcon)
    checked = verify(found_planar, planar)
    ver = checked.verification
    assert ver.eta_final == pytest.approx(found_planar.eta[-1], abs=0.005)
    assert ver.max_limit_excess <= 1e-6
    assert ver.momentum_drift < 1e-12
    # The method's explicit-Euler attitude against the independent re-simulation.
    assert attitude_error_deg(found_planar.quaternion[-1], ver.final_quaternion) < 0.5
    assert abs(ver.extra["turn_error_deg"]) < 1.0  # the 180 deg turn itself; the rest is tilt


def test_search_reaches_the_thesis_value(planar):
    found = search_gradient(planar, budget=3, eta_threshold=0.0649, seed=2, maxiter=20)
    assert found.feasible and found.eta <= 0.0649
    assert found.runs > 10 and len(found.history) <= 3
    assert found.elapsed_s / found.runs < 0.5  # a run costs milliseconds


def test_table_2_2_stalls_above_one(limited):
    # Thesis: a local minimum at eta 2.4082 with both joints at +-pi/2. Ours stalls earlier, at
    # 2.96, inside the limits; our best search (FOUND_LIMITED) stalls at 2.694 on joint 2's limit.
    run = simulate_gradient(limited, TABLE_2_2)
    assert run.status == "local_minimum"
    assert run.eta_final == pytest.approx(2.9598, abs=0.01)
    assert np.all(np.abs(run.theta) <= math.pi / 2 + LIMIT_TOL)
    found = simulate_gradient(limited, FOUND_LIMITED)
    assert found.eta_final == pytest.approx(2.694, abs=0.01)
    assert found.eta_final > 1.0


def test_table_2_3_spatial(spatial):
    run = simulate_gradient(spatial, TABLE_2_3)
    assert run.eta[0] == pytest.approx(4.0, abs=1e-9)
    assert run.eta_final == pytest.approx(0.1182, abs=0.005)  # thesis 0.0805
    np.testing.assert_allclose(run.beta[-1], [-3.1533, -0.0109, -1.5822], atol=0.1)  # thesis's beta(T)
    # Flipping gamma1's sign (the joint-sign question) moves away from the thesis's run.
    flipped = simulate_gradient(spatial, replace(TABLE_2_3, gamma1=-TABLE_2_3.gamma1))
    assert flipped.eta_final > run.eta_final + 0.05
    assert simulate_gradient(spatial, FOUND_SPATIAL).eta_final == pytest.approx(0.0846, abs=0.005)


def test_thesis_states_need_no_joint_sign_flip(spatial):
    # The thesis's spatial start (eta 4) and end (eta 0.0805) states, plugged into our model as
    # printed: they reproduce its eta without negating theta; negated they do not.
    model = ocp.momentum_model(spatial.robot)
    body, target = spatial.pointing.body.T, spatial.pointing.target.T

    def eta(beta, theta):
        return float(model.eta(beta, theta, body, target))

    start = ([0, 0, -math.pi / 2], np.array([math.pi / 2, 0, math.pi / 2]))
    end = ([-3.1533, -0.0109, -1.5822], np.array([1.5182, -0.0001, 1.6255]))
    assert eta(*start) == pytest.approx(4.0, abs=1e-9)
    assert eta(*end) == pytest.approx(0.0805, abs=5e-4)
    assert eta(start[0], -start[1]) == pytest.approx(2.0, abs=1e-6)
    assert eta(end[0], -end[1]) > 1.5


def test_time_cap_runs_every_step(planar):
    # No stall rule within 60 s: all 12000 steps of one run (its cost is a benchmark matter).
    run = simulate_gradient(planar, replace(TABLE_2_1, stall_window=100.0))
    assert run.status == "time_cap" and len(run.rate) == 12000


# ---------------------------------------------------------------------------------------------
# Results, stop rule, configuration.
# ---------------------------------------------------------------------------------------------


def test_result_layout(planar, found_planar):
    res = found_planar
    n = len(res.t)
    assert res.method == "gradient"
    assert res.theta.shape == res.dtheta.shape == res.ddtheta.shape == (n, 2)
    assert res.quaternion.shape == (n, 4) and res.eta.shape == (n,)
    # exported at 125 Hz (the method's 200 Hz steps resampled; tests/test_resample.py checks the rows)
    np.testing.assert_allclose(np.diff(res.t), 1 / 125, rtol=0, atol=1e-12)
    method_t = res.params["export"]["method_duration_s"]
    assert method_t == pytest.approx(FOUND_PLANAR.dt * res.params["steps"], abs=1e-12)
    assert method_t <= res.t[-1] < method_t + 1 / 125
    _assert_rows_within_limits(planar.limits, res)
    np.testing.assert_allclose(res.quaternion[0], planar.initial_quaternion, atol=1e-12)
    assert res.params["alpha"] == FOUND_PLANAR.alpha and res.params["momentum_residual_max"] < RESIDUAL_TOL
    assert res.status in ("local_minimum", "time_cap")


def test_stall_index():
    eta = np.concatenate([np.linspace(3, 1, 50), np.full(30, 1.0)])
    assert stall_index(eta, 20, 1e-4) == 49 + 20
    assert stall_index(np.linspace(3, 0, 100), 20, 1e-4) is None


def test_params_validation():
    with pytest.raises(InputError, match="alpha"):
        GradientParams(gamma1=0.0, gamma2=0.0, xi=0.0, alpha=-1.0)
    with pytest.raises(InputError, match="xi_mode"):
        GradientParams(gamma1=0.0, gamma2=0.0, xi=0.0, alpha=1.0, xi_mode="sometimes")
    with pytest.raises(InputError, match="t_cap"):
        GradientParams(gamma1=0.0, gamma2=0.0, xi=0.0, alpha=1.0, t_cap=0.001)


def test_initial_beta_round_trip(spatial):
    np.testing.assert_allclose(initial_beta(spatial.initial_quaternion), [0, 0, -math.pi / 2], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Adaptive method (section 2.1.3, Fig. 2.27).
# ---------------------------------------------------------------------------------------------


def test_adaptive_beats_offline_beyond_an_offset(planar, found_planar):
    # Fig. 2.27: offline rates open loop from an attitude turned by psi about z, against the
    # adaptive method (replay until eta <= 0.8, then random targets for 10 s). Ours at 1 rad:
    # offline 1.478, adaptive 0.865 (seed 0). Without offset the offline run is (barely) better.
    replay = run_offline_replay(planar, found_planar, 1.0)
    adaptive = run_adaptive(planar, found_planar, t_lim=10.0, seed=0, initial_psi_offset=1.0)
    assert replay.eta[-1] == pytest.approx(1.478, abs=0.02)
    assert adaptive.eta[-1] < replay.eta[-1] - 0.4
    assert adaptive.params["momentum_residual_max"] < RESIDUAL_TOL
    _assert_rows_within_limits(planar.limits, adaptive)
    nominal = run_adaptive(planar, found_planar, t_lim=10.0, seed=0)
    assert found_planar.eta[-1] <= nominal.eta[-1]
    # Seeded: the same seed gives the same run.
    again = run_adaptive(planar, found_planar, t_lim=10.0, seed=0, initial_psi_offset=1.0)
    np.testing.assert_array_equal(again.theta, adaptive.theta)
    checked = verify(adaptive, planar).verification
    assert checked.eta_final == pytest.approx(adaptive.eta[-1], abs=0.01)
    assert checked.max_limit_excess <= 1e-6


def test_adaptive_with_table_2_1(planar):
    # Table 2.1 as the offline part: 1.921 open loop against about 1.01 adaptive at 1 rad.
    offline = run_gradient(planar, TABLE_2_1)
    replay = run_offline_replay(planar, offline, 1.0)
    adaptive = run_adaptive(planar, TABLE_2_1, t_lim=5.0, seed=1, initial_psi_offset=1.0)
    assert replay.eta[-1] == pytest.approx(1.921, abs=0.02)
    assert adaptive.eta[-1] < replay.eta[-1] - 0.5
