"""Morphology optimisation (OMAV paper section 3.3): the tilt angles that maximise the paper's costs (13)
and (14) over the force and torque spaces, and the fixed-rotor designs of the comparison (Table 3 c, d)."""

from __future__ import annotations

import time

import numpy as np

from tiltrotor_ros.core.vehicle import rot_x, rot_z
from tiltrotor_ros.studies.morphology.model import FixedRotorDesign, MassModel, Morphology, directions

OCTA = float(np.degrees(np.arccos(np.sqrt(2.0 / 3.0))))      # 35.26 deg: arms on an octahedron's vertices


def _softmin(r, tau):
    """A smooth lower bound of min(r) (log-sum-exp at temperature tau, N or N m); min(r) itself at tau 0."""
    m = r.min()
    return m if tau == 0 else m - tau * np.log(np.exp(-(r - m) / tau).sum())


def _cost(x, n, L, c_f, w_min, w_max, kind, dirs, mass_model, tau=0.0):
    """Cost (13) or (14) of theta = x[:n], beta = x[n:]; f_min > m g as an exact penalty (weight 10).
    (14)'s two objectives are scalarised as their sum, as the paper's tool does. tau > 0 smooths the
    minima over directions for the gradient-based search (the reported cost is at tau 0)."""
    m = Morphology(n, arm_length=L, theta=x[:n], beta=x[n:], c_f=c_f, w_min=w_min, w_max=w_max, mass_model=mass_model)
    mg = m.mass * m.gravity
    rf = m.force_envelope(dirs)
    fmin = _softmin(rf, tau)
    if kind == 13:
        fz = m.force_envelope(np.array([[0.0, 0.0, 1.0]]))[0]
        return -fz + 10.0 * max(0.0, mg - fmin)
    rt = m.torque_envelope(dirs, np.array([0.0, 0.0, mg]))
    return -(fmin + _softmin(rt, tau)) + 10.0 * max(0.0, mg - fmin)


def optimize(kind, n=6, L=0.3, c_f=3.86e-4, w_min=0.0, w_max=250.0, starts=8, seed=0, step=0.25, progress=True):
    """Minimise cost (13) or (14) over theta and beta in (-pi/2, pi/2): L-BFGS-B (numerical gradients)
    from ``starts`` random points on the smoothed cost (tau 2, then 0.5), then Powell on the cost itself.
    Returns (best x, its cost, [cost of every start], evaluations)."""
    from scipy.optimize import minimize

    dirs = directions(step)
    lim = np.pi / 2 - 1e-3
    bounds = [(-lim, lim)] * (2 * n)
    fargs = (n, L, c_f, w_min, w_max, kind, dirs, MassModel())
    rng = np.random.default_rng(seed)
    results, evals, t0 = [], 0, time.monotonic()
    for k in range(starts):
        x = rng.uniform(-lim, lim, 2 * n)
        for tau in (2.0, 0.5):
            r = minimize(_cost, x, args=(*fargs, tau), method="L-BFGS-B", bounds=bounds)
            x, evals = r.x, evals + r.nfev
        r = minimize(_cost, x, args=fargs, method="Powell", bounds=bounds, options={"xtol": 1e-6, "ftol": 1e-9})
        evals += r.nfev
        results.append((float(r.fun), r.x))
        if progress:
            print(f"  start {k + 1}/{starts}: cost {r.fun:.3f} (best {min(c for c, _ in results):.3f}, "
                  f"{time.monotonic() - t0:.0f} s)", flush=True)
    best = min(results, key=lambda q: q[0])
    return best[1], best[0], [c for c, _ in results], evals


def is_octahedron(P) -> bool:
    """The arm directions lie on an octahedron's vertices: every pair orthogonal or opposite (2 %)."""
    dots = np.abs(P @ P.T)[np.triu_indices(len(P), 1)]
    return bool(np.all(np.isclose(dots, 0.0, atol=0.02) | np.isclose(dots, 1.0, atol=0.02)))



def _axes(x):
    th, ph = x[:8], x[8:]
    return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], 1)


_CUBE = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], float) / np.sqrt(3)


def _omni_cost(x, L, f_max, dirs, hover):
    d = FixedRotorDesign("d", L * _CUBE, _axes(x), (-1.0) ** np.arange(8), f_max, True, arm_length=L)
    return -(d.force_envelope(dirs).min() + d.torque_envelope(dirs, hover).min())


def omnidirectional_design(L: float, f_max: float, seed=0, generations=80) -> FixedRotorDesign:
    """d) eight bidirectional fixed rotors at the vertices of a cube (Brescianini and D'Andrea 2016, Park
    et al. 2016), their axes optimised here for f_min + tau_min (cost 14's criterion; the OMAV paper
    gives no axes): differential evolution over two angles per axis, 578 directions."""
    from scipy.optimize import differential_evolution

    dirs = directions(0.25)
    hover = np.array([0.0, 0.0, MassModel().mass(8, L, tilting=False) * 9.81])
    print(f"  d): optimising the 8 rotor axes for f_min + tau_min ({generations} generations)", flush=True)
    r = differential_evolution(_omni_cost, [(0, np.pi)] * 8 + [(-np.pi, np.pi)] * 8, args=(L, f_max, dirs, hover),
                               seed=seed, maxiter=generations, popsize=10, polish=False, init="sobol")
    return FixedRotorDesign("d) omnidirectional", L * _CUBE, _axes(r.x), (-1.0) ** np.arange(8), f_max, True,
                            arm_length=L)


def fixed_designs(c_tilt_deg: float, f_max: float, L: float) -> dict:
    """c) a tilt-hex: six unidirectional rotors at the hexacopter's arms, tilted alternately by +-c_tilt
    about their arms (the OMAV paper gives no angle for Ryll et al. 2019's design: an ASSUMPTION);
    d) eight bidirectional rotors at the vertices of a cube (omnidirectional_design)."""
    g = 2 * np.pi * np.arange(6) / 6
    c = FixedRotorDesign("c) tilt-hex", positions=np.array([L * rot_z(a)[:, 0] for a in g]),
                         axes=np.array([rot_z(a) @ rot_x(np.deg2rad(c_tilt_deg) * (-1) ** i) @ [0, 0, 1]
                                        for i, a in enumerate(g)]),
                         spin=(-1.0) ** np.arange(1, 7), f_max=f_max, arm_length=L)
    d = omnidirectional_design(L, f_max)
    return {"c": c, "d": d}
