"""Optimality: the fastest gait, the area rule, the certified and gait lower bounds, the gap.

References that share no code with what they check: the independent simulator (scipy / CVODES
integration of the attitude, ocp.simulate) for the turn of a prescribed loop, and exact scaling
laws of the bound's linear program.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ocp.solver.bound import certified_bound, curvature_function, gait_estimate, plan_bound
from ocp.cli import main
from ocp.warmstart.gait import GaitSettings, fastest_gait
from ocp.model.chains import random_chain
from ocp.problem.limits import Limits
from ocp.problem.scenario import load_scenario
from ocp.check.simulate import JointMotion, simulate
from ocp.solver.solve import solve

IDEAL_LIMITED = "planar3-ideal-flip-limited"


def _loop_turn(robot, centre, radius, u, samples=4001):
    """Turn (rad) about ``u`` of one counter-clockwise circle in the joint plane, by the simulator."""
    period = 1.0
    t = np.linspace(0.0, period, samples)
    w = 2 * np.pi / period
    theta = centre + radius * np.column_stack([np.cos(w * t) - 1.0, np.sin(w * t)]) + [radius, 0.0]
    dtheta = radius * w * np.column_stack([-np.sin(w * t), np.cos(w * t)])
    q = simulate(robot, JointMotion.from_samples(t, theta, dtheta), [1.0, 0.0, 0.0, 0.0], t_eval=t[[0, -1]]).final_quaternion
    return 2.0 * math.atan2(float(q[1:] @ u), float(q[0]))


@pytest.mark.parametrize("name, order", [("planar3-ideal", 2), ("random3-s1", 1)])
def test_tiny_loops_turn_by_curvature_times_area(name, order):
    """The area rule: a loop of radius r around theta0 turns the body by F(theta0) pi r^2 (1 + O(r^order)).

    ``random3-s1`` is a 3D two-joint chain: its curvature includes the A1 x A2 term, and its
    holonomy, measured at the loop's start point, differs from the centre's at first order in r."""
    import ocp
    robot = ocp.load_robot(name) if name.startswith("planar") else random_chain(3, 1)
    u = np.array([0.0, 0.0, 1.0])
    fun = curvature_function(robot, u)
    centre = np.array([0.4, -0.7])
    f0 = float(fun(centre)[0])
    errors = []
    for radius in (0.04, 0.02):
        turn = _loop_turn(robot, centre, radius, u)
        errors.append(abs(turn / (f0 * np.pi * radius ** 2) - 1.0))
    assert errors[1] < 2e-3                                  # the rule holds for a tiny loop
    assert errors[1] < 1.2 * 0.5 ** order * errors[0]        # and its error shrinks like r^order


def test_fastest_gait_in_a_tiny_box_obeys_the_area_rule():
    """Confined to a 0.1 rad box, the fastest gait is a loop whose turn is F x its enclosed area."""
    problem = load_scenario(IDEAL_LIMITED)
    box = np.array([[0.35, 0.45], [-0.75, -0.65]])
    tiny = problem.replace(limits=Limits(box, problem.limits.velocity, problem.limits.acceleration),
                           joint_start=box.mean(axis=1))
    gait = fastest_gait(tiny, settings=GaitSettings(intervals=32, starts=2))
    x, y = gait.theta[:, 0], gait.theta[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))       # shoelace, signed
    f0 = float(curvature_function(tiny.robot, gait.axis_body)(box.mean(axis=1))[0])
    assert gait.turn > 0 and gait.resimulated["turn_rad"] == pytest.approx(gait.turn, rel=1e-5)
    assert gait.turn == pytest.approx(f0 * area, rel=0.02)                     # F varies 1-2 % over the box
    assert abs(area) > 0.5 * 0.1 * 0.1                                          # it uses the box


def test_certified_bound_scales_exactly_as_one_over_speed():
    problem = load_scenario(IDEAL_LIMITED)
    base = certified_bound(problem, cells=16)
    faster = problem.replace(limits=Limits(problem.limits.position, 2.5 * problem.limits.velocity,
                                           problem.limits.acceleration))
    fast = certified_bound(faster, cells=16)
    assert fast.seconds == pytest.approx(base.seconds / 2.5, rel=1e-7)
    assert fast.rate == pytest.approx(2.5 * base.rate, rel=1e-7)


def test_certified_bound_tightens_with_the_grid_and_stays_below_the_gait():
    problem = load_scenario(IDEAL_LIMITED)
    coarse, fine = certified_bound(problem, cells=16), certified_bound(problem, cells=32)
    gait = gait_estimate(problem)
    assert coarse.seconds < fine.seconds < gait.seconds
    assert fine.seconds > 0.85 * gait.seconds      # within 15 % of the fastest loop found


@pytest.mark.parametrize("scenario, margin", [(IDEAL_LIMITED, 0.88), ("planar3-ideal-flip", 0.78)])
def test_certified_bound_is_below_every_plan_and_within_the_stated_margin(scenario, margin):
    """On the exactly planar robot: the planner's plans (the gait transcription on the limited flip,
    loops on the torus of the free one, both screened starts of a 2-start multi-start) and the bound."""
    from ocp.solver.multistart import solve_multistart
    from ocp.solver.solve import SolverSettings

    problem = load_scenario(scenario)
    bound = certified_bound(problem, cells=32)
    result = solve(problem)
    assert result.success
    assert result.params["bound"]["lower_bound_kind"] == "certified"
    assert result.params["bound"]["optimality_gap"] >= 0.0
    durations = [result.duration]
    if scenario != IDEAL_LIMITED:
        _, spread = solve_multistart(problem, SolverSettings(), starts=2)
        durations += [entry["duration"] for entry in spread if entry["success"]]
    assert all(bound.seconds <= d for d in durations)
    # the stated margin (README, results/optimality.md) at 32 cells
    assert bound.seconds >= margin * min(durations)


def test_gap_is_never_negative_with_the_gait_estimate():
    problem = load_scenario("planar3-flip")
    # a plan faster than the gait estimate makes itself the estimate: gap 0, never negative
    bound = plan_bound(problem, duration=1.0)
    assert bound["lower_bound_kind"] == "gait estimate"
    assert bound["lower_bound_s"] == pytest.approx(1.0) and bound["optimality_gap"] == pytest.approx(0.0)
    slow = plan_bound(problem, duration=5.0)
    assert 0.0 < slow["optimality_gap"] and slow["lower_bound_s"] < 5.0


def test_solve_summary_reports_the_bound(tmp_path, capsys):
    assert main(["solve", "planar3-flip", "--no-plots", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["lower_bound_kind"] == "gait estimate"
    assert 2.0 < summary["lower_bound_s"] < summary["duration"]
    assert summary["optimality_gap"] == pytest.approx(summary["duration"] / summary["lower_bound_s"] - 1.0)
    assert "lower bound" in capsys.readouterr().out


def _two_link(tmp_path):
    robot = tmp_path / "two.toml"
    robot.write_text("""
