"""``reorient animate``: frame count and GIF duration match the plan; every frame draws the simulator's
geometry (checked against an independent forward kinematics, to 1e-9 m); the plan directory is
self-contained (``robot.toml``); MP4 through ffmpeg or a one-line fallback to GIF."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

import ocp
from ocp.plan.io import read_trajectory, write_result, write_robot_copy
from ocp.check.simulate import JointMotion, simulate
from ocp.viz import animation
from ocp.viz.animation import AnimationScene, AnimationSettings, animate_plan, gif_durations_ms, view_basis
from ocp.plan.plan import Plan
from ocp.viz.frames import frame_times, resimulate

from vizdata import chain_points, sinusoid_result, with_capsules, write_plan

SMALL = dict(width_px=160, height_px=120)


@pytest.fixture(scope="module")
def planar_dir(tmp_path_factory):
    return write_plan(tmp_path_factory.mktemp("planar") / "plan", "planar3", 1.23)


@pytest.fixture(scope="module")
def spatial_dir(tmp_path_factory):
    return write_plan(tmp_path_factory.mktemp("spatial") / "plan", "spatial4", 0.9)


@pytest.mark.parametrize("fps", [10.0, 30.0])
def test_frame_count_and_gif_duration_match_the_plan(planar_dir, tmp_path, fps):
    plan = Plan.read(planar_dir)
    report = animate_plan(plan, tmp_path / "a.gif", "gif", AnimationSettings(fps=fps, view="top", **SMALL))
    expected = plan.duration * fps
    assert abs(report.n_frames - expected) <= 1
    with Image.open(report.path) as gif:
        assert gif.n_frames == report.n_frames
        total_ms = 0
        for k in range(gif.n_frames):
            gif.seek(k)
            total_ms += gif.info["duration"]
    # GIF keeps hundredths of a second; the cumulative rounding keeps the total within 5 ms of F / fps
    assert abs(total_ms - 1000 * report.n_frames / fps) <= 5
    assert abs(total_ms / 1000 - plan.duration) <= 0.5 / fps + 0.005


def test_gif_durations_round_cumulatively():
    d = gif_durations_ms(91, 30.0)
    assert all(v % 10 == 0 for v in d)
    assert set(d) == {30, 40}
    assert np.max(np.abs(np.cumsum(d) - 1000 * np.arange(1, 92) / 30.0)) <= 5.0 + 1e-9


@pytest.mark.parametrize("which, view", [("planar", "top"), ("spatial", "iso"), ("spatial", "side")])
def test_every_frame_draws_the_simulators_geometry(planar_dir, spatial_dir, which, view):
    directory = planar_dir if which == "planar" else spatial_dir
    plan = Plan.read(directory)
    times = frame_times(plan.duration, 20.0)
    scene = AnimationScene(plan, resimulate(plan, times), AnimationSettings(fps=20.0, view=view, **SMALL))
    # the reference: the simulator run here on the exported samples, and forward kinematics from the file
    traj = read_trajectory(directory / "trajectory.csv")
    robot = ocp.load_robot(directory / "robot.toml")
    sim = simulate(robot, JointMotion.from_samples(traj.t, traj.theta, traj.dtheta),
                   plan.summary["initial_quaternion"], t_eval=times)
    proj, _ = view_basis(view)
    worst = 0.0
    for k in range(len(times)):
        scene.draw(k)
        expected = chain_points(robot, sim.quaternion[k], sim.theta[k])
        assert len(scene.drawn["links"]) == robot.n_links
        for drawn, pts in zip(scene.drawn["links"], expected):
            worst = max(worst, float(np.max(np.abs(drawn - pts @ proj.T))))
        body = expected[0][1]
        axes = ocp.model.rotations.quat_to_matrix(sim.quaternion[k])
        tips = (body + scene.axis_length * axes.T) @ proj.T
        worst = max(worst, float(np.max(np.abs(scene.drawn["axes"][:, 1, :] - tips))))
    assert worst < 1e-9, worst
    # the last frame is the end of the plan: the target is the exact motion's end, the drawing the
    # re-simulation of its 125 Hz samples (C1 Hermite), which lands within the interpolation error
    assert times[-1] == plan.duration
    assert scene.motion.attitude_error_deg[-1] < 1e-3


def test_capsules_are_drawn_where_the_links_are(spatial_dir):
    """Robots whose links carry capsules: each drawn capsule axis is its link's joint-to-joint segment."""
    plan = Plan.read(spatial_dir)
    robot = with_capsules(plan.robot)
    plan = Plan.read(spatial_dir, robot=robot)
    times = frame_times(plan.duration, 10.0)
    motion = resimulate(plan, times)
    scene = AnimationScene(plan, motion, AnimationSettings(fps=10.0, view="iso", **SMALL))
    proj, _ = view_basis("iso")
    assert len(scene.capsule_patches) == robot.n_links
    for k in range(len(times)):
        scene.draw(k)
        expected = chain_points(robot, motion.quaternion[k], motion.theta[k])
        for seg, pts in zip(scene.drawn["capsules"], expected):
            assert np.max(np.abs(seg - pts[[0, 2]] @ proj.T)) < 1e-9
        # the outline is the capsule's silhouette: every point at the radius from the segment
        outline = scene.capsule_patches[1].get_xy()
        a, b = scene.drawn["capsules"][1]
        u = (b - a) / np.linalg.norm(b - a)
        s = np.clip((outline - a) @ u, 0.0, np.linalg.norm(b - a))
        dist = np.linalg.norm(outline - (a + s[:, None] * u), axis=1)
        assert np.allclose(dist, 0.012, atol=1e-12)


