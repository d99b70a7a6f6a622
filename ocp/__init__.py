"""reorient: zero-angular-momentum reorientation planning for free-floating robots (chains and trees).

The stable public API::

    robot = ocp.load_robot("planar3")                       # or a robot TOML or URDF path
    w1 = ocp.base_angular_velocity(robot, theta, dtheta)    # (3,), body frame of link 1
    sim = ocp.simulate(robot, motion, initial_attitude, t_span=(0, T))
    problem = ocp.load_scenario("planar3-flip")             # or ocp.ReorientationProblem(...)
    result = ocp.solve(problem)                             # verified: result.success, result.verification
    plan = ocp.Library("out/library").plan(q0)              # from the nearest plan of a family (reorient family)

Every name is imported on first use (PEP 562), so that importing a lower layer (``ocp.model``,
``ocp.problem``, ``ocp.plan``) does not load the planner. ``solve``, ``simulate`` and ``verify`` live
in ``ocp.solver.solve``, ``ocp.check.simulate`` and ``ocp.check.verify``: no submodule of the package
shares their names, so importing those modules cannot replace the functions on the package.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "solve": "ocp.solver.solve", "simulate": "ocp.check.simulate", "verify": "ocp.check.verify",
    "MomentumModel": "ocp.model.dynamics", "base_angular_velocity": "ocp.model.dynamics",
    "momentum_model": "ocp.model.dynamics",
    "InputError": "ocp.errors", "ReorientError": "ocp.errors", "RobotFileError": "ocp.errors",
    "ReorientationProblem": "ocp.problem",
    "Limits": "ocp.plan.result", "Result": "ocp.plan.result", "Verification": "ocp.plan.result",
    "Trajectory": "ocp.plan.trajectory", "Plan": "ocp.plan.plan",
    "Capsule": "ocp.model.robot", "Joint": "ocp.model.robot", "Link": "ocp.model.robot", "Robot": "ocp.model.robot",
    "builtin_robots": "ocp.model.robot", "load_robot": "ocp.model.robot", "lock_joints": "ocp.model.robot",
    "parse_robot": "ocp.model.robot", "robot_to_toml": "ocp.model.robot",
    "builtin_scenarios": "ocp.problem.scenario", "load_scenario": "ocp.problem.scenario",
    "JointMotion": "ocp.check.simulate", "Pointing": "ocp.check.simulate", "Simulation": "ocp.check.simulate",
    "SolverSettings": "ocp.solver.solve", "Library": "ocp.tools.library",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'ocp' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
