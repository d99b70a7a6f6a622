"""Closed-loop execution: re-plans that change nothing on an exact model, help on a wrong one.

The references here do not share the tracker's loop: the open-loop replay of the same rows by the
independent simulator (its other integrator, DOP853), CasADi's own AD of the re-plan NLP, and the
rows' linear-rate algebra.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

import ocp
from ocp.cli import main
from ocp.model.perturb import link_size, perturbed_robot
from ocp.model.rotations import attitude_error_deg
from ocp.execute.replan import ReplanSettings, _ClassSolver, horizon_mesh
from ocp.problem.scenario import load_scenario
from ocp.check.simulate import JointMotion, simulate
from ocp.solver.solve import SolverSettings, solve
from ocp.execute.track import TrackSettings, plan_rows, read_plan, replan_schedule, track

TURN60 = 'robot = "planar3"\ninitial_attitude = [0, 0, 0]\ntarget_attitude = [0, 0, 60]\njoint_start = [0, 0]\n'


@pytest.fixture(scope="module")
def flip_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("flip")
    assert main(["solve", "planar3-flip", "--no-plots", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def turn_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("turn60")
    (root / "turn60.toml").write_text(TURN60, encoding="utf-8")
    assert main(["solve", str(root / "turn60.toml"), "--no-plots", "--out", str(root / "plan")]) == 0
    return root / "plan"


def _rows_of(run) -> tuple[np.ndarray, ...]:
    return run.t, run.theta, run.dtheta


def test_nominal_plant_without_delay_reproduces_the_open_loop_result(flip_dir):
    problem, rows, per = read_plan(flip_dir)
    # the nominal model throughout: the predictions are then the independent simulator's, exactly what the
    # nominal plant does (the online fit predicts with its own fourth-order integrator, 1e-6 deg off)
    run = track(problem, rows, TrackSettings(plant="nominal", estimate=False), samples_per_interval=per)
    fitted = track(problem, rows, TrackSettings(plant="nominal"), samples_per_interval=per)
    assert abs(fitted.final_error_deg - run.final_error_deg) < 1e-5 and fitted.final_shape_error < 1e-6
    assert np.max(np.abs(fitted.estimated_factors - 1.0)) < 1e-3   # nothing to learn on the model itself
    # every re-plan lands the (exact) model on the target, or the plan is kept: the one near the end
    # (4 intervals) that stops at its iteration cap gives a best-effort plan predicted to end 8e-5 deg
    # off, where the plan followed ends 1e-6 deg off
    assert len(run.replans) >= 25 and all((r["success"] and r["landed"]) or r["kept_plan"] for r in run.replans)
    assert all(r["replan_end_deg"] <= r["plan_end_deg"] for r in run.replans if not r["kept_plan"])
    # so the end attitude moves by < 1e-4 deg, and the closed loop ends no further off than the open loop
    assert float(attitude_error_deg(run.quaternion[-1], run.open_loop_quaternion[-1])) < 1e-4
    assert abs(run.final_error_deg - run.open_loop_error_deg) < 1e-4
    assert run.final_error_deg <= run.open_loop_error_deg + 1e-6
    assert run.final_error_deg < 1e-3 and run.final_shape_error < 1e-6
    # on the nominal plant the prediction is what happens: the last re-plan's says where the run ends
    last = run.replans[-1]
    predicted = last["plan_end_deg"] if last["kept_plan"] else last["replan_end_deg"]
    assert run.end_error_deg == pytest.approx(predicted, abs=1e-8)
    # the re-plans keep to the plan (Bellman: the tail of the plan is the re-plan's optimum)
    assert np.max(np.abs(run.theta - rows.theta)) < 1e-3
    # the executed rows are what a velocity-controlled motor does, and their attitude is what the
    # independent simulator's other integrator makes of them on the plant
    t, theta, dtheta = _rows_of(run)
    h = np.diff(t)[:, None]
    assert np.max(np.abs(theta[1:] - theta[:-1] - 0.5 * h * (dtheta[1:] + dtheta[:-1]))) < 1e-10
    again = simulate(run.robot, JointMotion.from_linear_rates(t, dtheta, theta[0]), problem.initial_quaternion,
                     t_eval=t[[0, -1]], method="dop853")
    assert float(attitude_error_deg(again.final_quaternion, run.quaternion[-1])) < 1e-6
    stats = run.replan_stats()
    assert stats["median_iterations"] <= 5     # warm-started from the plan being followed


def test_tracking_a_gradient_baseline_plan_is_no_worse_than_open_loop(tmp_path):
    """The thesis's gradient method does not end in its start shape, so the re-plans (which do) cannot
    land: their best-effort plans would bring the joints home and un-turn the body (measured before the
    plan was kept: 180.0 deg off where the plan ends 170.3 deg off, after its first second). They fail
    or are predicted worse, the plan is kept, and the closed loop is its open-loop replay."""
    from dataclasses import replace

    from baselines import gradient
    from ocp.check.verify import verify
    from ocp.plan.io import write_result

    scenario = load_scenario("planar3-flip")
    params = replace(gradient.default_params(scenario), t_cap=1.0)     # the first second: a cheap plan
    write_result(tmp_path / "gradient", verify(gradient.run_gradient(scenario, params), scenario))
    problem, rows, per = read_plan(tmp_path / "gradient")
    assert problem.name == "planar3-flip" and np.array_equal(problem.joint_start, scenario.joint_start)
    run = track(problem, rows, TrackSettings(plant="nominal"), samples_per_interval=per)
    stats = run.replan_stats()
    assert stats["count"] == 9 and stats["kept_plan"] == 9 and stats["worse"] >= 1
    assert run.open_loop_error_deg > 100.0
    assert run.final_error_deg <= run.open_loop_error_deg + 1e-6
    assert float(attitude_error_deg(run.quaternion[-1], run.open_loop_quaternion[-1])) < 1e-6


def test_perturbed_plant_closes_the_loop_better_than_open_loop(turn_dir):
    problem, rows, per = read_plan(turn_dir)
    settings = TrackSettings(plant="perturbed", perturb=0.05, cm_error=0.0, delay_s=0.008, seed=0)
    run = track(problem, rows, settings, samples_per_interval=per)
    assert run.open_loop_error_deg > 1.0              # seeded: +-5 % mass and inertia errors, 2.5 deg open loop
    assert run.end_error_deg < 0.25 * run.open_loop_error_deg
    # the plant really is another robot, and the open loop is the plain replay of the rows on it
    assert run.robot != problem.robot
    replay = simulate(run.robot, JointMotion.from_linear_rates(rows.t, rows.dtheta, rows.theta[0]),
                      problem.initial_quaternion, t_eval=rows.t[[0, -1]], method="dop853")
    assert abs(float(attitude_error_deg(replay.final_quaternion, problem.target_quaternion))
               - run.open_loop_error_deg) < 1e-6
    # the delay: every switch one tick after its measurement
    assert all(r["switch_tick"] == r["tick"] + 1 for r in run.replans)


def test_corrections_after_the_end_bring_the_error_under_the_tolerance(turn_dir):
    problem, rows, per = read_plan(turn_dir)
    # the nominal model throughout (with the online fit this turn ends 0.0024 deg off: nothing to correct)
    settings = TrackSettings(plant="perturbed", perturb=0.05, cm_error=0.0, seed=0, corrections=2,
                             correct_above_deg=0.02, estimate=False)
    run = track(problem, rows, settings, samples_per_interval=per)
    assert len(run.corrections) == 1 and run.corrections[0]["success"]
    assert run.corrections[0]["error_before_deg"] == pytest.approx(run.end_error_deg, abs=1e-9)
    # played open loop on the same wrong model: its error is that model error on a small turn
    assert run.final_error_deg < 0.02 < 0.1 < run.end_error_deg
    assert run.overrun_s == pytest.approx(sum(c["duration_s"] for c in run.corrections))
    assert len(run.t) == rows.end + 1 + round(run.overrun_s * rows.rate_hz)


def test_mujoco_plant_nominal_closed_loop(turn_dir):
    pytest.importorskip("mujoco")
    from ocp.model.inverse_dynamics import inverse_dynamics
    from ocp.model.mjcf import MujocoPlant

    problem, rows, per = read_plan(turn_dir)
    # the servo gains come from MuJoCo's base-free joint inertia, which is our model's
    plant = MujocoPlant(problem.robot)
    theta = np.array([0.7, -1.2])
    plant.reset([1.0, 0, 0, 0], theta)
    ours = np.asarray(inverse_dynamics(problem.robot).mass_matrix(theta))
    np.testing.assert_allclose(plant.joint_inertia(), ours, rtol=1e-10, atol=0)
    run = track(problem, rows, TrackSettings(plant="mujoco", bandwidth_hz=20.0), samples_per_interval=per)
    assert run.final_error_deg <= 0.05 and run.open_loop_error_deg <= 0.05
    # the servos follow: the executed joints stay near the plan, and end at rest in the start shape
    assert np.max(np.abs(run.theta - run.executed_plan.theta[:len(run.theta)])) < 0.05
    assert run.final_shape_error < 1e-3


def test_replan_derivatives_equal_casadi_ad():
    """The assembled re-plan NLP (interval lengths as its parameter), hard and best effort, against CasADi's
    AD of the same NLP, at a random point."""
    problem = load_scenario("planar3-flip")
    rng = np.random.default_rng(7)
    for soft in (False, True):
        ours = _ClassSolver(problem, 5, ReplanSettings(compile="never"), soft=soft)
        ref = _ClassSolver(problem, 5, ReplanSettings(derivatives="casadi"), soft=soft)
        w = rng.uniform(-0.8, 0.8, ours.layout.size)
        h = np.array([0.008, 0.032, 0.032, 0.024, 0.032])
        lam = rng.normal(size=ours.lbg.size)
        j_ours = np.asarray(ca.DM(ours.solver.get_function("nlp_jac_g")(w, h)[1]))
        j_ref = np.asarray(ca.DM(ref.solver.get_function("nlp_jac_g")(w, h)[1]))
        h_ours = np.triu(np.asarray(ca.DM(ours.solver.get_function("nlp_hess_l")(w, h, 0.7, lam))))
        h_ref = np.triu(np.asarray(ca.DM(ref.solver.get_function("nlp_hess_l")(w, h, 0.7, lam))))
        np.testing.assert_allclose(j_ours, j_ref, rtol=0, atol=1e-12 * np.abs(j_ref).max())
        np.testing.assert_allclose(h_ours, h_ref, rtol=0, atol=1e-12 * np.abs(h_ref).max())


def test_replan_mesh_and_schedule():
    settings = ReplanSettings(samples_per_interval=4)
    mesh = horizon_mesh(13, 42, settings)
    assert mesh.sum() == 29 and mesh[0] == 3 and np.all(mesh[1:-1] == 4) and mesh[-1] == 2   # boundaries at 16, 20, ..
    # counted back from the end: the last switch leaves 12 ticks, every 12 ticks before it
    schedule = replan_schedule(100, 12, 1, 12)
    assert schedule[-1] == (87, 88) and all(b - a == 12 for (a, _), (b, _) in zip(schedule, schedule[1:]))
    assert schedule[0][0] >= 12


def test_plan_rows_refuse_a_plan_not_made_for_linear_rates(tmp_path):
    problem = load_scenario("planar3-flip")
    plain = solve(problem, SolverSettings(nodes=40, controller_exact=False, interpolation="cubic"))
    with pytest.raises(ocp.InputError, match="interpolation"):
        plan_rows(plain.trajectory)


def test_cm_errors_move_the_cm_not_the_joints():
    robot = ocp.load_robot("planar3")
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    plain, f0 = perturbed_robot(robot, rng_a, 0.05)
    moved, f1 = perturbed_robot(robot, rng_b, 0.05, cm_error=0.05)
    np.testing.assert_array_equal(f0[:, :2], f1[:, :2])        # same mass and inertia draws
    assert np.all(f0[:, 2:] == 0) and np.all(np.abs(f1[:, 2:]) <= 0.05 * np.array(
        [link_size(robot, i) for i in range(robot.n_links)])[:, None] + 1e-15)
    for k, (a, b) in enumerate(zip(robot.joints, moved.joints)):
        np.testing.assert_allclose(b.at_parent, a.at_parent - f1[a.parent, 2:], atol=1e-15)
        np.testing.assert_allclose(b.at_child, a.at_child - f1[a.child, 2:], atol=1e-15)
    # the joints stay where they are on each body: the vector between a link's two joints is unchanged
    mid = 1
    before = robot.joints[1].at_parent - robot.joints[0].at_child
    after = moved.joints[1].at_parent - moved.joints[0].at_child
    assert robot.joints[0].child == mid == robot.joints[1].parent
    np.testing.assert_allclose(after, before, atol=1e-15)


def test_track_cli_writes_the_run(turn_dir, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["track", str(turn_dir), "--plant", "perturbed", "--perturb", "5%", "--cm-error", "0", "--delay",
                 "0.008", "--replan-hz", "10", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["success"] is True       # 0.0024 deg at the plan's end, with the online fit
    info = summary["track"]
    assert info["estimate"] is True and len(info["estimated_factors"]["mass_factor"]) == 3
    assert info["plant"] == "perturbed" and info["replans"]["count"] == 12
    assert info["final_attitude_error_deg"] < 0.25 * info["open_loop_attitude_error_deg"]
    assert info["model_errors"]["mass_factor"] and (out / "tracking.png").stat().st_size > 10_000
    header = (out / "replans.csv").read_text().splitlines()[0]
    assert header.startswith("tick,switch_tick,time_s,drift_deg,residual_deg") and \
        header.endswith("plan_end_deg,replan_end_deg,kept_plan")
    text = capsys.readouterr().out
    assert "re-plans: 12 at 10 Hz" in text and "open loop" in text and "model fit: mass factors" in text
    # the nominal model throughout misses: 0.39 deg
    code = main(["track", str(turn_dir), "--plant", "perturbed", "--delay", "0.008", "--no-estimate", "--no-plots",
                 "--out", str(tmp_path / "nominal")])
    summary = json.loads((tmp_path / "nominal" / "summary.json").read_text())
    assert code == 1 and summary["success"] is False and summary["track"]["estimate"] is False
    assert summary["track"]["final_attitude_error_deg"] > 0.1


@pytest.mark.parametrize("args, needle", [
    (["--delay", "-1"], "--delay"),
    (["--delay", "0.2"], "--delay: a delay of 0.2 s must be shorter than the re-plan period"),
    (["--plant", "rigid"], "invalid choice"),
    (["--perturb", "120"], "--perturb"),
    (["--replan-hz", "-3"], "--replan-hz"),
])
def test_track_bad_input_exits_2(turn_dir, args, needle, tmp_path, capsys):
    code = main(["track", str(turn_dir), *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err


def test_track_refuses_what_it_cannot_follow(turn_dir, tmp_path, capsys):
    assert main(["track", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 2
    assert "no such plan directory" in capsys.readouterr().err
    assert main(["track", str(turn_dir), "--out", str(turn_dir)]) == 2
    assert "own directory" in capsys.readouterr().err
    unaligned = tmp_path / "unaligned"
    assert main(["solve", str(turn_dir.parent / "turn60.toml"), "--no-controller-exact", "--interpolation", "cubic",
                 "--no-plots", "--out", str(unaligned)]) == 0
    capsys.readouterr()
    assert main(["track", str(unaligned), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interpolation" in err[0] and "--interpolation linear" in err[0]


def test_robustness_study_open_and_closed_loop(turn_dir, tmp_path):
    from ocp.tools import studies
    from ocp.plan.io import read_trajectory

    problem, rows, per = read_plan(turn_dir)
    traj = read_trajectory(turn_dir / "trajectory.csv")
    summary = json.loads((turn_dir / "summary.json").read_text())
    plan = ocp.Result(method="ocp", robot=problem.robot, trajectory=traj,
                      initial_quaternion=problem.initial_quaternion,
                      target_quaternion=problem.target_quaternion, converged=True, status="file", message="",
                      limits=problem.limits, params=summary["params"])
    study = studies.robustness_study(problem, plan, 0.05, 0.0, samples=2, seed=0, closed_loop=True, delay_s=0.008)
    assert set(study.errors) == {"open loop", "closed loop"} and study.factors.shape == (2, 3, 5)
    # sample k plays on the k-th robot drawn from the seed, as perturbed_robot draws them
    rng = np.random.default_rng(0)
    for k in range(2):
        robot, f = perturbed_robot(problem.robot, rng, 0.05, cm_error=0.0)
        np.testing.assert_array_equal(f, study.factors[k])
        replay = simulate(robot, JointMotion.from_linear_rates(rows.t, rows.dtheta, rows.theta[0]),
                          problem.initial_quaternion, t_eval=rows.t[[0, -1]])
        assert study.errors["open loop"][k] == pytest.approx(
            float(attitude_error_deg(replay.final_quaternion, problem.target_quaternion)), abs=1e-9)
    assert np.all(study.errors["closed loop"] < study.errors["open loop"])
    assert study.replan_times_s.size == int(study.replans.sum()) > 0
    files = studies.write_robustness(study, tmp_path)
    lines = files[1].read_text().splitlines()
    assert lines[0].startswith("loop,median_error_deg,p90_error_deg") and len(lines) == 3
    assert files[2].stat().st_size > 10_000


@pytest.mark.parametrize("args, needle", [
    (["--samples", "0"], "--samples"),
    (["--corrections", "2"], "--corrections goes with --closed-loop"),
    (["--delay", "0.5", "--closed-loop"], "--delay"),
])
def test_robustness_study_bad_input_exits_2(args, needle, tmp_path, capsys):
    code = main(["study", "robustness", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err


def test_track_states_the_executed_clearance_and_fails_a_collision(tmp_path):
    """The re-plans carry no collision rows, so the executed motion's clearance is checked on the plant's
    robot: planar3's time-optimal 60 deg turn folds link 3 over link 1, and played on the same robot
    with capsules on both it collides; the plan solved with the capsules keeps its 5 mm."""
    from ocp.execute.track import write_track
    from ocp.model.collision import min_clearance
    from ocp.model.tree import Capsule, Link, Robot
    from ocp.model.rotations import quat_from_euler_xyz

    base = ocp.load_robot("planar3")
    cap = Capsule(np.array([-0.05, 0.0, 0.0]), np.array([0.05, 0.0, 0.0]), 0.01)
    links = tuple(Link(lk.name, lk.mass, lk.inertia, () if i == 1 else (cap,), lk.merged, lk.reflected_rotor_inertia)
                  for i, lk in enumerate(base.links))
    robot = Robot("planar3-capsules", links, base.joints, base.description)
    problem = load_scenario("planar3-flip").replace(target_quaternion=quat_from_euler_xyz([0, 0, np.radians(60)]))
    free = solve(problem, SolverSettings())
    caps = problem.replace(robot=robot)
    run = track(caps, plan_rows(free.trajectory), TrackSettings(plant="nominal"),
                samples_per_interval=int(free.params.get("samples_per_interval") or 4))
    independent = min_clearance(robot, run.t, run.theta, run.dtheta)
    assert run.clearance.min_clearance_m == pytest.approx(independent.min_clearance_m, abs=1e-12)
    assert run.clearance.min_clearance_m < -0.01
    summary, _ = write_track(tmp_path / "free", caps, run)
    assert summary["success"] is False and "came within" in summary["message"]
    assert summary["track"]["min_clearance_m"] < -0.01 and summary["track"]["clearance_margin_m"] == caps.collision_margin
    kept = solve(caps, SolverSettings())
    assert kept.success
    again = track(caps, plan_rows(kept.trajectory), TrackSettings(plant="nominal"),
                  samples_per_interval=int(kept.params.get("samples_per_interval") or 4))
    assert again.clearance.min_clearance_m >= caps.collision_margin - 1e-4
    summary, _ = write_track(tmp_path / "kept", caps, again)
    assert summary["success"] is True
