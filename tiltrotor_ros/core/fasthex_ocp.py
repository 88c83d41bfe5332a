"""Minimum-energy trajectories of the FAST-Hex: problem (19) by Legendre pseudospectral collocation.

Problem (19) of the FAST-Hex paper: minimise the cost (17) (the motor energy when w(t0) = w(tf);
eq. (19)'s sum over all 18 states is a typo for the six motor speeds) subject to the dynamics (18) of
:meth:`tiltrotor_ros.core.fasthex.FastHex.dynamics`, fixed boundary states x(t0), x(tf), fixed tilt
angles alpha, beta and 0 <= w_i <= w_max, over the inputs eta = dw/dt (rad/s^2).

Transcription (pseudospectral, as PROPT, which the paper used, does): one global Lagrange polynomial
per state on N nodes tau_k in [-1, 1] (t = t0 + (tau + 1) T / 2), the dynamics imposed at the nodes
through the differentiation matrix D (D X = T/2 f(X, U)), the cost by the nodes' quadrature.

- scheme "lg" (default): N Legendre-Gauss nodes (interior), the boundary states imposed on the
  polynomials extrapolated to t0 and tf, Gauss quadrature. PROPT's default is collocation at Gauss
  points (its exact transcription is not published). Its 60-node optima do not resolve the paper's
  boundary layers (README "FAST-Hex": the (0, 0) one flown open loop ends 4 cm off, the (55, 15) one far off).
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

from tiltrotor_ros.core.fasthex import N_INPUTS, N_STATES, STATE_NAMES, FastHex, check_angle
from tiltrotor_ros.errors import NonFiniteError, ParameterError, ShapeError

__all__ = ["lgl_nodes", "lgr_nodes", "nodes", "SCHEMES", "barycentric_weights", "differentiation_matrix", "interpolate",
           "RadauMesh", "OcpProblem", "Solution", "solve", "solve_mesh", "refine", "simulate", "segment_errors",
           "STATE_SCALE", "INPUT_SCALE", "WARM_IPOPT"]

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
    :data:`~tiltrotor_ros.core.fasthex.STATE_NAMES`."""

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

    def __post_init__(self):
        if self.tf is None:
            self.tf = float(self.t[-1])

    @property
    def duration(self) -> float:
        return float(self.tf - self.t0)

    @property
    def tau(self) -> np.ndarray:
        """The nodes on [-1, 1] (global schemes)."""
        return 2.0 * (self.t - self.t0) / self.duration - 1.0

    @property
    def mesh(self) -> RadauMesh | None:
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
        d = dict(alpha_deg=math.degrees(self.alpha), beta_deg=math.degrees(self.beta),
                 n_collocation=self.n, scheme=self.scheme, energy_kJ=self.energy_J / 1000.0, converged=self.converged,
                 status=self.status, ipopt_status=self.ipopt_status, iterations=self.iterations,
                 solve_time_s=self.solve_time_s, build_time_s=self.build_time_s,
                 max_defect=self.max_defect, message=self.message)
        if self.scheme == "radau":
            d.update(segments=int(np.asarray(self.edges).size - 1), degree=self.degree,
                     max_segment_error=self.max_segment_error)
        return d

    def save_npz(self, path) -> None:
        extra = dict(edges=np.asarray(self.edges), degree=self.degree) if self.scheme == "radau" else {}
        np.savez_compressed(path, t=self.t, X=self.X, U=self.U, alpha=self.alpha, beta=self.beta, n=self.n,
                            energy_J=self.energy_J, status=self.status, converged=self.converged,
                            scheme=self.scheme, t0=self.t0, tf=self.tf, state_names=np.array(STATE_NAMES), **extra)

    def save_csv(self, path) -> None:
        header = ",".join(["t"] + list(STATE_NAMES) + [f"eta{i}" for i in range(1, 7)])
        np.savetxt(path, np.column_stack([self.t, self.X, self.U]), delimiter=",", header=header, comments="")

    @classmethod
    def load_npz(cls, path) -> "Solution":
        d = np.load(path)
        extra = dict(edges=d["edges"], degree=int(d["degree"])) if "edges" in d.files else {}
        return cls(alpha=float(d["alpha"]), beta=float(d["beta"]), n=int(d["n"]), t=d["t"], X=d["X"], U=d["U"],
                   energy_J=float(d["energy_J"]), status=str(d["status"]), converged=bool(d["converged"]),
                   ipopt_status="", iterations=0, solve_time_s=0.0, scheme=str(d["scheme"]), t0=float(d["t0"]),
                   tf=float(d["tf"]), **extra)


