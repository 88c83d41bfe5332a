"""Rotations of one 3x3 matrix at a time: the exponential and logarithm maps, the rotation angle and the
unit quaternion. scipy's Rotation does the same for stacks of rotations, at ~100-250 us a call for a
single one here (validation, broadcasting); these take a few microseconds, which matters in the
per-tick paths of the estimator, controller and trajectory publisher. test/test_so3.py checks them
against scipy.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["exp", "log", "angle", "quat_xyzw", "matrix_xyzw"]

_SMALL = 1e-6          # rad: below this the series forms are exact to double precision


def exp(phi) -> np.ndarray:
    """R = exp([phi]x) (Rodrigues' formula) of a rotation vector phi (3,), rad."""
    x, y, z = (float(c) for c in phi)
    t2 = x * x + y * y + z * z
    if t2 < _SMALL * _SMALL:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0              # sin t / t and (1 - cos t) / t^2, series
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + a * K + b * (K @ K)


def angle(R) -> float:
    """The rotation angle of R in [0, pi], rad: atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2), accurate near 0
    and near pi (arccos of the trace alone loses half the digits near 0)."""
    s = 0.5 * math.sqrt((R[2, 1] - R[1, 2]) ** 2 + (R[0, 2] - R[2, 0]) ** 2 + (R[1, 0] - R[0, 1]) ** 2)
    return math.atan2(s, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))


def log(R) -> np.ndarray:
    """The rotation vector phi (3,) of R, |phi| in [0, pi], rad."""
    R = np.asarray(R, dtype=float)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])    # sin(t) axis
    t = angle(R)
    if t < _SMALL:
        return v * (1.0 + t * t / 6.0)                      # t / sin t, series
    if t < math.pi - 1e-3:
        return v * (t / math.sin(t))
    # near pi the antisymmetric part vanishes: the axis from the symmetric part, R + R^T = 2 cos t I +
    # 2 (1 - cos t) n n^T, its largest column; the sign from v (any sign at exactly pi)
    c = math.cos(t)
    S = (R + R.T) * 0.5 - c * np.eye(3)
    i = int(np.argmax(np.diag(S)))
    n = S[:, i] / math.sqrt(S[i, i] * (1.0 - c))
    n /= np.linalg.norm(n)
    if float(n @ v) < 0.0:
        n = -n
    return n * t


def quat_xyzw(R) -> np.ndarray:
    """The unit quaternion (x, y, z, w) of R with w >= 0 (Shepperd's method: from the largest of the
    trace and the diagonal entries, so no square root of a small number)."""
    m00, m01, m02 = float(R[0, 0]), float(R[0, 1]), float(R[0, 2])
    m10, m11, m12 = float(R[1, 0]), float(R[1, 1]), float(R[1, 2])
    m20, m21, m22 = float(R[2, 0]), float(R[2, 1]), float(R[2, 2])
    tr = m00 + m11 + m22
    if tr >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def matrix_xyzw(q) -> np.ndarray:
    """The rotation matrix of the quaternion (x, y, z, w), normalised first (ValueError if its norm is 0 or it
    is not finite)."""
    x, y, z, w = (float(c) for c in q)
    n2 = x * x + y * y + z * z + w * w
    if not (math.isfinite(n2) and n2 > 1e-18):
        raise ValueError(f"quaternion {tuple(q)} is not finite or has zero norm")
    s = 2.0 / n2
    return np.array([[1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
                     [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
                     [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)]])
