"""Zero-momentum joint torques (ocp.model.inverse_dynamics) against Pinocchio's RNEA.

The reference is Pinocchio's recursive Newton-Euler algorithm on a free-flyer model built here
from the robot's link data (not from our kinematics): the root joint frame is link 1's frame with
its origin at link 1's CM, then one ``JointModelRevoluteUnaligned(axis)`` per joint, placed at the
joint in its parent's joint frame and carrying its link's inertia with the CM at ``-at_child``.
Gravity is off. The base velocity ``v_b`` and acceleration ``a_b`` come from Pinocchio's
centroidal map: zero momentum ``Ag v = 0``, and its time derivative ``Ag a + dAg v = 0``. The
RNEA torques of the joints must equal ours to ``REL_TOL`` (relative to their largest entry), and
the base wrench of the RNEA result must vanish (no external force keeps the momentum at zero).

Robots: planar3, spatial4, seeded random chains, and a hand-built kinematic tree (a body with two
branches, one of them two links long) given to the momentum map through ``Robot.topology``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ocp
from ocp.errors import RobotFileError
from ocp.model.chains import random_chain
from ocp.model.inverse_dynamics import inverse_dynamics, joint_power, joint_torques
from ocp.model.robot import Joint, Link, Robot, parse_robot

pin = pytest.importorskip("pinocchio")

N_CONFIGS = 20
REL_TOL = 1e-9
BASE_WRENCH_TOL = 1e-11   # base wrench, relative to the largest joint torque


def _tree_robot() -> Robot:
    """Links 0 (body), 1 and 3 (one branch), 2 (another branch): joints 0->1, 0->2, 1->3."""
    rng = np.random.default_rng(42)
    links = []
    for i in range(4):
        rot = Rotation.random(random_state=rng).as_matrix()
        moments = rng.uniform(0.5, 1.0, size=3) * [1e-3, 2e-3, 2.5e-3][i % 3]
        links.append(Link(name=f"l{i}", mass=float(rng.uniform(0.2, 1.5)), inertia=rot @ np.diag(moments) @ rot.T))
    axes = [rng.normal(size=3) for _ in range(3)]
    places = ((0, 1, np.array([0.12, 0.03, -0.01]), np.array([-0.08, 0.01, 0.0])),
              (0, 2, np.array([-0.1, 0.05, 0.02]), np.array([0.07, 0.0, 0.01])),
              (1, 3, np.array([0.09, -0.02, 0.0]), np.array([-0.1, 0.0, 0.02])))
    joints = tuple(Joint(f"j{k}", a / np.linalg.norm(a), *place) for k, (a, place) in enumerate(zip(axes, places)))
    return Robot(name="tree4", links=tuple(links), joints=joints)


def _placements(robot: Robot) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(parent, at_parent, at_child) of each joint, read from the robot's joints (not our kinematics)."""
    return [(jt.parent, jt.at_parent, jt.at_child) for jt in robot.joints]


def _pin_model(robot: Robot, placements: list[tuple[int, np.ndarray, np.ndarray]]):
    """Pinocchio free-flyer model (module docstring); ``placements`` in joint order."""
    model = pin.Model()
    links = robot.links
    joint_of = [model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")]
    cm_in_frame = [np.zeros(3)]   # each link's CM in its joint frame
    model.appendBodyToJoint(joint_of[0], pin.Inertia(links[0].mass, np.zeros(3), links[0].inertia),
                            pin.SE3.Identity())
    for k, (joint, (parent, at_parent, at_child)) in enumerate(zip(robot.joints, placements)):
        jid = model.addJoint(joint_of[parent], pin.JointModelRevoluteUnaligned(np.asarray(joint.axis, float)),
                             pin.SE3(np.eye(3), cm_in_frame[parent] + np.asarray(at_parent)), joint.name)
        cm = -np.asarray(at_child, float)
        model.appendBodyToJoint(jid, pin.Inertia(links[k + 1].mass, cm, links[k + 1].inertia), pin.SE3.Identity())
        joint_of.append(jid)
        cm_in_frame.append(cm)
    model.gravity = pin.Motion.Zero()
    return model


def _pin_torques(model, theta, dtheta, ddtheta, quat_xyzw):
    """RNEA at zero centroidal momentum: (joint torques (j,), base wrench (6,))."""
    data = model.createData()
    q = np.concatenate([np.zeros(3), quat_xyzw, theta])
    ag = pin.computeCentroidalMap(model, data, q).copy()
    v = np.concatenate([np.linalg.solve(ag[:, :6], -ag[:, 6:] @ dtheta), dtheta])
    pin.computeCentroidalMapTimeVariation(model, data, q, v)
    a_base = np.linalg.solve(ag[:, :6], -(ag[:, 6:] @ ddtheta + data.dAg @ v))
    tau = pin.rnea(model, data, q, v, np.concatenate([a_base, ddtheta]))
    return tau[6:].copy(), tau[:6].copy()


def _robot(spec: str) -> Robot:
    if spec == "tree4":
        return _tree_robot()
    if spec.startswith("random:"):
        _, n, seed, kind = spec.split(":")
        return random_chain(int(n), int(seed), planar=(kind == "planar"))
    return ocp.load_robot(spec)


SPECS = ["planar3", "spatial4", "tree4"] + [f"random:{n}:{seed}:{kind}" for n in (3, 5, 8) for seed in (0, 1)
                                            for kind in ("planar", "spatial")]


@pytest.mark.parametrize("spec", SPECS)
def test_torques_match_pinocchio_rnea(spec):
    robot = _robot(spec)
    placements = _placements(robot)
    model = _pin_model(robot, placements)
    j = robot.n_joints
    rng = np.random.default_rng([7, SPECS.index(spec)])
    theta = rng.uniform(-np.pi, np.pi, size=(N_CONFIGS, j))
    dtheta = rng.normal(scale=3.0, size=(N_CONFIGS, j))
    ddtheta = rng.normal(scale=100.0, size=(N_CONFIGS, j))
    ours = joint_torques(robot, theta, dtheta, ddtheta)
    assert ours.shape == (N_CONFIGS, j)
    for k in range(N_CONFIGS):
        quat = Rotation.random(random_state=rng).as_quat()   # scalar last; torques do not depend on it
        ref, wrench = _pin_torques(model, theta[k], dtheta[k], ddtheta[k], quat)
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(ours[k] - ref)) <= REL_TOL * scale, f"{spec} config {k}: {ours[k]} vs {ref}"
        assert np.max(np.abs(wrench)) <= BASE_WRENCH_TOL * scale, f"{spec} config {k}: base wrench {wrench}"


