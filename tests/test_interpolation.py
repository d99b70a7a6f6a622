"""Controller-faithful exports: each interpolation replays the export made for it exactly.

A controller reads exported samples one of three ways (linear rates, C1 cubic, C2 quintic). The
planner aligns its mesh with the export grid so that the motion between two samples is one
polynomial piece the controller's interpolation reproduces; these tests check that claim against
what does not share the planner's discretisation: the rows' own algebra (linear consistency), the
independent simulator (two integrators), and the collocation polynomials' own attitude.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ocp
from ocp.cli import main
from ocp.warmstart.gait import GaitSettings, fastest_gait
from ocp.warmstart.gaitplan import GaitPlanSettings, align_gait_plan, plan_gait
from ocp.model.rotations import attitude_error_deg, quat_from_euler_xyz
from ocp.problem.scenario import load_scenario
from ocp.check.simulate import JointMotion, simulate
from ocp.solver.solve import SolverSettings, aligned_mesh, solve, verified_result
from ocp.check.verify import replay

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _consistency(t, theta, dtheta, ddtheta) -> tuple[float, float]:
    """How far rows are from linear-rate consistency: angle (rad) and acceleration (rad/s^2) residuals."""
    h = np.diff(t)[:, None]
    angle = np.max(np.abs(theta[1:] - theta[:-1] - 0.5 * h * (dtheta[1:] + dtheta[:-1])))
    acc = np.max(np.abs(ddtheta[:-1] - np.diff(dtheta, axis=0) / h))
    return float(angle), float(acc)


@pytest.fixture(scope="module")
def flip_plans():
    problem = load_scenario("planar3-flip")
    plain = solve(problem, SolverSettings(nodes=40, controller_exact=False, interpolation="cubic"))
    exact = solve(problem, SolverSettings(nodes=40))
    return problem, plain, exact


def test_quintic_pieces_reproduce_quintics():
    rng = np.random.default_rng(5)
    c = rng.normal(size=(6, 3))

    def f(t, d=0):
        powers = np.arange(5, -1, -1)
        out = np.zeros((len(t), 3))
        for i, p in enumerate(powers):
            if p >= d:
                out += c[i] * math.perm(p, d) * t[:, None] ** (p - d)
        return out

    t = np.array([0.0, 0.2, 0.45, 1.0])
    motion = JointMotion.from_quintic(t, f(t), f(t, 1), f(t, 2))
    s = np.linspace(0.0, 1.0, 41)
    theta, dtheta = motion(s)
    assert np.max(np.abs(theta - f(s))) < 1e-12 and np.max(np.abs(dtheta - f(s, 1))) < 1e-11
    assert motion.coefficients.shape == (6, 3, 3)


def test_three_readings_of_a_smooth_motion_converge_as_expected():
    """Sampled at 100 Hz, a sinusoid replays within 1e-3 deg linearly, 1e-6 deg with the Hermite pieces; the
    quintic and cubic pieces go through the compiled CVODES path and scipy's DOP853 alike."""
    robot = ocp.load_robot("planar3")
    w = np.array([3.0, 1.5])
    exact = simulate(robot, lambda s: (np.sin(w * s), w * np.cos(w * s)), IDENTITY, t_span=(0.0, 2.0),
                     rtol=1e-13, atol=1e-14).final_quaternion
    t = np.linspace(0.0, 2.0, 201)
    args = (t, np.sin(np.outer(t, w)), w * np.cos(np.outer(t, w)), -w ** 2 * np.sin(np.outer(t, w)))
    errors = {}
    for name in ("linear", "cubic", "quintic"):
        motion = JointMotion.from_interpolation(name, *args)
        fast = simulate(robot, motion, IDENTITY, t_eval=t[[0, -1]]).final_quaternion
        slow = simulate(robot, motion, IDENTITY, t_eval=t[[0, -1]], method="dop853").final_quaternion
        assert attitude_error_deg(fast, slow) < 1e-6
        errors[name] = float(attitude_error_deg(fast, exact))
    assert 1e-5 < errors["linear"] < 1e-3
    assert errors["cubic"] < 1e-6 and errors["quintic"] < 1e-6
    with pytest.raises(ocp.InputError, match="interpolation"):
        JointMotion.from_interpolation("spline", *args)


def test_aligned_mesh_picks_whole_samples():
    assert aligned_mesh(2.9988 * 1.002, 125.0, 80) == (376, 4)         # 94 intervals of 4 samples
    assert aligned_mesh(2.9988 * 1.05, 125.0, 80) == (396, 4)          # 394 needed: 99 intervals
    samples, per = aligned_mesh(1.0, 125.0, 40)
    assert samples % per == 0 and 125 <= samples < 125 + per and samples / per >= 40
    assert aligned_mesh(1.0, 125.0, 40, longest=1) == (125, 1)
    # a fixed duration of whole samples keeps them: 374 = 2 x 11 x 17 samples in 187 intervals (not 375 in 75)
    assert aligned_mesh(2.992, 125.0, 40) == (375, 5)
    assert aligned_mesh(2.992, 125.0, 40, exact=True) == (374, 2)
    assert aligned_mesh(3.4, 125.0, 80, exact=True) == aligned_mesh(3.4, 125.0, 80) == (425, 5)


