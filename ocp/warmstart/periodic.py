"""Closed joint loops repeated in time, and the turn of the base they produce.

The net turn of a closed joint loop is a geometric phase: it depends on the path in joint
space, not on the speed along it. This module integrates the body-frame attitude over a number
of repetitions of a parameterised periodic joint motion with CasADi's CVODES (with forward
sensitivities, for gradient-based searches). The sinusoid baseline and the loop warm starts
both build on it.
"""

from __future__ import annotations

import math
from typing import Callable

import casadi as ca
import numpy as np

from ocp.model.dynamics import momentum_model
from ocp.model.robot import Robot

__all__ = ["cycle_integrator", "cycle_rk4", "twist_angle", "twist_angle_sx"]

# (t, params) -> (theta, dtheta): a periodic joint motion as CasADi expressions.
MotionSX = Callable[[ca.SX, ca.SX], tuple[ca.SX, ca.SX]]


def cycle_integrator(robot: Robot, motion: MotionSX, n_params: int, period: float,
                     grid: int = 0, tol: float = 1e-11) -> ca.Function:
    """CVODES over ``cycles`` periods of ``motion``, from the identity attitude.

    Parameters
    ----------
    robot : Robot
    motion : callable
        ``motion(t, p) -> (theta (j,), dtheta (j,))`` as SX expressions of time ``t`` and the
        parameters ``p`` (n_params,).
    n_params : int
    period : float
        Length (s) of one cycle of ``motion``.
    grid : int
        0: return the final attitude only; M > 0: the attitude at M equal steps of the horizon.
    tol : float
        CVODES relative and absolute tolerance.

    Returns
    -------
    casadi.Function
        ``(p (n_params,), cycles) -> q (4, max(1, grid))``: body-frame attitude of link 1.
    """
    model = momentum_model(robot)
    tau = ca.SX.sym("tau")
    q = ca.SX.sym("q", 4)
    p = ca.SX.sym("p", n_params)
    cycles = ca.SX.sym("cycles")
    horizon = cycles * period
    theta, dtheta = motion(horizon * tau, p)
    ode = horizon * model.qdot(q, theta, dtheta)
    times = [1.0] if grid == 0 else list(np.linspace(0.0, 1.0, grid + 1)[1:])
    integ = ca.integrator("cycles", "cvodes", {"x": q, "p": ca.vertcat(p, cycles), "t": tau, "ode": ode},
                          0.0, times, {"abstol": tol, "reltol": tol, "max_num_steps": 1000000})
    p_in = ca.MX.sym("p", n_params)
    k_in = ca.MX.sym("cycles")
    out = integ(x0=ca.DM([1.0, 0.0, 0.0, 0.0]), p=ca.vertcat(p_in, k_in))["xf"]
    return ca.Function("cycle_attitude", [p_in, k_in], [out], ["p", "cycles"], ["q"])


def cycle_rk4(robot: Robot, motion: MotionSX, n_params: int, period: float, steps: int = 32) -> ca.Function:
    """One period of ``motion`` integrated by ``steps`` fixed RK4 steps, from the identity attitude.

    A cheap stand-in for :func:`cycle_integrator` inside searches: on a smooth one-harmonic loop,
    32 steps give the turn to about 1e-6 relative (measured against CVODES at 1e-11 on planar3
    and a random 10-link chain), and its gradient by reverse-mode AD costs 2-4x less than a
    CVODES adjoint sweep.

    Returns
    -------
    casadi.Function
        ``p (n_params,) -> q (4,)``.
    """
    model = momentum_model(robot)
    state = ca.SX.sym("state", 5)                      # [q (4), t]
    p = ca.SX.sym("p", n_params)
    dt = period / steps

    def rate(q, t):
        theta, dtheta = motion(t, p)
        return model.qdot(q, theta, dtheta)

    q, t = state[0:4], state[4]
    k1 = rate(q, t)
    k2 = rate(q + dt / 2 * k1, t + dt / 2)
    k3 = rate(q + dt / 2 * k2, t + dt / 2)
    k4 = rate(q + dt * k3, t + dt)
    step = ca.Function("rk4_step", [state, p], [ca.vertcat(q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt)])
    p_in = ca.MX.sym("p", n_params)
    final = step.mapaccum("rk4_steps", steps)(ca.DM([1.0, 0.0, 0.0, 0.0, 0.0]), ca.repmat(p_in, 1, steps))
    return ca.Function("cycle_attitude_rk4", [p_in], [final[0:4, -1]], ["p"], ["q"])


def twist_angle(q: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (rad) of the twist of rotation ``q`` (4,) about the unit ``axis``."""
    return 2.0 * math.atan2(float(np.dot(q[1:4], axis)), float(q[0]))


def twist_angle_sx(q, axis: np.ndarray):
    """:func:`twist_angle` as a CasADi expression."""
    return 2.0 * ca.atan2(ca.dot(q[1:4], ca.DM(axis)), q[0])
