"""Falling robots: angular momentum, a landing shape, a deadline.

Tolerances: the momentum the replay sums from the link velocities stays the asked one to 1e-9
relative (the simulator integrates at rtol 1e-11); a still robot spins as a rigid body, checked
against the locked inertia summed link by link here (1e-9 rad over 2 s); the zero-momentum plan is
the committed planar3-flip plan to 1e-6 (the committed file was written on another machine: the
bits differ at 1e-8); deadlines are met to the sample.
"""

from __future__ import annotations

import json
from pathlib import Path
import math

import numpy as np
import pytest

import ocp
from ocp.check.simulate import JointMotion, simulate
from ocp.cli import main
from ocp.errors import InputError
from ocp.model.dynamics import momentum_model
from ocp.model.rotations import attitude_error_deg, quat_to_matrix
from ocp.plan.io import read_trajectory
from ocp.problem.scenario import parse_scenario

SPIN = 0.002   # N m s about z: planar3's straight shape then turns at 0.29 rad/s (A_zz = 6.9e-3 kg m^2)


def _solved(tmp_path: Path, text: str, code: int = 0) -> tuple[dict, Path]:
    """``reorient solve`` of the scenario ``text`` (written to a file), asserting its exit code; the
    summary and the plan directory."""
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "plan"
    assert main(["solve", str(path), "--no-plots", "--out", str(out)]) == code
    return json.loads((out / "summary.json").read_text()), out


def _locked_inertia(robot, theta) -> np.ndarray:
    """``sum_i R_i I_i R_i^T + m_i (|rho_i|^2 1 - rho_i rho_i^T)`` (body frame), from the link kinematics."""
    model = momentum_model(robot)
    rot = np.asarray(model.rotations(theta))
    rho = np.asarray(model.positions(theta))
    total = np.zeros((3, 3))
    for i, link in enumerate(robot.links):
        r = rot[:, 3 * i:3 * i + 3]
        total += r @ link.inertia @ r.T + link.mass * (rho[:, i] @ rho[:, i] * np.eye(3) - np.outer(rho[:, i], rho[:, i]))
    return total


def _still(theta, duration: float = 2.0, samples: int = 5) -> JointMotion:
    t = np.linspace(0.0, duration, samples)
    return JointMotion.from_samples(t, np.tile(theta, (samples, 1)), np.zeros((samples, len(theta))))


def test_still_joints_spin_about_a_principal_axis_at_momentum_over_inertia():
    # planar3-ideal is exactly planar: z is a principal axis of every shape, so the body turns about z
    # at L_z / A_zz, a closed form
    robot = ocp.load_robot("planar3-ideal")
    theta = np.array([0.4, -1.1])
    a_zz = _locked_inertia(robot, theta)[2, 2]
    momentum = np.array([0.0, 0.0, SPIN])
    t = np.linspace(0.0, 2.0, 9)
    sim = simulate(robot, _still(theta), [1.0, 0.0, 0.0, 0.0], t_eval=t, momentum=momentum)
    angle = SPIN / a_zz * t
    expected = np.column_stack([np.cos(angle / 2), np.zeros_like(t), np.zeros_like(t), np.sin(angle / 2)])
    assert np.max(np.radians(attitude_error_deg(sim.quaternion, expected))) <= 1e-9
    assert np.allclose(sim.omega_world[:, 2], SPIN / a_zz, rtol=1e-12, atol=0)


def test_still_joints_tumble_as_a_rigid_body():
    # spatial4 in a folded shape, momentum off every principal axis: w1 = A^-1 R1^T L at the start
    # and, along the tumble, the momentum and the rigid body's energy 1/2 w . L stay what they were
    robot = ocp.load_robot("spatial4")
    theta = np.array([math.pi / 2, 0.3, math.pi / 2])
    momentum = np.array([0.03, -0.02, 0.05])
    q0 = np.array([math.cos(0.3), math.sin(0.3) * 0.6, 0.0, math.sin(0.3) * 0.8])
    sim = simulate(robot, _still(theta, 3.0), q0, t_eval=np.linspace(0.0, 3.0, 301), momentum=momentum)
    inertia = _locked_inertia(robot, theta)
    r0 = quat_to_matrix(q0)
    assert np.allclose(sim.omega_world[0], r0 @ np.linalg.solve(inertia, r0.T @ momentum), rtol=1e-12, atol=1e-14)
    assert np.max(np.linalg.norm(sim.angular_momentum - momentum, axis=1)) <= 1e-12 * np.linalg.norm(momentum)
    energy = 0.5 * sim.omega_world @ momentum
    assert np.ptp(energy) <= 1e-9 * energy[0]
    assert np.max(np.abs(np.degrees(sim.euler_xyz[-1] - sim.euler_xyz[0]))) > 10   # it does tumble


