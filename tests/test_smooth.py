"""Smoothing: a jumpy (gradient) or sinusoid trajectory re-planned jerk-limited, verified, C2."""

import json
import math

import numpy as np
import pytest

from baselines.gradient import default_params, run_gradient
from ocp.cli import main
from ocp.plan.io import read_trajectory, write_result
from ocp.problem.limits import Limits
from ocp.model.robot import load_robot
from ocp.model.rotations import attitude_error_deg
from ocp.problem.scenario import load_scenario
from ocp.execute.smooth import deviation, smooth_trajectory


@pytest.fixture(scope="module")
def gradient_input(tmp_path_factory):
    """The thesis's gradient run on planar3-flip: jumps, and misses the target by ~3 deg."""
    src = tmp_path_factory.mktemp("gradient")
    write_result(src, run_gradient(load_scenario("planar3-flip"), default_params(load_scenario("planar3-flip"))))
    return src / "trajectory.csv"


@pytest.fixture(scope="module")
def smoothed(gradient_input, tmp_path_factory):
    out = tmp_path_factory.mktemp("smoothed")
    code = main(["smooth", str(gradient_input), "--robot", "planar3", "--scenario", "planar3-flip", "--no-plots",
                 "--out", str(out)])
    return code, out, json.loads((out / "summary.json").read_text())


def test_smoothed_gradient_is_verified_smooth_and_not_longer(gradient_input, smoothed):
    code, out, summary = smoothed
    assert code == 0 and summary["success"] is True
    assert summary["attitude_error_deg"] <= 0.01
    assert summary["max_limit_excess"] <= 1e-6
    assert summary["shape_error"] <= 1e-6
    rep = summary["smoothing"]
    assert rep["input"]["keeps_limits"] is True
    traj = read_trajectory(out / "trajectory.csv")
    src = read_trajectory(gradient_input)
    assert traj.t[-1] <= src.t[-1] + 1e-9  # the input kept its limits: not longer
    jerk = np.abs(np.diff(traj.ddtheta, axis=0)) / np.diff(traj.t)[:, None]
    limit = np.asarray(rep["jerk_limit"])
    assert limit == pytest.approx(20 * 300.0)
    assert np.all(jerk <= limit * (1 + 1e-6))
    assert np.max(np.abs(traj.ddtheta[0])) <= 1e-6 and np.max(np.abs(traj.ddtheta[-1])) <= 1e-6
    assert np.max(np.abs(traj.dtheta[[0, -1]])) <= 1e-6
    # the input's own jerk is large (its accelerations jump every 8 ms), the report measures the change
    assert max(rep["input"]["max_jerk_rad_s3"]) > 5 * limit.max()
    assert rep["duration_in"] == pytest.approx(src.t[-1]) and rep["duration_out"] == pytest.approx(traj.t[-1])
    dev = deviation(src.t, src.theta, traj.t, traj.theta)
    assert rep["deviation"]["max_rad"] == pytest.approx(dev["max_rad"], rel=1e-6)
    assert 0 < dev["rms_rad"] <= dev["max_rad"]


def test_smoothing_without_scenario_keeps_the_inputs_end_attitude():
    from baselines.sinusoid import plan_sinusoid

    robot = load_robot("planar3")
    limits = Limits.from_robot(robot)
    # two cycles of the thesis's sinusoids (Table 2.4-like): smooth already, but its
    # accelerations jump at both ends and its end attitude is whatever two cycles give
    src = plan_sinusoid(robot, limits, np.array([1.0, 0, 0, 0]), np.array([0, 0, 1.0]), math.radians(20.0),
                        theta0=np.zeros(2), amplitudes=np.array([1.0, 1.0]), ratio=2.0, starts=1)
    traj = src.trajectory
    result, report = smooth_trajectory(robot, traj)
    assert result.success, result.verification.reasons
    end = result.verification.final_quaternion
    assert attitude_error_deg(end, traj.quaternion[-1]) <= 0.01
    assert any("own end attitude" in note for note in report["notes"])
    assert report["target_from"].startswith("file")
    assert np.max(np.abs(result.ddtheta[[0, -1]])) <= 1e-6
    jerk = np.abs(np.diff(result.ddtheta, axis=0)) / np.diff(result.t)[:, None]
    assert np.all(jerk <= np.asarray(report["jerk_limit"]) * (1 + 1e-6))


def test_smooth_cli_failure_exits_1_and_still_writes(gradient_input, tmp_path, capsys):
    out = tmp_path / "fail"
    code = main(["smooth", str(gradient_input), "--robot", "planar3", "--scenario", "planar3-flip",
                 "--max-iter", "1", "--no-plots", "--out", str(out)])
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is False and "smoothing" in summary


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err, err


def test_smooth_cli_missing_file_exits_2(tmp_path, capsys):
    assert main(["smooth", str(tmp_path / "nope.csv"), "--robot", "planar3", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "no such trajectory file")
    assert not (tmp_path / "o").exists()


def test_smooth_cli_wrong_joint_count_exits_2(gradient_input, tmp_path, capsys):
    assert main(["smooth", str(gradient_input), "--robot", "spatial4", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "joints")
    assert not (tmp_path / "o").exists()


def test_smooth_cli_refuses_to_write_over_its_input(gradient_input, capsys):
    before = gradient_input.read_bytes()
    assert main(["smooth", str(gradient_input), "--robot", "planar3", "--out", str(gradient_input.parent)]) == 2
    _one_line_error(capsys, "--out")
    assert gradient_input.read_bytes() == before


def test_smooth_cli_requires_robot(gradient_input, capsys):
    assert main(["smooth", str(gradient_input)]) == 2
    _one_line_error(capsys, "--robot")
