"""Kinematic trees, URDF input and locked joints against Pinocchio's own URDF parser.

The reference never shares our parser: every Pinocchio model here comes from
``pin.buildModelFromUrdf`` / ``buildModelFromXML`` with a free-flyer root, on the vendored URDF
files (solo12, the astronaut's human model, planar3.urdf) or on URDF text written by this file
straight from a :class:`Robot`'s fields (random trees, with each link's URDF frame turned by a
random rotation so that the frame conversion is exercised). Our side is the built-in robot
(a TOML file written once by ``reorient robot import``) or our own URDF import of the same text.

With ``v = [v_base; w_base; dtheta]`` (base twist in the root's local frame), Pinocchio's
centroidal map ``Ag`` (rows [linear; angular], world frame, about the system CM) gives, with the
root at identity attitude, ``Ag[3:6, 3:6] = A(theta)`` and ``Ag[3:6, joint columns] = -B(theta)``
(tests/test_dynamics.py derives this). Locked joints: Pinocchio's full model at the locked
angles, with the columns of the free joints only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ocp
from ocp.errors import InputError, RobotFileError
from ocp.model.chains import random_tree
from ocp.model.robot import lock_joints, parse_robot, robot_to_toml
from ocp.model.urdf import Overrides, parse_urdf

pin = pytest.importorskip("pinocchio")

URDF_DIR = Path(ocp.__file__).parent / "model" / "robots" / "urdf"
REL_TOL = 1e-12
N_CONFIGS = 20


def _rel(value: np.ndarray, reference: np.ndarray) -> float:
    return float(np.max(np.abs(value - reference)) / np.max(np.abs(reference)))


def _compare(robot: ocp.Robot, pin_model, locked: dict[str, float] | None = None, seed: int = 0) -> float:
    """Worst relative error of A, B, w1 and the CM about the root over random configurations."""
    data = pin_model.createData()
    model = ocp.momentum_model(robot)
    rng = np.random.default_rng(seed)
    cols = [pin_model.joints[pin_model.getJointId(jt.name)].idx_v for jt in robot.joints]
    worst = 0.0
    for _ in range(N_CONFIGS):
        theta = rng.uniform(-np.pi, np.pi, robot.n_joints)
        dtheta = rng.normal(size=robot.n_joints)
        q = pin.neutral(pin_model)
        for name, angle in [*zip(robot.joint_names, theta), *(locked or {}).items()]:
            joint = pin_model.joints[pin_model.getJointId(name)]
            # a continuous joint's configuration is (cos, sin): nq = 2
            q[joint.idx_q:joint.idx_q + joint.nq] = [angle] if joint.nq == 1 else [np.cos(angle), np.sin(angle)]
        ag = pin.computeCentroidalMap(pin_model, data, q).copy()
        a, b = np.asarray(model.A(theta)), np.asarray(model.B(theta))
        w1 = ocp.base_angular_velocity(robot, theta, dtheta)
        # Pinocchio's zero-momentum base twist for the same joint rates (locked joints at rest)
        v_joints = np.zeros(pin_model.nv - 6)
        v_joints[np.array(cols) - 6] = dtheta
        v_base = np.linalg.solve(ag[:, :6], -ag[:, 6:] @ v_joints)
        # every joint's position about the system CM, both sides (independent of how links merged)
        com = pin.centerOfMass(pin_model, data, q)
        theirs = np.array([data.oMi[pin_model.getJointId(jt.name)].translation - com for jt in robot.joints])
        rho = np.asarray(model.positions(theta))
        rot = np.asarray(model.rotations(theta))
        ours = np.array([rho[:, jt.parent] + rot[:, 3 * jt.parent:3 * jt.parent + 3] @ jt.at_parent
                         for jt in robot.joints])
        worst = max(worst, _rel(a, ag[3:6, 3:6]), _rel(b, -ag[3:6, cols]), _rel(w1, v_base[3:6]), _rel(ours, theirs))
    return worst


# --- built-in robots against Pinocchio on the vendored URDFs -----------------------------------


def test_solo12_matches_pinocchio_on_its_urdf():
    robot = ocp.load_robot("solo12")
    assert (robot.n_links, robot.n_joints) == (13, 12) and not robot.is_chain
    model = pin.buildModelFromUrdf(str(URDF_DIR / "solo12.urdf"), pin.JointModelFreeFlyer())
    assert robot.total_mass == pytest.approx(sum(i.mass for i in model.inertias), rel=1e-14)
    assert _compare(robot, model) <= REL_TOL


def test_astronaut_matches_pinocchio_with_the_other_joints_held():
    import tomllib
    robot = ocp.load_robot("astronaut")
    locked = tomllib.loads((URDF_DIR / "astronaut.overrides.toml").read_text())["locked"]
    model = pin.buildModelFromUrdf(str(URDF_DIR / "human.urdf"), pin.JointModelFreeFlyer())
    assert model.nv - 6 == robot.n_joints + len(locked) == 36
    assert set(robot.joint_names) == {f"{side}_{part}_{axis}" for side in ("left", "right")
                                      for part in ("hip", "shoulder") for axis in "ZXY"}
    assert robot.total_mass == pytest.approx(sum(i.mass for i in model.inertias), rel=1e-14)
    assert _compare(robot, model, locked) <= REL_TOL


def test_planar3_urdf_is_planar3():
    urdf = ocp.load_robot(str(URDF_DIR / "planar3.urdf"))
    toml = ocp.load_robot("planar3")
    rng = np.random.default_rng(5)
    a_u, a_t = ocp.momentum_model(urdf), ocp.momentum_model(toml)
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi, 2)
        for f in ("A", "B"):
            assert _rel(np.asarray(getattr(a_u, f)(th)), np.asarray(getattr(a_t, f)(th))) <= 1e-12
    assert np.array_equal(urdf.velocity_limits, toml.velocity_limits)
    assert np.array_equal(urdf.acceleration_limits, toml.acceleration_limits)
    model = pin.buildModelFromUrdf(str(URDF_DIR / "planar3.urdf"), pin.JointModelFreeFlyer())
    assert _compare(urdf, model) <= REL_TOL


# --- random trees written as URDF text (rotated link frames) -----------------------------------


def _urdf_of(robot: ocp.Robot, rng: np.random.Generator) -> str:
    """URDF text of ``robot`` with every link's frame at its parent joint and turned by a random
    rotation (the root's at its CM, as ours): what a CAD export looks like."""
    n = robot.n_links
    # ours -> URDF frame; the root's stays ours, the reference both sides share
    turn = [np.eye(3)] + [Rotation.random(random_state=rng).as_matrix() for _ in range(n - 1)]

    def xyz(v):
        return " ".join(repr(float(x)) for x in v)

    def rpy(m):
        return xyz(Rotation.from_matrix(m).as_euler("xyz"))

    origin = [np.zeros(3)] + [jt.at_child for jt in robot.joints]   # frame origin -> CM, ours: -at_child
    lines = ['<robot name="tree">']
    for i, link in enumerate(robot.links):
        r = turn[i]
        com = r.T @ (-origin[i]) if i > 0 else np.zeros(3)
        inertia = r.T @ link.inertia @ r
        lines += [f'<link name="{link.name}"><inertial><origin xyz="{xyz(com)}" rpy="0 0 0"/>',
                  f'<mass value="{link.mass!r}"/>',
                  '<inertia ixx="{!r}" ixy="{!r}" ixz="{!r}" iyy="{!r}" iyz="{!r}" izz="{!r}"/>'.format(
                      *(float(inertia[a, b]) for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))),
                  '</inertial></link>']
    for jt in robot.joints:
        p, c = jt.parent, jt.child
        # joint position in the parent's URDF frame: (its frame origin -> CM) + at_parent, turned
        pos = turn[p].T @ ((-origin[p] if p > 0 else np.zeros(3)) + jt.at_parent)
        rel = turn[p].T @ turn[c]
        axis = turn[c].T @ jt.axis
        lines += [f'<joint name="{jt.name}" type="continuous"><parent link="{robot.links[p].name}"/>',
                  f'<child link="{robot.links[c].name}"/><origin xyz="{xyz(pos)}" rpy="{rpy(rel)}"/>',
                  f'<axis xyz="{xyz(axis)}"/><limit effort="0" velocity="7"/></joint>']
    return "\n".join(lines + ["</robot>"])