# ---------------------------------------------------------------------------------- NLP
def _dynamics_function(model: FastHex):
    """CasADi function (x, u, F1, F2) -> (dx/dt, Lagrangian of (17)) of eq. (18), in scaled variables."""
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
    xdot = ca.vertcat(X[1], acc[0], X[3], acc[1], X[5], acc[2], X[7], dom[0], X[9], dom[1], X[11], dom[2], eta)
    lag = ca.sum1(b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4) + b[6] * ca.sumsqr(eta)
    return ca.Function("f", [x, u, F1, F2], [xdot / sx, lag])


class _Nlp:
    """The transcribed NLP for a mesh (n global nodes of a scheme, or a RadauMesh) and a model, built
    once: F1, F2 and the boundary states are parameters. ``t_x``, ``t_u``: the times (from t0) of the
    state and input variables."""

    def __init__(self, model: FastHex, n, duration: float, scheme: str, ipopt: dict):
        import casadi as ca

        t0 = time.perf_counter()
        self.n, self.duration, self.scheme = n, duration, scheme
        f = _dynamics_function(model)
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


def _nlp(model: FastHex, n, duration: float, scheme: str, ipopt: dict) -> _Nlp:
    key = (id(model), n, duration, scheme, tuple(sorted(ipopt.items())))
    if key not in _CACHE:
        if len(_CACHE) > 64:          # refinement builds one NLP per mesh: keep memory bounded
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = (_Nlp(model, n, duration, scheme, ipopt), model)   # keep the model alive with its id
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
          *, scheme: str = "lg", ipopt: dict | None = None) -> Solution:
    """Solve problem (19) on n nodes of the global ``scheme`` (:func:`nodes`), or on a :class:`RadauMesh`
    ``n`` (then the scheme is "radau").

    guess: a previous Solution (any mesh or scheme: interpolated onto the new points), a tuple (X, U)
    on this NLP's state and input points, or None for the paper's starting guess (x = x(t0)
    everywhere, eta = 0). Never raises for a problem without a solution: see the module docstring for
    ``status``.
    """
    ipopt = dict(ipopt or {})
    radau = isinstance(n, RadauMesh)
    if radau:
        scheme = "radau"
    elif scheme == "radau":
        raise ValueError("scheme 'radau' needs a RadauMesh as n (e.g. RadauMesh.graded(duration))")
    else:
        n = int(n)
    nlp = _nlp(model, n, problem.duration, scheme, ipopt)
    build = nlp.build_time_s
    nlp.build_time_s = 0.0       # reported once
    t_x, t_u = nlp.t_x, nlp.t_u
    n_x, n_u = t_x.size, t_u.size
    empty = dict(alpha=problem.alpha, beta=problem.beta, n=n.n if radau else n, t=t_x, build_time_s=build,
                 scheme=scheme, t0=0.0, tf=problem.duration)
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


#: IPOPT options of a warm-started solve (a finer mesh level, a neighbouring alpha of the sweep): the
#: adaptive barrier update converges in few iterations from a nearby point, where IPOPT's default
#: (monotone, restarting at mu = 0.1) spends many; cold starts use the defaults.
WARM_IPOPT = {"mu_strategy": "adaptive"}


def solve_mesh(model: FastHex, problem: OcpProblem, meshes=(20, 40, 60), guess=None, *, scheme: str = "lg",
               ipopt=None, warm_ipopt=WARM_IPOPT, progress=None) -> list[Solution]:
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
        sol = solve(model, problem, n, start, scheme=scheme, ipopt=opts)
        sols.append(sol)
        if progress:
            progress(sol)
        if sol.converged:
            start = sol
    return sols