@pytest.mark.parametrize("spec", ["tree4", "solo12", "astronaut", "random:8:1:spatial"])
def test_newton_euler_torques_equal_the_lagrangian_route(spec):
    """``tau`` (Newton-Euler) against ``M(theta) ddtheta + bias`` (AD of the kinetic energy): two
    derivations that share only the link kinematics, on trees and a long chain."""
    robot = _robot(spec)
    idyn = inverse_dynamics(robot)
    j = robot.n_joints
    rng = np.random.default_rng([11, j])
    for _ in range(10):
        th, dth, ddth = rng.uniform(-np.pi, np.pi, j), rng.normal(scale=3.0, size=j), rng.normal(scale=100.0, size=j)
        ne = np.asarray(idyn.tau(th, dth, ddth)).ravel()
        lagrange = np.asarray(idyn.mass_matrix(th)) @ ddth + np.asarray(idyn.bias(th, dth)).ravel()
        assert np.max(np.abs(ne - lagrange)) <= 1e-12 * np.max(np.abs(lagrange))


def test_tree_is_not_a_chain():
    # the tree's momentum map differs from the chain read off the same links (a meaningful case)
    tree = _tree_robot()
    assert [p.parent for p in tree.topology] == [0, 0, 1]
    idyn = inverse_dynamics(tree)
    th = np.array([0.3, -0.7, 1.1])
    m = np.asarray(idyn.mass_matrix(th))
    assert abs(m[0, 1]) > 1e-6 and abs(m[1, 2]) > 1e-6


@pytest.mark.parametrize("spec", ["planar3", "spatial4", "tree4"])
def test_energy_balance(spec):
    """Joint power equals the rate of the kinetic energy: tau . dtheta = dT/dt (no other work)."""
    robot = _robot(spec)
    idyn = inverse_dynamics(robot)
    rng = np.random.default_rng(3)
    j = robot.n_joints
    for _ in range(10):
        th, dth, ddth = rng.uniform(-3, 3, j), rng.normal(size=j), rng.normal(scale=20, size=j)
        tau = np.asarray(idyn.tau(th, dth, ddth)).ravel()
        # dT/dt by a central difference along the motion theta + dth t + ddth t^2 / 2
        eps = 1e-5
        energy = [float(idyn.kinetic_energy(th + dth * s + 0.5 * ddth * s * s, dth + ddth * s)) for s in (-eps, eps)]
        d_energy = (energy[1] - energy[0]) / (2 * eps)
        assert float(tau @ dth) == pytest.approx(d_energy, rel=1e-7, abs=1e-12)
        m = np.asarray(idyn.mass_matrix(th))
        assert np.allclose(m, m.T, rtol=0, atol=1e-15 * np.max(np.abs(m)))
        assert np.linalg.eigvalsh(m)[0] > 0
        assert float(idyn.kinetic_energy(th, dth)) == pytest.approx(0.5 * dth @ m @ dth, rel=1e-12)


def test_joint_power_and_shapes():
    robot = ocp.load_robot("planar3")
    tau = joint_torques(robot, np.zeros((5, 2)), np.ones((5, 2)), np.zeros((5, 2)))
    assert tau.shape == (5, 2)
    np.testing.assert_array_equal(joint_power(tau, np.full((5, 2), 2.0)), 2.0 * tau)
    assert joint_torques(robot, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))).shape == (0, 2)


_BASE_TOML = """
name = "two"
[[link]]
mass = 1.0
inertia = [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]
to_next_joint = [0.1, 0, 0]
[[link]]
mass = 1.0
inertia = [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]
to_prev_joint = [-0.1, 0, 0]
[[joint]]
axis = [0, 0, 1]
"""


def test_max_torque_in_robot_file():
    robot = parse_robot(_BASE_TOML + "max_torque = 2.5\n", source="two.toml")
    assert robot.joints[0].max_torque == 2.5
    np.testing.assert_array_equal(robot.torque_limits, [2.5])
    assert np.isinf(parse_robot(_BASE_TOML, source="two.toml").torque_limits).all()
    assert np.isinf(robot.with_limits(torque=np.array([np.inf])).torque_limits).all()
    for bad in ("0", "-1.0", "\"big\""):
        with pytest.raises(RobotFileError, match=r"joint\[1\]\.max_torque"):
            parse_robot(_BASE_TOML + f"max_torque = {bad}\n", source="two.toml")
