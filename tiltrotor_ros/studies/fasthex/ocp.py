"""Minimum-energy trajectories of the FAST-Hex: problem (19) by Legendre pseudospectral collocation.

Problem (19) of the FAST-Hex paper: minimise the cost (17) (the motor energy when w(t0) = w(tf);
eq. (19)'s sum over all 18 states is a typo for the six motor speeds) subject to the dynamics (18) of
:meth:`tiltrotor_ros.studies.fasthex.model.FastHex.dynamics`, fixed boundary states x(t0), x(tf), fixed tilt
angles alpha, beta and 0 <= w_i <= w_max, over the inputs eta = dw/dt (rad/s^2).

Transcription (pseudospectral, as PROPT, which the paper used, does): one global Lagrange polynomial
per state on N nodes tau_k in [-1, 1] (t = t0 + (tau + 1) T / 2), the dynamics imposed at the nodes
through the differentiation matrix D (D X = T/2 f(X, U)), the cost by the nodes' quadrature.

- scheme "lg" (default): N Legendre-Gauss nodes (interior), the boundary states imposed on the
  polynomials extrapolated to t0 and tf, Gauss quadrature. PROPT's default is collocation at Gauss
  points (its exact transcription is not published). Its 60-node optima do not resolve the paper's
  boundary layers (docs/fasthex.md: the (0, 0) one flown open loop ends 4 cm off, the (55, 15) one far off).
- scheme "lgl": N Legendre-Gauss-Lobatto nodes (the ends included, the boundary states fixed there),
  LGL quadrature.
- scheme "radau" (:class:`RadauMesh`): multi-segment ("hp") flipped Legendre-Gauss-Radau collocation,
  as GPOPS-II does: on each segment the state is a polynomial through the segment's start and its N
  Radau points (the last is the segment's end and the next segment's start, so the states are
  continuous), the inputs are collocated at the Radau points. :func:`refine` bisects the segments whose
  input, integrated by DOP853 from the segment's start state, misses the collocated end state by more
  than a tolerance, and solves again: a (locally) optimal solution of (19) whose accuracy is checked by the
  ODE, not by the transcription itself. Needed here because the paper's boundary speed (356 rad/s, 5.7 times the hover
  speed in the rad/s convention) makes every optimum spin down and up again within ~20 ms at the ends,
  which one global polynomial of 60 nodes does not resolve.

Attitude kinematics (``kinematics`` of :func:`solve`, :func:`solve_mesh`, :func:`refine`; stored on the
Solution): "paper" is eq. (18) as printed (the body rates integrated as Euler-angle rates), "euler" the
physically consistent ZYX kinematics (:meth:`FastHex.dynamics`). :func:`simulate` and
:func:`segment_errors` integrate with the solution's own kinematics; :func:`fly_physical` flies any
optimum with the quaternion rigid body (:meth:`FastHex.dynamics_quaternion`), which is what the vehicle
would do with that input, and reports the end errors and the attitude excursion.

Refined levels start primal-dual (:data:`REFINE_WARM_IPOPT`, :func:`_map_duals`): the multipliers of
the coarser mesh are carried over as costate and path-multiplier densities, with a small initial barrier
parameter, so that IPOPT stays at the optimum it is refining instead of re-entering the interior from
mu = 0.1 (which, with primal warm starts only, left a (55, 15) optimum for a costlier one and, with the
"euler" kinematics, hit the 3000-iteration limit on the second level).

Mesh refinement as the paper did it (:func:`solve_mesh`): N = 20, then 40 and 60, each started from the
previous solution interpolated onto the new nodes (the warm levels with IPOPT's adaptive barrier update,
:data:`WARM_IPOPT`). The NLP is built with CasADi (SX, exact Hessian) and solved with IPOPT (MUMPS),
both bundled in the casadi wheel. Variables are scaled (positions by 5 m, speeds by 400 rad/s, eta by
1000 rad/s^2; cost in kJ) so that IPOPT sees O(1) numbers. The NLP takes F1, F2 and the boundary states
as parameters, so one built solver serves every (alpha, beta). The speed bounds hold at the nodes;
between them the polynomials may dip below 0 (reported by the energy tool as min_rotor_speed_rad_s).

Status of a solve (never an exception for a problem that has no solution): "optimal",
"acceptable" (IPOPT's acceptable level), "infeasible" (IPOPT detected local infeasibility, its
restoration failed on an infeasible point, or the boundary speeds violate the speed bounds),
"iteration_limit", "error" (anything else, e.g. a NaN in the evaluation); ``converged`` is True for
the first two only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from tiltrotor_ros.runtime.errors import NonFiniteError, ParameterError, ShapeError
from tiltrotor_ros.studies.fasthex.model import (
    KINEMATICS,
    N_INPUTS,
    N_STATES,
    STATE_NAMES,
    FastHex,
    check_angle,
    check_kinematics,
    from_quaternion_state,
    to_quaternion_state,
)

__all__ = ["lgl_nodes", "lgr_nodes", "nodes", "SCHEMES", "barycentric_weights", "differentiation_matrix", "interpolate",
           "RadauMesh", "OcpProblem", "Solution", "solve", "solve_mesh", "refine", "Refinement", "simulate",
           "segment_errors",
           "fly_physical", "attitude_excursion", "KINEMATICS", "STATE_SCALE", "INPUT_SCALE", "WARM_IPOPT",
           "WARM_DUAL_IPOPT", "REFINE_WARM_IPOPT"]

#: Variable scaling (physical = scale * NLP variable).
STATE_SCALE = np.array([5.0, 2.0, 5.0, 2.0, 5.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0] + [400.0] * 6)
INPUT_SCALE = 1000.0
COST_SCALE = 1.0e-3   # NLP cost in kJ

_CONVERGED = {"Solve_Succeeded": "optimal", "Solved_To_Acceptable_Level": "acceptable"}
_INFEASIBLE = {"Infeasible_Problem_Detected"}
_LIMIT = {"Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded"}


# ---------------------------------------------------------------------------------- LGL machinery
def lgl_nodes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n Legendre-Gauss-Lobatto nodes on [-1, 1] (ascending) and their quadrature weights.

    Nodes: -1, 1 and the roots of P'_{n-1}, by Newton's iteration on (1 - x^2) P'_{n-1}(x) from the
    Chebyshev-Gauss-Lobatto points; weights 2 / (n (n - 1) P_{n-1}(x_k)^2). Exact for polynomials of
    degree <= 2n - 3.
    """
    if int(n) != n or n < 3:
        raise ValueError(f"the number of LGL nodes must be an integer >= 3, got {n}")
    n = int(n)
    N = n - 1                                                  # polynomial degree
    x = -np.cos(np.pi * np.arange(n) / N)
    for _ in range(100):
        # Legendre P_0..P_N at x by the three-term recurrence
        p_prev, p = np.ones_like(x), x.copy()
        for k in range(2, N + 1):
            p_prev, p = p, ((2 * k - 1) * x * p - (k - 1) * p_prev) / k
        # Newton step on q(x) = P_{N-1}(x) - x P_N(x) (proportional to (1 - x^2) P'_N, zero at all LGL nodes)
        dx = (x * p - p_prev) / (n * p)
        x = x - dx
        if np.max(np.abs(dx)) < 1e-15:
            break
    p_prev, p = np.ones_like(x), x.copy()
    for k in range(2, N + 1):
        p_prev, p = p, ((2 * k - 1) * x * p - (k - 1) * p_prev) / k
    w = 2.0 / (N * n * p ** 2)
    x[0], x[-1] = -1.0, 1.0
    return x, w