@pytest.mark.parametrize("n, seed", [(4, 0), (7, 1), (12, 2), (16, 3)])
def test_random_trees_match_pinocchio(n, seed):
    robot = random_tree(n, seed)
    text = _urdf_of(robot, np.random.default_rng(seed))
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    # our model of the tree, built from the Robot's fields
    assert _compare(robot, model, seed=seed) <= REL_TOL
    # our URDF import of the same text: frames turned back to ours
    imported = parse_urdf(text, source="tree.urdf", overrides=Overrides(max_acceleration=300.0))
    assert _compare(imported, model, seed=seed + 10) <= 1e-11
    assert all(np.linalg.norm(jt.axis) == pytest.approx(1.0, abs=1e-15) for jt in imported.joints)


def test_fixed_joints_merge_like_pinocchio():
    """A tree with fixed joints: the merged robot against Pinocchio's model that keeps them."""
    robot = random_tree(9, 4)
    rng = np.random.default_rng(9)
    text = _urdf_of(robot, rng)
    for name in ("j2", "j5", "j8"):  # make three joints fixed
        text = text.replace(f'<joint name="{name}" type="continuous">', f'<joint name="{name}" type="fixed">')
    merged = parse_urdf(text, source="fixed.urdf", overrides=Overrides(max_acceleration=1.0))
    assert merged.n_joints == robot.n_joints - 3
    assert merged.total_mass == pytest.approx(robot.total_mass, rel=1e-14)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    assert _compare(merged, model) <= 1e-11
    # the same merge, by locking the joints at 0 in our own model instead of the URDF
    locked = lock_joints(robot, {"j2": 0.0, "j5": 0.0, "j8": 0.0})
    th = np.random.default_rng(1).uniform(-2, 2, merged.n_joints)
    for f in ("A", "B"):
        assert _rel(np.asarray(getattr(ocp.momentum_model(locked), f)(th)),
                    np.asarray(getattr(ocp.momentum_model(merged), f)(th))) <= 1e-11


