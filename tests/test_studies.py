"""``ocp.tools.studies``, ``baselines.studies`` and ``reorient study``: the thesis's sensitivity figures
(2.14, 2.27, 2.33) and the mass/inertia Monte-Carlo. Small grids, no planner solve (the gradient and
sinusoid paths)."""

import csv

import numpy as np
import pytest

import ocp.tools.compare
from baselines import studies as thesis
from baselines.gradient import TABLE_2_1, run_gradient
from baselines.sinusoid import plan_sinusoid
from ocp.tools import studies
from ocp.cli import main
from ocp.model.rotations import euler_xyz_from_quat
from ocp.problem.scenario import load_scenario
from ocp.check.simulate import JointMotion, simulate
from ocp.check.verify import verify


@pytest.fixture(scope="module")
def planar():
    return load_scenario("planar3-flip")


@pytest.fixture(scope="module")
def offline(planar):
    return run_gradient(planar, TABLE_2_1)


@pytest.fixture(scope="module")
def sinusoid(planar):
    # Table 2.4's fixed motion (no amplitude search), joint 1 negated to turn toward +z; a 30 degree
    # turn (3 cycles) keeps the replays short.
    plan = plan_sinusoid(planar.robot, planar.limits, planar.initial_quaternion, planar.turn_axis_world,
                         np.radians(30.0), theta0=planar.joint_start, amplitudes=[-1.9971, 1.9971],
                         omega=2.0433, ratio=2.0)
    assert plan.params["cycles"] == 3
    return verify(plan, planar)


def test_amplitude_study_reproduces_fig_2_33(planar):
    grid = np.array([0.5, 1.0, 1.5, 1.9971, 2.0])
    lines = []
    sweep = thesis.amplitude_study(planar.robot, grid, ratio=2.0, progress=lines.append)
    turn = sweep.series["turn_per_cycle_rad"]
    assert turn[3] == pytest.approx(0.180, abs=0.002)  # Table 2.4 / Fig. 2.33
    assert np.all(np.diff(turn) > 0)
    assert len(lines) == len(grid) and lines[0].startswith("study amplitude: 1/5")


def test_delay_study_zero_delay_is_the_undelayed_replay(offline):
    sweep = studies.delay_study(offline, [0.0, 0.3])
    plain = simulate(offline.robot, JointMotion.from_samples(offline.t, offline.theta, offline.dtheta),
                     offline.initial_quaternion, t_eval=offline.t)
    psi_plain = euler_xyz_from_quat(plain.quaternion)[-1, 2]
    psi = sweep.series["final_psi_rad"]
    assert abs(psi[0] - psi_plain) < 1e-9
    assert abs(psi[1] - psi[0]) > 1e-3  # Fig. 2.14: the delay changes the final yaw
    assert sweep.meta["psi_undelayed_rad"] == pytest.approx(psi_plain, abs=1e-12)


def test_delayed_motion_keeps_both_joint_paths(offline):
    # Delay longer than the profile itself: joint 2's whole profile runs after joint 1 has stopped,
    # so the final shape is still the undelayed one and the replay ends at T + d.
    q_end, psi = studies.delayed_final_attitude(offline, offline.duration + 0.5, joint=2)
    assert np.isfinite(psi) and abs(np.linalg.norm(q_end) - 1.0) < 1e-12
    with pytest.raises(ocp.InputError):
        studies.delayed_final_attitude(offline, 0.1, joint=3)
    with pytest.raises(ocp.InputError):
        studies.delayed_final_attitude(offline, -0.1)


def test_initial_offset_adaptive_beats_offline_at_one_rad(planar, offline):
    sweep = thesis.initial_offset_study(planar, [0.0, 1.0], params=TABLE_2_1, seed=0,
                                         replays={"gradient": offline})
    s = sweep.series
    # Fig. 2.27: with a 1 rad offset the open-loop rates end far off, the adaptive method recovers.
    assert s["adaptive"][1] < s["offline"][1] - 0.5
    # Replaying the gradient samples with the independent simulator agrees with the method's own
    # Euler-integrated replay (within its O(dt) integration error).
    assert s["gradient"] == pytest.approx(s["offline"], abs=0.01)


def test_perturbed_robot_stays_physical(planar):
    rng = np.random.default_rng(3)
    robot, factors = studies.perturbed_robot(planar.robot, rng, 0.05)
    assert factors.shape == (planar.robot.n_links, 2) and np.all(np.abs(factors - 1) <= 0.05)
    for link, nominal, f in zip(robot.links, planar.robot.links, factors):
        assert link.mass == pytest.approx(nominal.mass * f[0], rel=1e-15)
        # the whole tensor scaled: positive definite, principal axes and moment ratios kept (so the
        # triangle inequality holds exactly when it held; planar3's rotor-loaded link 3 breaks it)
        np.testing.assert_allclose(link.inertia, nominal.inertia * f[1], rtol=1e-15)
        assert np.linalg.eigvalsh(link.inertia).min() > 0
    assert robot.joints == planar.robot.joints


