"""Kinematics and momentum map of a free-floating kinematic tree, as CasADi functions.

The model follows the thesis's chapter 1 generalised to any tree of revolute joints in 3D
(:mod:`ocp.model.tree`; a serial chain is one). Everything is expressed in the frame of link 1,
the root (the *body frame*), with positions measured from the system centre of mass, so the map
does not depend on the base attitude:

    A(theta) w1 = B(theta) dtheta          (thesis eq. 1.22, zero angular momentum)
    A(theta) w1 = B(theta) dtheta + h       (angular momentum h about the CM, body frame)
    A = sum_i I_i^1 + m_i (|rho_i|^2 1 - rho_i rho_i^T)           (locked inertia, A.17)
    B = -sum_i I_i^1 J^w_i + m_i [rho_i]x J^v_i                     (A.18)

where ``I_i^1 = R_i I_i R_i^T`` is link i's inertia in the body frame, ``rho_i`` its CM about
the system CM, ``J^w_i`` and ``J^v_i`` the joint Jacobians of its angular velocity and of
``rho_i``: column ``k`` is non-zero only for the links joint ``k`` moves (its subtree). ``w1`` is the angular velocity of link 1 in link 1's frame; in the world frame it is
``R1 w1``.

The angular momentum ``h`` is ``A w1 - B dtheta`` (the sum of the links' momenta). A free-falling
robot conserves its momentum ``L`` in the world frame (gravity exerts no moment about the CM), so
in the body frame ``h = R1^T L`` turns with the body: ``qdot_momentum`` takes ``L`` (world) and
the attitude. With ``L = 0`` it is ``qdot``; the planner keeps ``qdot`` (and its graphs) for
zero-momentum problems, so that they are computed exactly as before.

Each function is built once per robot (SX graphs) and works both symbolically inside an NLP and
numerically (numpy in, DM out; wrap with ``np.asarray``).

Symbols: ``n`` links, ``j = n - 1`` joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ocp.model.robot import Robot

__all__ = ["MomentumModel", "momentum_model", "base_angular_velocity", "body_momentum", "has_momentum",
           "quat_to_matrix_sx", "axis_rotation_sx", "solve_spd3"]


def _skew(v) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]),
                      ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def axis_rotation_sx(axis: np.ndarray, angle) -> ca.SX:
    """Rotation matrix ``Rot(axis, angle)`` (Rodrigues), axis a constant unit 3-vector."""
    k = ca.DM(_skew(ca.DM(axis)))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def quat_to_matrix_sx(q) -> ca.SX:
    """Rotation matrix of a unit quaternion ``q = [w, x, y, z]`` (scalar first)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _quat_times_vector(q, w) -> ca.SX:
    """``0.5 * q (x) [0, w]``: the attitude rate for a body-frame angular velocity ``w``."""
    qw, qv = q[0], q[1:4]
    return 0.5 * ca.vertcat(-ca.dot(qv, w), qw * w + ca.cross(qv, w))


def _euler_xyz_matrix(beta) -> ca.SX:
    """Thesis eq. (1.5): ``Q1 = Rx(phi) Ry(rho) Rz(psi)``."""
    ex, ey, ez = np.eye(3)
    return axis_rotation_sx(ex, beta[0]) @ axis_rotation_sx(ey, beta[1]) @ axis_rotation_sx(ez, beta[2])


@dataclass(frozen=True)
class MomentumModel:
    """CasADi functions of one robot's zero-momentum map (see the module docstring).

    Attributes (all ``casadi.Function``)
    ------------------------------------
    A : (theta[j]) -> (3, 3)
    B : (theta[j]) -> (3, j)
    omega : (theta[j], dtheta[j]) -> w1 (3,), body frame, ``A^-1 B dtheta``
    rotations : (theta[j]) -> (3, 3n), ``[R_1 | ... | R_n]`` relative to link 1 (R_1 = 1)
    positions : (theta[j]) -> (3, n), CMs about the system CM, body frame
    velocities : (theta[j], dtheta[j], w1[3]) -> (3, n), CM velocities (inertial, body frame)
    angular_velocities : (theta[j], dtheta[j], w1[3]) -> (3, n)
    momentum : (theta[j], dtheta[j], w1[3]) -> (h (3,), p (3,)), angular momentum about the
        system CM and linear momentum, body frame, summed from the link velocities
    qdot : (q[4], theta[j], dtheta[j]) -> dq/dt (4,) under zero momentum
    omega_momentum : (theta[j], dtheta[j], h[3]) -> w1 (3,), ``A^-1 (B dtheta + h)``, ``h`` the
        angular momentum about the CM in the body frame
    qdot_momentum : (q[4], theta[j], dtheta[j], L[3]) -> dq/dt (4,) with the angular momentum
        ``L`` about the CM in the world frame (``h = R1(q)^T L``)
    Q1 : (beta[3]) -> (3, 3), Euler XYZ matrix of eq. (1.5)
    S : (beta[3]) -> (3, 3), eq. (1.26): world angular velocity ``w = S dbeta``
    K : (beta[3], theta[j]) -> (3, 3 + j), eq. (1.30): ``K [dbeta; dtheta] = 0``
    eta : (beta[3], theta[j], s_body (3, n), s_target (3, n)) -> scalar, eq. (2.4)
    """

    robot: Robot
    A: ca.Function
    B: ca.Function
    omega: ca.Function
    rotations: ca.Function
    positions: ca.Function
    velocities: ca.Function
    angular_velocities: ca.Function
    momentum: ca.Function
    qdot: ca.Function
    omega_momentum: ca.Function
    qdot_momentum: ca.Function
    Q1: ca.Function
    S: ca.Function
    K: ca.Function
    eta: ca.Function

    @property
    def n_joints(self) -> int:
        return self.robot.n_joints


