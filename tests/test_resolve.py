"""Solving again on the same mesh with grown working sets (ocp.solver.resolve): the solution and its
multipliers carry over exactly, so that IPOPT restarts at the optimum instead of leaving it.

* The old variables (states, stages, joint controls, the old planes) keep their values; the new
  pair's planes are those of the configurations.
* The carried multipliers satisfy the new NLP's optimality conditions to the old solution's
  accuracy: the gradient of the new Lagrangian is as small as the old one's (a wrong row or
  variable map would leave it at the size of the multipliers).
* IPOPT started there with :data:`ocp.solver.resolve.WARM_IPOPT` stops at the same duration in fewer
  iterations than from the resampled solution without multipliers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ocp.model.collision import capsule_pairs
from ocp.model.rotations import quat_from_euler_xyz
from ocp.transcription.nlp import NLP, build_nlp, point_angles
from ocp.problem import ReorientationProblem
from ocp.solver.resolve import WARM_IPOPT, WorkingSets, same_mesh_start
from ocp.problem.limits import Limits
from ocp.solver.nlpsolve import guess_from_solution
from ocp.solver.solve import SolverSettings, solve_nlp
from ocp.warmstart.guess import guess_to_w
from ocp.transcription import make_transcription
from ocp.warmstart.registry import make_guesses

from test_separation import _capsule_robot  # noqa: E402

SETTINGS = SolverSettings(compile="never", max_iter=400)


def _problem() -> ReorientationProblem:
    robot = _capsule_robot("spatial4", half=0.06, radius=0.015)
    robot = robot.with_limits(torque=np.full(robot.n_joints, 10.0))
    return ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0, 0, 0]),
                                target_quaternion=quat_from_euler_xyz([0.4, -0.3, 0.6]),
                                joint_start=np.array([1.5, 0.2, 1.5]), limits=Limits.from_robot(robot),
                                objective={"time": 1.0})


def _lagrangian_gradient(nlp: NLP, w, lam_x, lam_g) -> np.ndarray:
    x = nlp.nlp["x"]
    grad = ca.Function("grad", [x], [ca.gradient(nlp.nlp["f"], x), ca.jacobian(nlp.nlp["g"], x)])
    gf, jg = grad(w)
    return np.asarray(gf).ravel() + np.asarray(jg.T @ ca.DM(lam_g)).ravel() + np.asarray(lam_x).ravel()


def test_a_grown_nlp_restarts_at_the_solution_with_its_multipliers():
    problem = _problem()
    transcription = make_transcription("radau", 3)
    n = 10
    pairs = capsule_pairs(problem.robot)
    assert len(pairs) == 2
    old_sets = WorkingSets(np.array([True, False]), np.array([], int))
    new_sets = WorkingSets(np.array([True, True]), np.array([0, 2]))
    # the pair left out of the old NLP stays 23 mm clear, the torque rows far from their limits:
    # the old optimum is the new one
    guess = make_guesses(problem, "auto", 0, None)[0]
    old = build_nlp(problem, transcription, n, pairs=pairs.select(old_sets.pairs), torque_joints=old_sets.torque_joints)
    sol = solve_nlp(old, guess_to_w(old, guess), SETTINGS)
    assert sol.success

    new = build_nlp(problem, transcription, n, pairs=pairs.select(new_sets.pairs), torque_joints=new_sets.torque_joints)
    start = same_mesh_start(old, sol.w, sol.lam_x, sol.lam_g, old_sets, new, new_sets, transcription.n_stage + 1)
    assert start.w.shape == start.lam_x.shape == (new.layout.size,) and start.lam_g.shape == new.lbg.shape

    # the point: the old values in place, the new pairs' planes from the configurations
    t_old, states, stages, controls = old.unpack(sol.w)
    t_new, states2, stages2, controls2 = new.unpack(start.w)
    assert t_new == t_old
    np.testing.assert_array_equal(states2, states)
    np.testing.assert_array_equal(stages2, stages)
    np.testing.assert_array_equal(controls2, controls)
    g = new.separation.n_planes
    planes = new.layout.planes(start.w).reshape(g, 2, 4, n)
    np.testing.assert_array_equal(planes[:, 0], old.layout.planes(sol.w).reshape(g, 1, 4, n)[:, 0])
    fresh = new.separation.initial(point_angles(states, stages, problem.n_joints)).reshape(g, 2, 4, n)
    np.testing.assert_allclose(planes[:, 1], fresh[:, 1], rtol=0, atol=1e-15)

    # the multipliers: stationarity of the new Lagrangian as good as the old one's
    scale = max(1.0, float(np.max(np.abs(sol.lam_g))))
    old_residual = np.max(np.abs(_lagrangian_gradient(old, sol.w, sol.lam_x, sol.lam_g)))
    new_residual = np.max(np.abs(_lagrangian_gradient(new, start.w, start.lam_x, start.lam_g)))
    assert old_residual <= 1e-6 * scale
    assert new_residual <= 10 * old_residual + 1e-9 * scale
    # and not by luck: the same multipliers dropped leave the residual at their size
    assert np.max(np.abs(_lagrangian_gradient(new, start.w, 0 * start.lam_x, 0 * start.lam_g))) > 1e3 * new_residual

    warm = solve_nlp(new, start.w, SolverSettings(compile="never", max_iter=400, ipopt=WARM_IPOPT), None, "",
                     (start.lam_x, start.lam_g))
    cold = solve_nlp(new, guess_to_w(new, guess_from_solution(sol), sol.duration),
                     SolverSettings(compile="never", max_iter=400, ipopt={"mu_init": 1e-3}))
    assert warm.success and cold.success
    # (measured: 11 against 17 here; 20 against over 100 on solo12-righting, see ocp/solver/resolve.py)
    assert warm.iterations < cold.iterations
    assert abs(warm.duration - sol.duration) <= 1e-6 * sol.duration
