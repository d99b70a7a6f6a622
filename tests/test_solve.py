"""The planner end to end: solved, exported, independently re-simulated; unreachable requests."""

import json
import math

import numpy as np
import pytest

import ocp
from ocp.model.chains import random_chain
from ocp.cli import main
from ocp.plan.io import read_trajectory
from ocp.problem import ReorientationProblem
from ocp.check.reachability import UnreachableError
from ocp.problem.limits import Limits
from ocp.problem.scenario import load_scenario
from ocp.check.simulate import JointMotion, simulate
from ocp.solver.solve import SolverSettings, solve
from ocp.model.rotations import attitude_error_deg


@pytest.fixture(scope="module")
def flip(tmp_path_factory):
    out = tmp_path_factory.mktemp("flip")
    code = main(["solve", "planar3-flip", "--no-plots", "--out", str(out)])
    return code, out, json.loads((out / "summary.json").read_text())


def test_planar3_flip_solves_and_verifies(flip):
    code, out, summary = flip
    assert code == 0 and summary["success"] is True
    assert summary["attitude_error_deg"] <= 0.01
    assert summary["shape_error"] <= 1e-6
    assert summary["max_limit_excess"] <= 1e-6
    # the time-optimal flip is about 3 s (thesis gradient method: 98 % of the turn, no exact end)
    assert 2.8 <= summary["duration"] <= 3.3
    assert summary["eta_final"] < 1e-4


def test_planar3_flip_export_replays_independently(flip):
    _, out, summary = flip
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    robot = ocp.load_robot("planar3")
    assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(summary["duration"], abs=1e-12)
    assert np.allclose(np.diff(traj.t)[:-1], 1 / 125)
    # every exported sample within the limits
    assert np.max(np.abs(traj.dtheta)) <= 7.0 * (1 + 1e-6)
    assert np.max(np.abs(traj.ddtheta)) <= 300.0 * (1 + 1e-6)
    # re-simulated with scipy's DOP853 (not the CVODES path the verification used)
    sim = simulate(robot, JointMotion.from_samples(traj.t, traj.theta, traj.dtheta), traj.quaternion[0],
                   t_eval=traj.t, method="dop853")
    assert attitude_error_deg(sim.final_quaternion, [0, 0, 0, 1]) <= 0.01
    # the planner's own attitude (collocation polynomials) agrees with the re-simulation
    assert np.max(attitude_error_deg(traj.quaternion, sim.quaternion)) <= 0.01


def test_controller_exact_makes_linear_rates_exact(tmp_path):
    problem = load_scenario("planar3-flip")
    plain = solve(problem, SolverSettings(nodes=40, controller_exact=False))
    exact = solve(problem, SolverSettings(nodes=40))     # the default: aligned, verified with linear rates
    lin_plain = plain.verification.extra["linear_rate_error_deg"]
    lin_exact = exact.verification.extra["linear_rate_error_deg"]
    assert not plain.success and plain.verification.extra["interpolation"] == "linear"
    assert lin_plain == plain.verification.attitude_error_deg
    assert lin_plain > 0.05          # a few tenths of a degree at 125 Hz
    # a controller interpolating the rates linearly replays exactly what the verification
    # integrated: only the (verified) collocation error remains
    assert lin_exact == pytest.approx(exact.verification.attitude_error_deg, abs=1e-6)
    assert lin_exact < 0.01
    assert exact.success
    n = round(exact.duration * 125)
    assert exact.duration == pytest.approx(n / 125, abs=1e-12)  # whole samples
    assert exact.duration <= 1.03 * plain.duration
    cost = exact.params["controller_exact"]
    assert cost["applied"] and cost["duration_after_s"] == exact.duration
    assert cost["duration_increase"] == pytest.approx(exact.duration / cost["duration_before_s"] - 1, abs=1e-12)
    assert cost["replay_error_before_deg"]["linear"] > 0.05 and cost["extra_solve_s"] > 0


def test_spatial4_flip_solves_and_verifies():
    result = solve(load_scenario("spatial4-flip"))
    assert result.success, result.verification.reasons
    assert result.verification.attitude_error_deg <= 0.01
    assert result.verification.eta_final < 1e-3   # thesis: 0.0805 with its gradient method
    assert result.duration < 10.0


def test_two_link_chain_is_unreachable():
    robot = random_chain(2, seed=1)
    problem = ReorientationProblem(robot, [1, 0, 0, 0], [math.cos(0.5), 0, 0, math.sin(0.5)], np.zeros(1),
                                   Limits.from_robot(robot))
    with pytest.raises(UnreachableError, match="2-link chain"):
        solve(problem)


