"""Wind for the plant (no rclpy): a mean wind, Dryden turbulence and discrete 1-cosine gusts, as air velocity
in the world frame (ENU, m/s).

Dryden turbulence (MIL-F-8785C, section 3.7.2; MIL-HDBK-1797 appendix A keeps the same forms). With the
mean wind speed V (m/s) turning the spatial turbulence into time (frozen turbulence), the one-sided power
spectral densities over the temporal frequency omega (rad/s), each integrating to sigma^2, are

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_v(omega) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v omega / V)^2) / (1 + (L_v omega / V)^2)^2

and Phi_w as Phi_v with L_w, sigma_w. u is along the mean wind, v horizontal across it, w vertical. The
forming filters driven by white noise of unit one-sided density are

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2

Each is sampled exactly: its state-space form is discretised with the matrix exponential and the
process-noise covariance of the continuous white noise (Van Loan's method), so the samples have the
model's spectrum at every rate, not only for steps short against L / V.

Low-altitude intensities and scale lengths (MIL-F-8785C, below 1000 ft, h in ft, W20 the wind speed at
20 ft): sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, L_w = h,
L_u = L_v = h / (0.177 + 0.000823 h)^1.2; W20 = 15 / 30 / 45 knots for light / moderate / severe
turbulence. :func:`low_altitude` gives them in SI units.

Discrete gust (MIL-F-8785C 3.7.3, in time): v(t) = A / 2 (1 - cos(2 pi (t - t0) / T)) for t0 <= t <= t0 + T.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

KNOT = 0.514444               # m/s
FOOT = 0.3048                 # m
#: W20 (wind speed at 20 ft) of MIL-F-8785C's light, moderate and severe turbulence, m/s
W20 = {"light": 15 * KNOT, "moderate": 30 * KNOT, "severe": 45 * KNOT}


def low_altitude(w20, altitude: float) -> tuple[np.ndarray, np.ndarray]:
    """(sigma (u, v, w) m/s, scale lengths (L_u, L_v, L_w) m) of MIL-F-8785C's low-altitude Dryden model
    at ``altitude`` m above ground, for the wind speed at 20 ft ``w20`` (m/s, or a name of :data:`W20`:
    light | moderate | severe)."""
    h = altitude / FOOT
    k = 0.177 + 0.000823 * h
    sigma_w = 0.1 * (W20[w20] if isinstance(w20, str) else float(w20))
    sigma_uv = sigma_w / k ** 0.4
    L_uv = h / k ** 1.2 * FOOT
    return np.array([sigma_uv, sigma_uv, sigma_w]), np.array([L_uv, L_uv, altitude])


def dryden_psd(omega, sigma: float, L: float, V: float, axis: str) -> np.ndarray:
    """The one-sided PSD (m^2/s^2 per rad/s) of Dryden component ``axis`` ("u", or "v" / "w") at ``omega``."""
    x = (L * np.asarray(omega, float) / V) ** 2
    if axis == "u":
        return sigma ** 2 * 2 * L / (math.pi * V) / (1 + x)
    return sigma ** 2 * L / (math.pi * V) * (1 + 3 * x) / (1 + x) ** 2


def _state_space(sigma: float, L: float, V: float, axis: str):
    """(A, B, C) of the forming filter of one component (input: white noise of unit one-sided density)."""
    a = V / L
    if axis == "u":
        k = sigma * math.sqrt(2 * L / (math.pi * V))
        return np.array([[-a]]), np.array([[1.0]]), np.array([[k * a]])
    # k (1 + sqrt3 s / a) / (1 + s / a)^2 = k a^2 (1 + sqrt3 s / a) / (s + a)^2, controllable form
    k = sigma * math.sqrt(L / (math.pi * V))
    A = np.array([[0.0, 1.0], [-a * a, -2 * a]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[k * a * a, k * a * math.sqrt(3.0)]])
    return A, B, C


def _discretise(A, B, dt: float, q: float):
    """(Phi, Q_d) of dx = A x dt + B dW, E[dW^2] = q dt, over a step dt (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = q * (B @ B.T)
    M[n:, n:] = A.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


class DrydenTurbulence:
    """Turbulence velocity (u, v, w) in wind axes, m/s, sampled every ``dt`` s from ``rng``; stationary from
    the first sample (the state starts drawn from its steady-state distribution)."""

    def __init__(self, sigma, scale_length, V: float, dt: float, rng: np.random.Generator):
        sigma, L = np.asarray(sigma, float), np.asarray(scale_length, float)
        if V <= 0.0:
            raise ValueError(f"Dryden turbulence needs a mean wind speed V > 0 (got {V})")
        self.rng = rng
        self.axes = []
        # white noise of unit one-sided density per rad/s has intensity q = pi (autocorrelation q delta)
        for s, l, axis in zip(sigma, L, "uvw"):
            A, B, C = _state_space(float(s), float(l), V, axis)
            Phi, Qd = _discretise(A, B, dt, math.pi)
            # steady state: P = Phi P Phi^T + Qd
            P = _steady_state(Phi, Qd)
            x0 = rng.multivariate_normal(np.zeros(len(P)), P) if s > 0 else np.zeros(len(P))
            self.axes.append([Phi, np.linalg.cholesky(Qd) if s > 0 else None, C, x0])

    def step(self) -> np.ndarray:
        """The next sample (u, v, w), m/s."""
        out = np.zeros(3)
        for i, ax in enumerate(self.axes):
            Phi, Lq, C, x = ax
            out[i] = float((C @ x)[0])
            if Lq is not None:
                ax[3] = Phi @ x + Lq @ self.rng.standard_normal(len(x))
        return out


def _steady_state(Phi, Qd):
    """Solution P of the discrete Lyapunov equation P = Phi P Phi^T + Qd."""
    n = len(Phi)
    K = np.eye(n * n) - np.kron(Phi, Phi)
    return np.linalg.solve(K, Qd.reshape(-1)).reshape(n, n)


def wind_axes(mean) -> np.ndarray:
    """Columns: the u (along the horizontal mean wind), v (horizontal, across it) and w (up) axes in the
    world frame; a mean wind without a horizontal part takes world x as u."""
    m = np.asarray(mean, float)
    h = np.hypot(m[0], m[1])
    u = np.array([m[0] / h, m[1] / h, 0.0]) if h > 1e-9 else np.array([1.0, 0.0, 0.0])
    w = np.array([0.0, 0.0, 1.0])
    return np.column_stack([u, np.cross(w, u), w])


def gust(t: float, t0: float, amplitude, duration: float) -> np.ndarray:
    """The 1-cosine gust's air velocity at ``t`` (zero outside [t0, t0 + duration]), m/s."""
    a = np.asarray(amplitude, float)
    if t < t0 or t > t0 + duration:
        return np.zeros(3)
    return a * 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / duration))
