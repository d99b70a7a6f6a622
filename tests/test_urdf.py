"""URDF input errors through the command line: exit code 2, one line naming file and element.

Every case starts from a valid 3-link URDF (``GOOD``, planar3-like), changes one thing, and runs
``reorient robot import`` in-process (one case also as a subprocess, to see that no traceback
reaches the terminal). Also: the overrides file, ``--max-acceleration``, ``--force``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ocp
from ocp.cli import main
from ocp.model.urdf import Overrides, parse_urdf

GOOD = """<?xml version="1.0"?>
<robot name="three">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="2.5e-4"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.1 0.04 0.02"/></geometry></collision>
  </link>
  <link name="mid">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.2"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="2.5e-4"/></inertial>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.01" length="0.08"/></geometry></collision>
  </link>
  <link name="tip">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.2"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="2.5e-4"/></inertial>
    <collision><origin xyz="0.08 0 0"/><geometry><sphere radius="0.015"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="mid"/><origin xyz="0.06 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" velocity="7" effort="2"/>
  </joint>
  <joint name="j2" type="continuous">
    <parent link="mid"/><child link="tip"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>
    <limit velocity="5" effort="1"/>
  </joint>
</robot>
"""
OVERRIDES = "max_acceleration = 300.0\n"


def _write(tmp_path: Path, text: str, overrides: str | None = OVERRIDES) -> Path:
    path = tmp_path / "three.urdf"
    path.write_text(text, encoding="utf-8")
    if overrides is not None:
        (tmp_path / "three.overrides.toml").write_text(overrides, encoding="utf-8")
    return path


def _import_fails(tmp_path, capsys, text: str, overrides: str | None = OVERRIDES) -> str:
    path = _write(tmp_path, text, overrides)
    out = tmp_path / "out.toml"
    assert main(["robot", "import", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not out.exists()
    assert path.read_text(encoding="utf-8") == text   # nothing a user wrote is touched
    return err


def test_good_urdf_imports(tmp_path, capsys):
    path = _write(tmp_path, GOOD)
    out = tmp_path / "three.toml"
    assert main(["robot", "import", str(path), "--out", str(out)]) == 0
    robot = ocp.load_robot(out)
    assert robot == ocp.load_robot(path)
    assert robot.joint_names == ["j1", "j2"] and robot.is_chain
    assert robot.joints[0].limits == (-1.5, 1.5) and robot.joints[1].limits is None
    np.testing.assert_array_equal(robot.velocity_limits, [7.0, 5.0])
    np.testing.assert_array_equal(robot.acceleration_limits, [300.0, 300.0])
    np.testing.assert_array_equal(robot.torque_limits, [2.0, 1.0])
    # primitives became capsules, in the link frame about the CM (ocp/model/capsule_fit.py; its
    # tests check enclosure and the excess by brute force)
    base, mid, tip = robot.links
    assert len(base.capsules) == 2   # the 100 x 40 x 20 mm box: two capsules side by side, 10 mm out
    assert all(abs(c.a[1]) == pytest.approx(0.01, abs=2e-3) and c.radius <= 0.0151 for c in base.capsules)
    cap, = mid.capsules              # the 10 mm x 80 mm rod along x: one capsule, a little shorter
    ends = sorted([cap.a[0], cap.b[0]])
    assert -0.04 < ends[0] < -0.03 and 0.03 < ends[1] < 0.04 and 0.01 <= cap.radius <= 0.0103
    np.testing.assert_allclose(np.r_[cap.a[1:], cap.b[1:]], 0.0, atol=1e-12)
    np.testing.assert_allclose(tip.capsules[0].a, [0.03, 0, 0], atol=1e-15)
    assert tip.capsules[0].radius == 0.015
    # refuses to overwrite
    assert main(["robot", "import", str(path), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["robot", "import", str(path), "--out", str(out), "--force"]) == 0


def test_squat_primitives_get_enclosing_capsules_in_the_link_frame(tmp_path):
    """A rotor cylinder (r 35 mm, l 20 mm) turned and moved by its <origin>, on the tip: its
    capsules, in the tip's frame about its CM, cover points sampled on the rotor's faces and
    rims (brute force here; tests/test_capsule_fit.py measures the excess)."""
    from scipy.spatial.transform import Rotation

    rpy, xyz = (0.3, -0.5, 1.1), np.array([0.09, 0.01, -0.02])
    rotor = (f'<collision><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
             '<geometry><cylinder radius="0.035" length="0.02"/></geometry></collision>')
    text = GOOD.replace('<geometry><sphere radius="0.015"/></geometry></collision>',
                        '<geometry><sphere radius="0.015"/></geometry></collision>' + rotor)
    tip = ocp.load_robot(_write(tmp_path, text)).links[2]
    assert len(tip.capsules) == 1 + 4
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 2 * np.pi, 20000)
    r = 0.035 * np.sqrt(rng.uniform(0, 1, 20000))
    faces = np.column_stack([r * np.cos(a), r * np.sin(a), rng.choice([-0.01, 0.01], 20000)])
    rims = np.column_stack([0.035 * np.cos(a), 0.035 * np.sin(a), rng.uniform(-0.01, 0.01, 20000)])
    rims[:2000, 2] = np.sign(rims[:2000, 2]) * 0.01
    local = np.vstack([faces, rims])
    # URDF's rpy is extrinsic x-y-z; the tip's CM sits 0.05 m along x in its URDF frame
    points = local @ Rotation.from_euler("xyz", rpy).as_matrix().T + xyz - [0.05, 0.0, 0.0]
    gaps = []
    for cap in tip.capsules[1:]:
        d = cap.b - cap.a
        t = np.clip((points - cap.a) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
        gaps.append(np.linalg.norm(points - cap.a - t[:, None] * d, axis=1) - cap.radius)
    assert float(np.max(np.min(gaps, axis=0))) <= 1e-12
    # ... and stick out at most 8.5 mm (7 mm is the target; one capsule stuck out 35 mm): points of
    # spheres swept along each capsule, taken back to the rotor's frame
    u = rng.normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s = rng.uniform(0, 1, 20000)[:, None]
    swept = np.vstack([cap.a + s * (cap.b - cap.a) + cap.radius * u for cap in tip.capsules[1:]])
    back = (swept + [0.05, 0.0, 0.0] - xyz) @ Rotation.from_euler("xyz", rpy).as_matrix()
    out = np.hypot(np.maximum(np.hypot(back[:, 0], back[:, 1]) - 0.035, 0), np.maximum(np.abs(back[:, 2]) - 0.01, 0))
    assert 0.007 < float(out.max()) <= 0.0085


@pytest.mark.parametrize("edit, needle", [
    (("<robot", "<robt"), "not valid XML"),
    (("<robot name=\"three\">", "<robot name=\"three\"><link"), "not valid XML"),
    (('<mass value="0.2"/>', '<mass value="0"/>'), "link[base].inertial.mass: must be > 0 kg"),
    (('<mass value="0.2"/>', '<mass value="-0.2"/>'), "link[base].inertial.mass: must be > 0 kg"),
    (('<mass value="0.2"/>', ''), "link[base].inertial.mass: missing"),
    (('<inertia ixx="1e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="2.5e-4"/>', ''),
     "link[base].inertial.inertia: missing"),
    (('ixx="1e-4" ixy="0"', 'ixx="-1e-4" ixy="0"'), "link[base].inertial.inertia: must be positive definite"),
    (('ixx="1e-4" ixy="0"', 'ixx="1e-5" ixy="0"'), "link[base].inertial.inertia: violates the triangle"),
    (('ixx="1e-4" ixy="0"', 'ixx="1e-4" ixy="2e-4"'), "link[base].inertial.inertia: must be positive definite"),
    (('type="revolute"', 'type="prismatic"'), "joint[j1].type: joint type 'prismatic' is not supported"),
    (('type="revolute"', 'type="floating"'), "joint[j1].type: joint type 'floating' is not supported"),
    (('type="revolute"', 'type="planar"'), "joint[j1].type: joint type 'planar' is not supported"),
    (('<limit velocity="5" effort="1"/>', '<limit velocity="5" effort="1"/><mimic joint="j1"/>'),
     "joint[j2].mimic: mimic joints are not supported"),
    (('<limit lower="-1.5" upper="1.5" velocity="7" effort="2"/>', ''), "joint[j1].limit: missing"),
    (('lower="-1.5" upper="1.5"', 'lower="1.5" upper="-1.5"'), "joint[j1].limit: needs lower < upper"),
    (('velocity="7"', 'velocity="-7"'), "joint[j1].limit.velocity: must be > 0"),
    (('<axis xyz="0 0 1"/>\n    <limit lower', '<axis xyz="0 0 0"/>\n    <limit lower'), "joint[j1].axis: must be a non-zero"),
    (('<parent link="mid"/><child link="tip"/>', '<parent link="base"/><child link="mid"/>'),
     "joint[j2].child: link 'mid' is the child of two joints"),
    (('<child link="tip"/>', '<child link="mid"/>'), "joint[j2].child: joint 'j2' joins link 'mid' to itself"),
    (('<parent link="mid"/>', '<parent link="nowhere"/>'), "joint[j2].parent: unknown link 'nowhere'"),
])
def test_urdf_errors(tmp_path, capsys, edit, needle):
    text = GOOD.replace(*edit, 1)
    assert text != GOOD
    err = _import_fails(tmp_path, capsys, text)
    assert needle in err and "three.urdf" in err, err


def _tip_inertial(text: str, inertial: str) -> str:
    """``text`` with the tip link's <inertial> element replaced."""
    start = text.index("<inertial>", text.index('<link name="tip">'))
    return text[:start] + inertial + text[text.index("</inertial>", start) + len("</inertial>"):]


