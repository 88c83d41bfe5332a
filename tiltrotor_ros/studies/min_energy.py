"""The OMAV's minimum-energy rest-to-rest flight between two poses: the FAST-Hex paper's method on the OMAV.

Problem: minimise the motors' energy E = integral of sum_j e_j i_j dt (core/motor.py: the FAST-Hex paper's eqs.
12-15) over the position path p(t), t in [0, T], from rest at p0 to rest at p1 (velocity, acceleration and jerk zero
at both ends), the attitude R(t) being the waypoint trajectory's between the two poses (the same rest-to-rest turn
as the minimum-snap trajectory of the same duration: what is compared is the translation). At each instant the
rotor speeds are those of the pseudo-inverse allocation (the OMAV paper's eq. 15, core/vehicle.py
``Vehicle.allocate``) of the wrench the rigid body needs, [R^T m (a + g e3); J psi + omega x J omega] (body frame),
and each rotor's acceleration is the time derivative of its speed.

Transcription (as studies/fasthex/ocp.py, whose nodes and differentiation matrix it uses): one global Lagrange
polynomial per axis on n Legendre-Gauss-Lobatto nodes, the end conditions on the polynomial and its first three
derivatives, the cost by LGL quadrature; CasADi (SX, exact Hessian) and IPOPT, started from the minimum-snap
path. :func:`path_energy` evaluates any path's energy on a fine grid with numpy alone (the same model, none of the
NLP's code): it is how the optimum and the minimum-snap path are compared, and how the NLP's cost is checked.
Units: SI.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.studies.fasthex.ocp import differentiation_matrix, interpolate, lgl_nodes

__all__ = ["Plan", "plan", "path_energy", "min_snap_path", "rotor_speeds", "samples"]


def _attitude(traj, t):
    """(R (m, 3, 3), body rates (m, 3), body angular accelerations (m, 3)) of ``traj`` at times t."""
    R, w, a = [], [], []
    for x in t:
        r = traj.sample(float(x))
        R.append(r.R)
        w.append(r.R.T @ r.omega)
        a.append(r.R.T @ r.psi)
    return np.array(R), np.array(w), np.array(a)


def rotor_speeds(vehicle, acc, R, omega_b, psi_b) -> np.ndarray:
    """(m, 12) rotor speeds (rad/s) of the pseudo-inverse allocation of the wrench the rigid body needs with world
    accelerations ``acc`` (m, 3), attitudes R (m, 3, 3), body rates and angular accelerations (m, 3) each."""
    g = np.array([0.0, 0.0, vehicle.gravity])
    f_b = np.einsum("mji,mj->mi", R, vehicle.mass * (acc + g))
    J = np.asarray(vehicle.inertia)
    tau = psi_b * J + np.cross(omega_b, omega_b * J)
    return vehicle.allocate_speeds(np.hstack([f_b, tau]))


def path_energy(vehicle, traj_attitude, t, a, j):
    """Energy (J) of a path sampled at times t (m,) with world accelerations and jerks a, j (m, 3) each, flown with
    the attitude of ``traj_attitude``: the rotor speeds
    of :func:`rotor_speeds`, their rates by the chain rule through a finite difference of the allocation along the
    jerk, each motor's power (core/motor.py), the trapezoidal rule. Also the total power (m,)."""
    R, w_b, psi_b = _attitude(traj_attitude, t)
    speeds = rotor_speeds(vehicle, a, R, w_b, psi_b)
    h = 1e-4                                   # d speeds / dt = d speeds / d acc . jerk (+ the attitude's share)
    ahead = rotor_speeds(vehicle, a + h * j, *_attitude(traj_attitude, t + h))
    rates = (ahead - speeds) / h
    power = vehicle.motor.power(speeds, rates).sum(axis=1)
    return float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))), power


def min_snap_path(traj, t):
    """(p, v, a, j) (m, 3) each of the trajectory ``traj`` at times t."""
    out = [traj.sample(float(x)) for x in t]
    return tuple(np.array([getattr(r, k) for r in out]) for k in ("p", "v", "a", "j"))


@dataclass
class Plan:
    """A minimum-energy path: its LGL nodes (times, s from the start), the positions there (n, 3), the NLP's
    status and cost (J), the wall time of the solve (s)."""

    duration: float
    tau: np.ndarray
    X: np.ndarray
    status: str
    cost_j: float
    solve_s: float

    @property
    def t_nodes(self) -> np.ndarray:
        """The times of the LGL nodes (n,), s from the start."""
        return (self.tau + 1.0) * self.duration / 2.0

    def derivatives(self, t) -> tuple[np.ndarray, ...]:
        """(p, v, a, j) (m, 3) each at times t (s from the start): the polynomial and its derivatives."""
        D = differentiation_matrix(self.tau) * (2.0 / self.duration)
        x = 2.0 * np.asarray(t, float) / self.duration - 1.0
        out, Y = [], self.X
        for _ in range(4):
            out.append(interpolate(self.tau, Y, x))
            Y = D @ Y
        return tuple(out)