def test_linear_export_replays_to_the_collocation_attitude(flip_plans):
    problem, plain, exact = flip_plans
    # the rows are exactly what a velocity-controlled motor makes of them
    angle, acc = _consistency(exact.t, exact.theta, exact.dtheta, exact.ddtheta)
    assert angle < 1e-12 and acc < 1e-8
    assert exact.duration * 125 == pytest.approx(round(exact.duration * 125), abs=1e-9)
    # replayed with linear rates, the attitude at every mesh point is the planner's own (the collocation
    # polynomials, most accurate there), to the collocation accuracy; unaligned, the same controller
    # drifts a tenth of a degree away (measured on the default mesh: at most 2.2e-3 deg mid-motion, the
    # collocation error, against 0.1-0.2 deg unaligned)
    per = exact.params["samples_per_interval"]
    _, sim = replay(exact, "linear", exact.t)
    assert float(np.max(attitude_error_deg(sim.quaternion[::per], exact.quaternion[::per]))) < 5e-3
    _, sim = replay(plain, "linear", plain.t)
    assert float(attitude_error_deg(sim.quaternion[-1], plain.quaternion[-1])) > 0.05
    ver = exact.verification
    assert exact.success and ver.extra["interpolation"] == "linear"
    # at the end too, the collocation error: 1.29e-3 deg from the loop warm start as searched with
    # BLAS on one thread (ocp/cache.py), 0.80e-3 from the same search with two threads
    assert ver.attitude_error_deg == ver.extra["replay_error_deg"]["linear"] < 2.5e-3
    # piecewise quadratic angles: the cubic reading of the same rows is the same motion
    assert abs(ver.extra["replay_error_deg"]["cubic"] - ver.attitude_error_deg) < 1e-7
    cost = exact.params["controller_exact"]
    assert 0.0 < cost["duration_increase"] < 0.02 and cost["replay_error_before_deg"]["linear"] > 0.05


def test_unaligned_plan_fails_a_linear_controller(flip_plans):
    problem, plain, exact = flip_plans
    from ocp.check.verify import VerifySettings, verify
    judged = verify(plain, problem, VerifySettings(interpolation="linear")).verification
    assert not judged.success and judged.attitude_error_deg > 0.05
    assert plain.verification.extra["interpolation"] == "cubic" and plain.success


def test_quintic_export_of_a_jerk_controlled_plan_is_exact():
    problem = load_scenario("planar3-flip").replace(
        target_quaternion=quat_from_euler_xyz([0.0, 0.0, math.radians(45)]), control="jerk",
        jerk_limit=np.full(2, 6000.0))
    result = solve(problem, SolverSettings(nodes=30, interpolation="quintic"))
    ver = result.verification
    assert result.success and ver.extra["interpolation"] == "quintic"
    per = result.params["samples_per_interval"]
    _, sim = replay(result, "quintic", result.t)
    assert float(np.max(attitude_error_deg(sim.quaternion[::per], result.quaternion[::per]))) < 2e-3
    # C2 cubic pieces: the cubic reading is exact too, the linear one is not
    assert abs(ver.extra["replay_error_deg"]["cubic"] - ver.attitude_error_deg) < 1e-7
    assert ver.extra["replay_error_deg"]["linear"] > 10 * max(ver.attitude_error_deg, 1e-4)


def test_gait_transcription_aligned_with_the_export_grid():
    """Every phase of a gait plan rounded up to whole samples (50 Hz here, to keep it small): the
    rows are linear-consistent, the linear replay lands, and the cost is under a sample per phase."""
    problem = load_scenario("planar3-flip-limited").replace(
        target_quaternion=quat_from_euler_xyz([0.0, 0.0, math.radians(20)]))
    gait = fastest_gait(problem, settings=GaitSettings(intervals=16, starts=1), constrain_axis=False)
    plan = plan_gait(problem, gait, settings=GaitPlanSettings(transition_intervals=8, two_cycles="no"))
    assert plan.success
    rate = 50.0
    aligned = align_gait_plan(plan, rate)
    assert aligned.success
    traversed = sum(seg.repeat for seg in aligned.segments)
    assert plan.duration <= aligned.duration < plan.duration + traversed / rate
    assert aligned.duration * rate == pytest.approx(round(aligned.duration * rate), abs=1e-9)
    settings = SolverSettings(rate_hz=rate)
    result = verified_result(aligned, settings, "ocp", {}, 0, 0.0, 0.0)
    angle, acc = _consistency(result.t, result.theta, result.dtheta, result.ddtheta)
    assert angle < 1e-10 and acc < 1e-6
    assert result.verification.success, result.verification.reasons
    unaligned = verified_result(plan, settings, "ocp", {}, 0, 0.0, 0.0).verification
    assert unaligned.extra["replay_error_deg"]["linear"] > 10 * result.verification.attitude_error_deg


@pytest.mark.parametrize("args, needle", [
    (["--interpolation", "quintic"], "interpolation: quintic interpolation needs continuous accelerations"),
    (["--control", "jerk", "--interpolation", "linear"], "interpolation: linear rate interpolation cannot"),
    (["--duration", "2.5", "--objective", "energy"], "duration: a fixed duration of 2.5 s is 312.5 samples"),
    (["--interpolation", "spline"], "invalid choice"),
])
def test_incompatible_interpolation_exits_2(args, needle, capsys, tmp_path):
    assert main(["solve", "planar3-flip", *args, "--no-plots", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "o").exists()