ZERO_INERTIAL = ('<inertial><origin xyz="0 0 0"/><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" '
                 'izz="0"/></inertial>')


@pytest.mark.parametrize("inertial", ["", ZERO_INERTIAL])
def test_massless_moving_leaf_is_held_at_rest(tmp_path, inertial):
    """A massless leaf on a revolute joint carries no momentum: the joint is held (at 0, or at its
    limit nearest 0) and the leaf merges into its parent, keeping its collision geometry."""
    robot = ocp.load_robot(_write(tmp_path, _tip_inertial(GOOD, inertial)))
    assert robot.joint_names == ["j1"] and robot.links[1].merged == ("tip",)
    assert robot.description == "imported from three.urdf; held at rest (they move massless links only): j2"
    # the tip's sphere, 0.08 m beyond j2 (0.1 m from mid's frame, whose CM is at 0.05 m)
    np.testing.assert_allclose(robot.links[1].capsules[-1].a, [0.13, 0, 0], atol=1e-15)
    # at 0.5 rad when 0 is outside the joint's range [0.5, 1.0]
    text = GOOD.replace('type="continuous"', 'type="revolute"').replace(
        '<limit velocity="5" effort="1"/>', '<limit lower="0.5" upper="1.0" velocity="5" effort="1"/>')
    robot = ocp.load_robot(_write(tmp_path, _tip_inertial(text, inertial)))
    np.testing.assert_allclose(robot.links[1].capsules[-1].a, [0.05 + 0.08 * np.cos(0.5), 0.08 * np.sin(0.5), 0],
                               atol=1e-15)