def solve_spd3(a, b) -> ca.SX:
    """``a^-1 b`` for a symmetric 3x3 ``a`` by its adjugate: a few dozen operations, where a
    symbolic QR (``ca.solve``) gives expressions (and their derivatives) several times larger."""
    a00, a01, a02, a11, a12, a22 = a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    adj = ca.vertcat(ca.horzcat(c00, c01, c02), ca.horzcat(c01, c11, c12), ca.horzcat(c02, c12, c22))
    return (adj @ b) / det


def _build(robot: Robot) -> MomentumModel:
    n, j = robot.n_links, robot.n_joints
    theta = ca.SX.sym("theta", j)
    dtheta = ca.SX.sym("dtheta", j)
    w1 = ca.SX.sym("w1", 3)
    q = ca.SX.sym("q", 4)
    beta = ca.SX.sym("beta", 3)
    masses = robot.masses
    total = robot.total_mass

    # Link rotations relative to link 1 and CM positions relative to link 1's CM.
    # joints in order, each joining an earlier link (parent) to the next one (child)
    rot = [ca.SX.eye(3)]
    pos = [ca.SX.zeros(3)]
    joint_pos = []
    for k, (joint, place) in enumerate(zip(robot.joints, robot.topology)):
        rot.append(rot[place.parent] @ axis_rotation_sx(joint.axis, theta[k]))
        qk = pos[place.parent] + rot[place.parent] @ ca.DM(place.at_parent)
        joint_pos.append(qk)
        pos.append(qk - rot[place.child] @ ca.DM(place.at_child))
    com = sum(masses[i] * pos[i] for i in range(n)) / total
    rho = [pos[i] - com for i in range(n)]
    axes = [rot[jt.parent] @ ca.DM(jt.axis) for jt in robot.joints]  # joint axes, body frame
    inertia = [rot[i] @ ca.DM(robot.links[i].inertia) @ rot[i].T for i in range(n)]

    # Closed-form Jacobians: joint k swings its child link and every link below it about its
    # axis through q_k (joints come parents first, so one pass finds the subtree).
    moves = np.array([robot.subtree(k) for k in range(j)]).reshape(j, n)
    dpos = [[ca.cross(axes[k], pos[i] - joint_pos[k]) if moves[k, i] else ca.SX.zeros(3)
             for k in range(j)] for i in range(n)]
    dcom = [sum(masses[i] * dpos[i][k] for i in range(n)) / total for k in range(j)]
    jv = [ca.horzcat(*[dpos[i][k] - dcom[k] for k in range(j)]) for i in range(n)]
    jw = [ca.horzcat(*[axes[k] if moves[k, i] else ca.SX.zeros(3) for k in range(j)]) for i in range(n)]

    eye = ca.SX.eye(3)
    a_mat = sum(inertia[i] + masses[i] * (ca.dot(rho[i], rho[i]) * eye - rho[i] @ rho[i].T)
                for i in range(n))
    b_mat = -sum(inertia[i] @ jw[i] + masses[i] * _skew(rho[i]) @ jv[i] for i in range(n))
    omega = solve_spd3(a_mat, b_mat @ dtheta)
    h_body = ca.SX.sym("h", 3)
    l_world = ca.SX.sym("L", 3)
    omega_h = solve_spd3(a_mat, b_mat @ dtheta + h_body)
    omega_l = ca.substitute(omega_h, h_body, quat_to_matrix_sx(q).T @ l_world)

    # Independent route for the checks: differentiate positions with CasADi, sum momenta.
    rho_all = ca.horzcat(*rho)
    vel = [ca.cross(w1, rho[i]) + ca.jtimes(rho[i], theta, dtheta) for i in range(n)]
    ang = [w1 + sum((axes[k] * dtheta[k] for k in range(j) if moves[k, i]), ca.SX.zeros(3)) for i in range(n)]
    h = sum(inertia[i] @ ang[i] + masses[i] * ca.cross(rho[i], vel[i]) for i in range(n))
    p = sum(masses[i] * vel[i] for i in range(n))

    # The thesis's Euler-XYZ (world-frame) form, for the baselines.
    q1 = _euler_xyz_matrix(beta)
    phi, rho_ang = beta[0], beta[1]
    s_mat = ca.vertcat(ca.horzcat(1, 0, ca.sin(rho_ang)),
                       ca.horzcat(0, ca.cos(phi), -ca.sin(phi) * ca.cos(rho_ang)),
                       ca.horzcat(0, ca.sin(phi), ca.cos(phi) * ca.cos(rho_ang)))
    k_mat = ca.horzcat(q1 @ a_mat @ q1.T @ s_mat, -(q1 @ b_mat))
    s_body = ca.SX.sym("s_body", 3, n)
    s_target = ca.SX.sym("s_target", 3, n)
    eta = 0.5 * sum(ca.norm_2(q1 @ rot[i] @ s_body[:, i] - s_target[:, i]) for i in range(n))

    f = ca.Function
    return MomentumModel(
        robot=robot,
        A=f("A", [theta], [a_mat], ["theta"], ["A"]),
        B=f("B", [theta], [b_mat], ["theta"], ["B"]),
        omega=f("omega", [theta, dtheta], [omega], ["theta", "dtheta"], ["w1"]),
        rotations=f("rotations", [theta], [ca.horzcat(*rot)], ["theta"], ["R"]),
        positions=f("positions", [theta], [rho_all], ["theta"], ["rho"]),
        velocities=f("velocities", [theta, dtheta, w1], [ca.horzcat(*vel)],
                     ["theta", "dtheta", "w1"], ["v"]),
        angular_velocities=f("angular_velocities", [theta, dtheta, w1], [ca.horzcat(*ang)],
                             ["theta", "dtheta", "w1"], ["w"]),
        momentum=f("momentum", [theta, dtheta, w1], [h, p], ["theta", "dtheta", "w1"], ["h", "p"]),
        qdot=f("qdot", [q, theta, dtheta], [_quat_times_vector(q, omega)], ["q", "theta", "dtheta"], ["dq"]),
        omega_momentum=f("omega_momentum", [theta, dtheta, h_body], [omega_h], ["theta", "dtheta", "h"], ["w1"]),
        qdot_momentum=f("qdot_momentum", [q, theta, dtheta, l_world], [_quat_times_vector(q, omega_l)],
                        ["q", "theta", "dtheta", "L"], ["dq"]),
        Q1=f("Q1", [beta], [q1], ["beta"], ["Q1"]),
        S=f("S", [beta], [s_mat], ["beta"], ["S"]),
        K=f("K", [beta, theta], [k_mat], ["beta", "theta"], ["K"]),
        eta=f("eta", [beta, theta, s_body, s_target], [eta],
              ["beta", "theta", "s_body", "s_target"], ["eta"]),
    )


