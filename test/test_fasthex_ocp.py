"""Problem (19) by pseudospectral collocation (tiltrotor_ros/studies/fasthex/ocp.py), checked independently.

- LGL nodes, weights and differentiation matrix against numpy's Legendre module and exact polynomials;
  Radau nodes by the degree of exactness that defines them;
- the multi-segment Radau transcription: per-segment defects with numpy, the input integrated segment by
  segment and across the whole run, adaptive refinement of the paper's flight down to micrometres;
- collocation defects recomputed with the numpy dynamics (FastHex.dynamics), not the CasADi graph;
- the optimal input integrated with scipy's DOP853 reproduces the collocated states and the end state;
- the NLP cost against the energy (15) of the interpolated rotor-speed history (numpy e i);
- staying in hover at the hover speed costs exactly the hand-computed hover energy;
- problems without a solution return status "infeasible".
"""

import math
import os

import numpy as np
import pytest
from numpy.polynomial import legendre as npleg

from tiltrotor_ros.studies.fasthex import ocp
from tiltrotor_ros.studies.fasthex.model import FastHex, load_params
from tiltrotor_ros.runtime.errors import NonFiniteError, ParameterError


@pytest.fixture(scope="module")
def hexa():
    return FastHex(load_params())


# ---------------------------------------------------------------------------------- LGL machinery
@pytest.mark.parametrize("n", [5, 20, 41, 60])
def test_lgl_nodes_weights_and_differentiation(n):
    x, w = ocp.lgl_nodes(n)
    interior = np.sort(npleg.legroots(npleg.legder([0] * (n - 1) + [1])))
    np.testing.assert_allclose(x[1:-1], interior, atol=1e-12)
    assert x[0] == -1.0 and x[-1] == 1.0
    for k in range(2 * n - 2):              # exact up to degree 2n - 3
        exact = (1 - (-1) ** (k + 1)) / (k + 1)
        assert np.sum(w * x ** k) == pytest.approx(exact, abs=1e-12)
    D = ocp.differentiation_matrix(x)
    for k in range(n):                      # exact for degree n - 1
        np.testing.assert_allclose(D @ x ** k, k * x ** max(k - 1, 0) if k else 0.0, atol=1e-9 * max(1, k) ** 2)
    xi = np.linspace(-1, 1, 7)
    np.testing.assert_allclose(ocp.interpolate(x, np.cos(x), xi), np.cos(xi), atol=1e-12 if n > 15 else 1e-4)


@pytest.mark.parametrize("n", [1, 3, 8, 12])
def test_lgr_nodes_are_the_radau_rule(n):
    """n nodes with +1 fixed and a rule exact to degree 2n - 2: the 2n - 1 moment conditions on n - 1
    free nodes and n weights determine the (flipped) Gauss-Radau rule uniquely."""
    x, w = ocp.lgr_nodes(n)
    assert x.size == n and x[-1] == 1.0 and np.all(np.diff(x) > 0) and x[0] > -1.0
    for k in range(2 * n - 1):
        exact = (1 - (-1) ** (k + 1)) / (k + 1)
        assert np.sum(w * x ** k) == pytest.approx(exact, abs=1e-12)
    D = ocp.differentiation_matrix(np.concatenate([[-1.0], x]))
    xs = np.concatenate([[-1.0], x])
    np.testing.assert_allclose(D @ xs ** n, n * xs ** (n - 1), atol=1e-9 * n ** 2)


def test_radau_mesh_validation_and_split():
    m = ocp.RadauMesh((0.0, 0.5, 1.0), 4)
    assert m.segments == 2 and m.n == 8
    assert m.split([1]).edges == (0.0, 0.5, 0.75, 1.0)
    g = ocp.RadauMesh.graded(15.0, first=0.005, ratio=2.0, uniform=8)
    d = np.diff(np.asarray(g.edges) * 15.0)
    assert d[0] == pytest.approx(0.005) and d[-1] == pytest.approx(0.005) and d.max() < 1.0
    with pytest.raises(ParameterError, match="increase strictly from 0 to 1"):
        ocp.RadauMesh((0.0, 0.6, 0.4, 1.0))
    with pytest.raises(ParameterError, match="degree"):
        ocp.RadauMesh((0.0, 1.0), 0)
    with pytest.raises(ValueError, match="RadauMesh"):
        ocp.solve(FastHex(load_params()), ocp.OcpProblem.paper(FastHex(load_params()), 0.0, 0.0), 20, scheme="radau")


# ---------------------------------------------------------------------------------- solutions
def numpy_defects(model, sol, kinematics="paper"):
    """D X - T/2 f(X, U) with the numpy model (independent of the CasADi expressions)."""
    D = ocp.differentiation_matrix(sol.tau)
    F = model.allocation(sol.alpha, sol.beta)
    f = np.array([model.dynamics(x, u, F[:3], F[3:], kinematics) for x, u in zip(sol.X, sol.U)])
    return D @ sol.X - sol.duration / 2 * f


