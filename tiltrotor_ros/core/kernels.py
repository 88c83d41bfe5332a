"""Compiled per-tick kernels (numba, nopython): the allocator's tick in healthy flight, the controllers' update
and the EKF's propagation and correction. Each is the same mathematics as the numpy methods it stands in for
(core/allocation.py, core/control.py, core/estimator.py; those import this module through core.compiled_kernels
when their first object is made, so that importing them does not import numba), written as loops over small
matrices: numpy spends a microsecond or more on each of the many small array operations of an allocator tick,
which was most of the tick (docs/benchmarks.md). The numpy methods stay the reference: tests fly both and compare
them tick by tick.

The five kernels the classes call (allocator_tick, lqri_tick, pid_tick, ekf_propagate, ekf_update) have explicit
signatures: they are compiled, or loaded from numba's cache next to this file, when this module is imported, which
happens before a node's start-up handshake; scripts/setup.sh fills the cache (:func:`warm_up` also compiles the
helpers as tests call them), so no flight pays for a compilation. Their array arguments are typed read-only and of
any layout: the wire layer's read-only views and strided arrays pass without a copy and without a new compilation,
and anything else (float32, a wrong rank) is refused with a TypeError, on which the callers take the numpy path.
``NUMBA_DISABLE_JIT=1`` runs them as plain Python (slow; for debugging).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types as T

_jit = numba.njit(cache=True, nogil=True)
_F, _B = T.float64, T.boolean
_V, _M, _M3 = (T.Array(T.float64, d, "A", readonly=True) for d in (1, 2, 3))   # read-only, any layout
_I = T.Array(T.int64, 1, "A", readonly=True)
_BW, _VW = T.Array(T.boolean, 1, "C"), T.Array(T.float64, 1, "C")              # state updated in place

# the allocator's configuration vector (DifferentialAllocator._kernel_config), by index
(C_CF, C_WMIN, C_WMAX, C_VA, C_VW, C_ACC, C_TILT, C_KW, C_UNW_RATE, C_TR_ANGLE, C_TR_RATE, C_ARRIVED, C_SETTLE,
 C_BIAS, C_EFFICIENT, C_UNWINDING, C_FF, C_LEAD_W, C_LEAD_A, C_DECAY, C_SHARE_LO, C_SHARE_SPAN, C_SIZE) = range(23)
_EPS = np.finfo(np.float64).eps


@_jit
def wrap(a):
    """a wrapped into (-pi, pi] (allocation.wrap_angle for a scalar)."""
    return math.pi - ((math.pi - a) % (2.0 * math.pi))


@_jit
def solve(M, b):
    """(x, True) of M x = b by Gaussian elimination with partial pivoting, or (zeros, False) where a pivot is
    exactly zero (where LAPACK's dgesv reports M singular)."""
    n = b.size
    A = M.copy()
    x = b.copy()
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            return np.zeros(n), False
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            if f != 0.0:
                for j in range(c + 1, n):
                    A[r, j] -= f * A[c, j]
                x[r] -= f * x[c]
    for c in range(n - 1, -1, -1):
        s = x[c]
        for j in range(c + 1, n):
            s -= A[c, j] * x[j]
        x[c] = s / A[c, c]
    return x, True


@_jit
def least_norm(A, b):
    """allocation.least_norm: x = A^T (A A^T)^-1 b, lstsq's answer where that misses b."""
    m, n = A.shape
    M = A @ A.T
    y, ok = solve(M, b)
    if ok:
        x = A.T @ y
        r = A @ x - b
        if r.dot(r) <= 1e-18 * max(b.dot(b), 1e-300):
            return x
    return np.linalg.lstsq(A, b, rcond=_EPS * max(m, n))[0]


@_jit
def a_alpha(A_lat, A_ver, arm_rotor, alpha):
    """Vehicle.A_alpha: (6, kn) at tilts alpha (n,)."""
    nr = arm_rotor.size
    out = np.empty((6, nr))
    for j in range(nr):
        s, c = math.sin(alpha[arm_rotor[j]]), math.cos(alpha[arm_rotor[j]])
        for r in range(6):
            out[r, j] = A_lat[r, j] * s + A_ver[r, j] * c
    return out


@_jit
def singular_values(A):
    """The singular values of A (m x n, m <= n) in descending order, by one-sided Jacobi rotations of its rows
    (Hestenes): pairs of rows are rotated until all are orthogonal to working precision; their norms are then
    the singular values, each to a small relative error (also the smallest: what a condition number needs)."""
    m = A.shape[0]
    X = A.copy()
    for _ in range(60):
        rotated = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                a, b, g = 0.0, 0.0, 0.0
                for j in range(X.shape[1]):
                    a += X[p, j] * X[p, j]
                    b += X[q, j] * X[q, j]
                    g += X[p, j] * X[q, j]
                if g == 0.0 or abs(g) <= 1e-15 * math.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for j in range(X.shape[1]):
                    xp, xq = X[p, j], X[q, j]
                    X[p, j] = c * xp - s * xq
                    X[q, j] = s * xp + c * xq
        if not rotated:
            break
    sv = np.empty(m)
    for p in range(m):
        sv[p] = math.sqrt((X[p] * X[p]).sum())
    return np.sort(sv)[::-1]


@_jit
def condition(A):
    """Vehicle.condition_of: sigma_max / sigma_min, inf where A has lost rank."""
    s = singular_values(A)
    if s[-1] <= s[0] * _EPS * 2.0 * A.shape[1]:       # Vehicle: eps max(A_rotor.shape), A_rotor is (6, 2 kn)
        return np.inf
    return s[0] / s[-1]


@_jit
def force_efficiency(c_f, rotor_lat, rotor_up, arm_rotor, n_arms, omega, alpha):
    """Vehicle.force_efficiency: |sum of the groups' forces| / sum of their magnitudes (0 without thrust)."""
    g = np.zeros((n_arms, 3))
    for j in range(omega.size):
        i = arm_rotor[j]
        s, c = math.sin(alpha[i]), math.cos(alpha[i])
        f = c_f * omega[j] * omega[j]
        for d in range(3):
            g[i, d] += f * (s * rotor_lat[j, d] + c * rotor_up[j, d])
    total = 0.0
    for i in range(n_arms):
        total += math.sqrt(g[i, 0] ** 2 + g[i, 1] ** 2 + g[i, 2] ** 2)
    if total == 0.0:
        return 0.0
    s0, s1, s2 = g[:, 0].sum(), g[:, 1].sum(), g[:, 2].sum()
    return math.sqrt(s0 * s0 + s1 * s1 + s2 * s2) / total


@_jit
def _mask_index(arms):
    m = 0
    for i in range(arms.size):
        if arms[i]:
            m |= 1 << i
    return m


@_jit
def optimum(cfg, pinvs, A_lat, A_ver, arm_rotor, bias_step, alpha, wrench, arms):
    """DifferentialAllocator.optimum for healthy actuators: (w* (kn,), alpha* (n,)) of ``wrench`` over the arms
    in ``arms``; ``pinvs[mask]`` is the pseudo-inverse of the group matrix over the arms of the bit mask (zero
    rows elsewhere). Over every arm the singularity bias is added and w* re-solved at the biased tilts."""
    n, nr = alpha.size, arm_rotor.size
    k = nr // n
    m = _mask_index(arms)
    P = pinvs[m]
    a = np.empty(n)
    sq = np.empty(n)
    for i in range(n):
        lat, ver = 0.0, 0.0
        for c in range(6):
            lat += P[2 * i, c] * wrench[c]
            ver += P[2 * i + 1, c] * wrench[c]
        a[i] = math.atan2(lat, ver) if arms[i] else alpha[i]
        sq[i] = math.hypot(lat, ver)
    w = np.empty(nr)
    full = m == (1 << n) - 1
    if full and cfg[C_BIAS] != 0.0:
        f = math.sqrt(wrench[0] ** 2 + wrench[1] ** 2 + wrench[2] ** 2)
        fz = wrench[2] / f if f > 1e-9 else 1.0
        scale = abs(2.0 * fz * fz - 1.0)
        for i in range(n):
            a[i] += bias_step[i] * scale
        x = least_norm(a_alpha(A_lat, A_ver, arm_rotor, a), wrench)
        for j in range(nr):
            w[j] = math.sqrt(max(x[j], 0.0))
    else:
        for j in range(nr):
            w[j] = math.sqrt(sq[arm_rotor[j]] / k)
    return w, a


@_jit
def toward(delta, speed, dt):
    """DifferentialAllocator._toward."""
    big = np.abs(delta).max() if delta.size else 0.0
    if speed <= 0.0 or big == 0.0:
        return np.zeros_like(delta)
    return delta * (speed / max(big, speed * dt))


@_jit
def _share(cfg, w_star, arms, k):
    """DifferentialAllocator._share."""
    n = arms.size
    T = np.zeros(n)
    for j in range(w_star.size):
        T[j % n] += w_star[j] * w_star[j]
    share = np.zeros(n)
    count, total = 0, 0.0
    for i in range(n):
        if arms[i]:
            count += 1
            total += T[i]
    if count == 0:
        return share
    mean = max(total / count, 1e-12)
    for i in range(n):
        if arms[i]:
            share[i] = min(max((T[i] / mean - cfg[C_SHARE_LO]) / cfg[C_SHARE_SPAN], 0.0), 1.0)
    return share


@_jit
def _first(mask):
    for i in range(mask.size):
        if mask[i]:
            return i
    return -1


@numba.njit((_V, _M3, _M, _M, _I, _M, _M, _V, _V, _V, _V, _V, _BW, _BW, _VW, _F, _B, _V, _F), cache=True, nogil=True)
def allocator_tick(cfg, pinvs, A_lat, A_ver, arm_rotor, rotor_lat, rotor_up, W_inv, bias_step,
                   omega0, alpha0, intended, unwinding, transit_state, transit_goal, frf, settled, wd_in, dt):
    """DifferentialAllocator.step in healthy flight (no excluded actuator, the projected null space): target,
    preferred rates, the primary task's weighted least-norm solve, saturation, integration and the figures, in
    one call. The state arrays ``unwinding``, ``transit_state``, ``transit_goal`` are updated in place; returns
    (omega, alpha, rates, commands (omega, alpha), saturation masks (speed, acceleration, tilt rate), unwinding,
    bias on, force and torque rate errors, condition number, force efficiency, filtered force rate, intended
    wrench, settled, share, transit mask)."""
    n, nr = alpha0.size, omega0.size
    k = nr // n
    half = n // 2
    w_min, w_max = cfg[C_WMIN], cfg[C_WMAX]
    acc_max, tilt_max = cfg[C_ACC], cfg[C_TILT]
    # the filtered force rate decides the unwinding (its quiet test)
    fr = math.sqrt(wd_in[0] ** 2 + wd_in[1] ** 2 + wd_in[2] ** 2)
    kq = cfg[C_DECAY]
    frf = kq * frf + (1.0 - kq) * fr if kq >= 0.0 else fr
    current = a_alpha(A_lat, A_ver, arm_rotor, alpha0) @ (omega0 * omega0)
    wd = wd_in + cfg[C_KW] * (intended - current)
    intended = intended + wd_in * dt

    # ---- the unwinding pair (DifferentialAllocator._unwinding_arms)
    if cfg[C_UNWINDING] == 0.0:
        unwinding[:] = False
    else:
        if unwinding.any() and frf > 2.0 * cfg[C_UNW_RATE]:
            unwinding[:] = False
        quiet = frf < cfg[C_UNW_RATE] and not transit_state.any()
        if not unwinding.any() and quiet and settled:
            wound = np.abs(alpha0) > math.pi
            i = _first(wound)
            if i >= 0:
                unwinding[i] = True
                if n % 2 == 0 and wound[(i + half) % n]:
                    unwinding[(i + half) % n] = True
    unwind = unwinding.copy()

    # ---- targets (DifferentialAllocator.target)
    every_arm = np.ones(n, np.bool_)
    w_full, a_full = optimum(cfg, pinvs, A_lat, A_ver, arm_rotor, bias_step, alpha0, current, every_arm)
    near_full = np.empty(n)
    for i in range(n):
        near_full[i] = alpha0[i] + wrap(a_full[i] - alpha0[i])
    if cfg[C_TR_ANGLE] > 0.0:
        goal = near_full.copy()
        if transit_state.any():
            for i in range(n):
                if transit_state[i]:
                    goal[i] = transit_goal[i] + wrap(a_full[i] - transit_goal[i])
        gap = np.abs(goal - alpha0)
        if transit_state.any():
            for i in range(n):
                transit_state[i] = transit_state[i] and not unwind[i] and gap[i] > cfg[C_ARRIVED] * 4.0
        transit_goal[:] = goal
        if not unwind.any():
            # a new transit (DifferentialAllocator._start_transit)
            jumped = (gap > cfg[C_TR_ANGLE]) & ~transit_state
            kt = _first(transit_state)
            if kt >= 0:
                for i in range(n):
                    if i != kt and i != (kt + half) % n:
                        jumped[i] = False
            if jumped.any():
                best, i = -1.0, 0
                for j in range(n):
                    g = gap[j] if jumped[j] else -1.0
                    if g > best:
                        best, i = g, j
                pair = transit_state.copy()
                pair[i] = True
                if n % 2 == 0 and jumped[(i + half) % n]:
                    pair[(i + half) % n] = True
                w_rest, _ = optimum(cfg, pinvs, A_lat, A_ver, arm_rotor, bias_step, alpha0, current, ~pair)
                top = -np.inf
                for j in range(nr):
                    if not pair[arm_rotor[j]]:
                        top = max(top, w_rest[j])
                if top <= 0.95 * w_max:
                    transit_state[:] = pair
    else:
        transit_state[:] = False
        transit_goal[:] = near_full
    transit = transit_state.copy()
    carry = ~transit
    every = carry.all()
    if every:
        w_star, a_star = w_full, a_full
    else:
        w_star, a_star = optimum(cfg, pinvs, A_lat, A_ver, arm_rotor, bias_step, alpha0, current, carry)
    share = _share(cfg, w_star, carry, k)
    ff = np.zeros(nr + n)
    if dt > 0.0 and cfg[C_FF] != 0.0:
        # the rates at which the optimum moves (DifferentialAllocator._target_rates)
        w1, a1 = optimum(cfg, pinvs, A_lat, A_ver, arm_rotor, bias_step, alpha0, current + wd * dt, carry)
        for i in range(n):
            if carry[i]:
                ff[nr + i] = min(max(wrap(a1[i] - a_star[i]) / dt * share[i], -tilt_max), tilt_max)
        for j in range(nr):
            inside = min(w1[j], w_star[j]) > w_min and max(w1[j], w_star[j]) < w_max
            if inside and carry[arm_rotor[j]]:
                ff[j] = min(max((w1[j] - w_star[j]) / dt, -acc_max), acc_max)
    bias_on = cfg[C_BIAS] != 0.0 and every
    if every:
        a_target = near_full
    else:
        a_target = transit_goal.copy()
        for i in range(n):
            if carry[i]:
                a_target[i] = alpha0[i] + wrap(a_star[i] - alpha0[i])
    if unwind.any():
        for i in range(n):
            if unwind[i]:
                a_target[i] = wrap(a_full[i])
                if abs(a_target[i] - alpha0[i]) < cfg[C_ARRIVED]:   # arrived: out of the unwinding task
                    unwinding[i] = False
                    unwind[i] = False
    w_t = w_star.copy()
    for j in range(nr):
        if unwind[arm_rotor[j]] or transit[arm_rotor[j]]:
            w_t[j] = w_min
        w_t[j] = min(max(w_t[j], w_min), w_max)
    if not unwind.any():
        settled = np.abs(w_t - omega0).max() < cfg[C_SETTLE]
    unwinding_now = unwind.any()

    # ---- preferred rates u* (DifferentialAllocator.preferred_rates)
    if unwinding_now:
        u = np.zeros(nr + n)
        arms = unwind
    else:
        u = ff.copy()
        arms = ~transit & (cfg[C_EFFICIENT] != 0.0)
    d = np.where(arms, a_target - alpha0, 0.0)
    u[nr:] += toward(d, cfg[C_VA], dt)
    if transit.any():
        for i in range(n):
            if transit[i]:
                di = a_target[i] - alpha0[i]
                u[nr + i] += math.copysign(min(cfg[C_TR_RATE], abs(di) / dt), di) if di != 0.0 else 0.0
    rotors = np.empty(nr, np.bool_)
    for j in range(nr):
        rotors[j] = arms[arm_rotor[j]] or transit[arm_rotor[j]]
    u[:nr] += toward(np.where(rotors, w_t - omega0, 0.0), cfg[C_VW], dt)

    # ---- the primary task: u = u* + W^-1 A_f^T (A_f W^-1 A_f^T)^-1 (wd - A_t u*) over the free rates
    # (A_t = A_rotor DeltaA, eq. 32; the tilts of arms in transit are not free)
    A_t = np.empty((6, nr + n))
    A_t[:, nr:] = 0.0
    for j in range(nr):
        i = arm_rotor[j]
        s, c = math.sin(alpha0[i]), math.cos(alpha0[i])
        w = omega0[j]
        for r in range(6):
            A_t[r, j] = A_lat[r, j] * (2.0 * w * s) + A_ver[r, j] * (2.0 * w * c)
            A_t[r, nr + i] += A_lat[r, j] * (w * w * c) - A_ver[r, j] * (w * w * s)
    wi = W_inv.copy()
    for i in range(n):
        if transit[i]:
            wi[nr + i] = 0.0
    AW = A_t * wi
    M = AW @ A_t.T
    rhs = wd - A_t @ u
    lam, ok = solve(M, rhs)
    if not ok:                                  # every rotor at rest: A_tilde has lost rank
        lam = np.linalg.lstsq(M, rhs, rcond=_EPS * 6)[0]
    u += AW.T @ lam
    # saturate the rates, then the speeds they integrate to
    acc_sat = np.abs(u[:nr]) > acc_max
    tilt_sat = np.abs(u[nr:]) > tilt_max
    for j in range(nr):
        u[j] = min(max(u[j], -acc_max), acc_max)
    for i in range(n):
        u[nr + i] = min(max(u[nr + i], -tilt_max), tilt_max)
    omega = omega0 + u[:nr] * dt
    speed_sat = (omega <= w_min) | (omega >= w_max)
    for j in range(nr):
        omega[j] = min(max(omega[j], w_min), w_max)
        u[j] = (omega[j] - omega0[j]) / dt
    alpha = alpha0 + u[nr:] * dt
    err = wd - A_t @ u
    # the commands lead the integrated ones by the actuators' lags (DifferentialAllocator.commands)
    cmd_w = omega + cfg[C_LEAD_W] * u[:nr]
    for j in range(nr):
        cmd_w[j] = min(max(cmd_w[j], w_min), w_max)
    cmd_a = alpha + cfg[C_LEAD_A] * u[nr:]
    cond = condition(a_alpha(A_lat, A_ver, arm_rotor, alpha))
    eff = force_efficiency(cfg[C_CF], rotor_lat, rotor_up, arm_rotor, n, omega, alpha)
    return (omega, alpha, u, cmd_w, cmd_a, speed_sat, acc_sat, tilt_sat, unwinding_now, bias_on,
            math.sqrt(err[0] ** 2 + err[1] ** 2 + err[2] ** 2), math.sqrt(err[3] ** 2 + err[4] ** 2 + err[5] ** 2),
            cond, eff, frf, intended, settled, share, transit)


# ---------------------------------------------------------------- controllers (core/control.py)
@_jit
def _cross(a, b):
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


@_jit
def _tmul(R, x):
    """R^T x for a 3 x 3 R and a 3-vector x (loops: R may be read-only and strided)."""
    return np.array((R[0, 0] * x[0] + R[1, 0] * x[1] + R[2, 0] * x[2], R[0, 1] * x[0] + R[1, 1] * x[1] + R[2, 1] * x[2],
                     R[0, 2] * x[0] + R[1, 2] * x[1] + R[2, 2] * x[2]))


@_jit
def _errors(p, v, a, R, omega, psi, rp, rv, ra, rR, romega, rpsi, e_pi, e_Ri, dt, lim_p, lim_R):
    """_Base.errors: the 24-state error (e_p, e_pi, e_v, e_a, e_R, e_Ri, e_w, e_psi) with the integrals stepped
    by dt and clamped, and w_d = R^T omega_d, p_d = R^T psi_d."""
    e = np.empty(24)
    S = np.empty((3, 3))                                  # R_d^T R - R^T R_d
    for i in range(3):
        for j in range(3):
            S[i, j] = (rR[0, i] * R[0, j] + rR[1, i] * R[1, j] + rR[2, i] * R[2, j]
                       - R[0, i] * rR[0, j] - R[1, i] * rR[1, j] - R[2, i] * rR[2, j])
    e_R = 0.5 * np.array((S[2, 1], S[0, 2], S[1, 0]))
    w_d, p_d = _tmul(R, romega), _tmul(R, rpsi)
    e_psi = psi + _cross(omega, w_d) - p_d
    for i in range(3):
        e_p = p[i] - rp[i]
        e[i] = e_p
        e[3 + i] = min(max(e_pi[i] + e_p * dt, -lim_p), lim_p)
        e[6 + i] = v[i] - rv[i]
        e[9 + i] = a[i] - ra[i]
        e[12 + i] = e_R[i]
        e[15 + i] = min(max(e_Ri[i] + e_R[i] * dt, -lim_R), lim_R)
        e[18 + i] = omega[i] - w_d[i]
        e[21 + i] = e_psi[i]
    return e, w_d, p_d


@_jit
def _wrench_rate(m, J, r_com, g_W, a, R, omega, psi, j_cmd, psi_dot):
    """_Base.wrench_rate: (B(j), B(zeta), d f_B/dt, d tau_B/dt) of a world jerk command and d psi/dt; J the
    principal moments (3,)."""
    f_B = m * _tmul(R, a - g_W)
    jb = _tmul(R, j_cmd)
    f_rate = m * jb - _cross(omega, f_B)
    tau_rate = J * psi_dot + _cross(psi, J * omega) + _cross(omega, J * psi) + _cross(r_com, f_rate)
    return jb, psi_dot + _cross(omega, psi), f_rate, tau_rate


@numba.njit((_M, _F, _V, _V, _V, _V, _V, _V, _M, _V, _V, _V, _V, _V, _V, _M, _V, _V, _V, _V, _V, _F, _F, _F),
           cache=True, nogil=True)
def lqri_tick(Kg, m, J, r_com, g_W, p, v, a, R, omega, psi, rp, rv, ra, rj, rR, romega, rpsi, rzeta, e_pi, e_Ri,
              dt, lim_p, lim_R):
    """LQRI.update after its checks: (finite inputs, B(j), B(zeta), d f_B/dt, d tau_B/dt, error (24,)); nothing
    is computed (zeros) where an input is not finite."""
    z = np.zeros(3)
    if not math.isfinite(p.sum() + v.sum() + a.sum() + omega.sum() + psi.sum() + R.sum() + rp.sum() + rv.sum()
                         + ra.sum() + rj.sum() + rR.sum() + romega.sum() + rpsi.sum() + rzeta.sum()):
        return False, z, z, z, z, np.zeros(24)
    e, w_d, p_d = _errors(p, v, a, R, omega, psi, rp, rv, ra, rR, romega, rpsi, e_pi, e_Ri, dt, lim_p, lim_R)
    u = np.zeros(Kg.shape[0])
    for i in range(Kg.shape[0]):
        for j in range(e.size):
            u[i] -= Kg[i, j] * e[j]
    psi_dot = (u[3:] - _cross(psi, w_d) + _cross(omega, _cross(omega, w_d)) - 2.0 * _cross(omega, p_d)
               + _tmul(R, rzeta))
    jb, zb, fr, tr = _wrench_rate(m, J, r_com, g_W, a, R, omega, psi, rj + u[:3], psi_dot)
    return True, jb, zb, fr, tr, e


@numba.njit((_M, _V, _V, _F, _F, _V, _V, _V, _V, _V, _V, _M, _V, _V, _V, _V, _V, _M, _V, _V, _V, _V, _F, _F, _F,
            _F), cache=True, nogil=True)
def pid_tick(gains, prev_a, prev_psi, k_track, m, J, r_com, g_W, p, v, a, R, omega, psi, rp, rv, ra, rR, romega,
             rpsi, e_pi, e_Ri, dt, dt_diff, lim_p, lim_R):
    """PID.update after its checks: (finite inputs, B(j), B(zeta), d f_B/dt, d tau_B/dt, error (24,), a_cmd,
    psi_cmd); ``gains`` rows k_p, k_p_i, k_v, k_R, k_R_i, k_omega; the previous commands ``prev_*`` differentiated
    over dt_diff."""
    z = np.zeros(3)
    if not math.isfinite(p.sum() + v.sum() + a.sum() + omega.sum() + psi.sum() + R.sum() + rp.sum() + rv.sum()
                         + ra.sum() + rR.sum() + romega.sum() + rpsi.sum()):
        return False, z, z, z, z, np.zeros(24), z, z
    e, w_d, p_d = _errors(p, v, a, R, omega, psi, rp, rv, ra, rR, romega, rpsi, e_pi, e_Ri, dt, lim_p, lim_R)
    a_cmd = ra - gains[0] * e[0:3] - gains[2] * e[6:9] - gains[1] * e[3:6]                       # world
    psi_cmd = p_d - gains[3] * e[12:15] - gains[5] * e[18:21] - gains[4] * e[15:18]              # body
    j_cmd = (a_cmd - prev_a) / dt_diff + k_track * (prev_a - a)
    psi_dot = (psi_cmd - prev_psi) / dt_diff + k_track * (prev_psi - psi)
    jb, zb, fr, tr = _wrench_rate(m, J, r_com, g_W, a, R, omega, psi, j_cmd, psi_dot)
    return True, jb, zb, fr, tr, e, a_cmd, psi_cmd



# ---------------------------------------------------------------- the estimator's EKF (core/estimator.py)
@_jit
def _mm(A, B):
    """A @ B by loops (small matrices of any layout, read-only ones too)."""
    n, k, m = A.shape[0], A.shape[1], B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for j in range(k):
            a = A[i, j]
            if a != 0.0:
                for c in range(m):
                    C[i, c] += a * B[j, c]
    return C


@_jit
def _mv(A, x):
    y = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            y[i] += A[i, j] * x[j]
    return y


@_jit
def _skew(x, y, z):
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


@_jit
def so3_exp(phi):
    """so3.exp: Rodrigues' formula, with its series below 1e-6 rad."""
    x, y, z = phi[0], phi[1], phi[2]
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    K = _skew(x, y, z)
    return np.eye(3) + a * K + b * _mm(K, K)


@numba.njit((_V, _V, _M, _V, _V, _M, _M, _M, _V, _V, _V, _V, _V, _F), cache=True, nogil=True)
def ekf_propagate(p, v, R, ba, bg, P, Qc, G0, g, accel0, gyro0, accel1, gyro1, dt):
    """ErrorStateEKF._propagate's step of the nominal state and covariance from one IMU sample to the next:
    (p, v, R, P)."""
    f0, f1 = accel0 - ba, accel1 - ba
    w = 0.5 * (gyro0 + gyro1) - bg
    E = so3_exp(w * dt)
    R1 = _mm(R, E)
    a0, a1 = _mv(R, f0) + g, _mv(R1, f1) + g
    p1 = p + v * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt
    v1 = v + 0.5 * (a0 + a1) * dt
    Ef1 = _mv(E, f1)
    S0, S1 = _skew(f0[0], f0[1], f0[2]), _skew(Ef1[0], Ef1[1], Ef1[2])
    F = np.eye(15)
    RS = _mm(R, S0 / 3.0 + S1 / 6.0)
    RS2 = _mm(R, S0 + S1)
    Jr = np.eye(3) - 0.5 * _skew(w[0] * dt, w[1] * dt, w[2] * dt)
    RfJ = _mm(_mm(R1, _skew(f1[0], f1[1], f1[2])), Jr) * dt
    for i in range(3):
        F[i, 3 + i] = dt
        for j in range(3):
            F[i, 6 + j] = -RS[i, j] * dt * dt
            F[i, 9 + j] = -(R[i, j] / 3.0 + R1[i, j] / 6.0) * dt * dt
            F[3 + i, 6 + j] = -0.5 * RS2[i, j] * dt
            F[3 + i, 9 + j] = -0.5 * (R[i, j] + R1[i, j]) * dt
            F[i, 12 + j] = RfJ[i, j] * dt * dt / 6.0
            F[3 + i, 12 + j] = 0.5 * RfJ[i, j] * dt
            F[6 + i, 6 + j] = E[j, i]
            F[6 + i, 12 + j] = -Jr[i, j] * dt
    G = np.empty(G0.shape)
    G[:, :] = G0
    for i in range(3):
        for j in range(3):
            G[3 + i, j] = -0.5 * (R[i, j] + R1[i, j])
    Pn = F @ np.ascontiguousarray(P) @ F.T + (G @ np.ascontiguousarray(Qc) @ G.T) * dt
    return p1, v1, R1, 0.5 * (Pn + Pn.T)


@numba.njit((_V, _V, _M, _V, _V, _M, _M, _M, _V, _M), cache=True, nogil=True)
def ekf_update(p, v, R, ba, bg, P, H, Rm, r, S):
    """ErrorStateEKF._update: the Kalman correction by the innovation r (6,) of covariance S, Joseph form:
    (p, v, R, ba, bg, P)."""
    Pc, Hc = np.ascontiguousarray(P), np.ascontiguousarray(H)
    K = Pc @ Hc.T @ np.linalg.inv(np.ascontiguousarray(S))
    dx = K @ np.ascontiguousarray(r)
    IKH = np.eye(15) - K @ Hc
    Pn = IKH @ Pc @ IKH.T + K @ np.ascontiguousarray(Rm) @ K.T
    return p + dx[0:3], v + dx[3:6], _mm(R, so3_exp(dx[6:9])), ba + dx[9:12], bg + dx[12:15], Pn

def warm_up() -> None:
    """Compile (or load from the cache) the helpers as tests and tools call them directly, with writable
    C-contiguous arrays (the three kernels are compiled on import): scripts/setup.sh runs this."""
    A = np.arange(72.0).reshape(6, 12) % 7.0 + np.eye(6, 12)
    b = np.ones(6)
    solve(A[:, :6].copy(), b)
    least_norm(A, b)
    condition(A)
    singular_values(A)
    toward(b, 1.0, 0.01)

