"""The solve pipeline (ocp.solver.session) on the cases the robot corpus found:

* a start shape inside the collision margin is refused before solving, naming the pair, and the
  output directory still says why;
* a user's 20 mm margin is kept to the last micron (the NLP keeps a little more, ocp.transcription.separation);
* a 10-link chain verifies with the defaults (the controller-exact plan is refined too while its
  collocation error fails);
* a warm-start family that finds nothing falls back to a wider search, then to the other families.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import ocp
from ocp.check.reachability import UnreachableError
from ocp.cli import main
from ocp.errors import ReorientError
from ocp.model.collision import min_clearance
from ocp.model.robot import robot_to_toml
from ocp.model.rotations import quat_from_euler_xyz
from ocp.model.tree import Capsule, Link, Robot
from ocp.problem.scenario import load_scenario
from ocp.solver.session import Session
from ocp.solver.settings import SolverSettings
from ocp.warmstart import make_guesses
from ocp.warmstart import registry


def _capsule_planar3(half: float = 0.05, radius: float = 0.01) -> Robot:
    """planar3 with one capsule along x on links 1 and 3 (the pair that can meet)."""
    base = ocp.load_robot("planar3")
    cap = Capsule(np.array([-half, 0.0, 0.0]), np.array([half, 0.0, 0.0]), radius)
    links = tuple(Link(lk.name, lk.mass, lk.inertia, () if i == 1 else (cap,), lk.merged, lk.reflected_rotor_inertia)
                  for i, lk in enumerate(base.links))
    return Robot("planar3-capsules", links, base.joints, base.description)


def test_a_start_shape_inside_the_margin_is_refused_naming_the_pair(tmp_path, capsys):
    robot = _capsule_planar3()
    folded = np.array([2.6, 2.6])                  # link 3 folded back over link 1
    assert min_clearance(robot, np.array([0.0, 1.0]), np.vstack([folded, folded])).min_clearance_m < 0
    problem = load_scenario("planar3-flip").replace(robot=robot, joint_start=folded)
    with pytest.raises(UnreachableError, match="start shape puts links body1 and body3"):
        Session(problem, SolverSettings()).run("loops")
    # the command: one line, exit 2, and the output directory says why
    (tmp_path / "robot.toml").write_text(robot_to_toml(robot), encoding="utf-8")
    (tmp_path / "folded.toml").write_text('robot = "robot.toml"\ninitial_attitude = [0, 0, 0]\n'
                                          'target_attitude = [0, 0, 90]\njoint_start = [2.6, 2.6]\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["solve", str(tmp_path / "folded.toml"), "--no-plots", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("reorient: error:") and "body1 and body3" in err[-1] and "mm" in err[-1]
    assert "Traceback" not in "\n".join(err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is False and summary["status"] == "refused"
    assert "body1 and body3" in summary["message"] and summary["field"] == "joint_start"


def test_a_20_mm_margin_is_kept_at_20_mm():
    """The case a user reported: planar3 with capsules on links 1 and 3, a 75 deg turn, a 20 mm
    margin, which ended 19.989 mm apart when the NLP kept exactly the margin."""
    problem = load_scenario("planar3-flip").replace(robot=_capsule_planar3(),
                                                    target_quaternion=quat_from_euler_xyz([0, 0, np.radians(75)]),
                                                    collision_margin=0.02)
    plan = Session(problem, SolverSettings(compile="never")).run("loops")
    ver = plan.verification
    assert plan.success, ver.reasons
    assert ver.extra["clearance_margin_m"] == 0.02
    assert ver.extra["min_clearance_m"] >= 0.02
    # the margin binds: the plan is not clear by accident
    assert ver.extra["min_clearance_m"] < 0.0215


def test_a_ten_link_chain_verifies_with_the_defaults():
    from ocp.model.chains import random_chain
    from ocp.tools.scaling import chain_problem

    problem = chain_problem(random_chain(10, 1), 90.0)
    plan = Session(problem, SolverSettings()).run()
    ver = plan.verification
    assert plan.success, ver.reasons
    assert ver.attitude_error_deg <= 0.01 and ver.extra["interpolation"] == "linear"
    assert plan.params["controller_exact"]["applied"]


def test_a_clearance_short_between_mesh_points_is_refined_a_limit_is_not():
    """A converged plan whose verified clearance falls short of the margin (the planes hold at the
    mesh's points only) is the mesh's to fix, as the attitude error is; an exceeded limit is not."""
    from types import SimpleNamespace

    session = Session(load_scenario("planar3-flip"), SolverSettings())

    def verification(attitude, clearance=None, success=False):
        extra = {} if clearance is None else {"min_clearance_m": clearance, "clearance_margin_m": 0.005,
                                              "min_clearance_links": ["limb2_link2", "limb3_link1"]}
        return SimpleNamespace(verification=SimpleNamespace(attitude_error_deg=attitude, success=success, extra=extra))

    assert session.mesh_shortfall(verification(0.0473)) == "attitude error 0.0473 deg > 0.01"
    why = session.mesh_shortfall(verification(0.0008, 0.00417))
    assert why == "links limb2_link2 and limb3_link1 come within 4.17 mm between the mesh's points (margin 5 mm)"
    assert session.mesh_shortfall(verification(0.0008, 0.0051)) is None     # failed on something else
    assert session.mesh_shortfall(verification(0.0008)) is None             # no capsules: a limit, say
    assert session.mesh_shortfall(verification(0.02, 0.004, success=True)) is None


def test_a_clearance_short_of_the_margin_solves_the_same_mesh_again_with_more_margin():
    """A plan within the attitude tolerance that dips 0.83 mm below a 5 mm margin between the mesh's
    points is solved again on the same mesh, from itself, with the NLP keeping 1.5 x 0.83 mm more at
    its points; the verified margin stays the problem's."""
    from types import SimpleNamespace

    problem = load_scenario("planar3-flip")
    session = Session(problem, SolverSettings())
    t = np.linspace(0.0, 3.0, 41)
    start = ocp.warmstart.guess.guess_from_arrays(t, np.tile([1.0, 0, 0, 0], (41, 1)), np.zeros((41, 2)),
                                                   np.zeros((41, 2)), np.zeros((41, 2)), "test")
    extra = {"min_clearance_m": 0.00417, "clearance_margin_m": 0.005, "min_clearance_links": ["a", "b"]}
    short = SimpleNamespace(verification=SimpleNamespace(attitude_error_deg=0.0008, success=False, extra=extra))
    done = SimpleNamespace(verification=SimpleNamespace(attitude_error_deg=0.0008, success=True, extra={}))
    sol = SimpleNamespace(nlp=SimpleNamespace(n_intervals=40), duration=3.0, success=True)
    job = session.job(40, start, 3.0, "mesh 40")
    session.solutions.append((job, None, sol))
    solved = []

    import ocp.solver.session as session_module
    original = session_module.guess_from_solution
    session_module.guess_from_solution = lambda s: start
    try:
        session.solve_mesh = lambda j: solved.append(j) or sol
        session.finish = lambda s, settings, extra=None: done
        never = lambda s, r: pytest.fail("a clearance dip is not refined on a finer mesh")  # noqa: E731
        _, result = session.refine(sol, short, never, session.final)
    finally:
        session_module.guess_from_solution = original
    assert result is done and len(solved) == 1
    assert solved[0].n == 40 and solved[0].warm == (sol, None) and solved[0].label == "mesh 40 (margin +1.2 mm)"
    assert session.margin_extra == pytest.approx(1.5 * 0.00083, rel=1e-9)
    assert session.problem.collision_margin == problem.collision_margin    # verified against the problem's


def test_an_aligned_mesh_is_refined_on_the_same_export_samples():
    """The refinement of a controller-exact mesh keeps its export samples and puts fewer of them in
    each interval (a divisor of the sample count), down to one; the refinement loop stops at one."""
    from types import SimpleNamespace

    session = Session(load_scenario("planar3-flip"), SolverSettings())
    t = np.linspace(0.0, 3.0, 376)
    start = ocp.warmstart.guess.guess_from_arrays(t, np.tile([1.0, 0, 0, 0], (376, 1)), np.zeros((376, 2)),
                                                   np.zeros((376, 2)), np.zeros((376, 2)), "test")
    failed = SimpleNamespace(verification=SimpleNamespace(attitude_error_deg=0.0106, success=False, extra={}))

    def solution(n):
        return SimpleNamespace(nlp=SimpleNamespace(n_intervals=n), duration=3.0, success=True)

    import ocp.solver.session as session_module
    original = session_module.guess_from_solution
    session_module.guess_from_solution = lambda sol: start
    try:
        job = session.finer_aligned(solution(125), failed, 375)       # 125 intervals of 3 samples
        assert (job.n, len(job.fractions) + 1, job.fixed) == (375, 1, 3.0)   # 375 intervals of one sample
        assert job.label == "controller-exact mesh 375 x 1 samples (refined)"
        job = session.finer_aligned(solution(50), failed, 400)        # 50 intervals of 8 samples
        assert 400 % job.n == 0 and 400 // job.n <= 4 and job.fractions == tuple(k / (400 // job.n) for k in range(1, 400 // job.n))
        assert session.finer_aligned(solution(375), failed, 375) is None    # one sample per interval already
    finally:
        session_module.guess_from_solution = original
    # the loop: refines while the attitude error fails and a finer mesh exists, then stops
    jobs = iter([SimpleNamespace(n=250), None])
    monkey = {"solves": 0}

    def solve_mesh(job):
        monkey["solves"] += 1
        return solution(job.n)

    session.solve_mesh = solve_mesh
    session.finish = lambda sol, settings, extra=None: failed
    sol, result = session.refine(solution(125), failed, lambda s, r: next(jobs), session.final)
    assert monkey["solves"] == 1 and sol.nlp.n_intervals == 250 and result is failed


def test_a_family_that_finds_nothing_falls_back(monkeypatch):
    problem = load_scenario("planar3-flip")
    loops = registry.family("loops")
    calls = []

    def usual_search_fails(request):
        calls.append(request.effort)
        if request.effort == 0:
            raise ReorientError("no closed joint loop turns the body toward the target")
        return loops.build(request)

    monkeypatch.setitem(registry._FAMILIES, "loops", replace(loops, build=usual_search_fails))
    lines = []
    guesses = make_guesses(problem, "auto", progress=lines.append)
    assert calls == [0, 1] and guesses[0].source.startswith("loops")
    assert any("loops found nothing" in line and "wider search" in line for line in lines)

    def never(request):
        raise ReorientError("no closed joint loop turns the body toward the target")

    monkeypatch.setitem(registry._FAMILIES, "loops", replace(loops, build=never))
    guesses = make_guesses(problem, "auto")
    fallbacks = sorted((f for f in registry._FAMILIES.values() if f.fallback is not None and f.name != "loops"),
                       key=lambda f: f.fallback)
    assert guesses[0].source.split(" ")[0] == fallbacks[0].name
    # a family asked for by name is not replaced by another one
    with pytest.raises(ReorientError, match="the loops warm start found nothing"):
        make_guesses(problem, "loops")


def _chain_problem(n_links: int):
    from ocp.model.chains import random_chain
    from ocp.problem import ReorientationProblem
    from ocp.problem.limits import Limits
    robot = random_chain(n_links, 0)
    return ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0, 0, 0]),
                                target_quaternion=quat_from_euler_xyz([np.pi / 2, 0, 0]),
                                joint_start=np.zeros(robot.n_joints), limits=Limits.from_robot(robot))


def test_a_big_robots_free_plan_goes_to_the_aligned_solve_as_it_is_unless_its_mesh_was_fixed():
    """Session.aligned_remeshes: on the planner's own first mesh a big robot's free plan is neither fitted
    nor refined before the controller-exact solve (a finer free mesh left the optimum on solo12); on a
    mesh the caller fixed much coarser, the free plan is refined first, as the aligned solve keeps its
    duration: the 6-joint chain on 6 intervals ends at the same plan as on 18 refined ones."""
    big, small = _chain_problem(7), _chain_problem(4)
    assert Session(big, SolverSettings()).aligned_remeshes
    assert not Session(big, SolverSettings(nodes=6)).aligned_remeshes
    assert not Session(big, SolverSettings(controller_exact=False)).aligned_remeshes
    assert not Session(small, SolverSettings()).aligned_remeshes
    result = ocp.solve(big, settings=SolverSettings(nodes=6))
    labels = [h["label"] for h in result.params["history"]]
    assert result.verification.success
    assert labels[0] == "mesh 6" and labels[1].startswith("mesh ") and labels[2].startswith("controller-exact")
    # the refined free plan's duration, not the 6-interval one's (0.70 s aligned as it was)
    assert result.duration < 0.6