# --- URDFs as they come: placeholder roots, massless frames (Pinocchio parses the same text) ------

# A quadruped leg pair written the way public URDFs are: a root frame whose placeholder inertia
# (1e-6 * ones(3, 3), singular) is fixed to the trunk; sensor and "shoulder" frames with an explicit
# <mass value="0"/> and zero inertia fixed to links; a massless frame between two revolute joints
# (a 2-axis hip); a foot of zero mass but non-zero inertia fixed to the shin (Bolt's); a massless
# leaf on a revolute joint (a gripper without inertial data), which carries no momentum.
PLACEHOLDERS = """<?xml version="1.0" encoding="utf-8"?>
<robot name="placeholders">
  <link name="base"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.000001"/>
    <inertia ixx="0.000001" ixy="0.000001" ixz="0.000001" iyy="0.000001" iyz="0.000001" izz="0.000001"/>
  </inertial></link>
  <joint name="floating_base" type="fixed"><parent link="base"/><child link="trunk"/>
    <origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <link name="trunk"><inertial><origin xyz="0.012 0.002 -0.004" rpy="0.1 -0.2 0.3"/><mass value="5.2"/>
    <inertia ixx="0.016" ixy="0.0001" ixz="-0.0002" iyy="0.037" iyz="0.00003" izz="0.045"/></inertial></link>
  <link name="imu"><inertial><origin xyz="0 0 0"/><mass value="0"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="imu_joint" type="fixed"><parent link="trunk"/><child link="imu"/>
    <origin xyz="-0.01 0.02 0.03" rpy="0.5 0 1.0"/></joint>
  <link name="L_hip"><inertial><origin xyz="0 0 0"/><mass value="0"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="L_hip_x" type="revolute"><parent link="trunk"/><child link="L_hip"/>
    <origin xyz="0.18 0.05 0" rpy="0 0 0.2"/><axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="20" velocity="20"/></joint>
  <link name="L_thigh"><inertial><origin xyz="-0.003 0.02 -0.03" rpy="0 0.4 0"/><mass value="0.7"/>
    <inertia ixx="0.002" ixy="-0.00001" ixz="0.0001" iyy="0.002" iyz="0.00002" izz="0.0006"/></inertial></link>
  <joint name="L_hip_y" type="revolute"><parent link="L_hip"/><child link="L_thigh"/>
    <origin xyz="0 0.08 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="3.0" effort="20" velocity="20"/></joint>
  <link name="L_thigh_shoulder"><inertial><origin xyz="0 0 0"/><mass value="0"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="L_thigh_shoulder_fixed" type="fixed"><parent link="L_thigh"/><child link="L_thigh_shoulder"/>
    <origin xyz="0 0.03 0"/></joint>
  <link name="L_calf"><inertial><origin xyz="0.004 0 -0.1"/><mass value="0.15"/>
    <inertia ixx="0.001" ixy="0" ixz="0.00001" iyy="0.001" iyz="0" izz="0.00003"/></inertial></link>
  <joint name="L_knee" type="continuous"><parent link="L_thigh"/><child link="L_calf"/>
    <origin xyz="0 0 -0.2" rpy="0.3 0 0"/><axis xyz="0 0.6 0.8"/><limit effort="20" velocity="20"/></joint>
  <link name="L_foot"><inertial><origin xyz="0 0 0"/><mass value="0"/>
    <inertia ixx="5.3e-07" ixy="0" ixz="0" iyy="5.7e-07" iyz="0" izz="8.4e-07"/></inertial></link>
  <joint name="L_foot_fixed" type="fixed"><parent link="L_calf"/><child link="L_foot"/>
    <origin xyz="0 0 -0.2"/></joint>
  <link name="R_thigh"><inertial><origin xyz="0 -0.02 -0.03"/><mass value="0.7"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0006"/></inertial></link>
  <joint name="R_hip" type="revolute"><parent link="trunk"/><child link="R_thigh"/>
    <origin xyz="0.18 -0.13 0" rpy="0 0.1 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="3.0" effort="20" velocity="20"/></joint>
  <link name="R_gripper"/>
  <joint name="R_gripper_joint" type="revolute"><parent link="R_thigh"/><child link="R_gripper"/>
    <origin xyz="0 0 -0.2"/><axis xyz="1 0 0"/><limit lower="0.2" upper="1.0" effort="1" velocity="1"/></joint>
  <link name="R_finger"><inertial><origin xyz="0 0 0"/><mass value="0"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="R_finger_joint" type="revolute"><parent link="R_gripper"/><child link="R_finger"/>
    <origin xyz="0 0 -0.02"/><axis xyz="0 1 0"/><limit lower="-1.0" upper="1.0" effort="1" velocity="1"/></joint>
</robot>
"""