def test_parameters_study_exact_at_zero_and_spread_at_five_percent(planar, sinusoid):
    exact = studies.parameters_study(planar, {"sinusoid": sinusoid}, relative_error=0.0, samples=2, seed=0)
    own = sinusoid.verification.attitude_error_deg
    assert exact.nominal["sinusoid"] == pytest.approx(own, abs=1e-9)
    np.testing.assert_allclose(exact.errors["sinusoid"], own, atol=1e-9)
    lines = []
    noisy = studies.parameters_study(planar, {"sinusoid": sinusoid}, relative_error=0.05, samples=4, seed=1,
                                     progress=lines.append)
    assert np.ptp(noisy.errors["sinusoid"]) > 1e-3
    assert len(lines) == 4 and lines[-1].startswith("study parameters: 4/4")
    again = studies.parameters_study(planar, {"sinusoid": sinusoid}, relative_error=0.05, samples=4, seed=1)
    np.testing.assert_array_equal(again.errors["sinusoid"], noisy.errors["sinusoid"])  # seeded
    with pytest.raises(ocp.InputError):
        studies.parameters_study(planar, {"sinusoid": sinusoid}, relative_error=1.5)


def _rows(path):
    with path.open(newline="") as fh:
        return list(csv.reader(fh))


def test_cli_studies_write_csv_and_png(tmp_path, planar, offline, sinusoid, monkeypatch, capsys):
    # The nominal plans come from run_method; hand it the fixtures instead of planning again
    # (the "ocp" slot gets the gradient run: the CLI's plumbing is what is tested here).
    plans = {"ocp": offline, "gradient": offline, "sinusoid": sinusoid}
    monkeypatch.setattr(ocp.tools.compare, "run_method", lambda problem, method, seed=0, progress=None: plans[method])
    out = tmp_path / "studies"
    assert main(["study", "amplitude", "--points", "3", "--range", "1.9,2.0", "--out", str(out)]) == 0
    assert main(["study", "delay", "--points", "2", "--range", "0,0.2", "--out", str(out)]) == 0
    assert main(["study", "initial-offset", "--points", "1", "--range", "1,1", "--out", str(out)]) == 0
    assert main(["study", "parameters", "--methods", "sinusoid", "--samples", "3", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "study delay: 2/2" in captured.err and "90th percentile" in captured.out
    for stem in ("amplitude", "delay_gradient", "initial_offset", "parameters"):
        assert (out / f"{stem}.png").stat().st_size > 1000
    assert _rows(out / "amplitude.csv")[0] == ["amplitude_rad", "turn_per_cycle_rad", "signed_turn_rad"]
    assert len(_rows(out / "delay_gradient.csv")) == 3
    assert _rows(out / "initial_offset.csv")[0] == ["psi_offset_rad", "offline", "adaptive", "ocp"]
    rows = _rows(out / "parameters.csv")
    assert rows[0] == ["sample", "method", "error_deg"] and len(rows) == 4
    assert (out / "parameters_summary.csv").is_file()
    # the pages: the study's figure embedded, its table, the nominal plans animated
    for stem, views in (("delay_gradient", 1), ("initial_offset", 1), ("parameters", 1)):
        page = (out / f"{stem}.html").read_text()
        assert page.count('class="view" id="view-') == views and "data:image/png;base64," in page, stem
    assert "<td>sinusoid</td>" in (out / "parameters.html").read_text()


@pytest.mark.parametrize("args, needle", [
    (["study", "delay", "--points", "0"], "--points"),
    (["study", "delay", "--range", "0.5,0.1"], "--range"),
    (["study", "delay", "--range=-1,0"], "delays must be >= 0"),
    (["study", "delay", "--method", "sinusoid"], "invalid choice"),
    (["study", "parameters", "--error", "150"], "--error"),
    (["study", "parameters", "--samples", "0"], "--samples"),
    (["study", "parameters", "--methods", "ocp,nosuch"], "nosuch"),
    (["study", "amplitude", "--scenario", "nosuchscenario"], "unknown scenario"),
    (["study", "amplitude", "--seed", "1"], "unrecognized"),
    (["study"], "required"),
])
def test_study_bad_options_exit_2_with_one_line(args, needle, tmp_path, capsys):
    assert main([*args, "--out", str(tmp_path / "o")] if args != ["study"] else args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "o").exists()


def test_study_out_must_be_a_directory(tmp_path, capsys):
    path = tmp_path / "file.txt"
    path.write_text("x")
    assert main(["study", "amplitude", "--points", "2", "--out", str(path)]) == 2
    assert "not a directory" in capsys.readouterr().err
