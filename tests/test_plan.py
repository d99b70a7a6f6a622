"""The plan layer: the one trajectory record, the one plan-directory reader, and the problem a plan answers.

References: the problem the plan was made for (field by field, to the last bit after the JSON round
trip), the CSV read by numpy alone, and what ``reorient track`` used to read off an old summary.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ocp
from ocp.check.verify import verify
from ocp.cli import main
from ocp.plan.io import write_result
from ocp.plan.plan import Plan
from ocp.plan.trajectory import Trajectory
from ocp.problem import Deadline, Limits, Pointing, ReorientationProblem

from vizdata import sinusoid_result

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _samples(n: int = 5, j: int = 2) -> dict:
    rng = np.random.default_rng(1)
    return dict(t=np.arange(n) / 125, quaternion=np.tile([1.0, 0, 0, 0], (n, 1)), theta=rng.normal(size=(n, j)),
                dtheta=rng.normal(size=(n, j)), ddtheta=rng.normal(size=(n, j)))


def test_trajectory_window_splice_and_columns():
    traj = Trajectory(**_samples(), torque=np.ones((5, 2)))
    assert traj.n_samples == 5 and traj.n_joints == 2 and traj.duration == pytest.approx(4 / 125, abs=1e-15)
    tail = traj.window(2)
    assert tail.n_samples == 3 and np.array_equal(tail.theta, traj.theta[2:]) and np.array_equal(tail.t, traj.t[2:])
    assert np.array_equal(traj.window(1, 3).dtheta, traj.dtheta[1:3])
    again = traj.window(0, 2).spliced(2, tail)
    for name in ("t", "quaternion", "theta", "dtheta", "ddtheta", "torque"):
        assert np.array_equal(getattr(again, name), getattr(traj, name)), name
    assert traj.window(0, 2).spliced(2, tail.with_torque(None)).torque is None   # kept only when both have one
    assert np.array_equal(tail.from_zero().t, traj.t[2:] - traj.t[2])
    assert traj.columns().shape == (5, 5 + 4 * 2) and traj.with_torque(None).columns().shape == (5, 5 + 3 * 2)


@pytest.mark.parametrize("change, field", [
    ({"theta": np.zeros((4, 2))}, "theta"),
    ({"dtheta": np.zeros((5, 3))}, "dtheta"),
    ({"quaternion": np.zeros((5, 3))}, "quaternion"),
    ({"torque": np.zeros((5, 1))}, "torque"),
    ({"ddtheta": np.full((5, 2), np.nan)}, "ddtheta"),
    ({"t": np.array([0.0, 0.1, 0.1, 0.2, 0.3])}, "t"),
])
def test_trajectory_refuses_bad_shapes_and_values_in_one_line(change, field):
    with pytest.raises(ocp.InputError) as info:
        Trajectory(**{**_samples(), **change})
    assert info.value.field == field and "\n" not in str(info.value)


def _damaged_csv(tmp_path, change) -> Path:
    """A written trajectory.csv with its fourth line (the third row) changed by ``change(values)``."""
    write_result(tmp_path / "plan", sinusoid_result("planar3", 0.2))
    path = tmp_path / "plan" / "trajectory.csv"
    lines = path.read_text().splitlines()
    lines[3] = ",".join(change(lines[3].split(",")))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("change, message", [
    (lambda v: v[:10], "line 4 has 10 of the 13 values (no ddtheta_2, tau_1, tau_2): a truncated row? complete or "
                       "delete it"),
    (lambda v: v + ["1"], "line 4 has 14 values but the header names 13 columns; remove the extra values"),
    (lambda v: v[:6] + ["nan"] + v[7:], "line 4, column theta_2: nan is not a finite number"),
    (lambda v: v[:2] + ["inf"] + v[3:], "line 4, column qx: inf is not a finite number"),
    (lambda v: v[:12] + ["2.x"], "line 4, column tau_2: '2.x' is not a number"),
])
def test_a_bad_csv_row_is_named_by_its_line_and_column(tmp_path, change, message, capsys):
    from ocp.plan.io import read_trajectory
    path = _damaged_csv(tmp_path, change)
    with pytest.raises(ocp.InputError) as err:
        read_trajectory(path)
    assert str(err.value) == f"{path}: {message}" + ("; every value must be one" if "finite" in message else "")
    assert "usecols" not in str(err.value)
    assert main(["smooth", str(path), "--robot", "planar3", "--out", str(tmp_path / "o")]) == 2   # and in one line
    assert capsys.readouterr().err.strip() == f"reorient: error: {err.value}"


def test_a_csv_with_one_row_says_how_many_it_has(tmp_path):
    from ocp.plan.io import read_trajectory
    path = _damaged_csv(tmp_path, lambda v: v)
    path.write_text("\n".join(path.read_text().splitlines()[:2]) + "\n\n")
    with pytest.raises(ocp.InputError, match=r"needs at least 2 rows of 13 numbers after the header \(has 1\)"):
        read_trajectory(path)


def test_result_reads_through_its_trajectory():
    res = sinusoid_result("planar3", 0.4)
    assert res.t is res.trajectory.t and res.theta is res.trajectory.theta and res.torque is None
    assert res.duration == res.trajectory.duration and res.n_joints == 2
    with pytest.raises(ocp.InputError, match="3 joints but robot planar3 has 2"):
        ocp.Result(method="x", robot=res.robot, trajectory=Trajectory(**_samples(j=3)), initial_quaternion=[1, 0, 0, 0],
                   target_quaternion=[1, 0, 0, 0], converged=True, status="ok", message="", limits=res.limits)


def _problem(robot: ocp.Robot, res: ocp.Result) -> ReorientationProblem:
    """Every field away from its default, so that a field dropped on the way shows."""
    lim = Limits(np.array([[-2.5, 2.0], [-np.inf, np.inf]]), np.array([9.0, 8.0]), np.array([400.0, np.inf]),
                 np.array([np.inf, 3.5]))
    rng = np.random.default_rng(4)
    pointing = Pointing(rng.normal(size=(robot.n_links, 3)), rng.normal(size=(robot.n_links, 3)))
    return ReorientationProblem(robot=robot, initial_quaternion=res.initial_quaternion,
                                target_quaternion=res.target_quaternion, joint_start=res.theta[0], limits=lim,
                                duration=(0.25, 7.5), objective={"time": 1.0, "jerk": 1e-9}, control="jerk",
                                jerk_limit=np.array([5000.0, 6000.0]), wrap=np.array([False, True]),
                                pointing=pointing, name="every-field", collision_margin=0.0125,
                                initial_momentum=np.array([0.001, -0.002, 0.003]), joint_end=res.theta[0] + [0.1, -0.2],
                                end_at_rest=False, deadline=Deadline.from_drop(40.0, 3.71, 1.5))


def _same_problem(a: ReorientationProblem, b: ReorientationProblem) -> None:
    for name in ("initial_quaternion", "target_quaternion", "joint_start", "jerk_limit", "wrap", "initial_momentum",
                 "joint_end"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("position", "velocity", "acceleration", "torque"):
        assert np.array_equal(getattr(a.limits, name), getattr(b.limits, name)), name
    assert np.array_equal(a.pointing.body, b.pointing.body) and np.array_equal(a.pointing.target, b.pointing.target)
    assert (a.duration, a.objective, a.control, a.name, a.collision_margin, a.robot, a.end_at_rest, a.deadline) == \
        (b.duration, b.objective, b.control, b.name, b.collision_margin, b.robot, b.end_at_rest, b.deadline)
    assert a.initial_joints is None and b.initial_joints is None and b.initial_rates is None


@pytest.fixture(scope="module")
def block_dir(tmp_path_factory):
    """A plan verified against a problem with every field set: its summary carries the problem block."""
    res = sinusoid_result("planar3", 0.8)
    problem = _problem(res.robot, res)
    res = verify(ocp.Result(**{**res.__dict__, "limits": problem.limits}), problem)
    out = tmp_path_factory.mktemp("block") / "plan"
    write_result(out, res, extra={"scenario": "test"})
    return out, problem


def test_problem_block_reads_back_as_the_problem(block_dir):
    out, problem = block_dir
    summary = json.loads((out / "summary.json").read_text())
    assert summary["schema_version"] == 2 and summary["limits"] == summary["problem"]["limits"]
    assert set(summary["problem"]) == {"name", "initial_quaternion", "target_quaternion", "joint_start", "limits",
                                       "duration", "objective", "control", "jerk_limit", "wrap", "collision_margin",
                                       "pointing", "initial_joints", "initial_rates", "initial_momentum", "joint_end",
                                       "end_at_rest", "deadline"}
    plan = Plan.read(out)
    _same_problem(plan.problem(), problem)
    # the in-memory plan of the same result reads the same problem
    res = verify(sinusoid_result("planar3", 0.8), problem)
    assert Plan.from_result(res).problem().name == "every-field"


def test_a_summary_without_the_block_reads_with_the_old_fallbacks(block_dir, tmp_path):
    out, problem = block_dir
    old = tmp_path / "old"
    shutil.copytree(out, old)
    summary = json.loads((old / "summary.json").read_text())
    del summary["problem"]
    summary["params"].update(objective_weights={"time": 1.0, "acceleration": 1e-6}, scenario="from-params")
    (old / "summary.json").write_text(json.dumps(summary))
    plan = Plan.read(old)
    got = plan.problem()
    assert np.array_equal(got.joint_start, plan.trajectory.theta[0])            # the first row
    assert np.array_equal(got.limits.position, problem.limits.position)         # the summary's limits
    assert np.array_equal(got.limits.torque, problem.limits.torque)
    assert got.objective == {"time": 1.0, "acceleration": 1e-6} and got.name == "from-params"
    assert got.control == "acceleration" and got.duration == (0.1, 200.0) and got.pointing is None
    assert np.array_equal(got.initial_quaternion, problem.initial_quaternion / np.linalg.norm(problem.initial_quaternion))


@pytest.mark.parametrize("method", ["ocp", "gradient", "sinusoid"])
def test_the_stored_plans_read_as_their_scenario(method):
    """The plans in results/ predate the block: they still read, as the scenario they were made for."""
    plan = Plan.read(RESULTS / "planar3-flip" / method)
    problem = plan.problem()
    scenario = ocp.load_scenario("planar3-flip")
    assert problem.robot.key() == scenario.robot.key() and problem.n_joints == 2
    assert np.allclose(problem.target_quaternion, scenario.target_quaternion, atol=1e-15)
    assert np.array_equal(problem.joint_start, plan.trajectory.theta[0])
    assert np.array_equal(problem.limits.velocity, scenario.limits.velocity)


def test_a_bad_problem_block_is_one_line_naming_the_file(block_dir, tmp_path, capsys):
    out, _ = block_dir
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    summary = json.loads((bad / "summary.json").read_text())
    summary["problem"]["joint_start"] = [0.0]
    (bad / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ocp.InputError, match="problem.joint_start"):
        Plan.read(bad).problem()
    assert main(["track", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad / "summary.json") in err[0] and "problem.joint_start" in err[0], err


def test_track_refuses_a_jerk_controlled_plan_in_one_line(block_dir, tmp_path, capsys):
    out, _ = block_dir
    assert main(["track", str(out), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "jerk-controlled" in err[0] and "problem.control" in err[0], err


def test_the_plan_layer_imports_neither_the_planner_nor_plots():
    code = ("import sys, ocp.plan.plan; print(sorted({'.'.join(m.split('.')[:2]) for m in sys.modules "
            "if m.startswith(('ocp.check', 'ocp.solver', 'ocp.transcription', 'ocp.execute', 'ocp.viz', 'matplotlib'))}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