def test_planar_chain_cannot_tilt():
    robot = random_chain(4, seed=2, planar=True)
    target = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]  # 90 deg about x: out of the plane
    problem = ReorientationProblem(robot, [1, 0, 0, 0], target, np.zeros(3), Limits.from_robot(robot))
    with pytest.raises(UnreachableError, match="only turn about"):
        solve(problem)


def test_duration_bound_too_short_is_unreachable():
    problem = load_scenario("planar3-flip").replace(duration=(0.001, 0.01))
    with pytest.raises(UnreachableError, match="allow a longer duration"):
        solve(problem)


def test_infeasible_fixed_duration_is_reported_in_words(tmp_path, capsys):
    code = main(["solve", "planar3-flip", "--duration", "1.0", "--objective", "energy", "--nodes", "30",
                 "--no-plots", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code == 1 and summary["success"] is False
    assert "no motion meets the target" in summary["message"] or "final attitude off" in summary["message"]


@pytest.mark.parametrize("args, needle", [
    (["solve", "nosuchscenario"], "unknown"),
    (["solve", "planar3-flip", "--warm-start", "nosuchfile.csv"], "--warm-start"),
    (["solve", "planar3-flip", "--duration", "3.0"], "objective"),   # time objective with fixed duration
    (["solve", "planar3-flip", "--degree", "12"], "degree"),
    (["solve", "planar3-flip", "--transcription", "euler"], "transcription"),
])
def test_solve_bad_input_exits_2(args, needle, capsys, tmp_path):
    assert main(args + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_warm_start_from_an_exported_file(flip, tmp_path, capsys):
    _, out, summary = flip
    code = main(["solve", "planar3-flip", "--warm-start", str(out / "trajectory.csv"), "--no-plots",
                 "--out", str(tmp_path)])
    again = json.loads((tmp_path / "summary.json").read_text())
    assert code == 0 and again["success"]
    assert again["params"]["warm_start"].startswith("file ")
    # starting from the optimum: no worse, and far fewer iterations than from scratch
    assert again["duration"] <= summary["duration"] * (1 + 1e-3)
    assert again["iterations"] < summary["iterations"]


def test_warm_start_file_that_is_the_output_is_refused(flip, tmp_path, capsys):
    _, out, _ = flip
    target = tmp_path / "run"
    target.mkdir()
    (target / "trajectory.csv").write_text((out / "trajectory.csv").read_text())
    assert main(["solve", "planar3-flip", "--warm-start", str(target / "trajectory.csv"), "--out", str(target)]) == 2
    assert "overwrite" in capsys.readouterr().err


def test_two_link_chain_with_a_continuous_joint_reaches_whole_revolutions():
    from ocp.check.reachability import check_reachable
    robot = random_chain(2, seed=1)
    start = np.zeros(1)
    one_turn = simulate(robot, lambda t: (start + t, np.ones(1)), np.array([1.0, 0, 0, 0]),
                        t_span=(0.0, 2 * math.pi), t_eval=np.array([0.0, 2 * math.pi])).final_quaternion
    assert attitude_error_deg(one_turn, [1, 0, 0, 0]) > 1.0   # a revolution does turn the base
    two_turns = ocp.model.rotations.quat_multiply(one_turn, one_turn)
    reachable = ReorientationProblem(robot, [1, 0, 0, 0], two_turns, start, Limits.from_robot(robot), wrap=[True])
    check_reachable(reachable)   # no error: two revolutions get there
    other = ReorientationProblem(robot, [1, 0, 0, 0], [math.cos(0.3), 0, math.sin(0.3), 0], start,
                                 Limits.from_robot(robot), wrap=[True])
    with pytest.raises(UnreachableError, match="whole joint revolutions"):
        check_reachable(other)


def test_verification_replays_the_readings_asked_for():
    """An intermediate plan replays its own reading and the controller's only; the final one all three;
    an unknown reading is an InputError naming the field."""
    from ocp.check.verify import VerifySettings, verify
    from ocp.errors import InputError

    problem = load_scenario("planar3-flip")
    result = solve(problem, SolverSettings(nodes=40, controller_exact=False))
    assert set(result.verification.extra["replay_error_deg"]) == {"linear", "cubic", "quintic"}
    part = verify(result, problem, VerifySettings(interpolation="cubic", readings=("linear",)))
    assert set(part.verification.extra["replay_error_deg"]) == {"cubic", "linear"}
    assert part.verification.extra["replay_error_deg"]["linear"] == pytest.approx(
        result.verification.extra["replay_error_deg"]["linear"], abs=1e-9)
    with pytest.raises(InputError, match="readings"):
        VerifySettings(readings=("spline",))
