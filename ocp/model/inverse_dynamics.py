"""Joint torques of a free-floating robot at zero momentum (no gravity), as CasADi functions.

(:func:`momentum_torques` and :func:`joint_torques` with ``momentum`` give them for a robot with
angular momentum: the Newton-Euler route below holds for any momentum, only ``w1`` changes.)

The base is free and the total momentum (angular and linear) is zero, so the base velocity is a
function of the joint state: ``w1 = omega(theta, dtheta)`` and the system CM at rest. Put into
the kinetic energy, that leaves the *reduced* kinetic energy on the joint space alone

    T(theta, dtheta) = 1/2 sum_i m_i |v_i|^2 + w_i^T I_i^1 w_i = 1/2 dtheta^T M(theta) dtheta,

with ``v_i``, ``w_i`` the inertial CM and angular velocities of link i (body frame) and
``I_i^1 = R_i I_i R_i^T``. The joint dynamics are the Euler-Lagrange equations of ``T``: this is
Routh reduction of the base's symmetry (rotations and translations) at zero momentum, where the
gyroscopic (curvature) term and the amended potential both vanish, being proportional to the
momentum. ``mass_matrix``, ``bias`` and ``kinetic_energy`` come from CasADi's AD of ``T``.

The torques ``tau`` are computed by a second, independent route, Newton-Euler, because the AD
route's expression graph is large (two AD levels of the momentum map, 140 000 operations per
evaluation on solo12), and the NLP needs two more levels on top for its torque rows (the
compiled per-interval Hessian of solo12 was 781 MB of C). Newton-Euler needs only forward
derivatives of the link positions and one 3x3 solve (about 25x smaller on solo12):

* link accelerations in the body frame (which turns at ``w1``): ``a_i = rho_i'' + 2 w1 x rho_i' +
  dw1 x rho_i + w1 x (w1 x rho_i)`` for the CM (``rho_i`` about the system CM, which does not
  accelerate; primes are body-frame derivatives) and ``alpha_i = dw1 + W_i' + w1 x W_i`` for the
  angular acceleration (``W_i`` the link's angular velocity relative to link 1);
* ``dw1`` from the conservation of angular momentum about the system CM,
  ``sum_i rho_i x m_i a_i + I_i alpha_i + w_i x I_i w_i = 0``, which is ``A dw1 + (the same sum
  at dw1 = 0) = 0`` with the momentum map's ``A``;
* ``tau_k = z_k . sum_{i below joint k} ((rho_i - p_k) x m_i a_i + I_i alpha_i + w_i x I_i w_i)``,
  Euler's law for the subtree about the joint's pivot ``p_k`` (axis ``z_k``): the only external
  moment on the subtree about ``p_k`` is the joint's.

The two routes agree to rounding (``tests/test_inverse_dynamics.py``, which also checks both
against Pinocchio's RNEA with a free-flyer root whose acceleration keeps the centroidal momentum
at zero). They use :func:`ocp.model.dynamics.momentum_model`'s link kinematics only, so they follow
whatever kinematic tree that model describes.

Symbols: ``n`` links, ``j`` joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ocp.model.dynamics import momentum_model, solve_spd3
from ocp.model.robot import Robot

__all__ = ["InverseDynamics", "inverse_dynamics", "momentum_torques", "joint_torques", "joint_power"]


@dataclass(frozen=True)
class InverseDynamics:
    """CasADi functions of one robot's zero-momentum joint dynamics (module docstring).

    Attributes (all ``casadi.Function``, SX)
    ----------------------------------------
    tau : (theta[j], dtheta[j], ddtheta[j]) -> (j,)
        Joint torques (N m) that make the joints follow ``ddtheta`` (Newton-Euler).
    mass_matrix : (theta[j]) -> (j, j)
        The reduced (locked-base-eliminated) joint-space mass matrix ``M(theta)``, kg m^2.
    bias : (theta[j], dtheta[j]) -> (j,)
        ``tau`` at zero acceleration: ``(dM/dt) dtheta - dT/dtheta``.
    kinetic_energy : (theta[j], dtheta[j]) -> scalar
        ``T`` (J).
    """

    robot: Robot
    tau: ca.Function
    mass_matrix: ca.Function
    bias: ca.Function
    kinetic_energy: ca.Function


def _build(robot: Robot) -> InverseDynamics:
    model = momentum_model(robot)
    j = robot.n_joints
    theta = ca.SX.sym("theta", j)
    dtheta = ca.SX.sym("dtheta", j)
    ddtheta = ca.SX.sym("ddtheta", j)
    w1 = model.omega(theta, dtheta)
    vel = model.velocities(theta, dtheta, w1)
    ang = model.angular_velocities(theta, dtheta, w1)
    rot = model.rotations(theta)
    energy = 0
    for i, link in enumerate(robot.links):
        r_i = rot[:, 3 * i:3 * i + 3]
        w_i = ang[:, i]
        # w_i^T (R_i I_i R_i^T) w_i, with the rotation applied to the vector (smaller graph)
        w_link = r_i.T @ w_i
        energy += 0.5 * link.mass * ca.sumsqr(vel[:, i]) + 0.5 * ca.dot(w_link, ca.DM(link.inertia) @ w_link)
    momentum = ca.gradient(energy, dtheta)                  # M dtheta
    mass = ca.jacobian(momentum, dtheta)
    mass = 0.5 * (mass + mass.T)
    bias = ca.jtimes(momentum, theta, dtheta) - ca.gradient(energy, theta)
    f = ca.Function
    return InverseDynamics(
        robot=robot,
        tau=f("tau", [theta, dtheta, ddtheta], [_newton_euler(robot, theta, dtheta, ddtheta)],
              ["theta", "dtheta", "ddtheta"], ["tau"]),
        mass_matrix=f("mass_matrix", [theta], [ca.substitute(mass, dtheta, ca.DM.zeros(j))], ["theta"], ["M"]),
        bias=f("bias", [theta, dtheta], [bias], ["theta", "dtheta"], ["bias"]),
        kinetic_energy=f("kinetic_energy", [theta, dtheta], [energy], ["theta", "dtheta"], ["T"]),
    )


def _newton_euler(robot: Robot, theta, dtheta, ddtheta, h=None) -> ca.SX:
    """Joint torques (j,) by Newton-Euler (module docstring); SX inputs (j,), and the angular
    momentum ``h`` (3,) about the CM in the body frame (None: zero)."""
    model = momentum_model(robot)
    n, j = robot.n_links, robot.n_joints
    rot, rho_all = model.rotations(theta), model.positions(theta)
    rho = [rho_all[:, i] for i in range(n)]
    rot_i = [rot[:, 3 * i:3 * i + 3] for i in range(n)]
    axes = [rot_i[jt.parent] @ ca.DM(jt.axis) for jt in robot.joints]
    pivots = [rho[jt.parent] + rot_i[jt.parent] @ ca.DM(jt.at_parent) for jt in robot.joints]
    moves = np.array([robot.subtree(k) for k in range(j)]).reshape(j, n)
    w1 = model.omega(theta, dtheta) if h is None else model.omega_momentum(theta, dtheta, h)
    rel = [sum((axes[k] * dtheta[k] for k in range(j) if moves[k, i]), ca.SX.zeros(3)) for i in range(n)]
    # body-frame time derivatives, one forward sweep for all links at once (shared subexpressions)
    rel_all = ca.horzcat(*rel)
    rel_dot_all = ca.reshape(ca.jtimes(ca.vec(rel_all), theta, dtheta), 3, n)
    vel_all = ca.reshape(ca.jtimes(ca.vec(rho_all), theta, dtheta), 3, n)
    acc_all = ca.reshape(ca.jtimes(ca.vec(vel_all), theta, dtheta) + ca.jtimes(ca.vec(rho_all), theta, ddtheta), 3, n)
    rel_dot = [rel_dot_all[:, i] + sum((axes[k] * ddtheta[k] for k in range(j) if moves[k, i]), ca.SX.zeros(3))
               for i in range(n)]
    vel = [vel_all[:, i] for i in range(n)]
    acc = [acc_all[:, i] for i in range(n)]
    inertia = [rot_i[i] @ ca.DM(robot.links[i].inertia) @ rot_i[i].T for i in range(n)]
    mass = robot.masses
    w = [w1 + rel[i] for i in range(n)]
    # every link's linear and angular acceleration at dw1 = 0; dw1 adds dw1 x rho_i and dw1
    a0 = [acc[i] + 2 * ca.cross(w1, vel[i]) + ca.cross(w1, ca.cross(w1, rho[i])) for i in range(n)]
    alpha0 = [rel_dot[i] + ca.cross(w1, rel[i]) for i in range(n)]
    spin0 = [inertia[i] @ alpha0[i] + ca.cross(w[i], inertia[i] @ w[i]) for i in range(n)]
    total0 = sum(ca.cross(rho[i], mass[i] * a0[i]) + spin0[i] for i in range(n))
    dw1 = -solve_spd3(model.A(theta), total0)
    a = [a0[i] + ca.cross(dw1, rho[i]) for i in range(n)]
    spin = [spin0[i] + inertia[i] @ dw1 for i in range(n)]
    tau = []
    for k in range(j):
        moment = sum((ca.cross(rho[i] - pivots[k], mass[i] * a[i]) + spin[i] for i in range(n) if moves[k, i]),
                     ca.SX.zeros(3))
        tau.append(ca.dot(axes[k], moment))
    return ca.vertcat(*tau)


@lru_cache(maxsize=64)
def inverse_dynamics(robot: Robot) -> InverseDynamics:
    """The (cached) :class:`InverseDynamics` of ``robot``; built once per distinct robot."""
    return _build(robot)


@lru_cache(maxsize=64)
def momentum_torques(robot: Robot) -> ca.Function:
    """``tau(theta[j], dtheta[j], ddtheta[j], h[3]) -> (j,)``: the joint torques (N m) with the angular
    momentum ``h`` about the CM (body frame, N m s). The base then turns at ``w1 = A^-1 (B dtheta + h)``;
    Euler's laws about the CM and about the pivots are unchanged (a free fall exerts no moment about
    the CM), so Newton-Euler (module docstring) holds with that ``w1``. Built on first use."""
    j = robot.n_joints
    theta, dtheta, ddtheta = (ca.SX.sym(name, j) for name in ("theta", "dtheta", "ddtheta"))
    h = ca.SX.sym("h", 3)
    return ca.Function("tau_momentum", [theta, dtheta, ddtheta, h], [_newton_euler(robot, theta, dtheta, ddtheta, h)],
                       ["theta", "dtheta", "ddtheta", "h"], ["tau"])


def joint_torques(robot: Robot, theta, dtheta, ddtheta, quaternion=None, momentum=None) -> np.ndarray:
    """Joint torques along sampled joint motion.

    Parameters
    ----------
    robot : Robot
    theta, dtheta, ddtheta : array_like, shape (N, j)
        Joint angles (rad), rates (rad/s) and accelerations (rad/s^2) of each sample.
    quaternion : array_like, shape (N, 4), optional
        Attitude of link 1 at each sample; needed with ``momentum``.
    momentum : array_like, shape (3,), optional
        Angular momentum about the CM, world frame (N m s); default zero.

    Returns
    -------
    ndarray, shape (N, j)
        ``tau`` (N m) of each sample.
    """
    from ocp.model.dynamics import body_momentum, has_momentum

    j = robot.n_joints
    th, dth, ddth = (np.asarray(a, float).reshape(-1, j) for a in (theta, dtheta, ddtheta))
    if len(th) == 0:
        return np.zeros((0, j))
    if not has_momentum(momentum):
        tau = inverse_dynamics(robot).tau.map(len(th))
        return np.asarray(tau(th.T, dth.T, ddth.T)).T.reshape(len(th), j)
    if quaternion is None:
        raise ValueError("joint torques with an angular momentum need the attitude of every sample")
    h = body_momentum(np.asarray(quaternion, float).reshape(-1, 4), momentum)
    tau = momentum_torques(robot).map(len(th))
    return np.asarray(tau(th.T, dth.T, ddth.T, h.T)).T.reshape(len(th), j)


def joint_power(torque, dtheta) -> np.ndarray:
    """Mechanical power of each joint, ``tau * dtheta`` (W): arrays (N, j) -> (N, j)."""
    return np.asarray(torque, float) * np.asarray(dtheta, float)
