"""Attitude helpers at the edges (numpy): quaternions are unit, scalar first ``[w, x, y, z]``.

The thesis's Euler angles are ``Q1 = Rx(phi) Ry(rho) Rz(psi)``, i.e. intrinsic XYZ (scipy's
``"XYZ"``). Written with numpy alone (SciPy's ``Rotation`` costs half a second of import in every
command); ``tests/test_rotations.py`` checks every function against ``scipy.spatial.transform``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["quat_from_euler_xyz", "euler_xyz_from_quat", "quat_to_matrix", "quat_from_matrix",
           "attitude_error_deg", "axis_angle", "normalize_quat", "quat_multiply", "quat_conjugate", "quat_from_rotvec"]


def normalize_quat(q) -> np.ndarray:
    """Quaternion(s) scaled to unit norm (sign kept), shape (4,) or (N, 4)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return q


def _axis_quat(axis: int, angle: np.ndarray) -> np.ndarray:
    q = np.zeros(np.shape(angle) + (4,))
    q[..., 0] = np.cos(0.5 * angle)
    q[..., 1 + axis] = np.sin(0.5 * angle)
    return q


def quat_from_euler_xyz(angles_rad) -> np.ndarray:
    """Quaternion (4,) (or (N, 4)) of ``Rx(phi) Ry(rho) Rz(psi)`` from ``[phi, rho, psi]`` in rad."""
    a = np.asarray(angles_rad, float)
    return quat_multiply(quat_multiply(_axis_quat(0, a[..., 0]), _axis_quat(1, a[..., 1])), _axis_quat(2, a[..., 2]))


def euler_xyz_from_quat(q, unwrap: bool = True) -> np.ndarray:
    """Euler XYZ angles ``[phi, rho, psi]`` (rad) of quaternions (N, 4) -> (N, 3).

    With ``unwrap`` (for time series) each angle is made continuous along the first axis. At the
    gimbal lock (``rho = +-90 deg``) ``psi`` is taken as 0.
    """
    m = quat_to_matrix(np.atleast_2d(np.asarray(q, float)))
    rho = np.arcsin(np.clip(m[:, 0, 2], -1.0, 1.0))
    lock = np.abs(m[:, 0, 2]) > 1.0 - 1e-12
    phi = np.where(lock, np.arctan2(m[:, 2, 1], m[:, 1, 1]), np.arctan2(-m[:, 1, 2], m[:, 2, 2]))
    psi = np.where(lock, 0.0, np.arctan2(-m[:, 0, 1], m[:, 0, 0]))
    angles = np.column_stack([phi, rho, psi])
    return np.unwrap(angles, axis=0) if unwrap and len(angles) > 1 else angles


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) or (N, 3, 3) of quaternion(s) (normalised first)."""
    q = normalize_quat(q)
    w, x, y, z = (q[..., i] for i in range(4))
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def quat_from_matrix(m) -> np.ndarray:
    """Quaternion (4,) or (N, 4) of rotation matrix (3, 3) or (N, 3, 3), with ``w >= 0``.

    Shepperd's method: the largest of ``w, x, y, z`` is taken from the diagonal, the others from
    the off-diagonal sums, so no division is by a small number.
    """
    m = np.asarray(m, float)
    single = m.ndim == 2
    m = m.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    cand = np.column_stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]])
    k = np.argmax(cand, axis=1)
    q = np.empty((len(m), 4))
    for i in range(len(m)):
        r = m[i]
        if k[i] == 0:
            s = 2.0 * np.sqrt(1.0 + tr[i])
            q[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif k[i] == 1:
            s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
            q[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif k[i] == 2:
            s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
            q[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
            q[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    q = normalize_quat(q)
    return q[0] if single else q


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions, shape (4,) or (N, 4), not normalised."""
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
    """Geodesic angle (deg) between attitudes: the angle of ``R_target^T R``, in [0, 180]."""
    rel = quat_multiply(quat_conjugate(normalize_quat(q_target)), normalize_quat(q))
    angle = 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))
    out = np.degrees(angle)
    return float(out) if np.ndim(out) == 0 else out


def axis_angle(q) -> np.ndarray:
    """Rotation vectors (axis * angle, rad, angle in [0, pi]) of quaternions (N, 4) -> (N, 3)."""
    q = normalize_quat(np.atleast_2d(np.asarray(q, float)))
    q = q * np.where(q[:, :1] < 0, -1.0, 1.0)
    s = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(s > 1e-12, angle / np.where(s > 0, s, 1.0), 2.0 / np.maximum(q[:, 0], 1e-300))
    return q[:, 1:] * factor[:, None]


def quat_from_rotvec(v) -> np.ndarray:
    """Unit quaternions of rotation vectors (axis * angle, rad): (3,) -> (4,), (N, 3) -> (N, 4)."""
    v = np.asarray(v, float)
    w = np.atleast_2d(v)
    angle = np.linalg.norm(w, axis=1)
    half = 0.5 * angle
    with np.errstate(invalid="ignore", divide="ignore"):
        # sin(angle/2)/angle, with its series near zero
        k = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 0, angle, 1.0), 0.5 - angle ** 2 / 48.0)
    q = np.hstack([np.cos(half)[:, None], w * k[:, None]])
    return q[0] if v.ndim == 1 else q


def turn_axis(q_start, q_end) -> np.ndarray:
    """Unit world axis (3,) of the rotation from ``q_start`` to ``q_end``, the shorter way (z when
    they coincide)."""
    rel = quat_multiply(np.asarray(q_end, float), quat_conjugate(np.asarray(q_start, float)))
    v = rel[1:] * (1.0 if rel[0] >= 0 else -1.0)
    n = float(np.linalg.norm(v))
    return np.array([0.0, 0.0, 1.0]) if n < 1e-15 else v / n
