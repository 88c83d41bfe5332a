"""sim/metrics.py against hand computations: attitude errors against rotations built with Rodrigues'
formula (not scipy), RMSE and the summary figures on small examples, and the loop's error series on
ticks with known offsets."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiltrotor_ros.sim.metrics import attitude_errors, estimation_errors, rmse, tracking_errors, tracking_figures


def rodrigues(w):
    """R = exp([w]x) = I + sin(a) K + (1 - cos(a)) K^2, K the unit axis' cross-product matrix."""
    a = np.linalg.norm(w)
    if a == 0:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def test_attitude_error_is_the_rotation_from_reference_to_flown_in_the_reference_frame():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(50, 3))
    w *= (rng.uniform(0.0, 3.0, 50) / np.linalg.norm(w, axis=1))[:, None]     # angles below pi
    R_ref = np.array([rodrigues(rng.normal(size=3)) for _ in range(50)])
    R = np.array([Rr @ rodrigues(x) for Rr, x in zip(R_ref, w)])
    np.testing.assert_allclose(attitude_errors(R_ref, R), w, atol=1e-9)
    # scipy Rotations are taken as they are
    np.testing.assert_allclose(attitude_errors(Rotation.from_matrix(R_ref), Rotation.from_matrix(R)), w, atol=1e-9)


def test_rmse_and_tracking_figures_on_a_hand_example():
    assert rmse([[3.0, 4.0], [0.0, 0.0]]) == pytest.approx(np.sqrt(25.0 / 2))
    e_p = np.array([[0.1, 0.0, 0.0], [0.0, -0.2, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0, -0.4]])
    e_R = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, -0.01], [0.02, 0.0, 0.0], [0.0, 0.0, 0.0]])
    f = tracking_figures(e_p, e_R)
    assert f["position_rmse_m"] == pytest.approx({"x": np.sqrt(0.1 / 4), "y": 0.1, "z": 0.2})
    assert f["attitude_rmse_rad"] == pytest.approx({"x": 0.01, "y": 0.0, "z": np.sqrt(2e-4 / 4)})
    assert f["position_max_error_m"] == pytest.approx(0.5) and f["attitude_max_error_rad"] == pytest.approx(0.02)


def test_loop_error_series_on_ticks_with_known_offsets():
    yaw = 0.05
    ticks = []
    for k in range(20):
        R_true = rodrigues(np.array([0.0, 0.2, 0.1 * k]))
        obs = SimpleNamespace(t=0.1 * k, position=np.array([1.0, 2.0, 0.1 * k]), velocity=np.array([0.5, 0.0, 0.0]),
                              quat_xyzw=Rotation.from_matrix(R_true).as_quat())
        ref = SimpleNamespace(p=obs.position - [0.0, 0.0, 0.03], R=R_true @ rodrigues(np.array([0.0, 0.0, -yaw])))
        est = SimpleNamespace(p=obs.position + [0.004, 0.0, 0.0], v=obs.velocity - [0.0, 0.002, 0.0],
                              R=R_true @ rodrigues(np.array([0.001, 0.0, 0.0])))
        ticks.append(SimpleNamespace(obs=obs, reference=ref, estimate=est if k >= 5 else None))
    pos, att = tracking_errors(ticks)
    np.testing.assert_allclose(pos, np.tile([0.0, 0.0, 0.03], (20, 1)), atol=1e-12)
    np.testing.assert_allclose(att, np.tile([0.0, 0.0, yaw], (20, 1)), atol=1e-9)
    # only ticks with an estimate, from t = 1 s on: the estimate's offsets
    p, a, v = estimation_errors(ticks, start=1.0)
    assert (p, a, v) == pytest.approx((0.004, 0.001, 0.002), rel=1e-6)
