"""The robot in MuJoCo: MJCF conversion, and a simulated plant that joint torques drive.

MuJoCo is an optional extra (``pip install 'reorient[mujoco]'``); it is imported only inside the
functions that use it.

The conversion (:func:`mjcf_xml`) writes one ``<body>`` per link, nested along
:attr:`~ocp.model.robot.Robot.topology`: link 1 carries a ``<freejoint/>`` and its frame is link 1's
frame with the origin at its CM; every other link's frame is its link frame with the origin at
its parent joint, where a ``hinge`` about the joint axis joins it to its parent. Each body's
``<inertial>`` is its mass, its CM and its full inertia tensor (``fullinertia``) in that frame.
Gravity, contacts and every constraint are off; the joints have no damping, armature, friction
or limits (position, speed and torque limits belong to the planner and verification).

MuJoCo's compiler rejects a tensor that breaks the rigid-body triangle inequality, which a link
with ``reflected_rotor_inertia`` may do (planar3's distal link). Such a link is written with
``balanceinertia`` allowed, and :func:`mujoco_model` then writes every body's exact principal
moments and frame into the compiled model, so the simulated robot is ours exactly; the runtime
needs only a positive-definite tensor.

:class:`MujocoPlant` is the simulated robot that a controller drives: set its state, apply joint
torques for one time step (:meth:`MujocoPlant.step`), read its attitude and joint state. Its
:meth:`~MujocoPlant.inverse_dynamics` gives the torques that produce given joint accelerations
with the base free, from MuJoCo's own mass matrix and bias forces (not from ours).
:func:`follow` drives it along a reference joint motion by computed torque (feed-forward
inverse dynamics plus a PD correction at a stated bandwidth).

Symbols: ``n`` links, ``j`` joints; MuJoCo's ``nv = 6 + j`` velocities (free joint: linear
velocity in the world frame, angular velocity in the body frame; then the joint rates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ocp.errors import InputError
from ocp.model.robot import Robot

__all__ = ["mjcf_xml", "mujoco_model", "MujocoPlant", "PlantState", "PlantTrace", "follow", "replay_samples"]

_FREE = 6          # velocities of the free joint
_FREE_Q = 7        # positions of the free joint (position, quaternion w x y z)


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _principal(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) and the rotation (3, 3, det +1) whose columns are the principal axes."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return moments, axes


def _is_rigid(inertia: np.ndarray) -> bool:
    m = np.sort(_principal(inertia)[0])
    return bool(m[0] + m[1] >= m[2] * (1 + 1e-12))


def mjcf_xml(robot: Robot, timestep: float = 5e-4, integrator: str = "RK4") -> str:
    """The MJCF text of ``robot`` (module docstring).

    Parameters
    ----------
    robot : Robot
    timestep : float
        MuJoCo's time step (s).
    integrator : str
        MuJoCo's integrator (``RK4``, ``Euler``, ``implicit``, ...).

    Returns
    -------
    str
        A complete ``<mujoco>`` document; bodies are named after the links, hinges after the joints.
    """
    if not (math.isfinite(timestep) and timestep > 0):
        raise InputError(f"must be > 0 s (got {timestep})", field="timestep")
    topology = robot.topology
    children: dict[int, list[int]] = {}
    for k, place in enumerate(topology):
        children.setdefault(place.parent, []).append(k)
    # each link's CM in its own body frame: link 1's frame sits at its CM, the others' at their joint
    cm = [np.zeros(3)] + [-np.asarray(topology[k].at_child, float) for k in range(robot.n_joints)]
    balance = not all(_is_rigid(link.inertia) for link in robot.links)

    def inertial(i: int, pad: str) -> str:
        link = robot.links[i]
        t = link.inertia
        full = [t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]]
        return f'{pad}<inertial pos="{_fmt(cm[i])}" mass="{float(link.mass)!r}" fullinertia="{_fmt(full)}"/>\n'

    def body(i: int, depth: int) -> str:
        pad = "  " * depth
        out = ""
        for k in children.get(i, []):
            place, joint, child = topology[k], robot.joints[k], robot.links[topology[k].child]
            pos = cm[i] + np.asarray(place.at_parent, float)
            out += f'{pad}<body name="{_name(child.name, place.child)}" pos="{_fmt(pos)}">\n'
            out += (f'{pad}  <joint name="{_name(joint.name, k, "joint")}" type="hinge" axis="{_fmt(joint.axis)}" '
                    f'pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>\n')
            out += inertial(place.child, pad + "  ")
            out += body(place.child, depth + 1)
            out += f"{pad}</body>\n"
        return out

    root = robot.links[0]
    return (f'<mujoco model="{_name(robot.name, 0, "robot")}">\n'
            f'  <compiler angle="radian" autolimits="false" balanceinertia="{"true" if balance else "false"}"/>\n'
            f'  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 0">\n'
            '    <flag contact="disable" gravity="disable" constraint="disable"/>\n'
            '  </option>\n'
            '  <worldbody>\n'
            f'    <body name="{_name(root.name, 0)}" pos="0 0 0">\n'
            '      <freejoint name="root"/>\n'
            + inertial(0, "      ") + body(0, 3) +
            '    </body>\n'
            '  </worldbody>\n'
            '</mujoco>\n')


def _name(text: str, index: int, kind: str = "link") -> str:
    clean = "".join(c if (c.isalnum() or c in "_-.") else "_" for c in str(text))
    return clean or f"{kind}{index + 1}"


def mujoco_model(robot: Robot, timestep: float = 5e-4, integrator: str = "RK4") -> Any:
    """The compiled ``mujoco.MjModel`` of ``robot``, with every body's exact inertia (module docstring)."""
    try:
        import mujoco
    except ImportError:
        raise InputError("the mujoco plant needs the optional 'mujoco' extra: "
                         "pip install 'reorient[mujoco]'") from None
    model = mujoco.MjModel.from_xml_string(mjcf_xml(robot, timestep, integrator))
    topology = robot.topology
    cm = [np.zeros(3)] + [-np.asarray(topology[k].at_child, float) for k in range(robot.n_joints)]
    for i, link in enumerate(robot.links):
        body = 1 + _body_order(robot).index(i)
        moments, axes = _principal(link.inertia)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, axes.ravel())
        model.body_inertia[body] = moments
        model.body_iquat[body] = quat
        model.body_ipos[body] = cm[i]
        model.body_mass[body] = link.mass
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)
    return model