def plan(vehicle, traj, *, n: int = 30, ipopt: dict | None = None) -> Plan:
    """The minimum-energy path of the rest-to-rest flight of ``traj`` (a waypoint trajectory of one segment: its
    start and end poses, its duration and its attitude) for ``vehicle`` (with a motor model), on n LGL nodes."""
    import casadi as ca

    T = traj.duration
    tau, wq = lgl_nodes(n)
    t = (tau + 1.0) * T / 2.0
    D = differentiation_matrix(tau) * (2.0 / T)
    R, w_b, psi_b = _attitude(traj, t)
    J = np.asarray(vehicle.inertia)
    tau_b = psi_b * J + np.cross(w_b, w_b * J)                      # (n, 3): the attitude's torque, fixed
    pinv = vehicle._A_pinv                                          # (12, 6): group (lateral, vertical) vectors
    m, g, k = vehicle.mass, vehicle.gravity, vehicle.rotors_per_arm
    motor = vehicle.motor
    p0, p1 = traj.sample(0.0).p, traj.sample(T).p
    X = ca.SX.sym("x", n, 3)
    V, A, Jk = ca.mtimes(D, X), ca.mtimes(ca.mtimes(D, D), X), ca.mtimes(ca.mtimes(ca.mtimes(D, D), D), X)
    speeds = []
    for i in range(n):
        f_b = ca.mtimes(ca.DM(R[i].T), m * (A[i, :].T + ca.DM([0.0, 0.0, g])))
        u = ca.mtimes(ca.DM(pinv), ca.vertcat(f_b, ca.DM(tau_b[i])))
        u = ca.reshape(u, 2, vehicle.n_arms)
        speeds.append(ca.sqrt(ca.sqrt(ca.sum1(u ** 2) + 1e-6) / k))  # (1, n_arms): each group's rotor speed
    W = ca.vertcat(*speeds)                                        # (n, n_arms)
    Wd = ca.mtimes(D, W)
    power = k * ca.sum2(motor.power_expression(W, Wd))             # (n, 1): all motors
    cost = ca.mtimes(ca.DM(wq * T / 2.0).T, power)
    g_ = [X[0, :].T - p0, X[-1, :].T - p1]
    for Y in (V, A, Jk):
        g_ += [Y[0, :].T, Y[-1, :].T]
    lo_w = ca.vec(W) - vehicle.w_min
    hi_w = vehicle.w_max - ca.vec(W)
    G = ca.vertcat(*g_, lo_w, hi_w)
    n_eq = 8 * 3                                                    # p0, p1; v, a, j zero at both ends
    lbg = np.concatenate([np.zeros(n_eq), np.zeros(2 * n * vehicle.n_arms)])
    ubg = np.concatenate([np.zeros(n_eq), np.full(2 * n * vehicle.n_arms, np.inf)])
    opts = {"ipopt": {"print_level": 0, "tol": 1e-9, "max_iter": 500, "sb": "yes", **(ipopt or {})},
            "print_time": False, "error_on_fail": False}
    solver = ca.nlpsol("omav_min_energy", "ipopt", {"x": ca.vec(X), "f": cost / 1e3, "g": G}, opts)
    x0 = min_snap_path(traj, t)[0]
    t0 = time.perf_counter()
    sol = solver(x0=x0.ravel(order="F"), lbg=lbg, ubg=ubg)              # ca.vec is column-major
    solve_s = time.perf_counter() - t0
    status = solver.stats()["return_status"]
    Xo = np.array(sol["x"]).reshape((n, 3), order="F")
    return Plan(T, tau, Xo, "optimal" if status == "Solve_Succeeded" else status, float(sol["f"]) * 1e3, solve_s)


def samples(traj_attitude, path, t) -> list[dict]:
    """The samples of a sampled trajectory file (core/trajectory.py) of a path: ``path`` (p, v, a, j) (m, 3) each at
    times t, the attitude and body rates of ``traj_attitude`` there; rest at both ends exactly."""
    p, v, a, j = path
    out = []
    for i, x in enumerate(t):
        r = traj_attitude.sample(float(x))
        rest = i in (0, len(t) - 1)
        row = {"t": round(float(x), 9), "position": [float(c) for c in p[i]]}
        for key, val in (("velocity", v), ("acceleration", a), ("jerk", j)):
            row[key] = [0.0, 0.0, 0.0] if rest else [float(c) for c in val[i]]
        row["rpy_deg"] = [float(c) for c in Rotation.from_matrix(r.R).as_euler("xyz", degrees=True)]
        row["angular_velocity"] = [0.0, 0.0, 0.0] if rest else [float(c) for c in r.R.T @ r.omega]
        out.append(row)
    return out