@pytest.fixture(scope="module", params=("lgl", "lg"))
def hover_to_target(hexa, request):
    """Section IV's flight (origin -> [4, 6, 8] m, 45 deg yaw, 15 s) starting and ending at the hover
    speed: a smooth optimum that 30 nodes resolve."""
    wh = hexa.hover_speed_level()
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    pb.x0[12:] = wh
    pb.xf[12:] = wh
    return pb, ocp.solve_mesh(hexa, pb, (20, 30), scheme=request.param)


def test_solution_satisfies_dynamics_at_and_between_the_nodes(hexa, hover_to_target):
    pb, (s20, s30) = hover_to_target
    assert s20.converged and s30.converged
    d = numpy_defects(hexa, s30) / ocp.STATE_SCALE
    assert np.abs(d).max() < 1e-7
    ends, _ = s30.at(np.array([0.0, pb.duration]))          # the polynomials at t0 and tf
    np.testing.assert_allclose(ends, np.stack([pb.x0, pb.xf]), rtol=1e-9, atol=1e-9)
    t, X = ocp.simulate(hexa, s30, s30.t)
    assert np.max(np.linalg.norm(X[:, [0, 2, 4]] - s30.X[:, [0, 2, 4]], axis=1)) < 2e-3        # m
    _, (end,) = ocp.simulate(hexa, s30, [pb.duration])
    assert np.linalg.norm(end[[0, 2, 4]] - pb.xf[[0, 2, 4]]) < 2e-3                             # m
    assert np.abs(end[[1, 3, 5]]).max() < 2e-3                                                 # m/s
    assert abs(end[10] - math.pi / 4) < 1e-3 and np.abs(end[[6, 8]]).max() < 1e-3               # rad
    # off the nodes: the states of the ODE at mid-points match the collocation polynomials
    tm = 0.5 * (s30.t[1:] + s30.t[:-1])
    _, Xm = ocp.simulate(hexa, s30, tm)
    Pm, _ = s30.at(tm)
    assert np.max(np.linalg.norm(Xm[:, [0, 2, 4]] - Pm[:, [0, 2, 4]], axis=1)) < 2e-3


def test_cost_equals_the_energy_of_the_rotor_speed_history(hexa, hover_to_target):
    pb, (_, s30) = hover_to_target
    tf = np.linspace(0, pb.duration, 20001)
    X, U = s30.at(tf)
    e15 = hexa.energy(tf, X[:, 12:], U)              # numpy e i of eqs. (12), (14), trapezoid
    assert s30.energy_J == pytest.approx(e15, rel=2e-4)
    # more than hovering in place for 15 s, less than twice that
    hover = hexa.hover_energy(pb.duration, hexa.hover_speed_level())
    assert hover < s30.energy_J < 2 * hover


def test_staying_in_hover_costs_the_hand_computed_hover_energy(hexa):
    wh = hexa.hover_speed_level()
    x0 = np.zeros(18)
    x0[12:] = wh
    pb = ocp.OcpProblem(alpha=0.0, beta=0.0, x0=x0, xf=x0.copy(), duration=15.0)
    s = ocp.solve(hexa, pb, 12)
    assert s.converged
    b = hexa.b
    by_hand = 6 * 15.0 * (b[0] + b[1] * wh + b[2] * wh ** 2 + b[3] * wh ** 3 + b[4] * wh ** 4)
    assert s.energy_J == pytest.approx(by_hand, rel=1e-6)
    np.testing.assert_allclose(s.X[:, 12:], wh, rtol=1e-5)


def test_paper_boundary_states_solution_integrates_to_the_target(hexa):
    """The paper's flight (w = 356.047 rad/s at both ends, a 20 ms deceleration at the start) on 40
    Gauss nodes: converged, and the optimal input flown open loop for 15 s ends near the target."""
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    s = ocp.solve_mesh(hexa, pb, (20, 40), scheme="lg")[-1]
    assert s.converged
    assert np.abs(numpy_defects(hexa, s) / ocp.STATE_SCALE).max() < 1e-7
    # bounds at the nodes (IPOPT's relaxation)
    assert np.all(s.X[:, 12:] >= -1e-3) and np.all(s.X[:, 12:] <= 750 + 1e-3)
    _, (end,) = ocp.simulate(hexa, s, [pb.duration])
    assert np.linalg.norm(end[[0, 2, 4]] - pb.xf[[0, 2, 4]]) < 0.3         # m, of an 11.7 m flight (0.21 here)
    assert np.abs(end[[1, 3, 5]]).max() < 0.05                             # m/s (0.02 here)


def numpy_segment_defects(model, sol):
    """Per segment: D X_support - h/2 f(X, U) at the collocation points, with the numpy model."""
    F = model.allocation(sol.alpha, sol.beta)
    out = []
    for k in range(len(sol.edges) - 1):
        sup, Xk, Uk = sol.segment(k)
        h = sol.edges[k + 1] - sol.edges[k]
        f = np.array([model.dynamics(x, u, F[:3], F[3:]) for x, u in zip(Xk[1:], Uk)])
        out.append(ocp.differentiation_matrix(sup)[1:] @ Xk - h / 2 * f)
    return np.concatenate(out)


