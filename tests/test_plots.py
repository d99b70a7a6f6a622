"""Figures: the standard set is written as real PNGs, matplotlib stays out of the core modules,
and the stroboscopic geometry is consistent (joints shared, CM at the origin)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import ocp
from ocp.viz import plots
from ocp.model import geometry
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.problem import Limits, Pointing, ReorientationProblem
from ocp.check.simulate import JointMotion, simulate
from ocp.check.verify import verify

PNG = b"\x89PNG\r\n\x1a\n"
MIN_BYTES = 5_000
ALL_FILES = ["eta.png", "euler.png", "joints.png", "rates.png", "attitude.png", "strobe.png"]


def _sinusoid_result(n: int = 81) -> Result:
    """planar3 under theta = [2 sin 2t, 2 sin t] over one cycle, attitude from the simulator."""
    robot = ocp.load_robot("planar3")
    t = np.linspace(0.0, 2 * np.pi, n)
    theta = np.column_stack([2 * np.sin(2 * t), 2 * np.sin(t)])
    dtheta = np.column_stack([4 * np.cos(2 * t), 2 * np.cos(t)])
    ddtheta = np.column_stack([-8 * np.sin(2 * t), -2 * np.sin(t)])
    motion = JointMotion.from_callable(
        lambda s: (np.array([2 * np.sin(2 * s), 2 * np.sin(s)]),
                   np.array([4 * np.cos(2 * s), 2 * np.cos(s)])), (0.0, 2 * np.pi))
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    sim = simulate(robot, motion, q0, t_eval=t, rtol=1e-9, atol=1e-10)
    return Result(method="sinusoid", robot=robot, trajectory=Trajectory(t, sim.quaternion, theta, dtheta, ddtheta),
                  initial_quaternion=q0, target_quaternion=sim.final_quaternion,
                  converged=True, status="ok", message="hand-made test result",
                  limits=Limits.from_robot(robot))


@pytest.fixture(scope="module")
def result() -> Result:
    return _sinusoid_result()


def _assert_pngs(paths, out_dir, names):
    assert [p.name for p in paths] == names
    for name in names:
        f = out_dir / name
        assert f.is_file(), name
        data = f.read_bytes()
        assert data.startswith(PNG), name
        assert len(data) > MIN_BYTES, (name, len(data))


def test_figure_set_from_own_arrays(result, tmp_path):
    paths = plots.save_figure_set(result, tmp_path / "own")
    # no eta anywhere and no pointing: no eta.png
    _assert_pngs(paths, tmp_path / "own", ALL_FILES[1:])
    assert not (tmp_path / "own" / "eta.png").exists()


def test_figure_set_with_pointing(result, tmp_path):
    paths = plots.save_figure_set(result, tmp_path, pointing=Pointing.uniform(3))
    _assert_pngs(paths, tmp_path, ALL_FILES)


def test_figure_set_from_verification(result, tmp_path):
    problem = ReorientationProblem(robot=result.robot, initial_quaternion=result.initial_quaternion,
                                   target_quaternion=result.target_quaternion, joint_start=result.theta[0],
                                   limits=result.limits, pointing=Pointing.uniform(3))
    checked = verify(result, problem)
    assert checked.verification.simulation.eta is not None
    paths = plots.save_figure_set(checked, tmp_path)
    _assert_pngs(paths, tmp_path, ALL_FILES)


def test_comparison_plots(result, tmp_path):
    eta = np.linspace(3.0, 0.5, len(result.t))
    p1 = plots.plot_eta([("a", result.t, eta), ("b", result.t[::2], eta[::2] + 0.1)], tmp_path / "e.png")
    p2 = plots.plot_joint_path([("a", result.theta), ("b", 0.5 * result.theta)], tmp_path / "jp.png")
    for p in (p1, p2):
        assert p.read_bytes().startswith(PNG) and p.stat().st_size > MIN_BYTES
    limited = result.limits.with_position([[-2.5, 2.5], [-1.0, 3.0]])
    p3 = plots.plot_joints(result.t, result.theta, tmp_path / "j.png", limits=limited)
    assert p3.read_bytes().startswith(PNG)
    with pytest.raises(ocp.InputError):
        plots.plot_joint_path([("3 joints", np.zeros((5, 3)))], tmp_path / "bad.png")


def test_spatial_strobe_has_two_panels(tmp_path):
    robot = ocp.load_robot("spatial4")
    assert not geometry.is_planar(robot) and geometry.is_planar(ocp.load_robot("planar3"))
    t = np.linspace(0.0, 1.0, 11)
    theta = np.outer(t, [1.0, 0.7, -1.2])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    p = plots.plot_strobe(robot, t, q, theta, tmp_path / "s.png", n_frames=4)
    assert p.read_bytes().startswith(PNG) and p.stat().st_size > MIN_BYTES


def test_core_modules_do_not_import_matplotlib():
    code = ("import sys, ocp, ocp.model.dynamics, ocp.check.simulate, ocp.model.robot; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize("name", ["planar3", "spatial4"])
def test_link_polylines_geometry(name):
    robot = ocp.load_robot(name)
    rng = np.random.default_rng(7)
    theta = rng.uniform(-np.pi, np.pi, robot.n_joints)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    lines = geometry.link_polylines(robot, q, theta)
    assert len(lines) == robot.n_links
    for i in range(robot.n_joints):
        # joint i+1 (1-based): the end of link i's drawing and the start of link i+1's
        np.testing.assert_allclose(lines[i][-1], lines[i + 1][0], rtol=0, atol=1e-12)
    cms = np.array([line[1] for line in lines])
    np.testing.assert_allclose(robot.masses @ cms / robot.total_mass, 0.0, rtol=0, atol=1e-12)
    # the free ends are the CM mirrored through the joint: each end link is drawn symmetric
    np.testing.assert_allclose(lines[0].mean(axis=0), lines[0][1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lines[-1].mean(axis=0), lines[-1][1], rtol=0, atol=1e-12)
    # lengths are preserved by the rotations
    r = robot.joints[0].at_parent
    assert np.linalg.norm(lines[0][2] - lines[0][1]) == pytest.approx(np.linalg.norm(r), abs=1e-12)


def test_link_polylines_on_a_tree():
    """A tree: every link is a star from its CM to each of its joints; joints are shared points."""
    from ocp.model.chains import random_tree
    robot = random_tree(9, 2)
    rng = np.random.default_rng(3)
    theta = rng.uniform(-np.pi, np.pi, robot.n_joints)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    lines = geometry.link_polylines(robot, q, theta)
    joints = geometry.joint_positions(robot, q, theta)
    cms = np.array([line[1] for line in lines])
    np.testing.assert_allclose(robot.masses @ cms / robot.total_mass, 0.0, rtol=0, atol=1e-12)
    for i, line in enumerate(lines):
        own = robot.joints_of(i)
        assert line.shape == (max(3, 2 * len(own) - 1), 3)
        np.testing.assert_allclose(line[1::2], np.tile(line[1], (len(line) // 2, 1)), rtol=0, atol=0)
        drawn = line[0::2]
        for k in own:  # each of the link's joints is one of its polyline's ends
            assert np.min(np.linalg.norm(drawn - joints[k], axis=1)) <= 1e-12
    # a joint is the same point seen from its parent and from its child
    rot, cm = geometry.link_frames(robot, q, theta)
    for k, jt in enumerate(robot.joints):
        np.testing.assert_allclose(cm[jt.child] + rot[jt.child] @ jt.at_child, joints[k], rtol=0, atol=1e-12)


def test_strobe_draws_a_tree_with_capsules(tmp_path):
    robot = ocp.load_robot("solo12")
    t = np.linspace(0.0, 1.0, 5)
    theta = np.outer(np.sin(t), np.ones(robot.n_joints))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))
    p = plots.plot_strobe(robot, t, q, theta, tmp_path / "tree.png", n_frames=3)
    assert p.read_bytes().startswith(PNG) and p.stat().st_size > MIN_BYTES
    caps = geometry.world_capsules(robot, q[0], theta[0])
    assert len(caps) == sum(len(link.capsules) for link in robot.links)
    ring = geometry.stadium(caps[0][1][:2], caps[0][2][:2], caps[0][3])
    # every outline point is one radius from the projected segment
    from ocp.model.collision import segment_distance
    d, _, _ = segment_distance(
        np.c_[ring, np.zeros(len(ring))], np.c_[ring, np.zeros(len(ring))],
        np.r_[caps[0][1][:2], 0.0], np.r_[caps[0][2][:2], 0.0])
    np.testing.assert_allclose(d, caps[0][3], rtol=1e-12)


def test_strobe_start_pose_is_drawn_on_top_of_an_identical_end_pose():
    """A closed joint loop from rest at zero attitude change ends in its start pose: the first frame
    is drawn dashed above every other frame, so the last frame cannot hide it."""
    robot = ocp.load_robot("planar3")
    t = np.linspace(0.0, 1.0, 21)
    theta = np.column_stack([np.sin(2 * np.pi * t), np.zeros_like(t)])   # out and back: the end pose is the start
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    fig = plots.strobe_figure(robot, t, q, theta, n_frames=5)
    lines = {line.get_gid(): line for line in fig.axes[0].get_lines() if line.get_gid()}
    first, last = [lines[f"frame {k} link 0"] for k in (0, 4)]
    np.testing.assert_allclose(first.get_xydata(), last.get_xydata(), atol=1e-12)   # the same place ...
    top = max(line.get_zorder() for gid, line in lines.items() if not gid.startswith("frame 0 "))
    assert all(lines[f"frame 0 link {i}"].get_zorder() > top for i in range(robot.n_links))   # ... the start above
    assert first.get_linestyle() == "--" and last.get_linestyle() == "-"
    words = [text.get_text() for text in fig.axes[0].texts]
    assert words == ["start = end"]
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any(label.startswith("start, t = 0 s (dashed, on top)") for label in labels)


def test_a_curve_under_a_later_one_is_found_and_only_that():
    from ocp.viz.overlap import hidden_under, overlay
    t = np.linspace(0.0, 8.0, 400)
    replayed = np.column_stack([t, np.cos(t)])                       # the first 8 s of the next one
    longer = np.column_stack([np.linspace(0.0, 18.0, 900), np.cos(np.linspace(0.0, 18.0, 900))])
    crossing = np.column_stack([t, np.sin(t)])                       # crosses both, follows neither
    near = np.column_stack([t, np.cos(t) + 0.1])                     # parallel, 5 % of the height away
    assert hidden_under([replayed, crossing, near, longer]) == {0: 3}
    assert hidden_under([longer, replayed]) == {}     # only 8 of its 18 s are under the shorter one
    assert hidden_under([replayed, replayed + [0.0, 1e-3]]) == {0: 1}
    styles = overlay([replayed, crossing, longer], ["gradient", "sinusoid", "adaptive"])
    assert styles == [("gradient (wide, under adaptive)", 1, False), ("sinusoid", 0, False), ("adaptive", 0, True)]


def test_eta_overlay_draws_a_hidden_curve_wide_and_says_so(tmp_path):
    t = np.linspace(0.0, 8.0, 200)
    styles = plots._overlay_styles([np.column_stack([t, np.cos(t)])] * 2, ["gradient", "adaptive"])
    (label0, hidden), (label1, top) = styles
    assert label0 == "gradient (wide, under adaptive)" and label1 == "adaptive"
    assert hidden["linewidth"] > top["linewidth"] and "linestyle" not in hidden and top["linestyle"] != "-"
    path = plots.plot_eta([("gradient", t, np.cos(t)), ("adaptive", t, np.cos(t))], tmp_path / "eta.png")
    assert path.read_bytes().startswith(PNG)


def test_joint_path_legend_shows_only_what_is_drawn():
    """bound.png with the certified bound alone: the start shape is one dot (its legend entry a dot, not a
    line that appears nowhere), and the bound's dashed contour has its own entry."""
    grid = np.linspace(-1.0, 1.0, 9)
    w = (np.abs(grid)[:, None] < 0.5) & (np.abs(grid)[None, :] < 0.5)
    curvature = (grid, grid, np.outer(grid, grid))
    fig = plots.joint_path_figure([("start shape", np.zeros((2, 2)))], curvature=curvature,
                                  region=(grid, grid, w.astype(float)))
    handles, labels = fig.axes[0].get_legend_handles_labels()
    assert labels == ["certified bound's optimal loop", "start shape"]
    assert handles[0].get_linestyle() == "--"
    assert handles[1].get_linestyle() == "None" and handles[1].get_marker() == "o"
    # a path: its line, and the meaning of its start dot and end cross
    loop = np.column_stack([np.cos(grid), np.sin(grid)])
    labels = plots.joint_path_figure([("gait", loop)]).axes[0].get_legend_handles_labels()[1]
    assert labels == ["gait", "start", "end"]