def test_drawing_ignores_the_csv_quaternion_columns(planar_dir, tmp_path):
    """The movie shows what the joint motion does (re-simulated), not what the method predicted."""
    import shutil
    forged = tmp_path / "forged"
    shutil.copytree(planar_dir, forged)
    lines = (forged / "trajectory.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    for row in rows:
        row[1:5] = ["1", "0", "0", "0"]
    (forged / "trajectory.csv").write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    times = frame_times(1.23, 10.0)
    a = resimulate(Plan.read(planar_dir), times)
    b = resimulate(Plan.read(forged), times)
    assert np.array_equal(a.quaternion, b.quaternion)
    assert np.degrees(2 * np.arccos(min(1.0, abs(a.quaternion[-1, 0])))) > 1.0  # the motion does turn the body


def test_plan_directory_is_self_contained(tmp_path):
    import dataclasses
    result = sinusoid_result("spatial4", 0.5)
    summary = write_result(tmp_path / "a", result)
    assert summary["robot_file"] == "robot.toml"
    assert ocp.load_robot(tmp_path / "a" / "robot.toml") == result.robot
    # a robot that is no longer its file (perturbed masses) is written out from its parameters
    robot = result.robot
    heavier = ocp.Robot(robot.name, tuple(dataclasses.replace(link, mass=1.1 * link.mass) for link in robot.links),
                        robot.joints, robot.description, robot.source)
    (tmp_path / "b").mkdir(exist_ok=True)
    assert write_robot_copy(tmp_path / "b", heavier) == "robot.toml"
    loaded = ocp.load_robot(tmp_path / "b" / "robot.toml")
    assert loaded == heavier and loaded != robot
    # a random chain has no file at all
    from ocp.model.chains import random_chain
    chain = random_chain(6, 4)
    (tmp_path / "c").mkdir()
    assert write_robot_copy(tmp_path / "c", chain) == "robot.toml"
    assert np.allclose(ocp.load_robot(tmp_path / "c" / "robot.toml").key(), chain.key(), rtol=1e-14, atol=0)
    # a user's own robot.toml in the output directory is left alone
    (tmp_path / "d").mkdir()
    mine = tmp_path / "d" / "robot.toml"
    mine.write_text("# mine\n")
    assert write_robot_copy(tmp_path / "d", robot) is None
    assert mine.read_text() == "# mine\n"


def test_mp4_or_a_one_line_fallback(planar_dir, tmp_path, monkeypatch):
    plan = Plan.read(planar_dir)
    settings = AnimationSettings(fps=10.0, view="top", **SMALL)
    ffmpeg = animation.find_ffmpeg()
    if ffmpeg is not None:
        report = animate_plan(plan, tmp_path / "a.mp4", "mp4", settings)
        assert report.format == "mp4" and report.note == ""
        assert report.path.read_bytes()[4:8] == b"ftyp"
        probe = subprocess.run([ffmpeg, "-i", str(report.path), "-map", "0:v:0", "-c", "copy", "-f", "null", "-"],
                               capture_output=True, text=True)
        frames = [line for line in probe.stderr.splitlines() if "frame=" in line]
        assert frames and int(frames[-1].split("frame=")[1].split()[0]) == report.n_frames
    monkeypatch.setattr(animation, "find_ffmpeg", lambda: None)
    report = animate_plan(plan, tmp_path / "b.mp4", "mp4", settings)
    assert report.format == "gif" and report.path == tmp_path / "b.gif" and report.path.is_file()
    assert "ffmpeg" in report.note and "\n" not in report.note


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True, timeout=300)