def test_radau_solution_satisfies_dynamics_and_reaches_the_target(hexa):
    """The hover-to-target flight on a graded Radau mesh: numpy defects, the ODE segment by segment and
    over the whole run (the state carried across the segments' edges), the energy of the history."""
    wh = hexa.hover_speed_level()
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    pb.x0[12:] = wh
    pb.xf[12:] = wh
    mesh = ocp.RadauMesh.graded(pb.duration, uniform=3, degree=6)     # even this flight's ends are steep
    s = ocp.solve(hexa, pb, mesh)
    n = mesh.segments * 6
    assert s.converged and s.scheme == "radau" and s.n == n and s.X.shape == (n + 1, 18) and s.U.shape == (n + 1, 6)
    assert np.abs(numpy_segment_defects(hexa, s) / ocp.STATE_SCALE).max() < 1e-7
    np.testing.assert_allclose(s.X[[0, -1]], np.stack([pb.x0, pb.xf]), atol=1e-12)
    assert ocp.segment_errors(hexa, s).max() < 1e-7
    tm = np.linspace(0.0, pb.duration, 97)
    _, Xode = ocp.simulate(hexa, s, tm)
    Xpoly, _ = s.at(tm)
    assert np.max(np.linalg.norm(Xode[:, [0, 2, 4]] - Xpoly[:, [0, 2, 4]], axis=1)) < 1e-3        # m
    assert np.linalg.norm(Xode[-1, [0, 2, 4]] - pb.xf[[0, 2, 4]]) < 1e-3
    tf = np.linspace(0, pb.duration, 20001)
    Xf, Uf = s.at(tf)
    assert s.energy_J == pytest.approx(hexa.energy(tf, Xf[:, 12:], Uf), rel=2e-4)
    # the Radau optimum and the global Legendre-Gauss one are the same flight
    lg = ocp.solve_mesh(hexa, pb, (20, 30), scheme="lg")[-1]
    assert s.energy_J == pytest.approx(lg.energy_J, rel=1e-4)


def test_refinement_resolves_the_paper_flight(hexa, tmp_path):
    """The paper's (0, 0) flight (20 ms spin-down from 356 rad/s at both ends): adaptive Radau
    refinement from the 20-node Gauss solution ends with every segment within 1e-6 and the optimal input,
    flown open loop for 15 s, reaching the target to a millimetre. The converged energy lies above the
    60-node global polynomial's (which under-resolves the ends)."""
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    lg = ocp.solve_mesh(hexa, pb, (20,))[-1]
    coarse = ocp.RadauMesh.graded(pb.duration, first=0.04, uniform=3, degree=5)   # 40 ms: too coarse at the ends
    sols = ocp.refine(hexa, pb, lg, coarse, tol=1e-6)
    s = sols[-1]
    assert len(sols) >= 2 and s.converged and s.max_segment_error <= 1e-6 < sols[0].max_segment_error
    assert np.abs(numpy_segment_defects(hexa, s) / ocp.STATE_SCALE).max() < 1e-6
    # each refined level bisects exactly the segments that were out of tolerance (the ends' here)
    for prev, nxt in zip(sols, sols[1:]):
        bad = np.flatnonzero(ocp.segment_errors(hexa, prev) > 1e-6)
        assert bad.size
        np.testing.assert_allclose(nxt.mesh.edges, prev.mesh.split(bad).edges, rtol=0, atol=1e-12)
    assert min(sols[1].mesh.edges[1], 1 - sols[1].mesh.edges[-2]) * pb.duration < 0.04
    _, (end,) = ocp.simulate(hexa, s, [pb.duration])
    assert np.linalg.norm(end[[0, 2, 4]] - pb.xf[[0, 2, 4]]) < 1e-3 and np.abs(end[[1, 3, 5]]).max() < 1e-3
    assert abs(end[10] - math.pi / 4) < 1e-4 and np.abs(end[12:] - pb.xf[12:]).max() < 1e-2
    tf = np.linspace(0, pb.duration, 150001)
    Xf, Uf = s.at(tf)
    assert s.energy_J == pytest.approx(hexa.energy(tf, Xf[:, 12:], Uf), rel=1e-4)
    lg60 = ocp.solve_mesh(hexa, pb, (20, 40, 60))[-1]
    assert lg60.energy_J < s.energy_J
    s.save_npz(tmp_path / "s.npz")
    back = ocp.Solution.load_npz(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.at(tf[::1000])[1], s.at(tf[::1000])[1])


