"""The ``reorient`` command line: exit codes, one-line errors, the files it writes."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ocp.cli import main
from ocp.plan.io import SCHEMA_VERSION, read_trajectory, trajectory_header


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True, timeout=300)


BAD_ROBOT = """
name = "bad"
[[link]]
mass = -1.0
inertia = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
to_next_joint = [0.1, 0, 0]
[[link]]
mass = 1.0
inertia = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
to_prev_joint = [-0.1, 0, 0]
[[joint]]
axis = [0, 0, 1]
"""


def test_bad_robot_file_exits_2_with_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_ROBOT)
    proc = run_cli("baseline", "sinusoid", "--robot", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(path) in lines[0] and "link[1].mass" in lines[0]
    assert not (tmp_path / "out").exists()
    assert path.read_text() == BAD_ROBOT  # the user's file is untouched


@pytest.mark.parametrize("args, needle", [
    (["baseline", "sinusoid", "--robot", "nosuchrobot", "--out", "x"], "unknown robot"),
    (["baseline", "sinusoid", "--omega", "-3", "--out", "x"], "--omega"),
    (["baseline", "sinusoid", "--robot", "planar3"], "--out"),
    (["baseline", "nosuchmethod", "--out", "x"], "invalid choice"),
])
def test_usage_errors_exit_2(args, needle, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_sinusoid_cli_writes_verified_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    # fixed thesis parameters (Table 2.4), 2 cycles: fast, and the exit code says verification failed
    code = main(["baseline", "sinusoid", "--robot", "planar3", "--amplitude", "1.9971", "--omega", "2.0433",
                 "--ratio", "2", "--target-angle", "-20.6", "--rate", "125", "--out", str(out)])
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["schema_version"] == SCHEMA_VERSION and summary["method"] == "sinusoid"
    assert summary["params"]["cycles"] == 2
    # 2 cycles of the sinusoid, slowed to a whole number of 125 Hz samples
    assert summary["duration"] == pytest.approx(np.ceil(2 * 2 * np.pi / 2.0433 * 125) / 125, abs=1e-12)
    assert code == (0 if summary["success"] else 1)
    assert "attitude error" in printed
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == ",".join(trajectory_header(2))
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(summary["duration"], abs=1e-12)
    # rows consistent under linear rates: the sinusoid to the smoothing of one sample window
    scale = 2 * 2 * np.pi / 2.0433 / summary["duration"]
    assert np.allclose(traj.theta[:, 0], 1.9971 * np.sin(2.0433 * scale * traj.t), atol=2e-4)
    assert summary["params"]["export"]["max_angle_deviation_rad"] < 2e-4
    assert np.allclose(np.linalg.norm(traj.quaternion, axis=1), 1.0, atol=1e-12)
    for name in ("eta.png", "euler.png", "joints.png", "rates.png", "attitude.png", "strobe.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    # verification fields are all present and numeric
    for key in ("attitude_error_deg", "shape_error", "max_limit_excess", "momentum_drift", "eta_final"):
        assert isinstance(summary[key], float)
    assert summary["momentum_drift"] < 1e-12


def test_sinusoid_wrong_direction_is_reported(tmp_path, capsys):
    code = main(["baseline", "sinusoid", "--amplitude", "1.9971", "--omega", "2.0433", "--ratio", "2",
                 "--target-angle", "20.6", "--no-plots", "--out", str(tmp_path)])
    assert code == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "no_turn" and "negate" in summary["message"]


@pytest.mark.parametrize("method", ["gradient", "adaptive"])
def test_gradient_baselines_cli(method, tmp_path, capsys):
    out = tmp_path / method
    code = main(["baseline", method, "planar3-flip", "--no-plots", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert code == (0 if summary["success"] else 1)
    assert summary["method"] == method and summary["parameters_from"] == "thesis Table 2.1"
    # Table 2.1 lowers eta from 3 well below 1.5 on our model (thesis: 0.0649, see baselines/gradient.py)
    assert summary["eta_final"] < 1.5
    if method == "gradient":
        assert summary["params"]["momentum_residual_max"] < 1e-10   # K lambdadot = 0 at every step
    assert summary["max_limit_excess"] <= 1e-6
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(summary["duration"], abs=1e-12)


def test_gradient_cli_rejects_unknown_scenario(capsys, tmp_path):
    assert main(["baseline", "gradient", "nosuch", "--out", str(tmp_path)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_the_planners_path_imports_no_scipy():
    """SciPy costs about a second of imports: the modules every solve loads stay clear of it (SciPy
    loads where it is used: a loop search that is not cached, the certified bound's LP, plots)."""
    import subprocess
    import sys
    code = ("import sys, ocp, ocp.cli, ocp.solver.solve, ocp.plan.io, ocp.check.verify, ocp.solver.bound, ocp.warmstart.gait, ocp.warmstart.gaitplan, ocp.warmstart;"
            "from ocp.warmstart import family_names; family_names();"
            "print(sorted({m.split('.')[0] for m in sys.modules if m.split('.')[0] in ('scipy', 'matplotlib')}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


@pytest.mark.parametrize("args, needle", [
    (["track", "no-plan", "--perturb", "-5%", "--out", "x"], "must be a percentage in [0, 100), got '-5%'"),
    (["study", "robustness", "--perturb", "-5", "--out", "x"], "must be a percentage in [0, 100), got '-5'"),
    (["study", "robustness", "--cm-error", "-0.5%", "--out", "x"], "must be a percentage in [0, 100)"),
])
def test_negative_looking_values_reach_their_option(args, needle, capsys):
    """``-5%`` is the option's value (refused by its type with the range), not an unknown option
    (argparse alone says ``expected one argument``)."""
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "expected one argument" not in err, err


def test_a_negative_range_reaches_the_study(tmp_path, capsys):
    assert main(["study", "delay", "--range", "-1,0", "--out", str(tmp_path / "o")]) == 2
    assert "delays must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize("cells", ["0", "3", "-2"])
def test_bound_refuses_too_few_cells(cells, tmp_path, capsys):
    # planar3-flip's certified bound does not apply: --cells used to pass unread, exit 0
    assert main(["bound", "planar3-flip", "--cells", cells, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--cells must be an integer >= 4" in err and f"got {cells}" in err, err
    assert not (tmp_path / "o").exists()


def _subcommands(parser, prefix=""):
    import argparse
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield f"{prefix}{name}", sub
                yield from _subcommands(sub, f"{prefix}{name} ")


def test_every_robot_option_says_urdf_works():
    from ocp.cli import build_parser
    helps = {name: action.help for name, sub in _subcommands(build_parser()) for action in sub._actions
             if "--robot" in action.option_strings}
    assert {"solve", "gait", "bound", "smooth", "animate", "view", "export", "baseline sinusoid"} <= set(helps)
    stale = {name: text for name, text in helps.items() if "URDF" not in text}
    assert not stale, stale