def _body_order(robot: Robot) -> list[int]:
    """Link indices in MuJoCo's body order (depth first from link 1, as :func:`mjcf_xml` nests them)."""
    children: dict[int, list[int]] = {}
    for place in robot.topology:
        children.setdefault(place.parent, []).append(place.child)
    order: list[int] = []

    def visit(i: int) -> None:
        order.append(i)
        for c in children.get(i, []):
            visit(c)

    visit(0)
    return order


def _full_mass(mj: Any, model: Any, data: Any, out: np.ndarray) -> np.ndarray:
    """``mj_fullM`` into ``out``: (m, d, dst) from MuJoCo 4, (m, dst, qM) before."""
    if hasattr(data, "qM"):
        mj.mj_fullM(model, out, data.qM)
    else:
        mj.mj_fullM(model, data, out)
    return out


@dataclass(frozen=True)
class PlantState:
    """The plant's state at time ``t``.

    Attributes
    ----------
    t : float
    quaternion : ndarray, shape (4,)
        Attitude of link 1 (scalar first).
    theta, dtheta : ndarray, shape (j,)
    """

    t: float
    quaternion: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray


class MujocoPlant:
    """The robot simulated by MuJoCo, driven by joint torques (module docstring).

    Parameters
    ----------
    robot : Robot
    timestep : float
        MuJoCo step (s); :meth:`step` holds the torques over one step.
    integrator : str
        MuJoCo's integrator (default ``RK4``).

    Examples
    --------
    >>> plant = MujocoPlant(robot)                       # doctest: +SKIP
    >>> plant.reset([1, 0, 0, 0], theta0)                # at rest, zero momentum
    >>> tau = plant.inverse_dynamics(ddtheta_wanted)     # or a controller's torques
    >>> state = plant.step(tau)                          # one MuJoCo step
    """

    def __init__(self, robot: Robot, timestep: float = 5e-4, integrator: str = "RK4") -> None:
        self.robot = robot
        self.model = mujoco_model(robot, timestep, integrator)   # first: without MuJoCo, the one-line error
        import mujoco
        self.data = mujoco.MjData(self.model)
        self._mj = mujoco
        j = robot.n_joints
        order = _body_order(robot)
        # MuJoCo numbers joints in body order; ours are in topology order
        joint_of_child = {place.child: k for k, place in enumerate(robot.topology)}
        self._joints = np.array([joint_of_child[i] for i in order[1:]], int)   # MuJoCo dof k -> our joint
        self._mass = np.zeros((_FREE + j, _FREE + j))

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def _ours(self, values: np.ndarray) -> np.ndarray:
        out = np.empty(len(self._joints))
        out[self._joints] = values
        return out

    def _theirs(self, values) -> np.ndarray:
        return np.asarray(values, float)[self._joints]

    def reset(self, quaternion, theta, dtheta=None, t: float = 0.0, momentum=None) -> PlantState:
        """Set the attitude and joint state; the base velocity makes the total linear momentum zero and
        the angular momentum about the CM ``momentum`` (3,), world frame, N m s (default zero)."""
        mj, d = self._mj, self.data
        j = self.robot.n_joints
        dtheta = np.zeros(j) if dtheta is None else np.asarray(dtheta, float)
        mj.mj_resetData(self.model, d)
        d.time = t
        q = np.asarray(quaternion, float) / np.linalg.norm(quaternion)
        d.qpos[3:7] = q
        d.qpos[_FREE_Q:] = self._theirs(theta)
        d.qvel[_FREE:] = self._theirs(dtheta)
        mj.mj_forward(self.model, d)
        mass = self._full_mass()
        # the base's generalised momentum M_bb v_b + M_bj dtheta is the linear momentum (world frame,
        # zero) and the angular momentum about the base's origin in its own frame, which with no
        # linear momentum is the one about the CM: R1^T L
        wanted = np.zeros(_FREE)
        if momentum is not None:
            from ocp.model.rotations import quat_to_matrix
            wanted[3:] = quat_to_matrix(q).T @ np.asarray(momentum, float)
        d.qvel[:_FREE] = np.linalg.solve(mass[:_FREE, :_FREE], wanted - mass[:_FREE, _FREE:] @ d.qvel[_FREE:])
        mj.mj_forward(self.model, d)
        return self.state()

    def angular_momentum(self) -> np.ndarray:
        """The total angular momentum about the CM (3,), world frame (N m s), by MuJoCo's own sums."""
        self._mj.mj_subtreeVel(self.model, self.data)
        return self.data.subtree_angmom[1].copy()

    def state(self) -> PlantState:
        d = self.data
        return PlantState(float(d.time), d.qpos[3:7].copy(), self._ours(d.qpos[_FREE_Q:]),
                          self._ours(d.qvel[_FREE:]))

    def _full_mass(self) -> np.ndarray:
        """MuJoCo's dense mass matrix (nv, nv) at the last forward pass."""
        _full_mass(self._mj, self.model, self.data, self._mass)
        return self._mass

    def joint_inertia(self) -> np.ndarray:
        """Joint-space inertia with the base free (j, j), our joint order: ``M_jj - M_jb M_bb^-1 M_bj``
        of MuJoCo's mass matrix at the current state (what a joint torque accelerates)."""
        self._mj.mj_forward(self.model, self.data)
        mass = self._full_mass()
        jj, jb, bb = mass[_FREE:, _FREE:], mass[_FREE:, :_FREE], mass[:_FREE, :_FREE]
        reduced = jj - jb @ np.linalg.solve(bb, jb.T)
        out = np.empty_like(reduced)
        out[np.ix_(self._joints, self._joints)] = reduced
        return out

    def inverse_dynamics(self, ddtheta) -> np.ndarray:
        """Joint torques (j,) that give joint accelerations ``ddtheta`` (j,) now, the base free.

        From MuJoCo's mass matrix ``M`` and bias forces ``c``: the base acceleration solves
        ``M_bb a_b + M_bj ddtheta + c_b = 0`` (no force on the base) and
        ``tau = M_jb a_b + M_jj ddtheta + c_j``.
        """
        mj, d = self._mj, self.data
        mj.mj_forward(self.model, d)
        mass, bias = self._full_mass(), d.qfrc_bias
        acc = self._theirs(ddtheta)
        base = -np.linalg.solve(mass[:_FREE, :_FREE], mass[:_FREE, _FREE:] @ acc + bias[:_FREE])
        return self._ours(mass[_FREE:, :_FREE] @ base + mass[_FREE:, _FREE:] @ acc + bias[_FREE:])

    def step(self, tau) -> PlantState:
        """Hold joint torques ``tau`` (j,, N m) over one MuJoCo step; returns the new state."""
        d = self.data
        d.qfrc_applied[:_FREE] = 0.0
        d.qfrc_applied[_FREE:] = self._theirs(tau)
        self._mj.mj_step(self.model, d)
        return self.state()

    def momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """Angular momentum about the system CM and linear momentum (world frame), MuJoCo's own."""
        mj, d = self._mj, self.data
        mj.mj_forward(self.model, d)
        mj.mj_subtreeVel(self.model, d)
        return d.subtree_angmom[1].copy(), float(self.model.body_subtreemass[1]) * d.subtree_linvel[1].copy()