def test_massless_leaf_with_inertia_is_an_error(tmp_path, capsys):
    err = _import_fails(tmp_path, capsys, _tip_inertial(GOOD, ZERO_INERTIAL.replace('ixx="0"', 'ixx="1e-6"')))
    assert "three.urdf: link[tip].inertial.mass: must be > 0 kg when the inertia is not zero" in err


@pytest.mark.parametrize("declaration, encoding", [
    ('<?xml version="1.0" encoding="utf-8"?>', "utf-8"),
    ('<?xml version="1.0" encoding="UTF-8"?>', "utf-8-sig"),             # with a byte-order mark
    ("<?xml version='1.0' encoding='ISO-8859-1'?>", "latin-1"),
    ('<?xml version="1.0" encoding="windows-1252"?>', "cp1252"),
    ('<?xml version="1.0" encoding="utf-16"?>', "utf-16"),
    ("", "latin-1"),                                                     # undeclared, not UTF-8
])
def test_urdf_in_any_declared_encoding(tmp_path, declaration, encoding):
    text = GOOD.replace('<?xml version="1.0"?>', declaration).replace('<robot name="three">',
                                                                       '<robot name="three"><!-- bras articulé -->')
    path = tmp_path / "three.urdf"
    path.write_bytes(text.encode(encoding))
    (tmp_path / "three.overrides.toml").write_text(OVERRIDES)
    (tmp_path / "ref").mkdir()
    reference = ocp.load_robot(_write(tmp_path / "ref", GOOD))
    robot = ocp.load_robot(path)
    assert robot == reference and robot.name == "three" and robot.joint_names == ["j1", "j2"]
    if encoding == "utf-8":  # the same text as a Python string (a declared encoding is then moot)
        assert parse_urdf(text, source="three.urdf", overrides=Overrides(max_acceleration=300.0)) == reference


def test_mimic_joints_are_accepted_when_locked_or_fixed(tmp_path, capsys):
    mimic = GOOD.replace('<limit velocity="5" effort="1"/>', '<limit velocity="5" effort="1"/><mimic joint="j1"/>')
    err = _import_fails(tmp_path, capsys, mimic)
    assert "joint[j2].mimic: mimic joints are not supported" in err and "(locked = {j2 = 0.0} in three.overrides.toml)" in err
    robot = ocp.load_robot(_write(tmp_path, mimic, OVERRIDES + "locked = {j2 = 0.0}\n"))
    assert robot.joint_names == ["j1"]
    fixed = mimic.replace('<joint name="j2" type="continuous">', '<joint name="j2" type="fixed">')
    assert ocp.load_robot(_write(tmp_path, fixed)).joint_names == ["j1"]