def _second_level_costs_more(hexa, monkeypatch):
    """(problem, 20-node Gauss solution, coarse Radau mesh, the solves made): ocp.solve patched so that
    its second call (the second refined level) reports 1 % more energy than it found."""
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    lg = ocp.solve_mesh(hexa, pb, (20,))[-1]
    real, calls = ocp.solve, []

    def solve_then_jump(*a, **k):
        s = real(*a, **k)
        calls.append(s)
        if len(calls) == 2:
            s.energy_J *= 1.01
        return s

    monkeypatch.setattr(ocp, "solve", solve_then_jump)
    return pb, lg, ocp.RadauMesh.graded(pb.duration, first=0.04, uniform=3, degree=5), calls


def test_refinement_drops_a_level_that_leaves_the_basin(hexa, monkeypatch):
    """A refined level that costs 1 % more than its parent went to another local optimum: refine reports
    it, drops it and answers with the parent (the solver is made to do so on the second level here)."""
    pb, lg, coarse, calls = _second_level_costs_more(hexa, monkeypatch)
    seen = []
    sols = ocp.refine(hexa, pb, lg, coarse, tol=1e-6, progress=seen.append)
    assert len(calls) == 2 and sols == [calls[0]] and seen[-1] is calls[1]
    assert "left the previous level's optimum" in calls[1].message and calls[0].max_segment_error > 1e-6


def test_refinement_keeps_a_costlier_level_of_an_unresolved_parent(hexa, monkeypatch):
    """The basin check compares with a parent only when the parent is resolved (max segment error <=
    jump_after): a parent far from the ODE is not an optimum of it, and its cost says nothing."""
    pb, lg, coarse, calls = _second_level_costs_more(hexa, monkeypatch)
    sols = ocp.refine(hexa, pb, lg, coarse, tol=1e-6, jump_after=1e-5)
    assert sols.dropped is None and len(sols) >= 2 and sols[1] is calls[1] and calls[0].max_segment_error > 1e-5


def test_dual_warm_start_carries_the_multipliers(hexa):
    """_map_duals onto the solution's own mesh gives back its multipliers (rotor-speed bounds and defects);
    refining with the primal-dual warm start ends at the same optimum as with a primal one, in fewer
    iterations."""
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    lg = ocp.solve_mesh(hexa, pb, (20,))[-1]
    coarse = ocp.RadauMesh.graded(pb.duration, first=0.04, uniform=3, degree=5)
    s = ocp.solve(hexa, pb, coarse, lg)
    lam_x, lam_g = ocp._map_duals(s, coarse, pb.duration)
    np.testing.assert_allclose(lam_g, s.lam_g, rtol=1e-9, atol=1e-12 * np.abs(s.lam_g).max())
    nX = s.X.size
    LX, LX0 = s.lam_x[:nX].reshape(s.X.shape), lam_x[:nX].reshape(s.X.shape)
    np.testing.assert_allclose(LX0[:-2, 12:], LX[:-2, 12:], rtol=1e-9, atol=1e-12 * np.abs(LX[1:-1]).max())
    np.testing.assert_array_equal(LX0[[0, -1]], LX[[0, -1]])
    assert np.abs(LX[1:-2, 12:]).max() > 0 and np.all(LX0[1:-1, :12] == 0) and np.all(lam_x[nX:] == 0)
    dual = ocp.refine(hexa, pb, lg, coarse, tol=1e-6)
    primal = ocp.refine(hexa, pb, lg, coarse, tol=1e-6, warm_ipopt=ocp.WARM_IPOPT)
    assert [d.mesh.edges for d in dual] == [p.mesh.edges for p in primal] and len(dual) >= 3
    assert dual[-1].energy_J == pytest.approx(primal[-1].energy_J, rel=1e-8)
    assert sum(d.iterations for d in dual[1:]) < sum(p.iterations for p in primal[1:])


# ---------------------------------------------------------------------------------- attitude kinematics
def _hover_problem(model, a_deg, b_deg, pos, angles_deg, duration=3.0):
    wh = model.hover_speed_level(math.radians(a_deg), math.radians(b_deg))
    x0 = np.zeros(18)
    x0[12:] = wh
    xf = x0.copy()
    xf[[0, 2, 4]] = pos
    xf[[6, 8, 10]] = np.radians(angles_deg)
    return ocp.OcpProblem(alpha=math.radians(a_deg), beta=math.radians(b_deg), x0=x0, xf=xf, duration=duration)