def _held_joints(robot: ocp.Robot, pin_model) -> dict[str, float]:
    """Pinocchio's joints that our import holds at rest (0, or the limit nearest it)."""
    held = {}
    for name in pin_model.names[2:]:
        if name not in robot.joint_names:
            jid = pin_model.getJointId(name)
            iq = pin_model.joints[jid].idx_q
            lo, hi = pin_model.lowerPositionLimit[iq], pin_model.upperPositionLimit[iq]
            held[name] = float(min(max(0.0, lo), hi)) if pin_model.joints[jid].nq == 1 else 0.0
    return held


def _check_against_pinocchio(robot: ocp.Robot, model, tol: float) -> None:
    held = _held_joints(robot, model)
    assert robot.total_mass == pytest.approx(sum(i.mass for i in model.inertias), rel=1e-12)
    assert _compare(robot, model, held) <= tol
    # a held joint moves massless links only: its column of Pinocchio's centroidal map is zero
    data = model.createData()
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    ag = pin.computeCentroidalMap(model, data, q)
    for name in held:
        v = model.joints[model.getJointId(name)].idx_v
        assert np.max(np.abs(ag[:, v])) <= 1e-14 * np.max(np.abs(ag)), name


def test_placeholder_roots_and_massless_frames_match_pinocchio():
    robot = parse_urdf(PLACEHOLDERS.encode("utf-8"), source="placeholders.urdf",
                       overrides=Overrides(max_acceleration=300.0))
    assert robot.joint_names == ["L_hip_x", "L_hip_y", "L_knee", "R_hip"]
    assert robot.links[0].name == "base" and set(robot.links[0].merged) == {"trunk", "imu"}
    assert robot.links[1].mass == 0.0 and not np.any(robot.links[1].inertia)   # the 2-axis hip's frame
    assert "R_gripper_joint, R_finger_joint" in robot.description
    model = pin.buildModelFromXML(PLACEHOLDERS, pin.JointModelFreeFlyer())
    assert set(_held_joints(robot, model)) == {"R_gripper_joint", "R_finger_joint"}
    _check_against_pinocchio(robot, model, REL_TOL)


