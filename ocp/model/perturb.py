"""Model errors: a robot with seeded random errors in its links' masses, inertias and CMs.

The robustness studies and the ``perturbed`` plant of :mod:`ocp.execute.track` play a plan on such a
robot: the controller and the planner keep believing the nominal one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ocp.errors import InputError
from ocp.model.tree import Capsule, Robot

__all__ = ["perturbed_robot", "scaled_robot", "link_size"]


def link_size(robot: Robot, link: int) -> float:
    """The link's size (m): its CM's largest distance to one of its joints (0 for a lone body)."""
    reach = [float(np.linalg.norm(jt.at_parent)) for jt in robot.joints if jt.parent == link]
    reach += [float(np.linalg.norm(jt.at_child)) for jt in robot.joints if jt.child == link]
    return max(reach, default=0.0)


def scaled_robot(robot: Robot, factors: np.ndarray, suffix: str = "-estimated") -> Robot:
    """``robot`` with link ``i``'s mass scaled by ``factors[i, 0]`` and its inertia tensor by
    ``factors[i, 1]`` (``factors`` (n, 2), positive), named with ``suffix``."""
    factors = np.asarray(factors, float)
    if factors.shape != (robot.n_links, 2) or not np.all(factors > 0):
        raise InputError(f"must be positive, shape ({robot.n_links}, 2) (got {factors.shape})", field="factors")
    links = tuple(dataclasses.replace(link, mass=link.mass * float(f[0]), inertia=link.inertia * float(f[1]))
                  for link, f in zip(robot.links, factors))
    return Robot(robot.name + suffix, links, robot.joints, robot.description, robot.source, robot.allowed_collisions)


def perturbed_robot(robot: Robot, rng: np.random.Generator, relative_error: float,
                    cm_error: float = 0.0) -> tuple[Robot, np.ndarray]:
    """``robot`` with every link's mass and inertia tensor scaled by its own random factor, and its
    CM moved by a random offset.

    Each factor is uniform in ``[1 - e, 1 + e]`` (``e = relative_error``). Scaling a whole inertia
    tensor by a positive factor keeps it symmetric positive definite with the same principal axes
    and moment ratios, so a rigid body's tensor stays a rigid body's (triangle inequality) and a
    rotor-loaded one (``reflected_rotor_inertia``) stays what it was. With ``cm_error = c > 0``,
    each link's CM also moves by an offset whose components are uniform in ``[-c L, c L]`` in its
    own frame (``L``: :func:`link_size`): the joints (and capsules) stay where they are on the body,
    so their vectors from the CM shift by minus that offset. The factors are drawn first, in link
    order, then the offsets, so a seed gives the same factors with and without CM errors.

    Returns
    -------
    Robot
    factors : ndarray, shape (n, 5)
        Per link: the mass factor, the inertia factor, and the CM offset (m, link frame); the
        offset columns are zero without CM errors.
    """
    for name, value in (("relative_error", relative_error), ("cm_error", cm_error)):
        if not (math.isfinite(value) and 0.0 <= value < 1.0):
            raise InputError(f"must be in [0, 1) (got {value})", field=name)
    n = robot.n_links
    factors = np.zeros((n, 5))
    factors[:, :2] = 1.0 + rng.uniform(-relative_error, relative_error, size=(n, 2))
    if cm_error > 0:
        sizes = np.array([link_size(robot, i) for i in range(n)])
        factors[:, 2:] = rng.uniform(-cm_error, cm_error, size=(n, 3)) * sizes[:, None]
    offsets = factors[:, 2:]

    def moved(cap: Capsule, d: np.ndarray) -> Capsule:
        return dataclasses.replace(cap, a=cap.a - d, b=cap.b - d)

    scaled = scaled_robot(robot, factors[:, :2], suffix="-perturbed")
    if cm_error <= 0:
        return scaled, factors
    links = tuple(dataclasses.replace(link, capsules=tuple(moved(c, d) for c in link.capsules))
                  for link, d in zip(scaled.links, offsets))
    joints = tuple(dataclasses.replace(jt, at_parent=jt.at_parent - offsets[jt.parent],
                                       at_child=jt.at_child - offsets[jt.child]) for jt in robot.joints)
    return Robot(scaled.name, links, joints, robot.description, robot.source, robot.allowed_collisions), factors