SPIN_SCENARIO = f"""
robot = "planar3"
initial_attitude = [0, 0, 0]
target_attitude = [0, 0, 180]
initial_momentum = [0, 0, {SPIN}]
"""


@pytest.fixture(scope="module")
def spin(tmp_path_factory):
    """The built-in planar3-spin: SPIN_SCENARIO, with a description."""
    out = tmp_path_factory.mktemp("spin")
    code = main(["solve", "planar3-spin", "--no-plots", "--out", str(out / "plan")])
    return code, out / "plan", json.loads((out / "plan" / "summary.json").read_text())


def test_the_builtin_falls_are_the_requests_tested_here():
    spin, ours = ocp.load_scenario("planar3-spin"), parse_scenario(SPIN_SCENARIO)
    assert spin.initial_momentum.tolist() == [0.0, 0.0, SPIN] and spin.deadline is None
    for name in ("initial_quaternion", "target_quaternion", "joint_start"):
        assert np.array_equal(getattr(spin, name), getattr(ours, name)), name
    drop = ocp.load_scenario("planar3-drop")
    # 45 m: 3.029 s of fall, 1 % more than the 3.000 s time-optimal flip (44.1 m)
    assert drop.deadline.drop_height == 45.0 and drop.deadline.seconds == pytest.approx(math.sqrt(90 / 9.81), rel=1e-15)
    assert drop.deadline.height_for(3.0) == pytest.approx(44.145, abs=1e-9) and not drop.drifts


def test_a_flip_with_spin_is_verified_and_conserves_momentum(spin):
    code, out, summary = spin
    assert code == 0 and summary["success"] is True
    assert summary["initial_momentum"] == [0.0, 0.0, SPIN]
    assert summary["problem"]["initial_momentum"] == [0.0, 0.0, SPIN]
    # the drift turns the body too: faster than the 3.0 s flip at zero momentum
    assert summary["duration"] < 2.9
    assert "no bound for drifting motion" in summary["lower_bound_note"]
    # replayed independently (DOP853): the momentum summed from the link velocities is the asked one
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    robot = ocp.load_robot("planar3")
    sim = simulate(robot, JointMotion.from_linear_rates(traj.t, traj.dtheta, traj.theta[0]), traj.quaternion[0],
                   t_eval=traj.t, method="dop853", momentum=[0.0, 0.0, SPIN])
    assert np.max(np.linalg.norm(sim.angular_momentum - [0.0, 0.0, SPIN], axis=1)) <= 1e-9 * SPIN
    assert summary["momentum_drift"] <= 1e-9 * SPIN
    assert attitude_error_deg(sim.final_quaternion, [0, 0, 0, 1]) <= 0.01
    # at rest at the end, the body keeps turning at A^-1 L of the straight shape
    a_zz = _locked_inertia(robot, traj.theta[-1])
    rate = np.linalg.solve(a_zz, quat_to_matrix(sim.final_quaternion).T @ [0.0, 0.0, SPIN])
    assert np.allclose(summary["final_body_rate_rad_s"], quat_to_matrix(sim.final_quaternion) @ rate, atol=1e-9)
    assert summary["final_body_rate_rad_s"][2] == pytest.approx(0.2885, abs=1e-3)
    assert summary["duration"] == pytest.approx(2.176, abs=0.005)   # measured: 2.1760 s (controller-exact)