@dataclass(frozen=True)
class PlantTrace:
    """What :func:`follow` recorded at every plant step (first axis: the ``M + 1`` step times).

    Attributes
    ----------
    t : (M + 1,)
    quaternion : (M + 1, 4)
    theta, dtheta : (M + 1, j)
    torque : (M, j), the torques held over each step
    tracking_error : float, max ``|theta - theta_ref|`` at the step times (rad)
    """

    t: np.ndarray
    quaternion: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    torque: np.ndarray
    tracking_error: float


Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


def follow(plant: MujocoPlant, reference: Reference, t_end: float, bandwidth_hz: float = 50.0,
           damping: float = 1.0) -> PlantTrace:
    """Drive ``plant`` along ``reference`` by computed torque, from its current state to ``t_end``.

    Each step holds ``tau = inverse_dynamics(ddtheta_ref + Kp e + Kd de)`` with the reference
    acceleration taken at the step's midpoint, the errors ``e = theta_ref - theta`` and ``de`` at
    its start, ``Kp = w^2`` and ``Kd = 2 zeta w``
    (``w = 2 pi bandwidth_hz``, ``zeta = damping``): feed-forward exact in MuJoCo's own model,
    the PD correcting only the integration error.

    Parameters
    ----------
    plant : MujocoPlant
    reference : callable
        ``reference(t) -> (theta, dtheta, ddtheta)``, each (j,).
    t_end : float
        Final time (s); the last step is shortened to land on it.
    bandwidth_hz, damping : float
        The PD correction's natural frequency (Hz) and damping ratio.
    """
    if not bandwidth_hz > 0 or not damping > 0:
        raise InputError(f"bandwidth and damping must be > 0 (got {bandwidth_hz}, {damping})", field="bandwidth")
    w = 2 * math.pi * bandwidth_hz
    kp, kd = w * w, 2 * damping * w
    h = plant.timestep
    state = plant.state()
    rec_t, rec_q, rec_th, rec_dth, rec_tau = [state.t], [state.quaternion], [state.theta], [state.dtheta], []
    worst = 0.0
    while state.t < t_end - 1e-12:
        step = min(h, t_end - state.t)
        plant.model.opt.timestep = step
        th_ref, dth_ref, _ = (np.asarray(v, float) for v in reference(state.t))
        ddth_ref = np.asarray(reference(state.t + 0.5 * step)[2], float)   # the step's mean, to second order
        cmd = ddth_ref + kp * (th_ref - state.theta) + kd * (dth_ref - state.dtheta)
        tau = plant.inverse_dynamics(cmd)
        state = plant.step(tau)
        ref_now = np.asarray(reference(state.t)[0], float)
        worst = max(worst, float(np.max(np.abs(state.theta - ref_now))))
        rec_t.append(state.t)
        rec_q.append(state.quaternion)
        rec_th.append(state.theta)
        rec_dth.append(state.dtheta)
        rec_tau.append(tau)
    plant.model.opt.timestep = h
    return PlantTrace(np.array(rec_t), np.array(rec_q), np.array(rec_th), np.array(rec_dth),
                      np.array(rec_tau).reshape(-1, plant.robot.n_joints), worst)