def _robustness(times: np.ndarray, loops=("open loop",)):
    from ocp.tools.studies import Robustness
    rng = np.random.default_rng(1)
    n = 12
    settings = {"relative_error": 0.05, "cm_error": 0.05, "delay_s": 0.0, "noise_deg": 0.0, "replan_hz": 10.0,
                "samples": n, "seed": 0}
    return Robustness(scenario="planar3-flip", errors={loop: np.exp(rng.normal(0.0, 1.0, n)) for loop in loops},
                      replan_median_s=np.full(n, np.nan), replan_max_s=np.full(n, np.nan), replans=np.zeros(n, int),
                      failed=np.zeros(n, int), best_effort=np.zeros(n, int), replan_times_s=times,
                      factors=np.ones((n, 3, 5)), settings=settings, plan={})


def test_robustness_figure_has_no_blank_panel(tmp_path):
    fig = plots.robustness_figure(_robustness(np.zeros(0)))
    assert len(fig.axes) == 1 and "open loop only (no re-plans)" in fig.axes[0].get_title()
    closed = plots.robustness_figure(_robustness(np.full(40, 0.05), loops=("open loop", "closed loop")))
    assert len(closed.axes) == 2 and closed.axes[1].get_xlabel() == "re-plan time (ms)"
    assert plots.plot_robustness(_robustness(np.zeros(0)), tmp_path / "r.png").read_bytes().startswith(PNG)
