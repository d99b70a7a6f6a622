"""What a plan must respect and what it points at: joint limits and the thesis's eta vectors.

Both are part of the declaration of a problem (:mod:`ocp.problem.declaration`) and are read by
the layers above it (verification, results, plots); they depend on the model only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ocp.model.robot import Robot

__all__ = ["Limits", "Pointing"]


@dataclass(frozen=True)
class Limits:
    """Joint limits used for a plan and checked by verification.

    Attributes
    ----------
    position : ndarray, shape (j, 2)
        ``[lo, hi]`` in rad (``-inf``/``inf`` when free).
    velocity : ndarray, shape (j,)
        Speed limits, rad/s (``inf`` when free).
    acceleration : ndarray, shape (j,)
        Acceleration limits, rad/s^2 (``inf`` when free).
    torque : ndarray, shape (j,)
        Torque limits, N m (``inf`` when free; None given means all free).
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray | None = None

    def __post_init__(self) -> None:
        torque = np.full(np.shape(self.velocity), np.inf) if self.torque is None else np.asarray(self.torque, float)
        object.__setattr__(self, "torque", torque)  # frozen: normalised once, here

    @classmethod
    def from_robot(cls, robot: Robot) -> "Limits":
        return cls(robot.position_limits, robot.velocity_limits, robot.acceleration_limits, robot.torque_limits)

    @property
    def has_torque_limits(self) -> bool:
        return bool(np.any(np.isfinite(self.torque)))

    def with_position(self, position: np.ndarray) -> "Limits":
        return Limits(np.asarray(position, float).reshape(-1, 2), self.velocity, self.acceleration, self.torque)

    def to_dict(self) -> dict[str, Any]:
        def clean(a: np.ndarray) -> list:
            return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]
        return {"position": [clean(row) for row in self.position], "velocity": clean(self.velocity),
                "acceleration": clean(self.acceleration), "torque": clean(self.torque)}



@dataclass(frozen=True)
class Pointing:
    """The thesis's eta vectors (eq. 2.4): per-link body vectors ``s_ir`` and targets ``s_i0``.

    Attributes
    ----------
    body : ndarray, shape (n, 3)
        ``s_ir`` in each link's own frame.
    target : ndarray, shape (n, 3)
        ``s_i0`` in the world frame.
    """

    body: np.ndarray
    target: np.ndarray

    @classmethod
    def uniform(cls, n_links: int, body=(0.0, 1.0, 0.0), target=(0.0, -1.0, 0.0)) -> "Pointing":
        """The same vectors for every link (the thesis's planar flip uses these defaults)."""
        return cls(np.tile(np.asarray(body, float), (n_links, 1)),
                   np.tile(np.asarray(target, float), (n_links, 1)))