def test_mujoco_replay_of_a_drifting_plan_keeps_the_momentum(spin):
    # MuJoCo integrates the free joint itself (RK4): the momentum its own mass matrix sums stays the asked one
    # after every step, to RK4's error (~h^3 here: 2.9e-8 relative at 0.5 ms, 1.9e-9 at 0.2 ms, 2.3e-10 at
    # 0.1 ms, the step taken), and the base ends where our plan says (measured 2.3e-5 deg)
    pytest.importorskip("mujoco")
    from ocp.model.mjcf import MujocoPlant, replay_samples

    class Recording(MujocoPlant):
        def step(self, tau):
            state = super().step(tau)
            self.momenta.append(self.angular_momentum())
            return state

    _, out, _ = spin
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    momentum = np.array([0.0, 0.0, SPIN])
    plant = Recording(ocp.load_robot("planar3"), 1e-4)
    plant.momenta = []
    trace = replay_samples(plant.robot, traj.t, traj.theta, traj.dtheta, traj.quaternion[0], plant=plant,
                           momentum=momentum)
    assert len(plant.momenta) >= traj.t[-1] / 1e-4
    assert np.max(np.linalg.norm(np.array(plant.momenta) - momentum, axis=1)) <= 1e-9 * SPIN
    assert attitude_error_deg(trace.quaternion[-1], traj.quaternion[-1]) <= 1e-3


def test_zero_momentum_reproduces_the_committed_flip(tmp_path):
    out = tmp_path / "flip"
    assert main(["solve", "planar3-flip", "--no-plots", "--out", str(out)]) == 0
    mine = read_trajectory(out / "trajectory.csv", n_joints=2)
    committed = read_trajectory(Path(__file__).parent.parent / "results/planar3-flip/ocp/trajectory.csv", n_joints=2)
    assert mine.t.shape == committed.t.shape and mine.t[-1] == committed.t[-1]
    for name in ("quaternion", "theta", "dtheta"):
        assert np.max(np.abs(getattr(mine, name) - getattr(committed, name))) <= 1e-6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["iterations"] == 98 and summary["initial_momentum"] == [0.0, 0.0, 0.0]
    assert summary["final_body_rate_rad_s"] == [0.0, 0.0, 0.0]


def test_mujoco_plant_keeps_the_momentum():
    pytest.importorskip("mujoco")
    from ocp.model.dynamics import base_angular_velocity
    from ocp.model.mjcf import MujocoPlant

    robot = ocp.load_robot("planar3")
    momentum = np.array([0.0005, -0.0003, SPIN])
    plant = MujocoPlant(robot, timestep=1e-4)
    state = plant.reset([1.0, 0.0, 0.0, 0.0], [0.3, -0.2], momentum=momentum)
    # its base rate is our map's A^-1 (B dtheta + R1^T L), from MuJoCo's own mass matrix
    assert np.allclose(plant.data.qvel[3:6], base_angular_velocity(robot, state.theta, state.dtheta, momentum),
                       rtol=1e-9)
    for k in range(5000):      # 0.5 s of joint torques
        plant.step(np.array([0.01 * math.sin(20 * k * 1e-4), -0.005]))
    assert np.linalg.norm(plant.angular_momentum() - momentum) <= 1e-9 * np.linalg.norm(momentum)