def test_paper_and_euler_kinematics_agree_at_small_angles(hexa):
    """A 3 s hop of 0.6 m without yaw: roll and pitch stay below 3 deg, where T(phi, theta) is the
    identity to first order. Both models' optima (16 -> 24 Gauss nodes) are the same flight, and the
    paper model's optimum also flies with the physical (quaternion) rigid body."""
    pb = _hover_problem(hexa, 0, 0, [0.5, 0.3, 0.2], [0, 0, 0])
    s = {k: ocp.solve_mesh(hexa, pb, (16, 24), kinematics=k)[-1] for k in ocp.KINEMATICS}
    assert all(v.converged and v.kinematics == k for k, v in s.items())
    mo = ocp.attitude_excursion(s["euler"].X)
    assert 0.5 < max(mo["max_abs_roll_deg"], mo["max_abs_pitch_deg"]) < 3.0
    assert s["paper"].energy_J == pytest.approx(s["euler"].energy_J, rel=1e-7)
    d = np.abs(s["paper"].X - s["euler"].X)
    assert d[:, [0, 2, 4]].max() < 1e-4 and d[:, [6, 8, 10]].max() < 2e-3 and d[:, 12:].max() < 0.02
    for k in ocp.KINEMATICS:
        ph = ocp.fly_physical(hexa, s[k], pb)
        assert ph["end_position_error_m"] < 1e-3 and ph["end_attitude_error_deg"] < 0.01
    assert np.abs(numpy_defects(hexa, s["euler"], "euler") / ocp.STATE_SCALE).max() < 1e-7


def test_paper_and_euler_kinematics_differ_at_large_angles(hexa):
    """A 3 s reorientation to roll 30, pitch 20, yaw 120 deg while moving 1 m (alpha = 30, beta = 10 deg,
    fully actuated). The two models' optima differ; flown by the physical rigid body the euler one reaches
    the target, the paper one misses it (its angles are integrals of the body rates, not attitudes)."""
    pb = _hover_problem(hexa, 30, 10, [1.0, 0.0, 0.0], [30, 20, 120])
    s = {k: ocp.solve_mesh(hexa, pb, (16, 24), kinematics=k)[-1] for k in ocp.KINEMATICS}
    assert all(v.converged for v in s.values())
    assert np.abs(numpy_defects(hexa, s["euler"], "euler") / ocp.STATE_SCALE).max() < 1e-7
    assert np.abs(s["paper"].X[:, [7, 9, 11]] - s["euler"].X[:, [7, 9, 11]]).max() > 0.05       # rad/s
    ph = {k: ocp.fly_physical(hexa, v, pb) for k, v in s.items()}
    assert ph["euler"]["end_position_error_m"] < 0.01 and ph["euler"]["end_attitude_error_deg"] < 0.1
    assert ph["paper"]["end_position_error_m"] > 0.1 and ph["paper"]["end_attitude_error_deg"] > 1.0
    # each flies with its own model: the collocation is not what differs
    for v in s.values():
        _, (end,) = ocp.simulate(hexa, v, [pb.duration])
        assert np.linalg.norm(end[[0, 2, 4]] - pb.xf[[0, 2, 4]]) < 0.01
    # and the quaternion flight of the euler optimum is its Euler-angle flight
    t = np.linspace(0, pb.duration, 7)
    _, Xe = ocp.simulate(hexa, s["euler"], t)
    _, Xq = ocp.simulate(hexa, s["euler"], t, kinematics="quaternion")
    np.testing.assert_allclose(Xq, Xe, atol=1e-7)


# ---------------------------------------------------------------------------------- no solution
def test_boundary_speeds_outside_the_bounds_are_infeasible_without_a_solve(hexa):
    pb = ocp.OcpProblem.paper(hexa, 0.0, 0.0, w_max=300.0)     # w(t0) = 356 rad/s > w_max
    s = ocp.solve(hexa, pb, 10)
    assert s.status == "infeasible" and not s.converged and s.ipopt_status == "not_run"
    assert "outside" in s.message


def test_unreachable_target_is_infeasible(hexa):
    """w_max below the hover speed: the FAST-Hex cannot climb 8 m and stop there."""
    x0 = np.zeros(18)
    x0[12:] = 55.0
    xf = x0.copy()
    xf[4] = 8.0
    pb = ocp.OcpProblem(alpha=0.0, beta=0.0, x0=x0, xf=xf, w_max=0.95 * hexa.hover_speed_level())
    s = ocp.solve(hexa, pb, 12)
    assert s.status == "infeasible" and not s.converged


def test_bad_problem_input(hexa):
    x0, xf = hexa.p.mission.boundary_states()
    with pytest.raises(NonFiniteError, match="alpha"):
        ocp.OcpProblem(alpha=float("nan"), beta=0.0, x0=x0, xf=xf)
    with pytest.raises(ParameterError, match="w_min must be below w_max"):
        ocp.OcpProblem(alpha=0.0, beta=0.0, x0=x0, xf=xf, w_min=800.0, w_max=750.0)
    with pytest.raises(NonFiniteError, match="xf"):
        ocp.OcpProblem(alpha=0.0, beta=0.0, x0=x0, xf=np.full(18, np.inf))


# ---------------------------------------------------------------------------------- the sweep tool
def _hover_params(tmp_path):
    """Boundary speeds at the hover speed: a smooth optimum that 12 nodes resolve in a fraction of a second."""
    from tiltrotor_ros.studies.fasthex.model import default_params_file

    params = tmp_path / "hover.yaml"
    params.write_text(default_params_file().read_text().replace("boundary_rotor_speed: 356.047",
                                                                "boundary_rotor_speed: 62.9401"))
    return params