def refine(model: FastHex, problem: OcpProblem, guess=None, mesh: RadauMesh | None = None, *, tol: float = 1e-6,
           rounds: int = 6, jump: float = 1e-3, ipopt=None, warm_ipopt=WARM_IPOPT, progress=None) -> list[Solution]:
    """Adaptive hp mesh refinement on the "radau" scheme: solve on ``mesh`` (default
    :meth:`RadauMesh.graded`), integrate every segment's input from its start state with DOP853
    (:func:`segment_errors`), bisect the segments whose end-state error exceeds ``tol`` (in the scaled
    variables of :data:`STATE_SCALE`) and solve again from the last solution, until every segment is
    within tol, a solve fails, or after ``rounds`` refinements. A refined level should cost about what
    its parent did; one that costs more than ``jump`` (relative) above it has left the parent's basin for
    another local optimum (seen: a (55, 15) deg refinement from 2.516 to 2.534 kJ): it is reported to
    ``progress`` with a message and dropped, and the refinement stops at the parent. Every Solution
    carries its ``max_segment_error``; returns the levels kept (the last is the answer)."""
    if not (tol > 0.0 and math.isfinite(tol)):
        raise ParameterError("the refinement tolerance must be a positive number", key="tol", value=tol)
    mesh = mesh or RadauMesh.graded(problem.duration)
    sols = []
    start = guess
    for level in range(int(rounds) + 1):
        opts = dict(ipopt or {})
        if level:                    # from its own previous solution (the first from a guess: default options)
            opts.update(warm_ipopt or {})
        sol = solve(model, problem, mesh, start, ipopt=opts)
        if level and sol.converged and sol.energy_J > start.energy_J * (1.0 + jump):
            sol.message = (f"left the previous level's optimum ({start.energy_J / 1000:.5f} -> {sol.energy_J / 1000:.5f}"
                           f" kJ): dropped, the previous level is the answer")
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


def _integrate(model, F, eta, t_span, x_start, t_eval, rtol, atol, max_step, dense=False):
    from scipy.integrate import solve_ivp

    res = solve_ivp(lambda t, x: model.dynamics(x, eta(t), F[:3], F[3:]), t_span, x_start, method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step, dense_output=dense)
    if not res.success:
        raise RuntimeError(f"integration of the optimal input failed: {res.message}")
    return res


def simulate(model: FastHex, sol: Solution, t_eval=None, *, rtol=1e-10, atol=1e-10):
    """Integrate eq. (18) from the solution's state at t0 with the optimal input (its collocation
    polynomials; for "radau" segment by segment, the state carried across the edges) by scipy's DOP853.
    Returns (t, X (m, 18)); t_eval default: the solution's times and tf."""
    F = model.allocation(sol.alpha, sol.beta)
    if t_eval is None:
        t_eval = np.unique(np.concatenate([sol.t, [sol.tf]]))
    t_eval = np.asarray(t_eval, float)
    x = sol.at(np.array([sol.t0]))[0][0]
    if sol.scheme != "radau":
        # max_step: a steep start or end of the input is resolved by the step-size control, not skipped
        res = _integrate(model, F, _input_function(sol), (sol.t0, sol.tf), x, t_eval, rtol, atol,
                         sol.duration / (4 * sol.n))
        return res.t, res.y.T
    e = np.asarray(sol.edges)
    out = np.full((t_eval.size, N_STATES), np.nan)
    seg = np.clip(np.searchsorted(e, t_eval, side="right") - 1, 0, e.size - 2)
    for k in range(e.size - 1):
        m = seg == k
        res = _integrate(model, F, _input_function(sol, k), (e[k], e[k + 1]), x, None, rtol, atol, np.inf,
                         dense=True)
        if np.any(m):
            out[m] = res.sol(t_eval[m]).T
        x = res.y[:, -1]
    return t_eval, out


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
        res = _integrate(model, F, _input_function(sol, k), (e[k], e[k + 1]), sol.X[k * N], None, rtol, atol, np.inf)
        err[k] = np.max(np.abs(res.y[:, -1] - sol.X[k * N + N]) / STATE_SCALE)
    return err