def test_momentum_errors_are_one_line(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(SPIN_SCENARIO.replace(f"[0, 0, {SPIN}]", "[0, 0.002]"), encoding="utf-8")
    with pytest.raises(InputError, match=r"initial_momentum: must be a list of 3 numbers"):
        parse_scenario(path.read_text(), source=str(path))
    assert main(["solve", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "initial_momentum" in err[0]


def test_thesis_methods_refuse_a_drifting_robot(tmp_path, capsys):
    path = tmp_path / "spin.toml"
    path.write_text(SPIN_SCENARIO, encoding="utf-8")
    assert main(["baseline", "gradient", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "initial_momentum" in err[0] and "zero-momentum" in err[0]
    assert main(["gait", str(path), "--no-plots", "--out", str(tmp_path / "gait")]) == 2
    capsys.readouterr()
    # compare refuses before any method runs (not after the planner's solve)
    assert main(["compare", str(path), "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "initial_momentum" in err[0] and "--methods ocp" in err[0]
    assert not (tmp_path / "cmp" / "ocp").exists()
    # reorient bound gives neither bound a number: both assume the body turns by its joints alone
    assert main(["bound", str(path), "--out", str(tmp_path / "bound")]) == 0
    printed = capsys.readouterr().out
    assert "T ~" not in printed and "T >=" not in printed and printed.count("no bound for drifting motion") == 2
    written = json.loads((tmp_path / "bound" / "bound.json").read_text())
    assert written["gait_estimate"]["applies"] is False and written["certified"]["applies"] is False
    from ocp.solver.bound import gait_estimate
    with pytest.raises(InputError, match="no bound for drifting motion"):
        gait_estimate(parse_scenario(SPIN_SCENARIO))


LAND_SCENARIO = """
robot = "planar3"
initial_attitude = [0, 0, 0]
target_attitude = [0, 0, 180]
joint_end = {j1 = 0.8, j2 = -1.2}
"""


@pytest.mark.parametrize("at_rest", [True, False])
def test_a_landing_shape_is_met(tmp_path, at_rest):
    path = tmp_path / "land.toml"
    path.write_text(LAND_SCENARIO + ("" if at_rest else "end_at_rest = false\n"), encoding="utf-8")
    problem = parse_scenario(path.read_text(), source=str(path))
    assert problem.joint_end.tolist() == [0.8, -1.2] and problem.end_at_rest is at_rest
    out = tmp_path / "plan"
    assert main(["solve", str(path), "--no-plots", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    # the end shape is the landing shape, the start shape the start (to the NLP's bounds: 1e-9 rad)
    assert np.max(np.abs(traj.theta[-1] - [0.8, -1.2])) <= 1e-9 and np.max(np.abs(traj.theta[0])) <= 1e-12
    assert summary["shape_error"] <= 1e-6 and summary["problem"]["joint_end"] == [0.8, -1.2]
    assert summary["lower_bound_s"] is None and "joint_end" in summary["lower_bound_note"]
    rates = np.abs(traj.dtheta[-1])
    if at_rest:
        assert np.max(rates) <= 1e-9
        assert summary["verification"]["final_joint_rate_rad_s"] <= 1e-9
    else:   # a landing leg arrives moving, here at the speed limit (7 rad/s)
        assert np.max(rates) > 1.0 and np.max(rates) <= 7.0 * (1 + 1e-6)
    # a plan that misses the landing shape fails its verification (checked against joint_end)
    from ocp.plan.plan import Plan
    from ocp.check.verify import verify

    plan = Plan.read(out)
    problem = plan.problem()
    assert problem.joint_end.tolist() == [0.8, -1.2] and problem.end_at_rest is at_rest
    moved = problem.replace(joint_end=np.array([0.8, -1.1]))
    from ocp.plan.result import Result
    result = Result(method="ocp", robot=plan.robot, trajectory=plan.trajectory, initial_quaternion=plan.initial_quaternion,
                    target_quaternion=plan.target_quaternion, converged=True, status="x", message="x",
                    limits=plan.limits)
    ver = verify(result, moved).verification
    assert not ver.success and ver.shape_error == pytest.approx(0.1, abs=1e-9)
    assert any("final shape off by 0.1 rad" in reason for reason in ver.reasons)


def test_landing_shape_errors_are_one_line(tmp_path):
    for text, match in [("joint_end = [0.8]", r"joint_end: must be a list of 2 angles"),
                        ("joint_end = {knee = 0.1}", r"joint_end.knee: unknown or locked joint"),
                        ("end_at_rest = 1", r"end_at_rest: must be true or false"),
                        ("joint_end = [3.0, 0]\njoint_limits = [[-1, 1], [-1, 1]]", r"joint_end: joint 1 ends at 3")]:
        with pytest.raises(InputError, match=match):
            parse_scenario(SPIN_SCENARIO + text, source="x.toml")


FLIP = """
robot = "planar3"
initial_attitude = [0, 0, 0]
target_attitude = [0, 0, 180]
"""


def test_ballistic_deadlines():
    from ocp.problem.deadline import Deadline

    assert Deadline.from_drop(47.0).seconds == pytest.approx(math.sqrt(2 * 47.0 / 9.81), rel=1e-15)
    # thrown up at 3 m/s from 2 m: up 0.31 s, then down 2.46 m
    jump = Deadline.from_drop(2.0, 9.81, 3.0)
    assert 3.0 * jump.seconds - 0.5 * 9.81 * jump.seconds ** 2 == pytest.approx(-2.0, abs=1e-12)
    assert jump.height_for(jump.seconds) == pytest.approx(2.0, abs=1e-12)
    assert Deadline.from_drop(0.0, 9.81, 2.0).seconds == pytest.approx(4.0 / 9.81, rel=1e-15)
    problem = parse_scenario(FLIP + "drop_height = 2.0\ngravity = 3.71\ninitial_vertical_velocity = 3.0\n")
    assert problem.deadline == Deadline.from_drop(2.0, 3.71, 3.0)
    assert problem.duration_bounds == (0.1, problem.deadline.seconds)


def test_a_deadline_is_met(tmp_path):
    summary, out = _solved(tmp_path, FLIP + "drop_height = 47.0\n")
    deadline = math.sqrt(2 * 47.0 / 9.81)
    assert summary["deadline_s"] == pytest.approx(deadline, rel=1e-15) and summary["drop_height_m"] == 47.0
    assert summary["deadline_met"] is True and "min_deadline_s" not in summary
    assert summary["duration"] <= deadline and summary["success"] is True
    traj = read_trajectory(out / "trajectory.csv", n_joints=2)
    assert traj.t[-1] <= deadline
    from ocp.plan.plan import Plan
    assert Plan.read(out).problem().deadline.seconds == pytest.approx(deadline, rel=1e-15)


def test_a_deadline_caps_another_objective(tmp_path):
    # energy falls as T grows, so the minimum-energy flip runs into the deadline: the plan ends on it
    # (4.000 s, measured), verified, after the time-optimal plan (3.000 s) showed it can be met
    summary, _ = _solved(tmp_path, FLIP + "objective = \"energy\"\ndeadline = 4.0\n")
    assert summary["deadline_s"] == 4.0 and summary["deadline_met"] is True and summary["success"] is True
    assert 4.0 - 1 / 125 <= summary["duration"] <= 4.0 * (1 + 1e-12)
    assert summary["params"]["deadline"]["plain"]["duration_s"] == pytest.approx(3.0, rel=0.02)
    assert summary["problem"]["objective"] == {"energy": 1.0} and summary["problem"]["deadline"]["seconds"] == 4.0


def test_a_drifting_plan_that_ends_early_reports_its_attitude_at_touchdown(tmp_path):
    # planar3-spin flips in 2.176 s; with 2.5 s to touchdown it turns on at about its final rate, 0.2885 rad/s
    # about z, for 0.324 s: ~5.4 deg past the target, which the summary reports next to the plan's 0 deg
    summary, out = _solved(tmp_path, SPIN_SCENARIO + "deadline = 2.5\n")
    assert summary["deadline_met"] is True and summary["attitude_error_deg"] <= 0.01
    span = 2.5 - summary["duration"]
    expected = math.degrees(np.linalg.norm(summary["final_body_rate_rad_s"]) * span)
    assert summary["touchdown_attitude_error_deg"] == pytest.approx(expected, rel=0.02)
    assert 4.0 < summary["touchdown_attitude_error_deg"] < 7.0
    from ocp.plan.plan import Plan
    problem = Plan.read(out).problem()
    assert problem.deadline.seconds == 2.5 and problem.drifts


def test_an_unreachable_deadline_gives_a_verified_best_effort(tmp_path):
    summary, out = _solved(tmp_path, FLIP + "deadline = 2.5\n", code=1)
    assert summary["deadline_s"] == 2.5 and summary["deadline_met"] is False and summary["best_effort"] is True
    # what would make it: the plain time-optimal flip (the committed plan: 3.000 s), and its fall
    plain = json.loads((Path(__file__).parent.parent / "results/planar3-flip/ocp/summary.json").read_text())["duration"]
    assert summary["min_deadline_s"] == pytest.approx(plain, rel=0.02)
    assert summary["min_drop_height_m"] == pytest.approx(0.5 * 9.81 * summary["min_deadline_s"] ** 2, rel=1e-12)
    # the best effort ends by the deadline, whole samples, as close to the target as it can (41.2 deg)
    assert summary["duration"] == pytest.approx(2.496, abs=1e-12)
    assert 30.0 < summary["attitude_error_deg"] < 50.0
    # verified: only the attitude fails, and the replay ends where the plan says it does
    ver = summary["verification"]
    assert len(ver["reasons"]) == 1 and ver["reasons"][0].startswith("final attitude off by")
    assert ver["replay_vs_plan_deg"] <= 0.01
    assert summary["shape_error"] <= 1e-6 and summary["max_limit_excess"] <= 1e-6
    assert summary["problem"]["objective"]["attitude"] > 0 and summary["problem"]["duration"] == summary["duration"]


@pytest.mark.parametrize("text,field,words", [
    ("deadline = 2.0\ndrop_height = 5.0", "drop_height", "not both"),
    ("drop_height = -1.0", "drop_height", "must be a height >= 0 m"),
    ("deadline = -0.5", "deadline", "must be a positive number of seconds"),
    ("deadline = 0", "deadline", "must be a positive number of seconds"),
    ("drop_height = 2.0\ngravity = 0", "gravity", "must be > 0 m/s^2"),
    ("drop_height = 2.0\ngravity = -9.81", "gravity", "must be > 0 m/s^2"),
    ("gravity = 9.81", "gravity", "needs drop_height (m) or deadline (s)"),
    ("drop_height = 0.0", "drop_height", "takes no time"),
    ("deadline = 0.05", "duration", "not before the deadline"),
    ("deadline = 1.0\nduration = 2.0\nobjective = \"energy\"", "duration", "ends after the deadline"),
    ("initial_momentum = [1, 2, 3, 4]", "initial_momentum", "must be a list of 3 numbers"),
])
def test_fall_errors_are_one_line(tmp_path, capsys, text, field, words):
    path = tmp_path / "bad.toml"
    path.write_text(FLIP + text + "\n", encoding="utf-8")
    with pytest.raises(InputError) as info:
        parse_scenario(path.read_text(), source=str(path))
    assert info.value.field == field and words in info.value.detail
    assert main(["solve", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and words in err[0]


def test_height_grid_and_its_errors():
    from ocp.tools.falls import height_grid

    assert height_grid("44:45:1").tolist() == [44.0, 45.0]
    assert height_grid("0.5:1.1:0.2").tolist() == [0.5, 0.7, 0.9, 1.1]
    for text in ("1:2", "a:2:1", "0:2:1", "3:2:1", "1:2:0"):
        with pytest.raises(InputError) as info:
            height_grid(text)
        assert info.value.field == "heights"


def test_fall_sweeps_the_drop_height(tmp_path):
    import csv

    out = tmp_path / "fall"
    assert main(["fall", "planar3-drop", "--heights", "44:45:1", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "fall.csv").open(encoding="utf-8")))
    assert [float(r["height_m"]) for r in rows] == [44.0, 45.0]
    low, high = rows
    # 44 m falls for 2.9951 s, 5 ms short of the 3.000 s flip: the best effort at 2.992 s (whole 125 Hz
    # samples, kept exactly by the controller-exact mesh: 187 intervals of 2) misses by a fiftieth of a degree
    # (measured 0.022 deg); 45 m is made by the time-optimal plan
    assert float(low["deadline_s"]) == pytest.approx(math.sqrt(88 / 9.81), rel=1e-9)
    assert low["best_effort"] == "True" and low["made"] == "False"
    assert float(low["duration_s"]) == pytest.approx(2.992, abs=1e-9)
    assert 0.01 < float(low["attitude_error_deg"]) < 0.035   # 0.052 when the mesh took 375 samples in 75 intervals
    assert high["made"] == "True" and high["best_effort"] == "False" and high["iterations"] == "0"
    assert float(high["attitude_error_deg"]) <= 0.01 and float(high["duration_s"]) == pytest.approx(3.0, rel=0.02)
    text = (out / "fall.md").read_text(encoding="utf-8")
    assert "the least height that makes it is 44.1" in text and "makes it: 45 m" in text
    assert (out / "fall.png").stat().st_size > 10_000


def test_fall_refuses_bad_heights_in_one_line(tmp_path, capsys):
    assert main(["fall", "planar3-drop", "--heights", "0:2:1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "heights" in err[0]


def test_a_lower_heights_plan_answers_a_higher_one_when_it_ends_closer():
    """A plan that ends by a shorter deadline ends by a longer one too (at zero momentum the body then
    rests): IPOPT's own best effort for 42 m (4.000 deg off) is a local optimum that the 41.5 m plan,
    then rest, beats (3.597 deg)."""
    from ocp.tools.falls import fall_sweep

    problem = ocp.load_scenario("planar3-drop")
    sweep = fall_sweep(problem, [42.0, 41.5])
    high, low = sweep.points
    assert low.from_height_m is None and high.from_height_m == 41.5
    assert high.attitude_error_deg == pytest.approx(low.attitude_error_deg, rel=1e-9)
    assert high.duration_s == pytest.approx(low.duration_s) and high.duration_s < high.deadline_s
    assert "41.5 m plan, then rest" in high.message and not high.made