@lru_cache(maxsize=64)
def momentum_model(robot: Robot) -> MomentumModel:
    """The (cached) :class:`MomentumModel` of ``robot``; built once per distinct robot."""
    return _build(robot)


def has_momentum(momentum) -> bool:
    """Whether an angular momentum (3,) or None is other than zero."""
    return momentum is not None and bool(np.any(np.asarray(momentum, float) != 0.0))


def body_momentum(quaternion, momentum) -> np.ndarray:
    """The world-frame angular momentum ``L`` (3,) in the body frame of each attitude (N, 4):
    ``h = R1^T L`` (N, 3)."""
    from ocp.model.rotations import quat_to_matrix

    rot = quat_to_matrix(np.atleast_2d(np.asarray(quaternion, float)))
    return np.einsum("nji,j->ni", rot, np.asarray(momentum, float))


def base_angular_velocity(robot: Robot, theta, dtheta, h=None) -> np.ndarray:
    """Angular velocity of link 1 in link 1's frame.

    Parameters
    ----------
    robot : Robot
    theta, dtheta : array_like, shape (j,)
        Joint angles (rad) and rates (rad/s).
    h : array_like, shape (3,), optional
        Angular momentum about the CM in link 1's frame (N m s); default zero.

    Returns
    -------
    ndarray, shape (3,)
        ``w1 = A(theta)^-1 (B(theta) dtheta + h)`` in rad/s.
    """
    model = momentum_model(robot)
    theta, dtheta = np.asarray(theta, float), np.asarray(dtheta, float)
    if not has_momentum(h):
        return np.asarray(model.omega(theta, dtheta)).ravel()
    return np.asarray(model.omega_momentum(theta, dtheta, np.asarray(h, float))).ravel()
