"""The robot corpus (ocp/tools/corpus.py): generated URDFs, determinism, outcome classes, runner.

Cheap: the URDF checks take well under a second each; one solve of a 3-link chain (planar3,
90 deg, a few seconds) goes through the runner end to end.
"""

from __future__ import annotations

import math
import time
import tomllib
import xml.etree.ElementTree as ET
from importlib import resources

import numpy as np
import pytest

from ocp.tools import corpus, corpus_robots
from ocp.tools.corpus import CORPUS_HINT, CorpusRun, classify, corpus_runs, run_corpus, success_line, write_corpus
from ocp.tools.corpus_robots import random_chain_urdf, random_tree_urdf

pytest.importorskip("yourdfpy")

TREES = range(corpus.TREES)
ZERO_MASS_TREES = [k for k in TREES if k % 2 == 1]


def _write(robot, tmp_path):
    path = tmp_path / f"{robot.name}.urdf"
    path.write_text(robot.urdf(), encoding="utf-8")
    (tmp_path / f"{robot.name}.overrides.toml").write_text(robot.overrides(), encoding="utf-8")
    return path


def _robots():
    return [random_chain_urdf(n, 0) for n in (3, 7, 12)] + [random_tree_urdf(k, 0) for k in TREES]


@pytest.mark.parametrize("robot", _robots(), ids=lambda r: r.name)
def test_generated_urdf_parses_with_pinocchio(robot, tmp_path):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(_write(robot, tmp_path)))
    assert model.njoints - 1 == model.nv == len(robot.moving_joints)
    fixed = [f.name for f in model.frames if f.type == pin.FrameType.FIXED_JOINT and f.name != "universe"]
    assert sorted(fixed) == sorted(robot.fixed_joints)
    massless = [model.names[j] for j in range(1, model.njoints) if model.inertias[j].mass == 0.0]
    assert len(massless) == len(robot.massless_frames)
    spec_mass = sum(link.mass or 0.0 for link in robot.links)
    assert sum(i.mass for i in model.inertias) == pytest.approx(spec_mass, rel=1e-9)


def _ours(robot, tmp_path):
    from ocp.model.urdf import load_urdf
    return load_urdf(_write(robot, tmp_path))


@pytest.mark.parametrize("robot", _robots(), ids=lambda r: r.name)
def test_generated_urdf_imports_as_stated(robot, tmp_path):
    from ocp.model.collision import clearances

    ours = _ours(robot, tmp_path)
    assert ours.n_joints == len(robot.moving_joints)
    assert ours.joint_names == list(robot.moving_joints)
    assert sum(link.mass == 0.0 for link in ours.links) == len(robot.massless_frames)
    assert ours.total_mass == pytest.approx(sum(link.mass or 0.0 for link in robot.links), rel=1e-9)  # 10 digits
    # each collision cylinder becomes one capsule, or several for a squat one (ocp.model.capsule_fit)
    assert sum(len(link.capsules) for link in ours.links) >= sum(len(link.cylinders) for link in robot.links)
    acceleration = {jt.name: jt.max_acceleration for jt in robot.joints if jt.kind != "fixed"}
    assert [jt.max_acceleration for jt in ours.joints] == [acceleration[n] for n in ours.joint_names]
    # the corpus's own collision check of start shapes (its kinematics, one capsule per cylinder, whose
    # round caps stick out by the cylinder's radius, up to 20 mm here) agrees with the planner's, whose
    # capsules enclose each cylinder more tightly (ocp.model.capsule_fit): both enclose the same cylinders,
    # so their clearances differ by at most the two fits' excesses
    rng = np.random.default_rng(3)
    for _ in range(3):
        shape = {name: float(rng.uniform(-1.0, 1.0)) for name in robot.moving_joints}
        mine = robot.start_clearance(shape)
        planner = clearances(ours, np.array([shape[n] for n in ours.joint_names]))
        assert (planner.min() if planner.size else math.inf) == pytest.approx(mine, abs=0.03)


def test_trees_have_two_axis_joints_and_fixed_frames():
    for k in TREES:
        tree = random_tree_urdf(k, 0)
        assert 2 <= len(tree.moving_joints) <= corpus_robots.MAX_TREE_JOINTS
        assert tree.massless_frames and tree.fixed_joints
        text = tree.urdf()
        frame = tree.massless_frames[0]
        block = text[text.index(f'<link name="{frame}">'):].split("</link>")[0]
        assert ('<mass value="0"/>' in block) == (k in ZERO_MASS_TREES)
        assert ("<inertial>" in block) == (k in ZERO_MASS_TREES)