def lgr_nodes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n flipped Legendre-Gauss-Radau nodes on (-1, 1] (ascending, +1 included) and their weights.

    Nodes: the negated roots of P_{n-1} + P_n (the standard Radau nodes, which include -1); weights
    (1 + x) / (n^2 P_{n-1}(x)^2), 2 / n^2 at +1. Exact for polynomials of degree <= 2n - 2.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"the number of LGR nodes must be an integer >= 1, got {n}")
    n = int(n)
    c = np.zeros(n + 1)
    c[n - 1] = c[n] = 1.0
    r = np.sort(np.real(np.polynomial.legendre.legroots(c)))     # standard: -1 = r[0] < ... < 1
    r[0] = -1.0
    p = np.polynomial.legendre.legval(r, np.eye(n)[n - 1])
    w = (1.0 - r) / (n ** 2 * p ** 2)
    w[0] = 2.0 / n ** 2
    return -r[::-1], w[::-1]


def barycentric_weights(x: np.ndarray) -> np.ndarray:
    """Barycentric weights 1 / prod_{k != j} (x_j - x_k) of the nodes x, scaled to max |w| = 1."""
    x = np.asarray(x, float)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    # products in log space (no overflow), sign separately
    logw = -np.sum(np.log(np.abs(diff)), axis=1)
    sign = np.prod(np.sign(diff), axis=1)
    w = sign * np.exp(logw - logw.max())
    return w