def test_zero_velocity_limit_is_no_limit(tmp_path):
    robot = ocp.load_robot(_write(tmp_path, GOOD.replace('velocity="7"', 'velocity="0"')))
    assert robot.joints[0].max_velocity is None and robot.joints[1].max_velocity == 5.0


def test_massless_frames_between_joints_and_fixed_leaves_are_fine(tmp_path):
    text = GOOD.replace('</robot>', '<link name="sensor"/><joint name="mount" type="fixed"><parent link="tip"/>'
                                    '<child link="sensor"/><origin xyz="0.1 0 0"/></joint></robot>')
    robot = ocp.load_robot(_write(tmp_path, text))
    assert robot.n_links == 3 and robot.links[2].merged == ("sensor",)


def test_missing_acceleration_names_every_joint(tmp_path, capsys):
    err = _import_fails(tmp_path, capsys, GOOD, overrides=None)
    assert "joint: no acceleration limit for j1, j2" in err and "three.overrides.toml" in err
    path = tmp_path / "three.urdf"
    out = tmp_path / "ok.toml"
    assert main(["robot", "import", str(path), "--out", str(out), "--max-acceleration", "50"]) == 0
    np.testing.assert_array_equal(ocp.load_robot(out).acceleration_limits, [50.0, 50.0])
    # the overrides' per-joint value wins over the default and the command line
    (tmp_path / "three.overrides.toml").write_text("max_acceleration = 100.0\n[joint.j2]\nmax_acceleration = 20.0\n"
                                                   "max_velocity = 3.0\nlimits = [-2.0, 2.0]\n")
    robot = ocp.load_robot(path, max_acceleration=7.0)
    np.testing.assert_array_equal(robot.acceleration_limits, [100.0, 20.0])
    assert robot.joints[1].limits == (-2.0, 2.0) and robot.joints[1].max_velocity == 3.0


@pytest.mark.parametrize("overrides, needle", [
    ("max_acceleration = 300.0\n[joint.j9]\nmax_velocity = 1.0\n", "three.overrides.toml: joint.j9: unknown joint"),
    ("max_acceleration = 300.0\n[joint.j1]\nmax_speed = 1.0\n", "joint.j1.max_speed: unknown key"),
    ("max_acceleration = -3.0\n", "max_acceleration: must be > 0"),
    ("max_acceleration = 300.0\nlocked = {j7 = 0.1}\n", "locked.j7: unknown joint"),
    ("max_acceleration = 300.0\nlocked = {j1 = 2.0}\n", "locked.j1: 2 rad is outside the joint's limits"),
    ("max_acceleration = 300.0\nallowed_collisions = [[\"base\", \"nope\"]]\n", "allowed_collisions[0]: unknown link"),
    ("max_acceleration = [300.0\n", "not valid TOML"),
    ("max_acceleration = 300.0\n[[link.tipp.capsule]]\na = [0, 0, 0]\nradius = 0.1\n", "link.tipp: unknown link"),
])
def test_overrides_errors(tmp_path, capsys, overrides, needle):
    err = _import_fails(tmp_path, capsys, GOOD, overrides=overrides)
    assert needle in err, err


def test_locked_joint_in_overrides(tmp_path):
    robot = ocp.load_robot(_write(tmp_path, GOOD, OVERRIDES + "locked = {j2 = 0.5}\n"))
    assert robot.n_joints == 1 and robot.links[1].merged == ("tip",)


def test_solve_with_a_bad_urdf_robot_exits_2_without_traceback(tmp_path):
    path = _write(tmp_path, GOOD.replace('type="revolute"', 'type="prismatic"'))
    proc = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", "planar3-flip", "--robot", str(path),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and "joint[j1].type" in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


def test_urdf_robot_in_a_scenario_and_max_acceleration(tmp_path):
    _write(tmp_path, GOOD, overrides=None)
    scen = tmp_path / "s.toml"
    scen.write_text('robot = "three.urdf"\ntarget_attitude = [0, 0, 30]\nmax_acceleration = 40.0\n')
    problem = ocp.load_scenario(scen)
    np.testing.assert_array_equal(problem.limits.acceleration, [40.0, 40.0])
    scen.write_text('robot = "three.urdf"\ntarget_attitude = [0, 0, 30]\n')
    with pytest.raises(ocp.RobotFileError, match="no acceleration limit for j1, j2"):
        ocp.load_scenario(scen)
    np.testing.assert_array_equal(ocp.load_scenario(scen, max_acceleration=9.0).limits.acceleration, [9.0, 9.0])