def _records(out, stage):
    import json

    return {json.loads(f.read_text())["alpha_deg"]: json.loads(f.read_text())
            for f in (out / "points" / stage).glob("alpha*.json")}


@pytest.mark.serial("ray")
def test_sweep_runs_its_chains_as_task_dependencies_and_resumes(tmp_path, capsys):
    """A tiny sweep on a local Ray: every result a file; each task started only after the tasks it depends on
    had ended (pass 1: the inner neighbour; polish: its own pass 1, its mirror's pass 1 (alpha >= 0) or polish
    (alpha < 0) and its inner neighbour's polish; check: its final solve); then a rerun after losing a result solves
    only that alpha."""
    import json

    from tiltrotor_ros.studies.fasthex import cli as tool

    params = _hover_params(tmp_path)
    out = tmp_path / "sweep"
    argv = ["sweep", "--out", str(out), "--params", str(params), "--alpha-min", "-2", "--alpha-max", "2", "--n", "12",
            "--no-critical", "--no-plot"]
    assert tool.main(argv) == 0
    first, pol = _records(out, "pass1"), _records(out, "polish")
    assert sorted(first) == sorted(pol) == [-2.0, -1.0, 0.0, 1.0, 2.0]
    assert all(r["converged"] and r["n_collocation"] == 12 for r in [*first.values(), *pol.values()])
    # the solves run at this process's priority (Ray's default would be niceness 15)
    assert {r["nice"] for r in [*first.values(), *pol.values()]} == {os.nice(0)}
    # a worker process builds each NLP once (cold and warm start: two), not once per task
    builds = {}
    for r in first.values():
        builds.setdefault(r["pid"], []).append(r["build_time_s"] > 0)
    assert all(sum(b) <= 2 for b in builds.values()), builds
    # the chains walk outward from 0: each alpha warm-started from its inner neighbour, after it ended
    assert first[0.0]["start"] == first[-1.0]["start"] == "cold"
    for a, inner in ((1.0, 0.0), (2.0, 1.0), (-2.0, -1.0)):
        assert first[a]["start"] == "warm" and first[a]["warm_from_deg"] == inner
        assert first[a]["t_start"] >= first[inner]["t_end"]
    for a in first:
        mirror = pol[-a] if a < 0 else first[-a]
        deps = [first[a], mirror] + ([pol[a - math.copysign(1.0, a)]] if a not in (0.0, -1.0) else [])
        assert pol[a]["t_start"] >= max(d["t_end"] for d in deps), a
        assert [t["from_deg"] for t in pol[a]["polish_tries"]] == ([-a] if a else []) + (
            [a - math.copysign(1.0, a)] if a not in (0.0, -1.0) else [])
    # every optimum was flown open loop; its end error is in the summary and decides "flyable"
    checks = _records(out, "check")
    assert sorted(checks) == sorted(first)
    assert all(checks[a]["energy_kJ"] == pol[a]["energy_kJ"] for a in checks)
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["figures"]["n_converged"] == 5 and summary["figures"]["n_checked"] == 5
    errs = {p["alpha_deg"]: p["ode_end_position_error_m"] for p in summary["points"]}
    assert all(math.isfinite(e) for e in errs.values())
    assert summary["figures"]["n_flyable"] == sum(e <= tool.FLYABLE_M for e in errs.values())
    phys = {p["alpha_deg"]: p["physical_end_position_error_m"] for p in summary["points"]}
    assert summary["kinematics"] == "paper" and all(math.isfinite(e) for e in phys.values())
    assert summary["figures"]["n_flyable_physical"] == sum(e <= tool.FLYABLE_M for e in phys.values())
    # lose alpha = 1 (its records, and cut its polish file short as an interruption would): only alpha = 1 is
    # solved again, warm-started from the kept alpha = 0, and its check is redone; nothing else is touched
    kept = {f: f.stat().st_mtime_ns for f in (out / "points").rglob("alpha*.json") if "+001.0000" not in f.name}
    (out / "points" / "pass1" / "alpha+001.0000.json").unlink()
    (out / "points" / "check" / "alpha+001.0000.json").unlink()
    (out / "points" / "polish" / "alpha+001.0000.json").write_text('{"alpha_deg": 1.0, "ene')
    capsys.readouterr()
    assert tool.main(argv) == 0
    said = capsys.readouterr().out
    assert "to do: 1 pass1, 1 polish, 1 check" in said
    solved = [ln.split("alpha =")[1].split("deg")[0].strip() for ln in said.splitlines() if ln.startswith("[")]
    assert solved == ["+1.0000", "+1.0000"], said
    again = _records(out, "pass1")[1.0]
    assert again["start"] == "warm" and again["warm_from_deg"] == 0.0
    assert again["energy_kJ"] == pytest.approx(first[1.0]["energy_kJ"], rel=1e-6)
    assert {f: f.stat().st_mtime_ns for f in kept} == kept
    assert json.loads((out / "sweep.json").read_text())["figures"]["n_checked"] == 5
    # all done: a rerun starts no Ray and solves nothing
    capsys.readouterr()
    assert tool.main(argv) == 0
    assert "to do: 0 pass1, 0 polish, 0 check" in capsys.readouterr().out
    # a resume with other kinematics is refused (it would mix two models in one sweep)
    assert tool.main(argv + ["--kinematics", "euler"]) == 2
    assert "--kinematics paper" in capsys.readouterr().err


