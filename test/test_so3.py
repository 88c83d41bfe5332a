"""core/so3.py against scipy's Rotation (an independent implementation): random rotations, and the
corners where the formulas change (tiny angles, angles near and at pi, the identity)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import so3


def _vectors():
    rng = np.random.default_rng(11)
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, math.pi, 300), [0.0, 1e-12, 1e-7, 1e-6, 2e-6, 1e-3],
                             math.pi - np.array([1e-2, 1.1e-3, 9e-4, 1e-5, 1e-8, 0.0]),
                             rng.uniform(math.pi - 2e-3, math.pi, 88)])
    return axes[:len(angles)] * angles[:, None]


def test_exp_log_angle_and_quaternion_agree_with_scipy():
    for phi in _vectors():
        _check(phi)


def _check(phi):
    ref = Rotation.from_rotvec(phi)
    R = so3.exp(phi)
    assert np.abs(R - ref.as_matrix()).max() < 1e-14
    t = np.linalg.norm(phi)
    assert so3.angle(R) == pytest.approx(t, abs=2e-15 if t < 1e-3 else 1e-13)
    back = so3.log(R)
    if t < math.pi - 1e-7:
        assert np.abs(back - phi).max() < 1e-12
    else:                                   # at pi, phi and -phi are the same rotation
        assert np.abs(Rotation.from_rotvec(back).as_matrix() - R).max() < 1e-12
    assert np.abs(back - ref.as_rotvec()).max() < 1e-12 or t > math.pi - 1e-7
    q = so3.quat_xyzw(R)
    assert q[3] >= 0 and np.abs(q - ref.as_quat(canonical=True)).max() < 1e-14 or \
        (abs(q[3]) < 1e-12 and np.abs(np.abs(q) - np.abs(ref.as_quat())).max() < 1e-12)


def test_matrix_of_a_quaternion_agrees_with_scipy_also_unnormalised_and_refuses_zero():
    rng = np.random.default_rng(5)
    for q in rng.normal(size=(300, 4)) * rng.uniform(0.01, 10.0, size=(300, 1)):
        assert np.abs(so3.matrix_xyzw(q) - Rotation.from_quat(q).as_matrix()).max() < 1e-14
    for phi in _vectors()[::7]:
        R = so3.exp(phi)
        assert np.abs(so3.matrix_xyzw(so3.quat_xyzw(R)) - R).max() < 1e-14
    for bad in ((0, 0, 0, 0), (math.nan, 0, 0, 1), (math.inf, 0, 0, 1)):
        with pytest.raises(ValueError):
            so3.matrix_xyzw(bad)