[[link]]
mass = 1.0
inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]
to_next_joint = [0.1, 0, 0]
[[link]]
mass = 1.0
inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]
to_prev_joint = [-0.1, 0, 0]
[[joint]]
axis = [0, 0, 1]
max_velocity = 5.0
max_acceleration = 50.0
""")
    scenario = tmp_path / "turn.toml"
    scenario.write_text('robot = "two.toml"\ntarget_attitude = [0, 0, 90]\nwrap = true\n')
    return scenario


def test_gait_and_bound_reject_robots_they_do_not_apply_to(tmp_path, capsys):
    scenario = _two_link(tmp_path)
    for command in (["gait", str(scenario), "--out", str(tmp_path / "g")],
                    ["bound", str(scenario), "--out", str(tmp_path / "b")],
                    ["bound", "planar3-flip", "--certified"]):
        assert main(command) == 2, command
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) >= 1 and err[-1].startswith("reorient: error: ") and "Traceback" not in "\n".join(err)
    # a planar robot asked to tilt: no gait turns it about that axis
    tilt = tmp_path / "tilt.toml"
    tilt.write_text('robot = "planar3-ideal"\ntarget_attitude = [90, 0, 0]\n')
    assert main(["gait", str(tilt), "--out", str(tmp_path / "t")]) == 2
    assert "only turns about its joint axis" in capsys.readouterr().err


def test_gait_command_writes_the_loop(tmp_path, capsys):
    assert main(["gait", "planar3-flip", "--starts", "2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "rate" in out and "cycle" in out and "turn per cycle" in out
    data = np.loadtxt(tmp_path / "gait.csv", delimiter=",", skiprows=1)
    summary = json.loads((tmp_path / "gait.json").read_text())
    assert data[-1, 0] == pytest.approx(summary["period_s"])
    np.testing.assert_allclose(data[0, 1:3], data[-1, 1:3], atol=1e-8)       # a closed loop
    assert summary["rate_rad_s"] == pytest.approx(summary["turn_per_cycle_rad"] / summary["period_s"])
    assert (tmp_path / "gait.png").stat().st_size > 5000


def test_bound_command(tmp_path, capsys):
    assert main(["bound", IDEAL_LIMITED, "--cells", "16", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "bound.json").read_text())
    assert data["certified"]["applies"] and data["certified"]["lower_bound_kind"] == "certified"
    assert data["certified"]["lower_bound_s"] < data["gait_estimate"]["lower_bound_s"]
    assert "certified bound: T >=" in out and (tmp_path / "bound.png").is_file()


def test_registry_holds_every_family_and_auto_picks_by_the_loop_count():
    from ocp.warmstart import auto_family, family_names

    assert set(family_names()) == {"adaptive", "file", "gait", "gradient", "loops", "sinusoid"}
    assert auto_family(load_scenario("planar3-flip-limited")) == "gait"      # about 40 loops
    assert auto_family(load_scenario("planar3-flip")) == "loops"             # about 2


def test_a_motion_played_backwards_turns_180_deg_the_other_way_to_the_same_attitude():
    # why auto may start big robots one way round only (ocp.problem.BIG_ROBOT_JOINTS):
    # a rest-to-rest shape loop played backwards gives the inverse rotation, and Rot(u, pi) is its
    # own inverse. Checked by re-simulation of an unsolved, tilting warm start on spatial4.
    from ocp.model.rotations import attitude_error_deg, quat_conjugate, quat_multiply
    from ocp.warmstart import make_guesses

    problem = load_scenario("spatial4-flip")
    guess = make_guesses(problem, "loops")[0]
    t, th, dth = guess.t, guess.theta, guess.dtheta
    forward = simulate(problem.robot, JointMotion.from_samples(t, th, dth), problem.initial_quaternion,
                       t_eval=t[[0, -1]])
    backward = simulate(problem.robot, JointMotion.from_samples(t, th[::-1], -dth[::-1]),
                        problem.initial_quaternion, t_eval=t[[0, -1]])
    q0 = problem.initial_quaternion
    turn_f = quat_multiply(quat_conjugate(q0), forward.quaternion[-1])    # body-frame turns
    turn_b = quat_multiply(quat_conjugate(q0), backward.quaternion[-1])
    assert attitude_error_deg(turn_b, quat_conjugate(turn_f)) < 1e-6      # the inverse rotation
    angle = math.degrees(2 * math.acos(min(1.0, abs(turn_f[0]))))
    assert angle > 150                                                    # a near-half turn, tilted
    assert attitude_error_deg(forward.quaternion[-1], problem.target_quaternion) > 0.05
    # ... so only an exact half turn is its own inverse: ask auto for one way round on big robots
    assert len(make_guesses(problem)) == 6                  # 3 joints: three seeds, both ways round
    assert len(make_guesses(load_scenario("astronaut-turn"))) == 1        # 12 joints: one way


def test_long_limited_turn_is_a_verified_gait_transcription_with_the_mirror_pair():
    problem = load_scenario("planar3-flip-limited")
    result = solve(problem)
    assert result.success and result.verification.attitude_error_deg < 0.01
    scheme = result.params["transcription"]
    assert scheme.startswith("gait transcription") and "x cycle" in scheme and "x mirror" in scheme
    # 36.01 s with the loop warm start before the gait transcription; the gait estimate is 22.73 s
    assert 22.0 < result.duration < 25.0
    assert 0.0 <= result.params["bound"]["optimality_gap"] < 0.1