def replay_samples(robot: Robot, t, theta, dtheta, initial_quaternion, timestep: float = 5e-4,
                   bandwidth_hz: float = 50.0, plant: MujocoPlant | None = None, momentum=None) -> PlantTrace:
    """Replay exported samples in MuJoCo: the joints follow the C1 cubic Hermite through the
    samples' angles and rates (the motion our verification re-simulates; exact for rows
    consistent under linear rates), from ``initial_quaternion`` with the angular momentum
    ``momentum`` (zero by default; the free joint's initial velocity carries it,
    :meth:`MujocoPlant.reset`).

    Parameters
    ----------
    t : ndarray, shape (N,)
    theta, dtheta : ndarray, shape (N, j)
    initial_quaternion : ndarray, shape (4,)
    timestep, bandwidth_hz : float
        MuJoCo step (s) and the PD correction's bandwidth (:func:`follow`).
    plant : MujocoPlant, optional
        Reuse a plant (its time step is kept).
    momentum : array_like, shape (3,), optional
        Angular momentum about the CM, world frame (N m s).
    """
    from scipy.interpolate import CubicHermiteSpline
    t = np.asarray(t, float)
    spline = CubicHermiteSpline(t, np.asarray(theta, float), np.asarray(dtheta, float), axis=0)
    rate, acc = spline.derivative(), spline.derivative(2)
    t0, t1 = float(t[0]), float(t[-1])

    def reference(s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = min(max(s, t0), t1)
        return spline(s), rate(s), acc(s)

    plant = plant or MujocoPlant(robot, timestep)
    plant.reset(initial_quaternion, np.asarray(theta, float)[0], np.asarray(dtheta, float)[0], t=t0, momentum=momentum)
    return follow(plant, reference, t1, bandwidth_hz)