def test_placeholder_errors_name_the_element():
    def fails(edit, needle, *more):
        text = PLACEHOLDERS
        for old, new in (edit, *more):
            assert old in text
            text = text.replace(old, new, 1)
        with pytest.raises(RobotFileError) as info:
            parse_urdf(text.encode("utf-8"), source="p.urdf", overrides=Overrides(max_acceleration=300.0))
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith("p.urdf: ") and needle in msg, msg

    # the merged body must be physical: here the trunk's tensor is the one that breaks it
    fails(('ixx="0.016"', 'ixx="-0.016"'), "link[trunk].inertial.inertia: must be positive semi-definite")
    fails(('<mass value="5.2"/>', '<mass value="0.0"/>'), "link[base].inertial.mass (merged with trunk, imu): "
                                                           "must be > 0 kg when the inertia is not zero",
          ('<mass value="0.000001"/>', '<mass value="0"/>'))
    fails(('<mass value="0.7"/>', '<mass value="-0.7"/>'), "link[L_thigh].inertial.mass: must be > 0 kg, or 0")
    # a massless frame with inertia that moves on its own joint: a rotor without mass is not physical
    fails(('<link name="R_gripper"/>', ('<link name="R_gripper"><inertial><mass value="0"/><inertia ixx="1e-6" '
                                        'ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>')),
          "link[R_gripper].inertial.mass (merged with R_finger): must be > 0 kg when the inertia is not zero")
    # a leg so light that its merged body breaks the triangle inequality
    fails(('iyy="0.002" iyz="0" izz="0.0006"', 'iyy="0.0001" iyz="0" izz="0.0006"'),
          "link[R_thigh].inertial.inertia (merged with R_gripper, R_finger): violates the triangle inequality")