def differentiation_matrix(x: np.ndarray) -> np.ndarray:
    """D (n, n): (D f)(x_i) = d/dx of the interpolating polynomial of f at x_i (exact for degree n-1)."""
    x = np.asarray(x, float)
    b = barycentric_weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (b[None, :] / b[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def interpolate(x_nodes: np.ndarray, values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Barycentric Lagrange interpolation of ``values`` (n, ...) given at ``x_nodes`` (n,) onto ``x`` (m,)."""
    x_nodes = np.asarray(x_nodes, float)
    values = np.asarray(values, float)
    x = np.atleast_1d(np.asarray(x, float))
    b = barycentric_weights(x_nodes)
    d = x[:, None] - x_nodes[None, :]
    exact = d == 0.0
    d[exact] = 1.0
    c = b[None, :] / d
    out = (c @ values.reshape(values.shape[0], -1)) / c.sum(axis=1)[:, None]
    rows, cols = np.nonzero(exact)
    out[rows] = values.reshape(values.shape[0], -1)[cols]
    return out.reshape((x.size,) + values.shape[1:])


# ---------------------------------------------------------------------------------- problem and solution
@dataclass
class OcpProblem:
    """One instance of problem (19). Angles in rad, speeds in rad/s, times in s, states per
    :data:`~tiltrotor_ros.studies.fasthex.model.STATE_NAMES`."""

    alpha: float
    beta: float
    x0: np.ndarray
    xf: np.ndarray
    duration: float = 15.0
    w_min: float = 0.0
    w_max: float = 750.0

    def __post_init__(self):
        self.alpha = check_angle(self.alpha, "alpha")
        self.beta = check_angle(self.beta, "beta")
        for name in ("x0", "xf"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (N_STATES,):
                raise ShapeError(f"{name} must have shape ({N_STATES},) (states {', '.join(STATE_NAMES)}), "
                                 f"got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise NonFiniteError(f"{name} contains NaN or Inf: give finite boundary states")
            setattr(self, name, v)
        for name in ("duration", "w_min", "w_max"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise NonFiniteError(f"{name} must be finite, got {v}")
            setattr(self, name, v)
        if self.duration <= 0.0:
            raise ParameterError("the duration t_f - t_0 must be positive", key="duration", value=self.duration)
        if self.w_min < 0.0:
            raise ParameterError("w_min must be >= 0 (problem 19 bounds 0 <= w)", key="w_min", value=self.w_min)
        if not self.w_min < self.w_max:
            raise ParameterError(f"w_min must be below w_max ({self.w_max} rad/s): swap or fix the speed bounds",
                                 key="w_min", value=self.w_min, allowed=f"< w_max = {self.w_max}")

    @classmethod
    def paper(cls, model: FastHex, alpha: float, beta: float, **kw) -> "OcpProblem":
        """Section IV's boundary states (origin -> target, yaw, w_h at both ends) from the model's mission."""
        x0, xf = model.p.mission.boundary_states()
        kw.setdefault("duration", model.p.mission.duration)
        kw.setdefault("w_min", model.p.speed_min)
        kw.setdefault("w_max", model.p.speed_max)
        return cls(alpha=alpha, beta=beta, x0=x0, xf=xf, **kw)

    def boundary_violation(self) -> str | None:
        """Why the boundary states cannot satisfy the speed bounds, or None."""
        for name, x in (("x(t0)", self.x0), ("x(tf)", self.xf)):
            w = x[12:]
            if np.any(w < self.w_min) or np.any(w > self.w_max):
                return (f"the rotor speeds of {name} ({np.array2string(w, precision=1)}) rad/s lie outside "
                        f"[{self.w_min}, {self.w_max}] rad/s")
        return None


@dataclass(frozen=True)
class RadauMesh:
    """The segments of a multi-interval ("hp") Legendre-Gauss-Radau transcription: ``edges``, the segment
    boundaries in normalised time (ascending, 0 and 1 included), and ``degree`` collocation points per
    segment (the state is a polynomial of that degree on each segment, continuous across edges)."""

    edges: tuple
    degree: int = 8

    def __post_init__(self):
        e = np.asarray(self.edges, float)
        if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)):
            raise ShapeError(f"RadauMesh edges must be a 1-D list of at least two finite numbers, got {self.edges!r}")
        if e[0] != 0.0 or e[-1] != 1.0 or not np.all(np.diff(e) > 0.0):
            raise ParameterError("RadauMesh edges must increase strictly from 0 to 1 (normalised time)",
                                 key="edges", value=f"{e[0]} .. {e[-1]}, {e.size} edges")
        if int(self.degree) != self.degree or self.degree < 1:
            raise ParameterError("RadauMesh degree (collocation points per segment) must be an integer >= 1",
                                 key="degree", value=self.degree)
        object.__setattr__(self, "edges", tuple(float(v) for v in e))
        object.__setattr__(self, "degree", int(self.degree))

    @property
    def segments(self) -> int:
        """Number of segments."""
        return len(self.edges) - 1

    @property
    def n(self) -> int:
        """Collocation points in all."""
        return self.segments * self.degree

    @classmethod
    def graded(cls, duration: float, *, first: float = 0.005, ratio: float = 2.0, uniform: int = 8,
               degree: int = 8) -> "RadauMesh":
        """Segments that grow geometrically from both ends (first, first*ratio, ... s, up to a sixth of
        the duration), then ``uniform`` equal segments per half: fine where the rotor speeds leave and
        reach the boundary speeds, coarse in between."""
        if not (0.0 < first < duration / 6.0 and ratio > 1.0 and int(uniform) == uniform and uniform >= 1):
            raise ParameterError("graded mesh: need 0 < first < duration / 6, ratio > 1, uniform >= 1",
                                 key="first/ratio/uniform", value=(first, ratio, uniform))
        e = [0.0, first]
        while e[-1] * ratio < duration / 6.0:
            e.append(e[-1] * ratio)
        half = np.concatenate([e, np.linspace(e[-1], duration / 2.0, int(uniform) + 1)[1:]])
        edges = np.unique(np.concatenate([half, duration - half[::-1]])) / duration
        edges[0], edges[-1] = 0.0, 1.0
        return cls(tuple(edges), degree)

    def split(self, segments) -> "RadauMesh":
        """This mesh with the given segments (indices) bisected."""
        e = list(self.edges)
        mids = [0.5 * (e[k] + e[k + 1]) for k in sorted(set(int(k) for k in segments))]
        return RadauMesh(tuple(sorted(e + mids)), self.degree)


@dataclass
class Solution:
    """A solve of problem (19): times t (m,) s, states X (m, 18), inputs U (m, 6) rad/s^2, energy (J) =
    cost (17) by the collocation quadrature + the remark-3 boundary term.

    Global schemes ("lg", "lgl"): t are the n nodes, one polynomial per state and input. "radau": t are
    the support points (t0 and the n = segments x degree collocation points; the last of each segment is
    the first of the next), ``edges`` the segment boundaries (s); the inputs are one polynomial per
    segment through its collocation points (U[0] is the first segment's extrapolated to t0)."""

    alpha: float
    beta: float
    n: int
    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    energy_J: float
    status: str
    converged: bool
    ipopt_status: str
    iterations: int
    solve_time_s: float
    build_time_s: float = 0.0
    max_defect: float = float("nan")
    message: str = ""
    lam_g: np.ndarray | None = field(default=None, repr=False)
    lam_x: np.ndarray | None = field(default=None, repr=False)
    scheme: str = "lgl"
    t0: float = 0.0
    tf: float | None = None
    edges: np.ndarray | None = None
    degree: int = 0
    max_segment_error: float = float("nan")
    kinematics: str = "paper"

    def __post_init__(self):
        if self.tf is None:
            self.tf = float(self.t[-1])

    @property
    def duration(self) -> float:
        """t_f - t_0, s."""
        return float(self.tf - self.t0)

    @property
    def tau(self) -> np.ndarray:
        """The nodes on [-1, 1] (global schemes)."""
        return 2.0 * (self.t - self.t0) / self.duration - 1.0

    @property
    def mesh(self) -> RadauMesh | None:
        """The Radau mesh of a "radau" solution (its edges normalised to [0, 1]); None for the global schemes."""
        if self.scheme != "radau":
            return None
        return RadauMesh(tuple((np.asarray(self.edges) - self.t0) / self.duration), self.degree)

    def segment(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """"radau": segment k's support points on [-1, 1] with its states, and its collocation points'
        inputs: (tau_support (N+1,), X (N+1, 18), U (N, 6))."""
        N = self.degree
        tau_c, _ = lgr_nodes(N)
        return np.concatenate([[-1.0], tau_c]), self.X[k * N: k * N + N + 1], self.U[k * N + 1: k * N + N + 1]

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(X, U) of the collocation polynomials at times t (m,) (t0 and tf included for every scheme)."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.scheme != "radau":
            tau = 2.0 * (t - self.t0) / self.duration - 1.0
            return interpolate(self.tau, self.X, tau), interpolate(self.tau, self.U, tau)
        e = np.asarray(self.edges)
        seg = np.clip(np.searchsorted(e, t, side="right") - 1, 0, e.size - 2)
        X = np.empty((t.size, N_STATES))
        U = np.empty((t.size, N_INPUTS))
        for k in np.unique(seg):
            m = seg == k
            sup, Xk, Uk = self.segment(k)
            tau = 2.0 * (t[m] - e[k]) / (e[k + 1] - e[k]) - 1.0
            X[m] = interpolate(sup, Xk, tau)
            U[m] = interpolate(sup[1:], Uk, tau)
        return X, U

    def summary(self) -> dict:
        """JSON-ready figures of the solve: angles (deg), nodes, scheme, kinematics, energy (kJ), solver status,
        iterations, solve and build times (s), max defect; for "radau" also the segments, the degree and the
        max segment error."""
        d = dict(alpha_deg=math.degrees(self.alpha), beta_deg=math.degrees(self.beta),
                 n_collocation=self.n, scheme=self.scheme, kinematics=self.kinematics,
                 energy_kJ=self.energy_J / 1000.0, converged=self.converged,
                 status=self.status, ipopt_status=self.ipopt_status, iterations=self.iterations,
                 solve_time_s=self.solve_time_s, build_time_s=self.build_time_s,
                 max_defect=self.max_defect, message=self.message)
        if self.scheme == "radau":
            d.update(segments=int(np.asarray(self.edges).size - 1), degree=self.degree,
                     max_segment_error=self.max_segment_error)
        return d

    def save_npz(self, path) -> None:
        """Write t, X, U, the angles, energy, status, scheme and kinematics (for "radau" also the edges and degree) to
        the compressed NPZ file ``path``."""
        extra = dict(edges=np.asarray(self.edges), degree=self.degree) if self.scheme == "radau" else {}
        np.savez_compressed(path, t=self.t, X=self.X, U=self.U, alpha=self.alpha, beta=self.beta, n=self.n,
                            energy_J=self.energy_J, status=self.status, converged=self.converged,
                            scheme=self.scheme, t0=self.t0, tf=self.tf, state_names=np.array(STATE_NAMES),
                            kinematics=self.kinematics, **extra)

    def save_csv(self, path) -> None:
        """Write the CSV file ``path``: a header row, then t, the 18 states and the inputs eta1..eta6 per time."""
        header = ",".join(["t"] + list(STATE_NAMES) + [f"eta{i}" for i in range(1, 7)])
        np.savetxt(path, np.column_stack([self.t, self.X, self.U]), delimiter=",", header=header, comments="")

    @classmethod
    def load_npz(cls, path) -> "Solution":
        """A solution read from a file of :meth:`save_npz` (the IPOPT status, iterations and times are not stored:
        empty, 0)."""
        d = np.load(path)
        extra = dict(edges=d["edges"], degree=int(d["degree"])) if "edges" in d.files else {}
        return cls(alpha=float(d["alpha"]), beta=float(d["beta"]), n=int(d["n"]), t=d["t"], X=d["X"], U=d["U"],
                   energy_J=float(d["energy_J"]), status=str(d["status"]), converged=bool(d["converged"]),
                   ipopt_status="", iterations=0, solve_time_s=0.0, scheme=str(d["scheme"]), t0=float(d["t0"]),
                   tf=float(d["tf"]), kinematics=str(d["kinematics"]) if "kinematics" in d.files else "paper",
                   **extra)


# ---------------------------------------------------------------------------------- NLP
def _dynamics_function(model: FastHex, kinematics: str = "paper"):
    """CasADi function (x, u, F1, F2) -> (dx/dt, Lagrangian of (17)) of eq. (18), in scaled variables,
    with the attitude ``kinematics`` of :meth:`FastHex.dynamics`."""
    import casadi as ca

    p = model.p
    b = model.b
    sx = ca.DM(STATE_SCALE)
    x = ca.SX.sym("x", N_STATES)
    u = ca.SX.sym("u", N_INPUTS)
    F1 = ca.SX.sym("F1", 3, 6)
    F2 = ca.SX.sym("F2", 3, 6)
    X = x * sx
    eta = u * INPUT_SCALE
    w = X[12:]
    w2 = w ** 2
    phi, th, psi = X[6], X[8], X[10]
    cph, sph, cth, sth, cps, sps = ca.cos(phi), ca.sin(phi), ca.cos(th), ca.sin(th), ca.cos(psi), ca.sin(psi)
    R = ca.vertcat(
        ca.horzcat(cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph),
        ca.horzcat(sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph),
        ca.horzcat(-sth, cth * sph, cth * cph))
    acc = p.c_f / p.mass * ca.mtimes(R, ca.mtimes(F1, w2)) - ca.DM([0.0, 0.0, p.gravity])
    om = ca.vertcat(X[7], X[9], X[11])
    J = ca.DM(model.inertia)
    dom = ca.mtimes(ca.DM(model.inertia_inv), -ca.cross(om, ca.mtimes(J, om)) + p.c_f * ca.mtimes(F2, w2))
    if check_kinematics(kinematics) == "paper":
        rates = om
    else:      # ZYX: d[phi, theta, psi]/dt = T(phi, theta) omega_B (fasthex.euler_rates_matrix)
        T = ca.vertcat(ca.horzcat(1.0, sph * sth / cth, cph * sth / cth),
                       ca.horzcat(0.0, cph, -sph),
                       ca.horzcat(0.0, sph / cth, cph / cth))
        rates = ca.mtimes(T, om)
    xdot = ca.vertcat(X[1], acc[0], X[3], acc[1], X[5], acc[2], rates[0], dom[0], rates[1], dom[1], rates[2], dom[2],
                      eta)
    lag = ca.sum1(b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4) + b[6] * ca.sumsqr(eta)
    return ca.Function("f", [x, u, F1, F2], [xdot / sx, lag])


class _Nlp:
    """The transcribed NLP for a mesh (n global nodes of a scheme, or a RadauMesh) and a model, built
    once: F1, F2 and the boundary states are parameters. ``t_x``, ``t_u``: the times (from t0) of the
    state and input variables."""

    def __init__(self, model: FastHex, n, duration: float, scheme: str, ipopt: dict, kinematics: str = "paper"):
        import casadi as ca

        t0 = time.perf_counter()
        self.n, self.duration, self.scheme, self.kinematics = n, duration, scheme, kinematics
        f = _dynamics_function(model, kinematics)
        P = ca.SX.sym("p", 36 + 2 * N_STATES)
        F1p = ca.reshape(P[:18], 3, 6)
        F2p = ca.reshape(P[18:36], 3, 6)
        if scheme == "radau":
            mesh = n
            N, K = mesh.degree, mesh.segments
            tau_c, wq = lgr_nodes(N)
            D = differentiation_matrix(np.concatenate([[-1.0], tau_c]))[1:]        # (N, N + 1)
            h = np.diff(np.asarray(mesh.edges)) * duration
            n_x, n_u = 1 + K * N, K * N
            self.t_u = np.concatenate([mesh.edges[k] * duration + (tau_c + 1.0) * h[k] / 2.0 for k in range(K)])
            self.t_x = np.concatenate([[0.0], self.t_u])
            # block-diagonal differentiation (n_u, n_x): segment k's rows k N.., its support columns k N..k N + N
            Dk = np.zeros((n_u, n_x))
            for k in range(K):
                Dk[k * N:(k + 1) * N, k * N:k * N + N + 1] = D
            Dbig = ca.sparsify(ca.DM(Dk))
            half = np.repeat(h / 2.0, N)                          # d/dt = 2 / h_k d/dtau on segment k
            qw = half * np.tile(wq, K)
        else:
            tau, wq = nodes(scheme, n)
            n_x = n_u = tau.size
            self.t_x = self.t_u = (tau + 1.0) * duration / 2.0
            Dbig = ca.DM(differentiation_matrix(tau))
            half = np.full(n_u, duration / 2.0)
            qw = wq * duration / 2.0
        self.n_x, self.n_u = n_x, n_u
        Z = ca.SX.sym("z", n_x * N_STATES + n_u * N_INPUTS)
        Xs = ca.reshape(Z[: n_x * N_STATES], N_STATES, n_x)
        Us = ca.reshape(Z[n_x * N_STATES:], N_INPUTS, n_u)
        Xc = Xs[:, n_x - n_u:]                                     # the states at the collocation points
        fdot, L = f.map(n_u)(Xc, Us, ca.repmat(F1p, 1, n_u), ca.repmat(F2p, 1, n_u))
        # (18, n_u) collocation defects in the scaled variables, per unit of tau (as dimensionless as the
        # variables: the defects of a 5 ms segment weigh no more than those of a long one)
        g = ca.mtimes(Xs, Dbig.T) - fdot * ca.repmat(ca.DM(half).T, N_STATES, 1)
        gs = [ca.vec(g)]
        if scheme == "lg":
            # the boundary states are the polynomials' values at tau = -1, 1 (Lagrange extrapolation)
            e0 = interpolate(tau, np.eye(n_x), np.array([-1.0]))[0]
            ef = interpolate(tau, np.eye(n_x), np.array([1.0]))[0]
            gs += [ca.mtimes(Xs, ca.DM(e0)) - P[36:54], ca.mtimes(Xs, ca.DM(ef)) - P[54:72]]
        cost = COST_SCALE * ca.mtimes(L, ca.DM(qw))
        opts = {"ipopt": {"print_level": 0, "tol": 1e-8, "acceptable_tol": 1e-6, "max_iter": 3000, "sb": "yes",
                          **ipopt},
                "print_time": False, "error_on_fail": False}
        G = ca.vertcat(*gs)
        self.n_g = G.shape[0]
        self.solver = ca.nlpsol("fasthex_ocp", "ipopt", {"x": Z, "p": P, "f": cost, "g": G}, opts)
        self.defects = ca.Function("defects", [Z, P], [G])
        self.build_time_s = time.perf_counter() - t0


SCHEMES = ("lgl", "lg", "radau")
_CACHE: dict = {}


def nodes(scheme: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes on [-1, 1] and quadrature weights of a global scheme: "lgl" Legendre-Gauss-Lobatto (the ends
    included, the boundary states fixed there), "lg" Legendre-Gauss (interior nodes only, the boundary
    states by extrapolation: the Gauss pseudospectral method)."""
    if scheme == "lgl":
        return lgl_nodes(n)
    if scheme == "lg":
        if int(n) != n or n < 2:
            raise ValueError(f"the number of LG nodes must be an integer >= 2, got {n}")
        return np.polynomial.legendre.leggauss(int(n))
    if scheme == "radau":
        raise ValueError("the radau scheme has one set of nodes per segment: pass a RadauMesh instead of a node count")
    raise ValueError(f"unknown collocation scheme {scheme!r}: use one of {', '.join(SCHEMES)}")


def _nlp(model: FastHex, n, duration: float, scheme: str, ipopt: dict, kinematics: str) -> _Nlp:
    key = (id(model), n, duration, scheme, tuple(sorted(ipopt.items())), kinematics)
    if key not in _CACHE:
        if len(_CACHE) > 64:          # refinement builds one NLP per mesh: keep memory bounded
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = (_Nlp(model, n, duration, scheme, ipopt, kinematics), model)   # keep the model alive with its id
    return _CACHE[key][0]


def _pack(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    return np.concatenate([(X / STATE_SCALE).ravel(), (U / INPUT_SCALE).ravel()])


def _status(ipopt_status: str, primal_inf: float) -> str:
    if ipopt_status in _CONVERGED:
        return _CONVERGED[ipopt_status]
    if ipopt_status in _INFEASIBLE:
        return "infeasible"
    if ipopt_status == "Restoration_Failed" and primal_inf > 1e-6:
        return "infeasible"
    if ipopt_status in _LIMIT:
        return "iteration_limit"
    return "error"


def solve(model: FastHex, problem: OcpProblem, n, guess: Solution | tuple | None = None,
          *, scheme: str = "lg", ipopt: dict | None = None, kinematics: str = "paper") -> Solution:
    """Solve problem (19) on n nodes of the global ``scheme`` (:func:`nodes`), or on a :class:`RadauMesh`
    ``n`` (then the scheme is "radau"), with the attitude ``kinematics`` ("paper": eq. 18 as printed,
    "euler": ZYX angles driven by omega_B; :meth:`FastHex.dynamics`).

    guess: a previous Solution (any mesh or scheme: interpolated onto the new points), a tuple (X, U)
    on this NLP's state and input points, or None for the paper's starting guess (x = x(t0)
    everywhere, eta = 0). Never raises for a problem without a solution: see the module docstring for
    ``status``.
    """
    ipopt = dict(ipopt or {})
    check_kinematics(kinematics)
    radau = isinstance(n, RadauMesh)
    if radau:
        scheme = "radau"
    elif scheme == "radau":
        raise ValueError("scheme 'radau' needs a RadauMesh as n (e.g. RadauMesh.graded(duration))")
    else:
        n = int(n)
    nlp = _nlp(model, n, problem.duration, scheme, ipopt, kinematics)
    build = nlp.build_time_s
    nlp.build_time_s = 0.0       # reported once
    t_x, t_u = nlp.t_x, nlp.t_u
    n_x, n_u = t_x.size, t_u.size
    empty = dict(alpha=problem.alpha, beta=problem.beta, n=n.n if radau else n, t=t_x, build_time_s=build,
                 scheme=scheme, t0=0.0, tf=problem.duration, kinematics=kinematics)
    if radau:
        empty.update(edges=np.asarray(n.edges) * problem.duration, degree=n.degree)
    why = problem.boundary_violation()
    if why:
        return Solution(X=np.full((n_x, N_STATES), np.nan), U=np.full((n_x, N_INPUTS), np.nan),
                        energy_J=float("nan"),
                        status="infeasible", converged=False, ipopt_status="not_run", iterations=0,
                        solve_time_s=0.0, message=why, **empty)
    if guess is None:
        X0 = np.tile(problem.x0, (n_x, 1))
        U0 = np.zeros((n_u, N_INPUTS))
    elif isinstance(guess, Solution):
        if guess.scheme == scheme and guess.t.shape == t_x.shape and np.array_equal(guess.t, t_x):
            X0, U0 = guess.X.copy(), guess.U[n_x - n_u:].copy()
        else:
            X0, U0 = guess.at(t_x)[0], guess.at(t_u)[1]
    else:
        X0, U0 = (np.asarray(a, float) for a in guess)
        if X0.shape != (n_x, N_STATES) or U0.shape != (n_u, N_INPUTS):
            raise ShapeError(f"guess must be (X ({n_x}, {N_STATES}), U ({n_u}, {N_INPUTS})), got {X0.shape}, "
                             f"{U0.shape}")
        X0, U0 = X0.copy(), U0.copy()
    if not (np.all(np.isfinite(X0)) and np.all(np.isfinite(U0))):
        X0 = np.tile(problem.x0, (n_x, 1))
        U0 = np.zeros((n_u, N_INPUTS))
    X0[:, 12:] = np.clip(X0[:, 12:], problem.w_min, problem.w_max)

    lbX = np.full((n_x, N_STATES), -np.inf)
    ubX = np.full((n_x, N_STATES), np.inf)
    lbX[:, 12:] = problem.w_min
    ubX[:, 12:] = problem.w_max
    lbU = np.full((n_u, N_INPUTS), -np.inf)
    ubU = np.full((n_u, N_INPUTS), np.inf)
    if scheme in ("lgl", "radau"):
        X0[0], X0[-1] = problem.x0, problem.xf
        lbX[0] = ubX[0] = problem.x0
        lbX[-1] = ubX[-1] = problem.xf
    F = model.allocation(problem.alpha, problem.beta)
    P = np.concatenate([F[:3].ravel(order="F"), F[3:].ravel(order="F"), problem.x0 / STATE_SCALE,
                        problem.xf / STATE_SCALE])
    args = dict(x0=_pack(X0, U0), p=P, lbx=_pack(lbX, lbU), ubx=_pack(ubX, ubU), lbg=0.0, ubg=0.0)
    if radau and isinstance(guess, Solution) and ipopt.get("warm_start_init_point") == "yes":
        duals = _map_duals(guess, n, problem.duration)
        if duals is not None:
            args.update(lam_x0=duals[0], lam_g0=duals[1])
    t0 = time.perf_counter()
    try:
        res = nlp.solver(**args)
        stats = nlp.solver.stats()
        ipopt_status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", 0))
        z = np.asarray(res["x"]).ravel()
        lam_g = np.asarray(res["lam_g"]).ravel()
        lam_x = np.asarray(res["lam_x"]).ravel()
        cost = float(res["f"]) / COST_SCALE
        defects = np.asarray(nlp.defects(z, P))
        primal_inf = float(np.max(np.abs(defects))) if defects.size else 0.0
        message = ""
    except RuntimeError as e:        # CasADi evaluation errors: report, do not raise
        ipopt_status, iters, message = "exception", 0, str(e).splitlines()[-1] if str(e) else "error"
        z = _pack(X0, U0)
        lam_g = lam_x = None
        cost, primal_inf = float("nan"), float("inf")
    elapsed = time.perf_counter() - t0
    X = z[: n_x * N_STATES].reshape(n_x, N_STATES) * STATE_SCALE
    U = z[n_x * N_STATES:].reshape(n_u, N_INPUTS) * INPUT_SCALE
    if radau:        # align the inputs with t: the first segment's input polynomial at t0
        tau_c, _ = lgr_nodes(n.degree)
        U = np.vstack([interpolate(tau_c, U[: n.degree], np.array([-1.0])), U])
    status = _status(ipopt_status, primal_inf)
    energy = cost + model.boundary_energy(problem.x0[12:], problem.xf[12:])
    if not math.isfinite(primal_inf):
        primal_inf = float("nan")
    return Solution(X=X, U=U, energy_J=energy, status=status, converged=status in ("optimal", "acceptable"),
                    ipopt_status=ipopt_status, iterations=iters, solve_time_s=elapsed, max_defect=primal_inf,
                    message=message, lam_g=lam_g, lam_x=lam_x, **empty)


def _map_duals(guess: Solution, mesh: RadauMesh, duration: float):
    """The multipliers of a "radau" solution carried onto another Radau mesh of the same degree (None when
    there are none to carry), for IPOPT's primal-dual warm start. A defect multiplier is the costate
    times the point's LGR weight (the defects are per unit of tau, the cost per unit of time: the
    Lagrangian's sum_k Lambda_k (D X - h/2 f)_k is the quadrature of int lambda (dx/dt - f) dt), and a
    rotor-speed bound multiplier is the path multiplier times h/2 times that weight; both densities are
    interpolated in time on the old segments' collocation points and weighed again on the new points.
    The fixed boundary states keep their multipliers, the inputs (unbounded) get none."""
    if guess.scheme != "radau" or guess.lam_g is None or guess.lam_x is None or guess.degree != mesh.degree:
        return None
    N = mesh.degree
    tau_c, wq = lgr_nodes(N)
    e_old = np.asarray(guess.edges) - guess.t0
    K_old = e_old.size - 1
    n_x_old = 1 + K_old * N
    h_old = np.repeat(np.diff(e_old), N)
    lam_g = guess.lam_g.reshape(K_old * N, N_STATES) / np.tile(wq, K_old)[:, None]           # costates
    lam_X = guess.lam_x[: n_x_old * N_STATES].reshape(n_x_old, N_STATES)
    mu = lam_X[1:] / (h_old / 2.0 * np.tile(wq, K_old))[:, None]                                 # path densities
    mu[:, :12] = 0.0                     # only the rotor speeds have bounds (the fixed end state aside)
    mu[-1] = mu[-2] if mu.shape[0] > 1 else 0.0
    e_new = np.asarray(mesh.edges) * duration
    K = e_new.size - 1
    h_new = np.diff(e_new)
    t_new = np.concatenate([e_new[k] + (tau_c + 1.0) * h_new[k] / 2.0 for k in range(K)])
    seg = np.clip(np.searchsorted(e_old, t_new, side="right") - 1, 0, K_old - 1)
    seg[np.isclose(t_new, e_old[np.minimum(seg, K_old - 1)]) & (seg > 0)] -= 1     # an old edge: its left segment
    g_new = np.empty((t_new.size, N_STATES))
    mu_new = np.empty((t_new.size, N_STATES))
    for k in np.unique(seg):
        m = seg == k
        tau = 2.0 * (t_new[m] - e_old[k]) / (e_old[k + 1] - e_old[k]) - 1.0
        g_new[m] = interpolate(tau_c, lam_g[k * N:(k + 1) * N], tau)
        mu_new[m] = interpolate(tau_c, mu[k * N:(k + 1) * N], tau)
    w_new = np.tile(wq, K)
    lam_g0 = (g_new * w_new[:, None]).ravel()
    lam_X0 = np.vstack([lam_X[:1], mu_new * (np.repeat(h_new, N) / 2.0 * w_new)[:, None]])
    lam_X0[-1] = lam_X[-1]
    lam_x0 = np.concatenate([lam_X0.ravel(), np.zeros(K * N * N_INPUTS)])
    if not (np.all(np.isfinite(lam_g0)) and np.all(np.isfinite(lam_x0))):
        return None
    return lam_x0, lam_g0


#: IPOPT options of a primal-dual warm start from a solution on a nearby mesh (:func:`refine`): the
#: multipliers carried over (:func:`_map_duals`), a small initial barrier parameter and no push of the
#: start point off the bounds (rotor speeds sit at 0 during the ballistic phases).
WARM_DUAL_IPOPT = {"warm_start_init_point": "yes", "mu_init": 1e-5, "warm_start_bound_push": 1e-9,
                   "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_frac": 1e-9,
                   "warm_start_slack_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9}

#: IPOPT options of a warm-started solve (a finer mesh level, a neighbouring alpha of the sweep): the
#: adaptive barrier update converges in few iterations from a nearby point, where IPOPT's default
#: (monotone, restarting at mu = 0.1) spends many; cold starts use the defaults.
WARM_IPOPT = {"mu_strategy": "adaptive"}
#: The refined levels of :func:`refine`: adaptive barrier and the primal-dual warm start.
REFINE_WARM_IPOPT = {**WARM_IPOPT, **WARM_DUAL_IPOPT}


def solve_mesh(model: FastHex, problem: OcpProblem, meshes=(20, 40, 60), guess=None, *, scheme: str = "lg",
               ipopt=None, warm_ipopt=WARM_IPOPT, progress=None, kinematics: str = "paper") -> list[Solution]:
    """Mesh refinement: solve on each mesh in turn (node counts of ``scheme``, or RadauMesh), each from
    the previous solution (the first from ``guess``; None = the paper's guess). ``ipopt``: options of
    every level; ``warm_ipopt``: added for the levels that start from a solution. Returns the Solution
    of every level. A level that does not converge is still returned, and the next one starts from the
    last converged solution (or the original guess)."""
    sols = []
    start = guess
    for n in meshes:
        opts = dict(ipopt or {})
        if isinstance(start, Solution):
            opts.update(warm_ipopt or {})
        sol = solve(model, problem, n, start, scheme=scheme, ipopt=opts, kinematics=kinematics)
        sols.append(sol)
        if progress:
            progress(sol)
        if sol.converged:
            start = sol
    return sols


class Refinement(list):
    """The levels :func:`refine` kept (a list of Solution, the last is the answer); ``dropped``: the level
    that left the last kept level's optimum and was dropped, or None."""

    dropped: Solution | None = None


def refine(model: FastHex, problem: OcpProblem, guess=None, mesh: RadauMesh | None = None, *, tol: float = 1e-6,
           rounds: int = 6, jump: float = 1e-3, jump_after: float = 1e-3, ipopt=None, warm_ipopt=REFINE_WARM_IPOPT,
           progress=None, kinematics: str = "paper") -> Refinement:
    """Adaptive hp mesh refinement on the "radau" scheme: solve on ``mesh`` (default
    :meth:`RadauMesh.graded`), integrate every segment's input from its start state with DOP853
    (:func:`segment_errors`, the solution's kinematics), bisect the segments whose end-state error exceeds
    ``tol`` (in the scaled variables of :data:`STATE_SCALE`) and solve again from the last solution
    (``warm_ipopt``, default a primal-dual warm start: :func:`_map_duals`), until every segment is within
    tol, a solve fails, or after ``rounds`` refinements. A refined level of a resolved parent (max segment
    error <= ``jump_after``) should cost about what its parent did; one that costs more than ``jump``
    (relative) above it has left the parent's basin for another local optimum (seen, with primal warm
    starts only: a (55, 15) deg refinement from 2.516 to 2.534 kJ): it is reported to ``progress`` with a
    message, kept as ``dropped`` and the refinement stops at the parent. The cost of a parent further from
    the ODE says nothing about the optimum (seen: 2.688 kJ at a segment error of 7.4, then 2.702), so it is
    not compared. Every Solution carries its ``max_segment_error``; returns the levels kept (the last is
    the answer)."""
    if not (tol > 0.0 and math.isfinite(tol)):
        raise ParameterError("the refinement tolerance must be a positive number", key="tol", value=tol)
    mesh = mesh or RadauMesh.graded(problem.duration)
    sols = Refinement()
    start = guess
    for level in range(int(rounds) + 1):
        opts = dict(ipopt or {})
        if level:                    # from its own previous solution (the first from a guess: default options)
            opts.update(warm_ipopt or {})
        sol = solve(model, problem, mesh, start, ipopt=opts, kinematics=kinematics)
        if (level and sol.converged and start.max_segment_error <= jump_after
                and sol.energy_J > start.energy_J * (1.0 + jump)):
            sol.message = (f"left the previous level's optimum ({start.energy_J / 1000:.5f} -> "
                           f"{sol.energy_J / 1000:.5f} kJ): dropped, the previous level is the answer")
            sols.dropped = sol
            if progress:
                progress(sol)
            break
        sols.append(sol)
        if not sol.converged:
            if progress:
                progress(sol)
            break
        err = segment_errors(model, sol)
        sol.max_segment_error = float(err.max())
        if progress:
            progress(sol)
        if sol.max_segment_error <= tol:
            break
        mesh = mesh.split(np.flatnonzero(err > tol))
        start = sol
    return sols


# ---------------------------------------------------------------------------------- checks
def _input_function(sol: Solution, k: int | None = None):
    """eta(t) of the solution (global polynomial, or segment k's for "radau")."""
    if sol.scheme != "radau":
        tau_nodes, U = sol.tau, sol.U
        t0, half = sol.t0, sol.duration / 2.0
    else:
        sup, _, U = sol.segment(k)
        tau_nodes = sup[1:]
        t0, half = sol.edges[k], (sol.edges[k + 1] - sol.edges[k]) / 2.0
    b = barycentric_weights(tau_nodes)

    def eta(t):
        d = (t - t0) / half - 1.0 - tau_nodes
        j = np.flatnonzero(d == 0.0)
        if j.size:
            return U[j[0]]
        c = b / d
        return (c @ U) / c.sum()

    return eta


def _integrate(model, F, eta, t_span, x_start, t_eval, rtol, atol, max_step, dense=False, kinematics="paper"):
    from scipy.integrate import solve_ivp

    if kinematics == "quaternion":
        def rhs(t, x):
            return model.dynamics_quaternion(x, eta(t), F[:3], F[3:])
    else:
        check_kinematics(kinematics)

        def rhs(t, x):
            return model.dynamics(x, eta(t), F[:3], F[3:], kinematics)
    res = solve_ivp(rhs, t_span, x_start, method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step, dense_output=dense)
    if not res.success:
        raise RuntimeError(f"integration of the optimal input failed: {res.message}")
    return res


def simulate(model: FastHex, sol: Solution, t_eval=None, *, rtol=1e-10, atol=1e-10, kinematics: str | None = None):
    """Integrate eq. (18) from the solution's state at t0 with the optimal input (its collocation
    polynomials; for "radau" segment by segment, the state carried across the edges) by scipy's DOP853,
    with the attitude ``kinematics`` (default: the one the solution was optimised with; "quaternion":
    :meth:`FastHex.dynamics_quaternion`, returned as 18 states with ZYX angles in (-pi, pi]).
    Returns (t, X (m, 18)); t_eval default: the solution's times and tf."""
    kin = kinematics or sol.kinematics
    quat = kin == "quaternion"
    F = model.allocation(sol.alpha, sol.beta)
    if t_eval is None:
        t_eval = np.unique(np.concatenate([sol.t, [sol.tf]]))
    t_eval = np.asarray(t_eval, float)
    x = sol.at(np.array([sol.t0]))[0][0]
    if quat:
        x = to_quaternion_state(x)
    if sol.scheme != "radau":
        # max_step: a steep start or end of the input is resolved by the step-size control, not skipped
        res = _integrate(model, F, _input_function(sol), (sol.t0, sol.tf), x, t_eval, rtol, atol,
                         sol.duration / (4 * sol.n), kinematics=kin)
        Y = res.y.T
    else:
        e = np.asarray(sol.edges)
        Y = np.full((t_eval.size, x.size), np.nan)
        seg = np.clip(np.searchsorted(e, t_eval, side="right") - 1, 0, e.size - 2)
        for k in range(e.size - 1):
            m = seg == k
            res = _integrate(model, F, _input_function(sol, k), (e[k], e[k + 1]), x, None, rtol, atol, np.inf,
                             dense=True, kinematics=kin)
            if np.any(m):
                Y[m] = res.sol(t_eval[m]).T
            x = res.y[:, -1]
    if quat:
        Y = np.array([from_quaternion_state(y) for y in Y])
    return t_eval, Y


def segment_errors(model: FastHex, sol: Solution, *, rtol=1e-10, atol=1e-10) -> np.ndarray:
    """Per segment of a "radau" solution: the input integrated by DOP853 from the segment's start state,
    max over the states of |end state - collocated end state| / STATE_SCALE. A measure of how well the
    mesh resolves the solution (for a global scheme, :func:`simulate` the whole flight instead)."""
    if sol.scheme != "radau":
        raise ValueError(f"segment_errors needs a radau solution (segments), got scheme {sol.scheme!r}: "
                         "use simulate() for a global polynomial")
    F = model.allocation(sol.alpha, sol.beta)
    e = np.asarray(sol.edges)
    N = sol.degree
    err = np.empty(e.size - 1)
    for k in range(e.size - 1):
        res = _integrate(model, F, _input_function(sol, k), (e[k], e[k + 1]), sol.X[k * N], None, rtol, atol, np.inf,
                         kinematics=sol.kinematics)
        err[k] = np.max(np.abs(res.y[:, -1] - sol.X[k * N + N]) / STATE_SCALE)
    return err


def _rotation_angle(R: np.ndarray) -> float:
    """The angle (rad, in [0, pi]) of the rotation R."""
    return float(math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0)))))


def attitude_excursion(X: np.ndarray) -> dict:
    """max |roll|, max |pitch| and the yaw range (deg) of the angle columns of states X (m, 18); the yaw
    is unwrapped first (a quaternion flight returns it in (-180, 180])."""
    X = np.asarray(X, float)
    yaw = np.degrees(np.unwrap(X[:, 10]))
    return dict(max_abs_roll_deg=float(np.degrees(np.abs(X[:, 6]).max())),
                max_abs_pitch_deg=float(np.degrees(np.abs(X[:, 8]).max())),
                yaw_range_deg=[float(yaw.min()), float(yaw.max())],
                yaw_span_turns=float((yaw.max() - yaw.min()) / 360.0))


def fly_physical(model: FastHex, sol: Solution, problem: OcpProblem, *, samples: int = 3001,
                 rtol=1e-10, atol=1e-10) -> dict:
    """The optimal input flown open loop (DOP853, from x(t0)) by the *physical* rigid body, whatever
    kinematics the solution was optimised with: the quaternion model :meth:`FastHex.dynamics_quaternion`
    (no Euler-angle singularity, so a tumbling optimum can be flown too). Returns the end errors against
    problem.xf (position m, velocity m/s, attitude = angle of R_end^T R_target in deg, body rates rad/s,
    rotor speeds rad/s) and the attitude excursion of the flight (ZYX angles of the quaternion, yaw
    unwrapped over ``samples`` times). An integration that fails gives inf errors and its message."""
    from tiltrotor_ros.studies.fasthex.model import euler_to_R

    t = np.linspace(sol.t0, sol.tf, int(samples))
    try:
        _, X = simulate(model, sol, t, rtol=rtol, atol=atol, kinematics="quaternion")
    except RuntimeError as e:
        inf = float("inf")
        return dict(end_position_error_m=inf, end_velocity_error_m_s=inf, end_attitude_error_deg=inf,
                    end_rate_error_rad_s=inf, end_speed_error_rad_s=inf, message=str(e))
    end, xf = X[-1], problem.xf
    R_end = euler_to_R(end[6], end[8], end[10])
    R_f = euler_to_R(xf[6], xf[8], xf[10])
    return dict(end_position_error_m=float(np.linalg.norm(end[[0, 2, 4]] - xf[[0, 2, 4]])),
                end_velocity_error_m_s=float(np.linalg.norm(end[[1, 3, 5]] - xf[[1, 3, 5]])),
                end_attitude_error_deg=math.degrees(_rotation_angle(R_end.T @ R_f)),
                end_rate_error_rad_s=float(np.abs(end[[7, 9, 11]] - xf[[7, 9, 11]]).max()),
                end_speed_error_rad_s=float(np.abs(end[12:] - xf[12:]).max()),
                end_position_m=end[[0, 2, 4]].tolist(), motion=attitude_excursion(X))
