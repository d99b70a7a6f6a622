"""The ``file`` warm-start family: any method's ``trajectory.csv``."""

from __future__ import annotations

from ocp.errors import InputError
from ocp.warmstart.guess import Guess, guess_from_arrays
from ocp.plan.io import read_trajectory
from ocp.warmstart.registry import Request, register

__all__ = ["file_guess"]


@register("file", "a trajectory.csv written by any method (give its path to --warm-start)", both_ways=False)
def file_guess(request: Request) -> Guess:
    """The samples of ``request.path`` (checked against the problem's number of joints)."""
    if request.path is None:
        raise InputError("the file warm start needs a trajectory.csv path", field="warm_start")
    traj = read_trajectory(request.path, n_joints=request.problem.n_joints)
    return guess_from_arrays(traj.t, traj.quaternion, traj.theta, traj.dtheta, traj.ddtheta, f"file {request.path}")
