"""Self-collision avoidance in the NLP (ocp.transcription.separation): the separating-plane rows.

* The rows are exact: the largest margin they allow for one capsule pair (a small NLP in the
  plane ``n, d``) is the exact clearance of ``segment_distance`` (independent closed form), at
  random configurations of solo12.
* Their derivatives, assembled per interval like every other row, equal CasADi's AD of the whole
  NLP, for the rest-to-rest NLP and the multi-phase one.
* The planes started from a configuration meet the rows wherever it clears the margin.
* A plan that collides without the constraint keeps the margin with it (verified by the exact
  distances at the export rate and between samples).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import ocp
from ocp.transcription.derivatives import interval_derivatives, multiphase_options
from ocp.model.collision import capsule_pairs, capsule_points, clearances, min_clearance, segment_distance
from ocp.model.rotations import quat_from_euler_xyz
from ocp.model.tree import Capsule, Link, Robot
from ocp.transcription.nlp import build_nlp, point_angles
from ocp.transcription.phases import MultiPhaseNLP
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.problem.scenario import load_scenario
from ocp.transcription.separation import ROWS_PER_PAIR, plane_rows, separation_of
from ocp.solver.solve import SolverSettings, solve
from ocp.transcription import make_transcription

from adcheck import assert_assembled_equals_ad, dense  # noqa: E402


def _poses(robot: Robot, theta: np.ndarray):
    model = ocp.momentum_model(robot)
    rot = np.asarray(model.rotations(theta)).reshape(3, -1, 3).transpose(1, 0, 2)[None]
    cms = np.asarray(model.positions(theta)).T[None]
    return rot, cms


def test_largest_margin_the_rows_allow_is_the_exact_clearance():
    robot = ocp.load_robot("solo12")
    pairs = capsule_pairs(robot)
    n, d, s = ca.SX.sym("n", 3), ca.SX.sym("d"), ca.SX.sym("s")
    ends = ca.SX.sym("ends", 12)
    radii = ca.SX.sym("radii", 2)
    rows = plane_rows(ends[0:3], ends[3:6], ends[6:9], ends[9:12], n, d, radii[0], radii[1], s)
    solver = ca.nlpsol("plane", "ipopt", {"x": ca.vertcat(n, d, s), "p": ca.vertcat(ends, radii), "f": -s, "g": rows},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12})
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(4):
        theta = rng.uniform(robot.position_limits[:, 0], robot.position_limits[:, 1])
        a0, a1, b0, b1 = (x[0] for x in capsule_points(pairs, *_poses(robot, theta)))
        exact = segment_distance(a0, a1, b0, b1)[0] - pairs.radii
        for k in rng.choice(len(pairs), size=12, replace=False):
            p = np.concatenate([a0[k], a1[k], b0[k], b1[k], [pairs.radius_a[k], pairs.radius_b[k]]])
            sol = solver(x0=[1.0, 0.0, 0.0, 0.0, 0.0], p=p, lbg=0.0, ubg=np.inf)
            assert solver.stats()["success"]
            if exact[k] > -(pairs.radius_a[k] + pairs.radius_b[k]):     # the segments do not cross
                assert float(sol["x"][4]) == pytest.approx(exact[k], abs=1e-6)
                checked += 1
    assert checked >= 40


def _capsule_robot(name: str = "planar3", half: float = 0.05, radius: float = 0.01) -> Robot:
    """A built-in robot with one capsule along x on every link but the second."""
    base = ocp.load_robot(name)
    cap = Capsule(np.array([-half, 0.0, 0.0]), np.array([half, 0.0, 0.0]), radius)
    links = tuple(Link(lk.name, lk.mass, lk.inertia, () if i == 1 else (cap,), lk.merged, lk.reflected_rotor_inertia)
                  for i, lk in enumerate(base.links))
    return Robot(f"{name}-capsules", links, base.joints, base.description)


def test_initial_planes_meet_the_rows_where_the_shape_is_clear():
    robot = ocp.load_robot("solo12")
    sep = separation_of(robot, 0.005, 4)
    rng = np.random.default_rng(5)
    # 4 points and the end of 3 intervals, each near one shape (the planes must fit two neighbours)
    centre = rng.uniform(-2.6, 2.6, size=(1, 8, robot.n_joints))
    theta = centre + rng.uniform(-0.01, 0.01, size=(5, 8, robot.n_joints))      # (points + end, intervals, j)
    planes = sep.initial(theta)
    assert planes.shape == (sep.size, 8)
    th, pl = ca.SX.sym("th", robot.n_joints, 5), ca.SX.sym("pl", sep.size)
    rows_fn = ca.Function("rows", [th, pl], [sep.rows([th[:, p] for p in range(5)], pl)])
    counts = np.zeros(2, int)
    for k in range(8):
        rows = np.asarray(rows_fn(theta[:, k].T, planes[:, k])).reshape(3, sep.n_pairs, ROWS_PER_PAIR)
        # Radau: the end is the last point, so 4 configurations and 3 gaps
        clear = clearances(robot, theta[:4, k], sep.pairs) >= 0.006                # (points, P)
        both = clear[:-1] & clear[1:]                                               # a plane's two shapes
        assert np.all(rows[both] >= -1e-12)
        counts += [both.sum(), (~both).sum()]
    assert counts[0] > 1000 and counts[1] > 0      # both kinds of start occur


def _capsule_problem(control: str = "acceleration") -> ReorientationProblem:
    robot = _capsule_robot("spatial4")
    return ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0, 0, 0]),
                                target_quaternion=quat_from_euler_xyz([0.3, -0.2, 0.5]),
                                joint_start=np.array([1.5, 0.2, 1.5]), limits=Limits.from_robot(robot),
                                control=control, objective={"time": 1.0, "energy": 0.1},
                                jerk_limit=np.full(3, 5e3) if control == "jerk" else None)


@pytest.mark.parametrize("control, scheme", [("acceleration", "radau"), ("jerk", "radau"), ("acceleration", "legendre")])
def test_plane_rows_derivatives_equal_casadi_ad(control, scheme):
    problem = _capsule_problem(control)
    nlp = build_nlp(problem, make_transcription(scheme, 3), 4)
    sep = nlp.separation
    # degree 3: Radau has 3 gaps per interval (its end is the last stage), Legendre 4 (the end is not)
    gaps = 3 if scheme == "radau" else 4
    assert sep.n_pairs == 2 and nlp.layout.n_planes == 4 * 2 * gaps
    # 9 rows per pair and gap, 4 intervals, beside the jerk speed rows
    speed_rows = 2 * 3 * 4 if control == "jerk" else 0
    assert nlp.lbg.size - int(np.sum(nlp.lbg == nlp.ubg)) == 9 * 2 * gaps * 4 + speed_rows
    assert_assembled_equals_ad(nlp)


def test_plane_rows_in_the_multiphase_nlp_equal_casadi_ad():
    problem = _capsule_problem()
    mp = MultiPhaseNLP(problem, make_transcription("radau", 3))
    a = mp.add_phase("a", 3, (0.1, 5.0))
    b = mp.add_phase("b", 2, (0.1, 5.0))
    mp.add_constraint((b.states[4:7, 0] - a.states[4:7, -1]))
    objective = a.duration + b.duration
    weights = {"a": (0.1, 0.0, 0.0), "b": (0.1, 0.0, 0.0)}
    opts = multiphase_options(mp, interval_derivatives(mp.interval, "never"), objective, weights)
    f = objective + 0.1 * (a.energy + b.energy)
    ref = ca.nlpsol("ref", "ipopt", {"x": mp.w, "f": f, "g": ca.vertcat(*mp._g)},
                    {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})
    rng = np.random.default_rng(4)
    w = rng.uniform(-0.8, 0.8, mp.size)
    w[a.offset] = w[b.offset] = 1.3
    lam_g = rng.normal(size=mp.n_rows)
    g_ref, jac_ref = ref.get_function("nlp_jac_g")(w, [])
    g_asm, jac_asm = opts["jac_g"](w, [])
    np.testing.assert_allclose(np.asarray(g_asm), np.asarray(g_ref), rtol=0, atol=1e-14)
    assert np.max(np.abs(dense(jac_asm) - dense(jac_ref))) <= 1e-12 * np.max(np.abs(dense(jac_ref)))
    h_ref = np.triu(dense(ref.get_function("nlp_hess_l")(w, [], 1.0, lam_g)))
    h_asm = dense(opts["hess_lag"](w, [], 1.0, lam_g))
    assert np.max(np.abs(h_asm - h_ref)) <= 1e-12 * np.max(np.abs(h_ref))
    # a phase's block reads back its joint controls and fills the planes from the configurations
    t = np.linspace(0.0, 1.0, 50)
    theta = np.column_stack([1.5 + 0.2 * np.sin(3 * t), 0.2 + 0.1 * t, 1.5 - 0.3 * t])
    from ocp.warmstart.gait import cycle_guess
    block = cycle_guess(mp, a, 1.0, t, theta, np.gradient(theta, t, axis=0), np.zeros_like(theta),
                        np.tile([1.0, 0, 0, 0], (50, 1)))
    assert block.size == a.size
    w2 = np.concatenate([block, np.zeros(mp.size - a.size)])
    _, states, stages, controls = mp.phase_values(a, w2)
    assert controls.shape == (3, 3)
    planes = block[-a.n * a.nu:].reshape(a.nu, a.n, order="F")[3:]
    np.testing.assert_allclose(planes, mp.separation.initial(point_angles(states, stages, 3)), rtol=0, atol=1e-15)


def test_a_plan_that_collides_without_the_constraint_keeps_the_margin_with_it():
    """planar3 turning 60 deg: its time-optimal plan folds link 3 over link 1 (the links move in
    one plane, so capsules on both must collide); with the capsules the verified plan keeps 5 mm."""
    problem = load_scenario("planar3-flip").replace(target_quaternion=quat_from_euler_xyz([0, 0, np.radians(60)]))
    robot = _capsule_robot("planar3")
    settings = SolverSettings(compile="never")
    free = solve(problem, settings, guess="loops")
    assert free.success
    assert min_clearance(robot, free.t, free.theta, free.dtheta).min_clearance_m < -0.01
    kept = solve(problem.replace(robot=robot), settings, guess="loops")
    ver = kept.verification
    assert kept.success, ver.reasons
    assert ver.extra["min_clearance_m"] >= problem.collision_margin - 1e-6
    assert ver.extra["clearance_margin_m"] == problem.collision_margin
    assert kept.duration > free.duration                       # avoiding the fold costs time


def test_a_working_pair_the_controller_exact_solve_leaves_out_joins_it_when_its_solution_comes_near(monkeypatch):
    """The controller-exact solve gives planes only to the working pairs near the plan it re-meshes
    (WorkingPairs.near). Made to carry none, its first solution has no planes for the one pair
    that the plan keeps at the margin: that pair counts as new, the same mesh is solved again with
    it, and the exported plan keeps the margin (measured: 3 controller-exact solves, the warm
    re-solve from the plane-free solution stops and the safeguard starts over from the plan)."""
    from ocp.transcription.separation import WorkingPairs

    problem = load_scenario("planar3-flip").replace(target_quaternion=quat_from_euler_xyz([0, 0, np.radians(60)]),
                                                    robot=_capsule_robot("planar3"))
    monkeypatch.setattr(WorkingPairs, "near", lambda self, theta: np.zeros_like(self.active))
    plan = solve(problem, SolverSettings(compile="never"), guess="loops")
    labels = [h["label"] for h in plan.params["history"]]
    exact = [label for label in labels if label.startswith("controller-exact")]
    # (from that solution, or started over from the plan when IPOPT does not converge from it)
    assert len(exact) >= 2 and exact[1] == exact[0] + " (+1 pairs)", labels
    assert all(label.startswith(exact[1]) for label in exact[1:]), labels
    assert plan.success, plan.verification.reasons
    assert plan.verification.extra["min_clearance_m"] >= problem.collision_margin - 1e-6


def test_working_pairs_grow_near_and_measure_their_clearance():
    from ocp.transcription.separation import GROWING_DISTANCE, WORKING_DISTANCE, WorkingPairs

    problem = load_scenario("planar3-flip").replace(robot=_capsule_robot("planar3"))
    working = WorkingPairs(problem)
    assert len(working.checked) == 1 and len(working) == 0
    straight, folded = np.zeros((1, 2)), np.array([[2.6, 2.6]])
    # straight, links 1 and 3 are 12 cm apart: a solution there adds nothing (an empty set has no
    # clearance to report), a warm start there does (its net is wider)
    far = clearances(working.robot, straight, working.checked).min()
    assert problem.collision_margin + GROWING_DISTANCE < far < problem.collision_margin + WORKING_DISTANCE
    assert working.update(straight) == (0, np.inf)
    assert WorkingPairs(problem).extend(straight) == 1
    # folded over, the pair joins, and the clearance reported is the nearest along the whole motion
    near = clearances(working.robot, folded, working.checked).min()
    added, clearance = working.update(np.vstack([straight, folded]))
    assert added == 1 and len(working) == 1
    assert clearance == pytest.approx(min(far, near), abs=1e-15)
    assert working.extend(folded) == 0    # pairs join once
    # the pairs a re-meshing solve carries: working pairs near the motion, none when it is far
    np.testing.assert_array_equal(working.nearest(np.vstack([straight, folded])), [min(far, near)])
    assert working.near(folded).tolist() == [True] and working.near(straight).tolist() == [False]
    assert not WorkingPairs(problem).near(folded).any()     # only working pairs are carried
    # clearances the caller computed already serve update as its own would
    assert WorkingPairs(problem).update(folded, nearest=working.nearest(folded)) == (1, pytest.approx(near, abs=1e-15))
