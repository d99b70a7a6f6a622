"""Attitude helpers at the edges (numpy): quaternions are unit, scalar first ``[w, x, y, z]``.

Thin wrappers over :class:`scipy.spatial.transform.Rotation`. The thesis's Euler angles are
``Q1 = Rx(phi) Ry(rho) Rz(psi)``, i.e. intrinsic XYZ (scipy's ``"XYZ"``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["quat_from_euler_xyz", "euler_xyz_from_quat", "quat_to_matrix", "quat_from_matrix",
           "attitude_error_deg", "axis_angle", "normalize_quat", "quat_multiply", "quat_conjugate", "quat_from_rotvec"]


def normalize_quat(q) -> np.ndarray:
    """Quaternion(s) scaled to unit norm (sign kept), shape (4,) or (N, 4)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return q


def quat_from_euler_xyz(angles_rad) -> np.ndarray:
    """Quaternion (4,) of ``Rx(phi) Ry(rho) Rz(psi)`` from ``[phi, rho, psi]`` in rad."""
    return Rotation.from_euler("XYZ", np.asarray(angles_rad, float)).as_quat(scalar_first=True)


def euler_xyz_from_quat(q, unwrap: bool = True) -> np.ndarray:
    """Euler XYZ angles ``[phi, rho, psi]`` (rad) of quaternions (N, 4) -> (N, 3).

    With ``unwrap`` (for time series) each angle is made continuous along the first axis.
    """
    q = np.atleast_2d(np.asarray(q, float))
    angles = Rotation.from_quat(q, scalar_first=True).as_euler("XYZ")
    return np.unwrap(angles, axis=0) if unwrap and len(angles) > 1 else angles


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) or (N, 3, 3) of quaternion(s)."""
    return Rotation.from_quat(np.asarray(q, float), scalar_first=True).as_matrix()


def quat_from_matrix(m) -> np.ndarray:
    """Quaternion (4,) or (N, 4) of rotation matrix (3, 3) or (N, 3, 3)."""
    return Rotation.from_matrix(np.asarray(m, float)).as_quat(scalar_first=True)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions, shape (4,) or (N, 4), not normalised.

    (scipy's ``Rotation`` composes unit quaternions only; rates such as ``dq/dt`` are not unit.)
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    v = aw * bv + bw * av + np.cross(av, bv)
    return np.concatenate([w, v], axis=-1)


def quat_conjugate(q) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion), shape as input."""
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def attitude_error_deg(q, q_target) -> float | np.ndarray:
    """Geodesic angle (deg) between attitudes: the angle of ``R_target^T R``."""
    rel = Rotation.from_quat(np.asarray(q_target, float), scalar_first=True).inv() * \
        Rotation.from_quat(np.asarray(q, float), scalar_first=True)
    return np.degrees(rel.magnitude())


def axis_angle(q) -> np.ndarray:
    """Rotation vectors (axis * angle, rad) of quaternions (N, 4) -> (N, 3)."""
    return Rotation.from_quat(np.atleast_2d(np.asarray(q, float)), scalar_first=True).as_rotvec()


def quat_from_rotvec(v) -> np.ndarray:
    """Unit quaternions of rotation vectors (axis * angle, rad): (3,) -> (4,), (N, 3) -> (N, 4)."""
    v = np.asarray(v, float)
    q = Rotation.from_rotvec(np.atleast_2d(v)).as_quat(scalar_first=True)
    return q[0] if v.ndim == 1 else q