def test_a_sweep_task_reuses_the_model_and_its_built_nlps_across_copies(hexa):
    """Ray hands every task a fresh copy of the model, and ocp caches built NLPs per model object: a worker keeps
    one model per parameter set, so a copy finds the NLPs an earlier task built."""
    import pickle

    from tiltrotor_ros.studies.fasthex import sweep

    a, b = (pickle.loads(pickle.dumps(hexa)) for _ in range(2))
    assert a is not b and sweep._worker_model(a) is sweep._worker_model(b)
    problem = ocp.OcpProblem.paper(hexa, 0.0, 0.0)
    ocp.solve(sweep._worker_model(a), problem, 8)
    assert ocp.solve(sweep._worker_model(b), problem, 8).build_time_s == 0.0
    other = FastHex(load_params(mass=2.5))
    assert sweep._worker_model(other) is not sweep._worker_model(a)


@pytest.mark.serial("ray")
def test_sweep_reads_an_older_sweeps_json_lines_once(tmp_path, capsys):
    """An --out of the sweep before the engine (sweep.jsonl, checks.jsonl) resumes: its results are read into
    points/ and nothing is solved again; the euler kinematics reach the tasks (each record says which model)."""
    import json

    from tiltrotor_ros.studies.fasthex import cli as tool

    params = _hover_params(tmp_path)
    out = tmp_path / "sweep_euler"
    argv = ["sweep", "--out", str(out), "--params", str(params), "--alpha-min", "0", "--alpha-max", "1", "--n", "12",
            "--no-critical", "--no-plot", "--no-polish", "--kinematics", "euler"]
    assert tool.main(argv) == 0
    s_e = json.loads((out / "sweep.json").read_text())
    assert s_e["kinematics"] == "euler" and s_e["figures"]["n_converged"] == 2
    assert all(p["kinematics"] == "euler" for p in s_e["points"])
    # under the euler kinematics the model's own ODE flight is the physical one (12 nodes miss by ~1 m here)
    for p in s_e["points"]:
        assert p["physical_end_position_error_m"] == pytest.approx(p["ode_end_position_error_m"], rel=1e-6)
    assert s_e["figures"]["n_flyable_physical"] == s_e["figures"]["n_flyable"]
    # the same results as the older layout wrote them: one JSON line per result
    first, checks = _records(out, "pass1"), _records(out, "check")
    (out / "sweep.jsonl").write_text("".join(json.dumps(r) + "\n" for r in first.values()) + '{"alpha_deg": 5')
    (out / "checks.jsonl").write_text("".join(json.dumps(r) + "\n" for r in checks.values()))
    import shutil

    shutil.rmtree(out / "points")
    capsys.readouterr()
    assert tool.main(argv) == 0
    said = capsys.readouterr().out
    assert "read 4 results of an older sweep" in said and "to do: 0 pass1, 0 polish, 0 check" in said
    assert _records(out, "pass1") == first and _records(out, "check") == checks
    assert (out / "sweep.jsonl.imported").is_file() and not (out / "sweep.jsonl").exists()
    assert json.loads((out / "sweep.json").read_text())["figures"] == s_e["figures"]


@pytest.mark.parametrize("extra, said", [
    (["--workers", "0"], "--workers must be at least 1"),
    (["--workers", "2", "--address", "127.0.0.1:1"], "--workers sets the size of a local Ray"),
    (["--address", "127.0.0.1:1"], "--address 127.0.0.1:1: nothing answers there"),
])
@pytest.mark.serial("ray")
def test_sweep_engine_options_are_checked(tmp_path, capsys, extra, said):
    """Bad engine options are refused with exit 2, naming the option (an address nothing answers at once)."""
    from tiltrotor_ros.studies.fasthex import cli as tool

    argv = ["sweep", "--out", str(tmp_path / "s"), "--alpha-min", "0", "--alpha-max", "0", "--n", "8", "--no-plot"]
    try:
        rc = tool.main(argv + extra)
    except SystemExit as e:                              # argparse's error: exit 2
        rc = e.code
    assert rc == 2 and said in capsys.readouterr().err
    assert not (tmp_path / "s" / "points").exists()


def _alive(pid: int, start: int) -> bool:
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return False
    return fields[0] != "Z" and int(fields[19]) == start