def test_animate_cli(planar_dir, tmp_path, capsys):
    from ocp.cli import main
    out = tmp_path / "movie.gif"
    proc = run_cli("animate", str(planar_dir), "--fps", "8", "--view", "side", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and "10 frames at 8 fps" in proc.stdout
    for args, needle in [((str(tmp_path / "nowhere"),), "no such plan directory"),
                         ((str(planar_dir), "--out", str(planar_dir / "trajectory.csv")), "must end in .gif"),
                         ((str(planar_dir), "--format", "mp4", "--out", str(tmp_path / "x.gif")), "must end in .mp4"),
                         ((str(planar_dir), "--robot", "spatial4"), "joints")]:
        assert main(["animate", *args]) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], lines
    assert (planar_dir / "trajectory.csv").read_text().startswith("t,qw")


@pytest.mark.parametrize("value, nice", [(0.13, 0.1), (0.26, 0.2), (0.7, 0.5), (1.0, 1.0), (0.0049, 0.002), (37.0, 20.0)])
def test_nice_length(value, nice):
    assert animation.nice_length(value) == pytest.approx(nice)


@pytest.mark.parametrize("which", ["planar", "spatial"])
def test_main_view_has_a_scale_and_visible_axes(planar_dir, spatial_dir, which):
    """The main view has no ticks: a scale bar of a round length (in the screen's metres, which the
    orthographic view keeps) and a grid at a round spacing give the robot's size; the body's axes are
    outlined dark, so that the red x axis stays visible along the red reference body."""
    from matplotlib import patheffects
    plan = Plan.read(planar_dir if which == "planar" else spatial_dir)
    times = frame_times(plan.duration, 10.0)
    scene = AnimationScene(plan, resimulate(plan, times), AnimationSettings(fps=10.0, **SMALL))
    width = np.ptp(scene.ax.get_xlim())
    bar = scene.scale_bar.get_xydata()
    assert np.ptp(bar[:, 0]) == pytest.approx(scene.scale_m, rel=1e-12) and np.ptp(bar[:, 1]) == 0
    mantissa = scene.scale_m / 10 ** np.floor(np.log10(scene.scale_m))
    assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9 and 0.15 * width <= scene.scale_m <= 0.3 * width
    assert scene.grid_m <= scene.scale_m
    labels = [t.get_text() for t in scene.ax.texts]
    assert animation._metres(scene.scale_m) in labels
    assert any(f"grid every {animation._metres(scene.grid_m)}" in t.get_text() for t in scene.figure.texts)
    for line in scene.axis_lines:
        strokes = [e for e in line.get_path_effects() if isinstance(e, patheffects.Stroke)]
        assert [e._gc["foreground"] for e in strokes] == ["white", "black"]
