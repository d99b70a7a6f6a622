"""A deadline: when a falling or jumping robot touches down.

A :class:`Deadline` is given either as a time, or as a drop height ``H`` (m) under gravity ``g``
(m/s^2) from a vertical velocity ``v0`` (m/s, up positive): the robot's CM falls ``H`` after the
ballistic time

    T = (v0 + sqrt(v0^2 + 2 g H)) / g            (``sqrt(2 H / g)`` from rest),

the positive root of ``H = g T^2 / 2 - v0 T``. The same relation read the other way gives the
height a motion of duration ``T`` needs (:meth:`Deadline.height_for`), which a plan that misses its
deadline reports as ``min_drop_height_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from ocp.errors import InputError

__all__ = ["Deadline", "fall_time", "GRAVITY"]

GRAVITY = 9.81
"""Default gravity (m/s^2)."""


def fall_time(height: float, gravity: float = GRAVITY, vertical_velocity: float = 0.0) -> float:
    """Time (s) for the CM to fall ``height`` (m) from vertical velocity ``vertical_velocity`` (m/s, up
    positive): ``(v0 + sqrt(v0^2 + 2 g H)) / g`` (module docstring)."""
    v0 = float(vertical_velocity)
    return (v0 + math.sqrt(v0 * v0 + 2.0 * gravity * height)) / gravity


@dataclass(frozen=True)
class Deadline:
    """When the motion must end.

    Attributes
    ----------
    seconds : float
        The deadline ``T`` (s): the motion ends at or before it.
    drop_height : float or None
        The drop height (m) it was computed from, None when the deadline was given as a time.
    gravity : float
        m/s^2 (> 0), for the drop height and :meth:`height_for`.
    vertical_velocity : float
        The CM's vertical velocity at the start (m/s, up positive).
    """

    seconds: float
    drop_height: float | None = None
    gravity: float = GRAVITY
    vertical_velocity: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.gravity, bool) or not (isinstance(self.gravity, (int, float)) and math.isfinite(self.gravity)
                                                  and self.gravity > 0):
            raise InputError(f"must be > 0 m/s^2 (got {self.gravity!r})", field="gravity")
        if not (isinstance(self.vertical_velocity, (int, float)) and math.isfinite(self.vertical_velocity)):
            raise InputError(f"must be a finite number of m/s (got {self.vertical_velocity!r})",
                             field="initial_vertical_velocity")
        if self.drop_height is not None and not (math.isfinite(self.drop_height) and self.drop_height >= 0):
            raise InputError(f"must be a height >= 0 m (got {self.drop_height!r})", field="drop_height")
        if not (isinstance(self.seconds, (int, float)) and math.isfinite(self.seconds) and self.seconds > 0):
            if self.drop_height is not None:
                raise InputError(f"a drop of {self.drop_height:g} m from {self.vertical_velocity:g} m/s takes no time; "
                                 "give a height > 0 or an upward initial_vertical_velocity", field="drop_height")
            raise InputError(f"must be a positive number of seconds (got {self.seconds!r})", field="deadline")
        for name in ("seconds", "gravity", "vertical_velocity"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.drop_height is not None:
            object.__setattr__(self, "drop_height", float(self.drop_height))

    @classmethod
    def from_drop(cls, height: float, gravity: float = GRAVITY, vertical_velocity: float = 0.0) -> "Deadline":
        """The fall time of ``height`` (m) under ``gravity`` from ``vertical_velocity`` (module docstring)."""
        if not (isinstance(height, (int, float)) and math.isfinite(height) and height >= 0):
            raise InputError(f"must be a height >= 0 m (got {height!r})", field="drop_height")
        if isinstance(gravity, bool) or not (isinstance(gravity, (int, float)) and math.isfinite(gravity) and gravity > 0):
            raise InputError(f"must be > 0 m/s^2 (got {gravity!r})", field="gravity")
        return cls(fall_time(height, gravity, vertical_velocity), float(height), gravity, vertical_velocity)

    def height_for(self, seconds: float) -> float:
        """The drop height (m) that gives ``seconds`` of fall under this gravity and start velocity:
        ``max(0, g T^2 / 2 - v0 T)``."""
        return max(0.0, 0.5 * self.gravity * seconds * seconds - self.vertical_velocity * seconds)

    def to_dict(self) -> dict[str, Any]:
        return {"seconds": self.seconds, "drop_height": self.drop_height, "gravity": self.gravity,
                "vertical_velocity": self.vertical_velocity}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Deadline":
        """The inverse of :meth:`to_dict` (a drop height is computed again from its height)."""
        if data.get("drop_height") is not None:
            return cls.from_drop(data["drop_height"], data.get("gravity", GRAVITY), data.get("vertical_velocity", 0.0))
        return cls(data["seconds"], None, data.get("gravity", GRAVITY), data.get("vertical_velocity", 0.0))