@pytest.mark.serial("ray")
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_a_killed_sweep_leaves_no_process(tmp_path, how):
    """A sweep stopped mid-solve (kill PID, or kill -9) leaves nothing running: no solve, no process of its local
    Ray (after kill -9 its watchdog ends them; Ray alone leaves two of its agents); after SIGTERM it says how to
    resume."""
    import signal
    import subprocess
    import sys
    import time

    from tiltrotor_ros.graph.engine import _descendants as _below

    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "tiltrotor_ros.studies.fasthex.cli", "sweep", "--out", str(out), "--alpha-min", "-50",
           "--alpha-max", "50", "--step-deg", "25", "--n", "60", "--no-critical", "--no-plot", "--no-polish",
           "--no-check"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    procs = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:               # two solves running: two Ray workers busy
            assert p.poll() is None, p.communicate()
            procs = _below(p.pid)
            busy = [q for q, _ in procs if b"_pass1_task" in open(f"/proc/{q}/cmdline", "rb").read()]
            if len(busy) == 2:
                break
            time.sleep(0.2)
        assert len(busy) == 2, "no two solves started"
        time.sleep(2.0)
        procs = _below(p.pid)
        p.send_signal(getattr(signal, how))
        _, err = p.communicate(timeout=90)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(*q) for q in procs):
            time.sleep(0.2)
        left = [open(f"/proc/{q}/cmdline", "rb").read()[:80] for q, st in procs if _alive(q, st)]
        assert not left, f"{how}: still running after the sweep ended: {left}"
    finally:
        if p.poll() is None:
            p.kill()
        for q, st in procs:
            if _alive(q, st):
                os.kill(q, 9)
    if how == "SIGTERM":
        assert p.returncode == 130 and "to resume" in err, err


def test_energy_command_reports_both_kinematics_side_by_side(tmp_path, capsys):
    """`fasthex energy` on the hover-to-target flight: for each kinematics the paper-mesh levels, then a
    refined optimum within tol, flown open loop with its own kinematics and by the physical rigid body;
    one summary row per model (energy.json and the printed table); bad input is refused with exit 2."""
    import json

    from tiltrotor_ros.studies.fasthex.model import default_params_file
    from tiltrotor_ros.studies.fasthex import cli as tool

    params = tmp_path / "hover.yaml"
    params.write_text(default_params_file().read_text().replace("boundary_rotor_speed: 356.047",
                                                                "boundary_rotor_speed: 62.9401"))
    out = tmp_path / "energy"
    assert tool.main(["energy", "--case", "0,0", "--mesh", "12,16", "--params", str(params), "--out", str(out),
                      "--no-plot"]) == 0
    printed = capsys.readouterr().out
    rep = json.loads((out / "energy.json").read_text())
    assert rep["kinematics"] == ["paper", "euler"] and rep["outcome"] == "ok"
    case = rep["cases"][0]
    for kin in ("paper", "euler"):
        m = case["models"][kin]
        assert [lv["n_collocation"] for lv in m["levels"]] == [12, 16] and m["converged"]
        assert all(lv["kinematics"] == kin for lv in m["levels"])
        r = m["refined"]
        assert r["converged"] and r["within_tol"] and r["status"] in ("optimal", "acceptable")
        assert r["max_segment_error"] <= 1e-6
        assert r["checks"]["ode_kinematics"] == kin and r["checks"]["ode_end_position_error_m"] < 1e-3
        assert r["energy_kJ"] == pytest.approx(r["checks"]["energy_eq15_fine_J"] / 1000, rel=1e-3)
        assert (out / f"trajectory_alpha+00.0000_beta+00.0000_{kin}_radau_n{r['n_collocation']}.npz").is_file()
        assert (out / f"trajectory_alpha+00.0000_beta+00.0000_{kin}_lg_n16.csv").is_file()
    rows = {r["kinematics"]: r for r in rep["summary"]}
    assert sorted(rows) == ["euler", "paper"]
    e = rows["euler"]
    assert e["flyable"] and e["physical_end_position_error_m"] < 1e-3 and e["segments"] >= 1
    assert e["energy_kJ"] == case["models"]["euler"]["refined"]["energy_kJ"]
    assert e["max_abs_roll_deg"] < 5 and e["yaw_range_deg"][1] == pytest.approx(45.0, abs=0.01)
    # the two models give the same energy here (small roll and pitch); the table prints both rows
    assert rows["paper"]["energy_kJ"] == pytest.approx(e["energy_kJ"], rel=1e-5)
    table = printed[printed.index("summary"):]
    assert "paper" in table and "euler" in table and f"{e['energy_kJ']:.5f}" in table
    for bad, msg in ((["--case", "55"], "ALPHA,BETA"), (["--kinematics", "quat"], "--kinematics"),
                     (["--kinematics", "euler,euler"], "--kinematics"), (["--tol", "-1"], "--tol")):
        with pytest.raises(SystemExit) as ex:
            tool.main(["energy", *bad, "--out", str(out)])
        assert ex.value.code == 2 and msg in capsys.readouterr().err
