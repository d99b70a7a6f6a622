"""The problem layer: what is wanted, declared once (it imports only the model).

:mod:`ocp.problem.declaration` holds :class:`ReorientationProblem`, :mod:`ocp.problem.limits` the
joint limits and the thesis's pointing vectors it carries, :mod:`ocp.problem.deadline` a falling
robot's touchdown, and :mod:`ocp.problem.scenario` reads scenario files into problems.
"""

from ocp.problem.deadline import Deadline
from ocp.problem.declaration import BIG_ROBOT_JOINTS, OBJECTIVE_TERMS, ControlOrder, ReorientationProblem
from ocp.problem.limits import Limits, Pointing

__all__ = ["BIG_ROBOT_JOINTS", "OBJECTIVE_TERMS", "ControlOrder", "Deadline", "Limits", "Pointing",
           "ReorientationProblem"]