def _erd_robots() -> Path | None:
    """example-robot-data's robots directory, when installed (``pip install example-robot-data``)
    or named by EXAMPLE_ROBOT_DATA (the ``.../share/example-robot-data/robots`` directory)."""
    import os
    import sysconfig
    candidates = [Path(os.environ["EXAMPLE_ROBOT_DATA"])] if os.environ.get("EXAMPLE_ROBOT_DATA") else []
    for key in ("purelib", "platlib", "data"):
        candidates.append(Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots")
    candidates.append(Path("/opt/openrobots/share/example-robot-data/robots"))
    return next((c for c in candidates if (c / "a1_description").is_dir()), None)


ERD = _erd_robots()
ERD_URDFS = {  # legged robots of example-robot-data 6.0.0 with placeholder roots or massless frames
    "a1": "a1_description/urdf/a1.urdf", "go1": "go1_description/urdf/go1.urdf",
    "go2": "go2_description/urdf/go2.urdf", "b1": "b1_description/urdf/b1.urdf",
    "anymal_b": "anymal_b_simple_description/robots/anymal.urdf", "anymal_c": "anymal_c_simple_description/urdf/anymal.urdf",
    "hyq": "hyq_description/robots/hyq_no_sensors.urdf", "laikago": "laikago_description/urdf/laikago.urdf",
    "bolt": "bolt_description/robots/bolt.urdf", "alex": "alex_description/urdf/alex_nub_hands.urdf",
    "alexander": "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf",
}


@pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed (pip install example-robot-data)")
@pytest.mark.parametrize("name", list(ERD_URDFS))
def test_public_urdfs_match_pinocchio(name):
    path = ERD / ERD_URDFS[name]
    robot = ocp.load_robot(str(path), max_acceleration=300.0)
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    _check_against_pinocchio(robot, model, REL_TOL)


# --- locked joints ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_locked_robot_is_the_full_robot_with_those_joints_held(seed):
    robot = random_tree(10, seed)
    rng = np.random.default_rng(seed)
    names = list(rng.choice(robot.joint_names, size=4, replace=False))
    angles = {name: float(rng.uniform(-2, 2)) for name in names}
    locked = lock_joints(robot, angles)
    assert locked.n_joints == robot.n_joints - 4
    free = [robot.joint_index(name) for name in locked.joint_names]
    held = [robot.joint_index(name) for name in names]
    full, small = ocp.momentum_model(robot), ocp.momentum_model(locked)
    for _ in range(10):
        th = rng.uniform(-np.pi, np.pi, locked.n_joints)
        th_full = np.zeros(robot.n_joints)
        th_full[free] = th
        th_full[held] = [angles[n] for n in names]
        # the root is the same body in both, so the map agrees in its frame
        assert _rel(np.asarray(small.A(th)), np.asarray(full.A(th_full))) <= 1e-12
        assert _rel(np.asarray(small.B(th)), np.asarray(full.B(th_full))[:, free]) <= 1e-12
    # a merged link answers to the names of the links it absorbed
    for name in names:
        child = robot.links[robot.joints[robot.joint_index(name)].child].name
        assert locked.links[locked.link_index(child)].mass >= robot.links[robot.link_index(child)].mass


def test_lock_joints_errors():
    robot = random_tree(5, 0)
    with pytest.raises(InputError, match="locked.nope: unknown joint"):
        lock_joints(robot, {"nope": 0.1})
    with pytest.raises(InputError, match="no movable joint"):
        lock_joints(robot, {name: 0.0 for name in robot.joint_names})
    limited = robot.with_limits(position=np.tile([-1.0, 1.0], (4, 1)))
    with pytest.raises(InputError, match="outside the joint's limits"):
        lock_joints(limited, {"j1": 1.5})


def test_scenario_locks_and_names_joint_start(tmp_path):
    robot = tmp_path / "tree.toml"
    robot.write_text(robot_to_toml(random_tree(6, 3)))
    path = tmp_path / "s.toml"
    path.write_text('robot = "tree.toml"\ntarget_attitude = [0, 0, 90]\nlocked = {j2 = 0.4}\n'
                    'joint_start = {j4 = 0.25, j1 = -0.5}\n')
    problem = ocp.load_scenario(path)
    assert problem.robot.joint_names == ["j1", "j3", "j4", "j5"]
    np.testing.assert_array_equal(problem.joint_start, [-0.5, 0.0, 0.25, 0.0])
    path.write_text('robot = "tree.toml"\ntarget_attitude = [0, 0, 90]\nlocked = {j2 = 0.4}\njoint_start = {j2 = 0.1}\n')
    with pytest.raises(InputError, match=r"joint_start\.j2: unknown or locked joint"):
        ocp.load_scenario(path)


# --- the tree form of robot TOML files ----------------------------------------------------------

TREE = """
name = "y"
[[link]]
name = "arm"
mass = 1.0
inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]
[[link]]
name = "body"
mass = 2.0
inertia = [[0.02, 0, 0], [0, 0.03, 0], [0, 0, 0.04]]
[[link]]
name = "leg"
mass = 1.5
inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.015]]
[[joint]]
name = "shoulder"
parent = "body"
child = "arm"
at_parent = [0.1, 0.05, 0]
at_child = [-0.1, 0, 0]
axis = [0, 0, 1]
[[joint]]
name = "hip"
parent = "body"
child = "leg"
at_parent = [-0.1, 0.05, 0]
at_child = [0.0, 0.1, 0]
axis = [0, 1, 0]
max_acceleration = 10.0
"""


def test_tree_form_reorders_links_parents_first():
    robot = parse_robot(TREE, source="y.toml")
    assert [link.name for link in robot.links] == ["body", "arm", "leg"]
    assert [(jt.parent, jt.child) for jt in robot.joints] == [(0, 1), (0, 2)]
    assert robot.joint_names == ["shoulder", "hip"]
    assert parse_robot(robot_to_toml(robot)) == robot


@pytest.mark.parametrize("edit, field, words", [
    (('child = "leg"', 'child = "arm"'), "joint[2].child", "child of two joints"),
    (('child = "leg"', 'child = "body"'), "joint[2].child", "to itself"),
    (('child = "leg"', 'child = "foot"'), "joint[2].child", "unknown link"),
    (('name = "hip"\nparent = "body"', 'name = "hip"\nparent = "arm2"'), "joint[2].parent", "unknown link"),
    (('name = "hip"', 'name = "hip"\ntype = "prismatic"'), "joint[2].type", "not supported"),
    (('name = "hip"', 'name = "hip"\ntype = "floating"'), "joint[2].type", "not supported"),
    (('mass = 1.5', 'mass = 0.0'), "link[3].mass", "massless"),
    (('mass = 1.5', 'mass = -1.5'), "link[3].mass", "> 0"),
])
def test_tree_form_errors_name_the_field(edit, field, words):
    text = TREE.replace(*edit, 1)
    assert text != TREE
    with pytest.raises(RobotFileError) as info:
        parse_robot(text, source="y.toml")
    msg = str(info.value)
    assert "\n" not in msg and info.value.field == field and words in msg, msg


def test_tree_form_cycle():
    extra = TREE + """
[[link]]
name = "tail"
mass = 0.5
inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]
[[joint]]
name = "loop"
parent = "leg"
child = "tail"
at_parent = [0, 0, 0.1]
at_child = [0, 0, -0.1]
axis = [1, 0, 0]
"""
    # leg and tail hang from each other, body and arm from nothing that reaches them
    text = extra.replace('name = "hip"\nparent = "body"', 'name = "hip"\nparent = "tail"')
    with pytest.raises(RobotFileError, match="cycle") as info:
        parse_robot(text, source="y.toml")
    assert info.value.field == "joint" and "leg" in str(info.value) and "tail" in str(info.value)


def test_tree_form_two_roots_is_disconnected():
    text = TREE.replace('[[joint]]\nname = "hip"', '[[other]]\nname = "hip"').split("[[other]]")[0]
    with pytest.raises(RobotFileError, match="disconnected"):
        parse_robot(text, source="y.toml")


def test_fixed_joint_in_toml_lumps_mass_by_the_parallel_axis_theorem():
    text = TREE.replace('name = "hip"', 'name = "hip"\ntype = "fixed"').replace(
        'axis = [0, 1, 0]\nmax_acceleration = 10.0', "")
    robot = parse_robot(text, source="y.toml")
    assert robot.n_links == 2 and robot.links[0].merged == ("leg",)
    m1, m2 = 2.0, 1.5
    d = np.array([-0.1, 0.05, 0.0]) - np.array([0.0, 0.1, 0.0])   # leg CM in the body frame
    cm = m2 * d / (m1 + m2)
    expected = np.diag([0.02, 0.03, 0.04]) + np.diag([0.01, 0.01, 0.015])
    for m, r in ((m1, -cm), (m2, d - cm)):
        expected = expected + m * (r @ r * np.eye(3) - np.outer(r, r))
    np.testing.assert_allclose(robot.links[0].inertia, expected, rtol=1e-14, atol=0)
    np.testing.assert_allclose(robot.joints[0].at_parent, np.array([0.1, 0.05, 0]) - cm, rtol=0, atol=1e-16)


@pytest.mark.parametrize("make", [
    lambda: ocp.load_robot("planar3"), lambda: ocp.load_robot("spatial4"), lambda: ocp.load_robot("solo12"),
    lambda: ocp.load_robot("astronaut"), lambda: random_tree(11, 5),
    lambda: lock_joints(random_tree(8, 2), {"j3": 0.7, "j6": -1.1})])
def test_toml_writer_round_trips(make):
    robot = make()
    again = parse_robot(robot_to_toml(robot), source="again.toml")
    assert again == robot and again.key() == robot.key()
    assert again.joint_names == robot.joint_names
    for a, b in zip(again.joints, robot.joints):
        assert (a.limits, a.max_velocity, a.max_acceleration, a.max_torque) == \
            (b.limits, b.max_velocity, b.max_acceleration, b.max_torque)


def test_key_covers_the_tree_structure():
    robot = random_tree(6, 0)
    joints = list(robot.joints)
    k = next(i for i, jt in enumerate(joints) if jt.parent > 0)
    moved = ocp.Joint(**{**{f: getattr(joints[k], f) for f in ocp.Joint.__dataclass_fields__}, "parent": 0})
    joints[k] = moved
    other = ocp.Robot(robot.name, robot.links, tuple(joints))
    assert other != robot and hash(other) != hash(robot)


def test_planar3_urdf_solves_to_the_same_duration():
    """``reorient solve planar3-flip --robot planar3.urdf`` plans what the TOML robot plans."""
    from ocp.problem.limits import Limits
    problem = ocp.load_scenario("planar3-flip")
    urdf = ocp.load_robot(str(URDF_DIR / "planar3.urdf"))
    settings = ocp.SolverSettings()
    a = ocp.solve(problem, settings)
    b = ocp.solve(problem.replace(robot=urdf, limits=Limits.from_robot(urdf)), settings)
    assert a.success and b.success
    assert abs(b.duration - a.duration) <= 1e-6 * a.duration
