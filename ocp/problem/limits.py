"""What a plan must respect and what it points at: joint limits and the thesis's eta vectors.

Both are part of the declaration of a problem (:mod:`ocp.problem.declaration`) and are read by
the layers above it (verification, results, plots); they depend on the model only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ocp.errors import InputError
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

    @classmethod
    def from_dict(cls, data: Any, n_joints: int, source: str | None = None, field: str = "limits") -> "Limits":
        """The inverse of :meth:`to_dict` for ``n_joints`` joints: None (JSON null) is a free bound.

        A missing ``torque`` entry means no torque limits. Raises :class:`InputError` naming
        ``source`` and ``field`` when an entry is missing, has the wrong length or is not a number.
        """
        if not isinstance(data, dict):
            raise InputError("must be an object with position, velocity and acceleration", source=source, field=field)

        def values(key: str, free: np.ndarray) -> np.ndarray:
            raw = data.get(key)
            if raw is None and key == "torque":
                return np.full(n_joints, np.inf)
            flat = None if raw is None else np.ravel(np.array(raw, dtype=object))
            try:
                if flat is None or flat.size != free.size:
                    raise ValueError
                return np.array([lim if v is None else float(v) for v, lim in zip(flat, free.ravel())]).reshape(free.shape)
            except (TypeError, ValueError):
                raise InputError(f"needs {free.size} numbers or nulls" + (" ([lo, hi] per joint)" if free.ndim == 2
                                                                         else " (one per joint)"),
                                 source=source, field=f"{field}.{key}") from None

        free = np.full(n_joints, np.inf)
        return cls(values("position", np.column_stack([-free, free])), values("velocity", free),
                   values("acceleration", free), values("torque", free))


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

    def to_dict(self) -> dict[str, Any]:
        return {"body": np.asarray(self.body, float).tolist(), "target": np.asarray(self.target, float).tolist()}

    @classmethod
    def from_dict(cls, data: Any, n_links: int, source: str | None = None, field: str = "pointing") -> "Pointing":
        """The inverse of :meth:`to_dict` for ``n_links`` links; :class:`InputError` naming ``field`` when malformed."""
        try:
            body, target = (np.asarray(data[key], float) for key in ("body", "target"))
        except (KeyError, TypeError, ValueError):
            body = target = None
        if body is None or body.shape != (n_links, 3) or target.shape != (n_links, 3):
            raise InputError(f"needs body and target, {n_links} vectors of 3 numbers each", source=source, field=field)
        return cls(body, target)

    @classmethod
    def uniform(cls, n_links: int, body=(0.0, 1.0, 0.0), target=(0.0, -1.0, 0.0)) -> "Pointing":
        """The same vectors for every link (the thesis's planar flip uses these defaults)."""
        return cls(np.tile(np.asarray(body, float), (n_links, 1)),
                   np.tile(np.asarray(target, float), (n_links, 1)))
