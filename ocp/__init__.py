"""reorient: zero-angular-momentum reorientation planning for free-floating serial robots."""

from ocp.dynamics import MomentumModel, base_angular_velocity, momentum_model
from ocp.errors import InputError, ReorientError, RobotFileError
from ocp.robot import Joint, Link, Robot, builtin_robots, load_robot, parse_robot

__all__ = [
    "InputError", "Joint", "Link", "MomentumModel", "ReorientError", "Robot", "RobotFileError",
    "base_angular_velocity", "builtin_robots", "load_robot", "momentum_model", "parse_robot",
]