def test_corpus_is_deterministic_for_a_seed():
    first, notes = corpus_runs(0, package_root=None)
    again, _ = corpus_runs(0, package_root=None)
    assert [r.files for r in first] == [r.files for r in again]
    other, _ = corpus_runs(1, package_root=None)
    assert [r.files for r in first] != [r.files for r in other]
    assert {r.group for r in first} == {"chains", "trees"}
    assert sorted({r.robot for r in first if r.group == "chains"}) == [f"chain{n:02d}" for n in corpus.CHAIN_LINKS]
    assert {r.turn_deg for r in first} == set(corpus.TURNS_DEG)
    assert any(CORPUS_HINT in note for note in notes)  # the public robots are left out, with the command to add them


def test_quick_and_only_subsets():
    quick, notes = corpus_runs(0, quick=True)
    assert [r.run_id for r in quick] == ["chain04-90", "chain05-90", "chain07-90", "tree4-90"] and not notes
    only, _ = corpus_runs(0, only="chain1*,tree2", package_root=None)
    assert sorted({r.robot for r in only}) == ["chain10", "chain11", "chain12", "tree2"]


def test_start_shapes_are_inside_the_ranges_and_apart():
    for run in corpus_runs(0, package_root=None)[0]:
        robot = random_chain_urdf(int(run.robot[5:]), 0) if run.group == "chains" else \
            random_tree_urdf(int(run.robot[4:]), 0)
        start = tomllib.loads(dict(run.files)[run.scenario])["joint_start"]
        assert sorted(start) == sorted(robot.moving_joints)
        for name, value in start.items():
            limits = robot.joint(name).limits
            assert limits is None or limits[0] < value < limits[1]
        assert robot.start_clearance(start) >= corpus.START_CLEARANCE_M


def test_public_robot_overrides_name_real_joints():
    root = corpus_robots.package_robots_dir()
    if root is None:
        pytest.skip(f"example-robot-data is not installed ({CORPUS_HINT})")
    from ocp.model.urdf import read_overrides

    runs, notes = corpus_runs(0, only=",".join(r.name for r in corpus_robots.PUBLIC_ROBOTS))
    assert not notes and len(runs) == len(corpus_robots.PUBLIC_ROBOTS) * len(corpus.TURNS_DEG)
    for robot in corpus_robots.PUBLIC_ROBOTS:
        path = resources.files("ocp.tools") / "corpus_overrides" / f"{robot.name}.overrides.toml"
        overrides = read_overrides(path)
        names = {name for name, kind, _ in corpus_robots.urdf_joints(root / robot.folder / robot.urdf) if kind != "fixed"}
        assert set(overrides.joints) <= names and set(overrides.locked) <= names
        links = {el.get("name") for el in ET.fromstring((root / robot.folder / robot.urdf).read_bytes()).findall("link")}
        assert {name for pair in overrides.allowed_collisions for name in pair} <= links
        assert bool(overrides.allowed_collisions) == (robot.srdf is not None or robot.name == "talos")
        free = names - set(overrides.locked)
        assert set(overrides.joints) == free  # every moving joint has its acceleration limit
        if robot.group == "humanoids":
            assert len(free) == 12
    for run in runs:
        assert run.joints == 12 and run.package_folder is not None


@pytest.mark.parametrize("code, reason, outcome", [
    (0, "", "verified"),
    (2, "scenario.toml: unreachable: every joint axis is parallel to [0, 0, 1] and the mass lies in ...", "refused"),
    (2, "unreachable in time: turning 180 deg needs at least 3.1 s even with every joint at its speed limit",
     "refused"),
    (2, "scenario.toml: joint_start: the start shape is in collision: links thigh and base overlap by 3 mm",
     "refused"),
    (2, "a1.urdf: link[FR_thigh_shoulder].inertial.mass: must be > 0 kg (got 0.0)", "failed"),
    (2, "go2.urdf: cannot parse the URDF (TypeError: reading file objects must return bytes objects)", "failed"),
    (2, "traceback: ValueError: unreachable code", "failed"),
    (1, "IPOPT: Maximum_Iterations_Exceeded; not verified: attitude error 0.3 deg > 0.01 deg", "failed"),
    (None, "timeout (no answer within 900 s)", "failed"),
    (-9, "exit code -9, nothing on stderr", "failed"),
])
def test_classify(code, reason, outcome):
    assert classify(code, reason) == outcome


def _planar3_run() -> CorpusRun:
    """planar3 (the thesis prototype's URDF), 90 deg about z from the straight shape."""
    base = resources.files("ocp.model.robots") / "urdf"
    scenario = 'robot = "planar3.urdf"\ntarget_attitude = [0, 0, 90]\n'
    return CorpusRun("planar3-90", "chains", "planar3", 2, 90.0, (0.0, 0.0, 1.0),
                     (("planar3.urdf", (base / "planar3.urdf").read_text(encoding="utf-8")),
                      ("planar3.overrides.toml", (base / "planar3.overrides.toml").read_text(encoding="utf-8")),
                      ("planar3-90.toml", scenario)), None, "planar3-90.toml")


