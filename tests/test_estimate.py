"""The closed loop that makes a deadline: re-plans to the deadline, and the online fit of the model error.

References that do not share the code they check: the independent simulator (DOP853, its other
integrator) for the fit's own Magnus predictor, the plant's drawn factors for what the fit learns,
and the deadline tick for where a run ends.
"""

from __future__ import annotations

import numpy as np
import pytest

from ocp.check.simulate import JointMotion, simulate
from ocp.cli import main
from ocp.execute.estimate import InertiaEstimate, magnus_turn
from ocp.execute.track import TrackSettings, plan_rows, read_plan, track
from ocp.model.perturb import perturbed_robot, scaled_robot
from ocp.model.rotations import attitude_error_deg, quat_multiply
from ocp.problem import Deadline
from ocp.solver.solve import SolverSettings, solve

TURN60 = 'robot = "planar3"\ninitial_attitude = [0, 0, 0]\ntarget_attitude = [0, 0, 60]\njoint_start = [0, 0]\n'


@pytest.fixture(scope="module")
def turn(tmp_path_factory):
    """The 60 deg turn of planar3: problem, its time-optimal rows and re-plan mesh."""
    root = tmp_path_factory.mktemp("turn60")
    (root / "turn60.toml").write_text(TURN60, encoding="utf-8")
    assert main(["solve", str(root / "turn60.toml"), "--no-plots", "--out", str(root / "plan")]) == 0
    return read_plan(root / "plan")


@pytest.fixture(scope="module")
def deadline_turn(turn):
    """The same turn with a deadline 1.1 times its minimum time, solved: (problem, rows, mesh)."""
    problem, rows, per = turn
    timed = problem.replace(deadline=Deadline(1.1 * rows.t[-1]))
    plan = solve(timed, SolverSettings())
    assert plan.success and plan.duration == pytest.approx(rows.t[-1], rel=1e-6)
    return timed, plan_rows(plan.trajectory), int(plan.params.get("samples_per_interval") or 4)


def test_magnus_predictor_matches_the_independent_simulator(turn):
    problem, rows, _ = turn
    robot, _ = perturbed_robot(problem.robot, np.random.default_rng(3), 0.05)
    motion = JointMotion.from_linear_rates(rows.t, rows.dtheta, rows.theta[0])
    phi = magnus_turn(robot, motion, rows.t)
    reference = simulate(robot, motion, problem.initial_quaternion, t_eval=rows.t[[0, -1]], method="dop853",
                         rtol=1e-12, atol=1e-13)
    # fourth order on the 8 ms ticks: measured 2e-8 deg on this turn (1.3e-6 deg on the 180 deg flip)
    assert float(attitude_error_deg(quat_multiply(problem.initial_quaternion, phi), reference.final_quaternion)) < 1e-5


def test_the_fit_predicts_the_plant_it_has_measured(turn):
    """Fed the plant's turns over the first half of the plan, segment by segment, the fit predicts the
    second half's segments ten times better than the nominal model does."""
    problem, rows, _ = turn
    plant, factors = perturbed_robot(problem.robot, np.random.default_rng(1), 0.05)
    fit = InertiaEstimate(problem.robot, 0.05)
    t, cuts = rows.t, np.arange(0, rows.end + 1, 12)

    def segment(a: int, b: int):
        span = slice(a, b + 1)
        true = simulate(plant, JointMotion.from_linear_rates(t[span], rows.dtheta[span], rows.theta[a]),
                        problem.initial_quaternion, t_eval=t[[a, b]], method="dop853").final_quaternion
        return t[span], rows.dtheta[span], rows.theta[a], true

    half = len(cuts) // 2
    for a, b in zip(cuts[:half], cuts[1:half + 1]):
        fit.update(*segment(a, b)[:3], problem.initial_quaternion, segment(a, b)[3])
    nominal, fitted = [], []
    for a, b in zip(cuts[half:], cuts[half + 1:]):
        ts, rates, theta0, true = segment(a, b)
        nominal.append(attitude_error_deg(fit.end(problem.robot, ts, rates, theta0, problem.initial_quaternion), true))
        fitted.append(attitude_error_deg(fit.end(fit.robot(), ts, rates, theta0, problem.initial_quaternion), true))
    assert np.max(nominal) > 0.02                              # the model error shows: 5 % per link
    assert np.max(fitted) < 0.1 * np.max(nominal)
    assert fit.factors.shape == (3, 2) and np.all(np.abs(fit.factors - 1.0) < 0.1)
    # what the fit holds is a robot: the nominal one with its factors
    assert fit.robot() == scaled_robot(problem.robot, fit.factors)
    assert factors.shape == (3, 5)


def test_nominal_closed_loop_with_a_deadline_ends_there_on_target(deadline_turn):
    problem, rows, per = deadline_turn
    run = track(problem, rows, TrackSettings(plant="nominal"), samples_per_interval=per)
    deadline_tick = int(np.floor(problem.deadline.seconds * rows.rate_hz + 1e-9))
    assert rows.end < deadline_tick and len(run.t) == deadline_tick + 1
    assert run.final_error_deg < 1e-3 and run.final_shape_error < 1e-6
    # the controller stretched the plan to the deadline: it still moves after the plan's own end
    assert np.max(np.abs(run.dtheta[rows.end + 2:deadline_tick - 2])) > 1e-3
    assert np.all(np.abs(run.dtheta) <= problem.limits.velocity * (1 + 1e-9))


def test_the_fit_makes_the_deadline_on_a_wrong_model(deadline_turn):
    """+-5 % mass and inertia errors, an 8 ms delay, 10 Hz: with the fit the error at the deadline is
    some 1e-4 deg, without it (the nominal model throughout) tenths of a degree."""
    problem, rows, per = deadline_turn
    settings = TrackSettings(plant="perturbed", perturb=0.05, delay_s=0.008, seed=0)
    fitted = track(problem, rows, settings, samples_per_interval=per)
    nominal = track(problem, rows, TrackSettings(plant="perturbed", perturb=0.05, delay_s=0.008, seed=0,
                                                 estimate=False), samples_per_interval=per)
    assert fitted.open_loop_error_deg > 0.5
    assert fitted.end_error_deg < 0.01 < 0.03 < nominal.end_error_deg
    assert fitted.estimated_factors is not None and nominal.estimated_factors is None
    residuals = [r["residual_deg"] for r in fitted.replans]
    assert np.median(residuals[len(residuals) // 2:]) < 0.1 * residuals[0]


def test_deadline_tracking_refuses_corrections(deadline_turn):
    from ocp.errors import InputError

    problem, rows, per = deadline_turn
    with pytest.raises(InputError, match="no time for correction manoeuvres"):
        track(problem, rows, TrackSettings(plant="perturbed", corrections=1), samples_per_interval=per)


@pytest.mark.parametrize("args, needle", [
    (["--deadline", "0.5x"], "--deadline"),
    (["--deadline", "soon"], "--deadline"),
    (["--also-nominal-model"], "--also-nominal-model goes with --closed-loop"),
    (["--model-uncertainty", "150"], "--model-uncertainty"),
])
def test_study_deadline_bad_input_exits_2(args, needle, tmp_path, capsys):
    code = main(["study", "robustness", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