def test_runner_verifies_a_three_link_chain_and_times_out(tmp_path):
    lines = []
    row, = run_corpus([_planar3_run()], timeout_s=300.0, work_dir=tmp_path, progress=lines.append)
    assert row["outcome"] == "verified" and row["exit_code"] == 0 and row["reason"] == ""
    assert row["duration_s"] > row["lower_bound_s"] > 0 and row["iterations"] > 0 and row["wall_s"] > 0
    assert lines == [f"corpus: 1/1 done: planar3 90 deg: verified, wall {row['wall_s']:.1f} s, CPU {row['cpu_s']:.1f} s"]
    assert 0 < row["cpu_s"] < 2 * row["wall_s"]
    assert (tmp_path / "planar3-90" / "plan" / "summary.json").is_file()
    started = time.perf_counter()
    late, = run_corpus([_planar3_run()], timeout_s=0.5)
    assert (late["outcome"], late["exit_code"]) == ("failed", None) and late["reason"].startswith("timeout")
    assert time.perf_counter() - started < 5.0 and late["wall_s"] < 1.0


def test_reason_of_a_refused_import_names_the_file_not_the_directory(tmp_path):
    stderr = f"reorient: error: {tmp_path}/tree1.urdf: link[limb0_link0_frame].inertial.mass: must be > 0 kg (got 0.0)\n"
    row = corpus._outcome(2, stderr, None, 900.0, 2.5, tmp_path)
    assert row["reason"] == "tree1.urdf: link[limb0_link0_frame].inertial.mass: must be > 0 kg (got 0.0)"
    assert (row["outcome"], row["exit_code"], row["duration_s"]) == ("failed", 2, None)
    crash = corpus._outcome(1, "Traceback (most recent call last):\n  File ...\nKeyError: 'x'\n", None, 900.0, 1.0,
                            tmp_path)
    assert (crash["outcome"], crash["reason"]) == ("failed", "traceback: KeyError: 'x'")
    late = corpus._outcome(None, "reorient solve: ...\n  mesh 259 iter   10  objective 3.1  infeasibility 2e-01  5.0 s\n",
                           None, 900.0, 900.1, tmp_path)
    assert late["reason"] == "timeout (no answer within 900 s); last: mesh 259 iter 10 objective 3.1 infeasibility 2e-01 5.0 s"
    summary = {"success": False, "message": "IPOPT converged", "duration": 2.0,
               "verification": {"reasons": ["attitude error 0.02 deg > 0.01 deg"], "min_clearance_m": 0.004},
               "params": {"bound": {"lower_bound_s": 1.5, "optimality_gap": 0.33}}, "iterations": 12}
    failed = corpus._outcome(1, "", summary, 900.0, 1.0, tmp_path)
    assert failed["reason"] == "IPOPT converged; not verified: attitude error 0.02 deg > 0.01 deg"
    assert (failed["duration_s"], failed["lower_bound_s"], failed["gap"], failed["min_clearance_m"]) == \
        (2.0, 1.5, 0.33, 0.004)


def test_report_files(tmp_path):
    rows = [{"group": "chains", "robot": "chain03", "joints": 2, "turn_deg": 90.0, "axis": "[1.000, 0.000, 0.000]",
             "outcome": "verified", "exit_code": 0, "reason": "", "wall_s": 3.2, "cpu_s": 3.0, "duration_s": 1.5,
             "lower_bound_s": 1.2, "gap": 0.25, "min_clearance_m": 0.012, "iterations": 40, "run": "chain03-90"},
            {"group": "quadrupeds", "robot": "a1", "joints": 12, "turn_deg": 180.0, "axis": "[0.000, 1.000, 0.000]",
             "outcome": "failed", "exit_code": 2, "reason": "a1.urdf: link[x].inertial.mass: must be > 0 kg (got 0.0)",
             "wall_s": 2.0, "cpu_s": 1.9, "duration_s": None, "lower_bound_s": None, "gap": None, "min_clearance_m": None,
             "iterations": None, "run": "a1-180"}]
    assert success_line(rows) == "1 of 2 runs verified, 0 refused (structural), 1 failed"
    md, table = write_corpus(rows, tmp_path, "reorient bench --corpus", "on a test machine")
    text = md.read_text()
    assert "`reorient bench --corpus`" in text and "**1 of 2 runs verified" in text and "indicative" in text
    assert "## Chains" in text and "## Quadrupeds" in text
    assert "- failed: `a1` 180 deg (exit 2): a1.urdf: link[x].inertial.mass: must be > 0 kg (got 0.0)" in text
    lines = table.read_text().splitlines()
    assert lines[1].split(",") == list(corpus.CSV_COLUMNS) and len(lines) == 4


def test_cli_options_need_corpus():
    from ocp.cli import main

    assert main(["bench", "--quick"]) == 2
    assert main(["bench", "--corpus", "--scaling"]) == 2
    assert main(["bench", "--corpus", "--only", "no-such-robot"]) == 2
