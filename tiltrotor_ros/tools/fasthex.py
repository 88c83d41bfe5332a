"""FAST-Hex analyses of the hexarotor paper: allocation singularities, minimum-energy trajectories, alpha sweep.

    python -m tiltrotor_ros.tools.fasthex singularities [--out DIR]   rank, delta_A, det F; Fig. 3
    python -m tiltrotor_ros.tools.fasthex energy [--case A,B ...]     problem (19), mesh 20 -> 40 -> 60, refined,
                                                                      --kinematics paper,euler side by side;
                                                                      Fig. 6 (a)-(c)
    python -m tiltrotor_ros.tools.fasthex sweep [--n 40]              alpha in (-90, 90) deg, beta = 0; Fig. 6 (d)-(e)

(scripts/fasthex.sh runs these after setting up the environment.) Each writes JSON and PNG into --out
(default bags/fasthex/<subcommand>_<date-time>/) and prints progress. Parameters: --params FILE (default
params/fasthex/fasthex.yaml), --speed-unit rad/s|rev/s (the unit convention of c_f, c_tau), --kinematics
(paper = eq. 18 as printed, euler = ZYX angles driven by the body rates; every optimum is also flown by the
physical quaternion rigid body). Method and measured numbers: docs/fasthex.md.
The sweep writes one JSON line per finished solve (sweep.jsonl) and the trajectories (NPZ); run it
again with the same --out to resume where it stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from tiltrotor_ros.core import fasthex_ocp as ocp
from tiltrotor_ros.core.fasthex import FastHex, load_params
from tiltrotor_ros.errors import TiltrotorError
from tiltrotor_ros.tools.common import write_json

ROOT = Path(__file__).resolve().parents[2]
#: Paper figures (section IV) the measurements are compared with.
PAPER = {"energy_kJ": {(0.0, 0.0): 1.6933, (55.0, 15.0): 2.6404}, "sweep_min_kJ": 1.6495, "sweep_min_alpha_deg": 0.0,
         "sweep_J_per_deg": 70.5, "sweep_case4_kJ": 1.7191, "alpha_case4_deg": 3.4785,
         "alpha_case31_deg": -86.5215, "alpha_case4_cf17_deg": 3.0892, "hover_speed_rad_s": 395.483}


# ---------------------------------------------------------------------------------- helpers
def _load_model(params_file, speed_unit=None, **overrides) -> FastHex:
    """The FAST-Hex model of a parameter file (None: the default), with --speed-unit applied if given."""
    if speed_unit:
        overrides.setdefault("coefficient_speed_unit", speed_unit)
    return FastHex(load_params(params_file, **overrides))


def _model(args, **overrides) -> FastHex:
    return _load_model(args.params, getattr(args, "speed_unit", None), **overrides)


def _out_dir(args, what: str) -> Path:
    out = args.out or ROOT / "bags" / "fasthex" / f"{what}_{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finite_or_none(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def _clean(obj):
    """JSON-safe copy: NaN/Inf -> None, numpy -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return _finite_or_none(float(obj))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# ---------------------------------------------------------------------------------- singularities
def singularities(args) -> int:
    model = _model(args)
    out = _out_dir(args, "singularities")
    deg = math.degrees
    cases = []
    for c in model.singular_cases():
        a, b = c["alpha"], c["beta"]
        s = model.singular_values(a, b)
        rank = model.rank(a, b)
        cases.append(dict(case=c["case"], condition=c["condition"], alpha_deg=deg(a), beta_deg=deg(b),
                          rank=rank, delta_A=6 - rank, paper_rank=c["paper_rank"], agrees=rank == c["paper_rank"],
                          singular_values=s, det_F=float(np.linalg.det(model.allocation(a, b))),
                          det_eq6=model.det_closed_form(a, b)))
    # the critical angle for c_f^tau = 1.7e-2 m (section II-B, [14]): same l, c_tau = 1.7e-2 c_f
    m17 = _model(args, drag_coefficient=1.7e-2 * model.p.thrust_coefficient, drag_to_thrust_printed=1.7e-2)
    crit = dict(alpha_case4_deg=deg(model.alpha_case4()), alpha_case31_deg=deg(model.alpha_case31()),
                alpha_case4_cf_tau_0017_deg=deg(m17.alpha_case4()), c_f_tau_m=model.c_f_tau,
                paper=dict(alpha_case4_deg=PAPER["alpha_case4_deg"], alpha_case31_deg=PAPER["alpha_case31_deg"],
                           alpha_case4_cf_tau_0017_deg=PAPER["alpha_case4_cf17_deg"]),
                rank_at_case4_cf_tau_0017=m17.rank(m17.alpha_case4(), 0.0))
    # Fig. 3: delta_A over alpha in [-90, 90] deg, beta = 0, on a grid with the critical angles added
    grid = np.round(np.arange(-90.0, 90.0 + 1e-9, args.step_deg), 9)
    special = [deg(model.alpha_case31()), 0.0, deg(model.alpha_case4()), -90.0, 90.0]
    grid = np.unique(np.round(np.concatenate([grid, special]), 9)) + 0.0
    delta = np.array([model.underactuation_degree(math.radians(a), 0.0) for a in grid])
    det = np.array([np.linalg.det(model.allocation(math.radians(a), 0.0)) for a in grid])
    smin = np.array([model.singular_values(math.radians(a), 0.0)[-1] for a in grid])
    singular_points = [dict(alpha_deg=float(a), delta_A=int(d)) for a, d in zip(grid, delta) if d > 0]
    rep = dict(convention=model.p.coefficient_speed_unit, params_file=model.p.source, arm_length_m=model.l,
               critical_angles=crit, cases=cases, fig3=dict(beta_deg=0.0, step_deg=args.step_deg,
                                                            singular_points=singular_points,
                                                            fully_actuated_fraction=float(np.mean(delta == 0))),
               grid=dict(alpha_deg=grid, delta_A=delta, det_F=det, sigma_min=smin))
    write_json(out / "singularities.json", _clean(rep))
    print(f"c_f^tau = c_tau / c_f = {model.c_f_tau:.6g} m, l = {model.l} m")
    print(f"critical angles: case 4 alpha = atan(c_f^tau / l) = {crit['alpha_case4_deg']:.4f} deg (paper 3.4785), "
          f"case 3.1 alpha = -atan(l / c_f^tau) = {crit['alpha_case31_deg']:.4f} deg (paper -86.5215), "
          f"c_f^tau = 1.7e-2 m: {crit['alpha_case4_cf_tau_0017_deg']:.4f} deg (paper 3.0892)")
    for c in cases:
        print(f"  case {c['case']:>3}: alpha = {c['alpha_deg']:9.4f} deg, beta = {c['beta_deg']:8.4f} deg: "
              f"rank {c['rank']}, "
              f"delta_A = {c['delta_A']} (paper rank {c['paper_rank']}){'' if c['agrees'] else '  DIFFERS'}")
    print("  beta = 0, delta_A > 0 at alpha = " + ", ".join(f"{p['alpha_deg']:.4f} ({p['delta_A']})"
                                                       for p in singular_points) + " deg")
    if not args.no_plot:
        _plot_singularities(out / "fig3_underactuation.png", grid, delta, det, smin, special)
    return 0 if all(c["agrees"] for c in cases) else 1


def _plot_singularities(path, grid, delta, det, smin, special):
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].step(grid, delta, where="mid", color="k", lw=1)
    sing = delta > 0
    ax[0].plot(grid[sing], delta[sing], "ro")
    for a, d in zip(grid[sing], delta[sing]):
        ax[0].annotate(f"{a:.4f}", (a, d), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax[0].set_ylabel(r"$\delta_A$")
    ax[0].set_yticks([0, 1, 2])
    ax[0].set_ylim(-0.2, 2.5)
    ax[0].set_title(r"Underactuation degree of F($\alpha$, 0) (Fig. 3)")
    ax[1].plot(grid, det, "k", lw=1)
    ax[1].set_ylabel(r"det F($\alpha$, 0) [m$^3$]")
    ax[2].semilogy(grid, np.maximum(smin, 1e-18), "k", lw=1)
    ax[2].set_ylabel(r"$\sigma_{min}$(F)")
    ax[2].set_xlabel(r"$\alpha$ [deg]")
    for a_ in ax:
        for s in special:
            a_.axvline(s, color="0.7", lw=0.5, ls="--")
        a_.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------- energy
#: An optimum is "flyable" (energy command) when its input, flown open loop by the physical rigid body
#: (quaternion attitude, DOP853, the whole 15 s flight), ends within this distance of the target.
FLYABLE_ENERGY_M = 0.01


def _check_solution(model: FastHex, sol: ocp.Solution, problem: ocp.OcpProblem) -> dict:
    """Integrate the optimal input (ODE of the model it was optimised with), fly it with the physical
    (quaternion) rigid body, and recompute the energy on a fine grid."""
    if not np.all(np.isfinite(sol.X)):
        return {}
    t_eval = np.unique(np.concatenate([sol.t, [sol.tf]]))
    t_sim, X_all = ocp.simulate(model, sol, t_eval)
    X_sim = X_all[np.searchsorted(t_eval, sol.t)]
    err = np.abs(X_sim - sol.X)
    end = np.abs(X_all[-1] - problem.xf)
    tf = np.linspace(sol.t0, sol.tf, 30001)
    Xf, Uf = sol.at(tf)
    pos_err = np.linalg.norm(X_sim[:, [0, 2, 4]] - sol.X[:, [0, 2, 4]], axis=1)
    phys = ocp.fly_physical(model, sol, problem)
    return dict(ode_kinematics=sol.kinematics,
                ode_max_position_error_m=float(pos_err.max()),
                ode_max_velocity_error_m_s=float(err[:, [1, 3, 5]].max()),
                ode_max_angle_error_rad=float(err[:, [6, 8, 10]].max()),
                ode_max_speed_error_rad_s=float(err[:, 12:].max()),
                ode_end_position_error_m=float(np.linalg.norm(X_all[-1, [0, 2, 4]] - problem.xf[[0, 2, 4]])),
                ode_end_velocity_error_m_s=float(end[[1, 3, 5]].max()),
                ode_end_angle_error_rad=float(end[[6, 8, 10]].max()),
                physical=phys, flyable=bool(phys["end_position_error_m"] <= FLYABLE_ENERGY_M),
                energy_eq15_fine_J=model.energy(tf, Xf[:, 12:], Uf, cost="eq15"),
                energy_eq17_fine_J=model.energy(tf, Xf[:, 12:], Uf, cost="eq17"),
                min_rotor_speed_rad_s=float(Xf[:, 12:].min()), max_rotor_speed_rad_s=float(Xf[:, 12:].max()))


def _parse_case(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--case wants ALPHA,BETA in degrees (e.g. 55,15), got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"--case angles must be finite degrees, got {text!r}")
    return a, b


def _parse_kinematics(text: str) -> list[str]:
    vals = [v.strip() for v in text.split(",")]
    bad = [v for v in vals if v not in ocp.KINEMATICS]
    if bad or not vals or len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"--kinematics wants one or both of {', '.join(ocp.KINEMATICS)} "
                                         f"(comma-separated, no repeats), got {text!r}")
    return vals


def _fmt(v, spec: str, none: str = "-") -> str:
    return none if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _energy_model(model, problem, kin: str, args, out: Path, tag: str, target) -> tuple[dict, ocp.Solution]:
    """One case under one attitude model: the paper-mesh levels, their check, the refined optimum."""
    print(f"  kinematics {kin!r}:")

    def progress(s):
        print(f"    n = {s.n:3d}: {s.status:15s} E = {s.energy_J / 1000:.4f} kJ, {s.iterations:4d} iterations, "
              f"solve {s.solve_time_s:.2f} s (+ build {s.build_time_s:.2f} s)", flush=True)

    levels = ocp.solve_mesh(model, problem, tuple(args.mesh), scheme=args.scheme, progress=progress, kinematics=kin)
    final = levels[-1]
    for s in levels:
        if np.all(np.isfinite(s.X)):
            s.save_npz(out / f"trajectory_{tag}_{kin}_{args.scheme}_n{s.n}.npz")
    if np.all(np.isfinite(final.X)):
        final.save_csv(out / f"trajectory_{tag}_{kin}_{args.scheme}_n{final.n}.csv")
    checks = _check_solution(model, final, problem) if final.converged else {}
    if checks:
        print(f"    check: ODE ({kin}) from the optimal input ends {checks['ode_end_position_error_m']:.3g} m off, "
              f"the physical flight {checks['physical']['end_position_error_m']:.3g} m off; energy (15) on a fine "
              f"grid {checks['energy_eq15_fine_J'] / 1000:.4f} kJ", flush=True)
    res = dict(kinematics=kin, energy_kJ=final.energy_J / 1000.0, n_collocation=final.n,
               solve_time_s=final.solve_time_s, converged=final.converged, status=final.status,
               difference_to_paper_percent=(100.0 * (final.energy_J / 1000.0 - target) / target
                                            if target and final.converged else None),
               levels=[s.summary() for s in levels], checks=checks, refined=None,
               motion=ocp.attitude_excursion(final.X) if np.all(np.isfinite(final.X)) else {})
    if args.refine:
        res["refined"], best = _refine_case(model, problem, levels, args, out, tag, target, kin)
        if best.converged:
            final = best
    return res, final


def _row(case: dict, kin: str) -> dict:
    """The side-by-side row of one case and model (the refined optimum when there is one)."""
    m = case["models"][kin]
    r = m["refined"] or m
    c = r.get("checks") or {}
    ph = c.get("physical") or {}
    mo = r.get("motion") or {}
    return dict(alpha_deg=case["alpha_deg"], beta_deg=case["beta_deg"], kinematics=kin,
                solution="refined" if m["refined"] else f"{m['n_collocation']} nodes",
                energy_kJ=r["energy_kJ"] if r["converged"] or r.get("status") == "not_within_tol" else None,
                paper_energy_kJ=case["paper_energy_kJ"],
                difference_to_paper_percent=r.get("difference_to_paper_percent"),
                status=r["status"], within_tol=r.get("within_tol"), max_segment_error=r.get("max_segment_error"),
                segments=r.get("segments"), solve_time_s=r.get("solve_time_s"),
                ode_end_position_error_m=c.get("ode_end_position_error_m"),
                physical_end_position_error_m=ph.get("end_position_error_m"),
                physical_end_attitude_error_deg=ph.get("end_attitude_error_deg"),
                flyable=c.get("flyable"),
                max_abs_roll_deg=mo.get("max_abs_roll_deg"), max_abs_pitch_deg=mo.get("max_abs_pitch_deg"),
                yaw_range_deg=mo.get("yaw_range_deg"),
                physical_motion=ph.get("motion"))


def _print_table(rows: list[dict]) -> None:
    print("\nsummary (refined optima; 'model ODE' = the input flown with the kinematics optimised, 'physical' = "
          "flown by the quaternion rigid body):")
    print(f"  {'case':>9} {'kinematics':>10} {'E kJ':>8} {'paper':>7} {'diff %':>7} {'seg':>4} {'max seg err':>11} "
          f"{'model ODE m':>11} {'physical m':>10} {'att deg':>8} {'|roll|':>6} {'|pitch|':>7} {'yaw range deg':>17} "
          f"{'solve s':>8}  status")
    for r in rows:
        yaw = r["yaw_range_deg"]
        print(f"  {r['alpha_deg']:>4g},{r['beta_deg']:<4g} {r['kinematics']:>10} {_fmt(r['energy_kJ'], '.5f'):>8} "
              f"{_fmt(r['paper_energy_kJ'], '.4f'):>7} {_fmt(r['difference_to_paper_percent'], '+.2f'):>7} "
              f"{_fmt(r['segments'], 'd'):>4} {_fmt(r['max_segment_error'], '.2g'):>11} "
              f"{_fmt(r['ode_end_position_error_m'], '.2g'):>11} {_fmt(r['physical_end_position_error_m'], '.3g'):>10} "
              f"{_fmt(r['physical_end_attitude_error_deg'], '.3g'):>8} {_fmt(r['max_abs_roll_deg'], '.1f'):>6} "
              f"{_fmt(r['max_abs_pitch_deg'], '.1f'):>7} "
              f"{(f'{yaw[0]:.0f}..{yaw[1]:.0f}' if yaw else '-'):>17} {_fmt(r['solve_time_s'], '.1f'):>8}  "
              f"{r['status']}{'' if r['flyable'] is None else (', flyable' if r['flyable'] else ', NOT flyable')}")


def energy(args) -> int:
    model = _model(args)
    out = _out_dir(args, "energy")
    p = model.p
    w_level = model.hover_speed_level()
    hover = dict(hover_speed_level_rad_s=w_level, hover_speed_paper_formula_rad_s=model.hover_speed_paper_formula(),
                 paper_hover_speed_rad_s=PAPER["hover_speed_rad_s"],
                 hover_power_per_motor_W=model.hover_energy(1.0, w_level) / 6.0,
                 hover_energy_15s_J=model.hover_energy(p.mission.duration, w_level),
                 boundary_speed_power_per_motor_W=model.hover_energy(1.0, p.mission.boundary_rotor_speed) / 6.0,
                 b=model.b.tolist(), K_E_V_s_rad=p.K_E, J_m=p.J_m, J_L=p.J_L, J_t=p.J_t,
                 c_f_N_per_rad2=p.c_f, c_tau_Nm_per_rad2=p.c_tau)
    print(f"convention: c_f, c_tau per ({p.coefficient_speed_unit})^2 -> c_f = {p.c_f:.5g} N/(rad/s)^2; level hover "
          f"{w_level:.2f} rad/s, {hover['hover_power_per_motor_W']:.2f} W per motor, 15 s hover "
          f"{hover['hover_energy_15s_J'] / 1000:.4f} kJ")
    results = []
    sols = {}
    for a_deg, b_deg in args.case:
        problem = ocp.OcpProblem.paper(model, math.radians(a_deg), math.radians(b_deg))
        target = PAPER["energy_kJ"].get((a_deg, b_deg))
        print(f"alpha = {a_deg:g} deg, beta = {b_deg:g} deg" + (f" (paper: {target} kJ)" if target else ""))
        tag = f"alpha{a_deg:+08.4f}_beta{b_deg:+08.4f}"
        case = dict(alpha_deg=a_deg, beta_deg=b_deg, paper_energy_kJ=target, models={})
        for kin in args.kinematics:
            case["models"][kin], sols[(a_deg, b_deg, kin)] = _energy_model(model, problem, kin, args, out, tag, target)
        results.append(case)
    rows = [_row(c, k) for c in results for k in args.kinematics]
    _print_table(rows)
    failed = [r for r in rows if r["status"] not in ("optimal", "acceptable", "not_within_tol")]
    for c in results:                # a paper-mesh level that failed is a failure too, even when refined after it
        for kin, m in c["models"].items():
            if not m["converged"] and m["refined"] is not None:
                failed.append(dict(alpha_deg=c["alpha_deg"], beta_deg=c["beta_deg"], kinematics=kin,
                                   status=f"{m['status']} (the {m['n_collocation']}-node paper-mesh level)"))
    unresolved = [r for r in rows if r["status"] == "not_within_tol"]
    for r in unresolved:
        print(f"NOTE ({r['alpha_deg']:g}, {r['beta_deg']:g}) deg, kinematics {r['kinematics']!r}: not resolvable at "
              f"--tol {args.tol:g}: the refinement kept a level with max segment error {r['max_segment_error']:.2g} "
              f"(energy.json: refined.stopped): its energy is reported, but it is not an optimum refined to the "
              f"tolerance; exit status 3")
    for r in failed:
        print(f"FAILED ({r['alpha_deg']:g}, {r['beta_deg']:g}) deg, kinematics {r['kinematics']!r}: {r['status']}")
    rep = dict(convention=p.coefficient_speed_unit, params_file=p.source, mesh=list(args.mesh),
               kinematics=list(args.kinematics),
               kinematics_doc=dict(paper="eq. (18) as printed: body rates integrated as Euler-angle rates",
                                   euler="ZYX Euler angles (R_B = Rz(psi) Ry(theta) Rx(phi)) driven by the body "
                                         "angular velocity: d(phi, theta, psi)/dt = T(phi, theta) omega_B",
                                   physical_check="every optimum is also flown open loop by the quaternion rigid "
                                                  "body (fasthex_ocp.fly_physical)"),
               flyable_threshold_m=FLYABLE_ENERGY_M,
               refine=dict(tol=args.tol, rounds=args.rounds, scheme="radau", transcription="multi-segment "
                           "Legendre-Gauss-Radau collocation, segments bisected until each segment's input, integrated "
                           "by DOP853 (the model's kinematics) from the segment's start state, ends within tol of the "
                           "collocated end state (scaled variables)") if args.refine else None,
               scheme=args.scheme, transcription={"lgl": "Legendre-Gauss-Lobatto", "lg": "Legendre-Gauss"}[args.scheme]
               + " pseudospectral collocation, CasADi + IPOPT (MUMPS)",
               hover=hover, summary=rows, cases=results,
               outcome="failed" if failed else ("not_within_tol" if unresolved else "ok"),
               machine=dict(cpus=os.cpu_count()))
    write_json(out / "energy.json", _clean(rep))
    if not args.no_plot:
        _plot_fig6_abc(out, sols)
    if failed:
        return 1
    return 3 if unresolved else 0


def _refine_case(model, problem, levels, args, out: Path, tag: str, target, kin: str = "paper"):
    """The refined solve of one case: adaptive Radau refinement started from the first converged level
    (the 20-node one: the guess with which the (0, 0) and (55, 15) refinements were measured)."""
    guess = next((s for s in levels if s.converged), None)
    print(f"    refine (radau, tol {args.tol:g}) from the {guess.n if guess else 'paper'}"
          f"{'-node solution' if guess else ' guess'}:", flush=True)
    t_start = time.perf_counter()

    def progress(s):
        print(f"      {s.mesh.segments:3d} segments x {s.degree} = {s.n:4d} points: {s.status:15s} "
              f"E = {s.energy_J / 1000:.5f} kJ, max segment error {s.max_segment_error:.2g}, {s.iterations:4d} "
              f"iterations, solve {s.solve_time_s:.1f} s (+ build {s.build_time_s:.1f} s)"
              + (f"\n        {s.message}" if s.message else ""), flush=True)

    rounds = ocp.refine(model, problem, guess, tol=args.tol, rounds=args.rounds, progress=progress, kinematics=kin)
    best = rounds[-1]
    within = best.converged and best.max_segment_error <= args.tol
    stopped = None
    if not within:
        if not best.converged:
            stopped = f"the solve ended {best.status}"
        elif getattr(rounds, "dropped", None) is not None:
            stopped = (f"max segment error {best.max_segment_error:.2g} > tol {args.tol:g}: the next level left this "
                       f"optimum ({rounds.dropped.message})")
        else:
            stopped = (f"max segment error {best.max_segment_error:.2g} > tol {args.tol:g} after {len(rounds) - 1} "
                       f"refinement(s) (--rounds {args.rounds})")
        print(f"      not refined to tol: {stopped}", flush=True)
    if np.all(np.isfinite(best.X)):
        best.save_npz(out / f"trajectory_{tag}_{kin}_radau_n{best.n}.npz")
        best.save_csv(out / f"trajectory_{tag}_{kin}_radau_n{best.n}.csv")
    checks = _check_solution(model, best, problem) if best.converged else {}
    if checks:
        ph = checks["physical"]
        print(f"      check: ODE ({kin}) ends {checks['ode_end_position_error_m']:.3g} m off; physical flight ends "
              f"{ph['end_position_error_m']:.3g} m, {ph['end_attitude_error_deg']:.3g} deg off; energy (15) on a fine "
              f"grid {checks['energy_eq15_fine_J'] / 1000:.5f} kJ", flush=True)
    X = best.X
    motion = ocp.attitude_excursion(X) if np.all(np.isfinite(X)) else {}
    rep = dict(kinematics=kin, energy_kJ=best.energy_J / 1000.0, converged=bool(best.converged and within),
               within_tol=bool(within), stopped=stopped,
               status=best.status if within or not best.converged else "not_within_tol", segments=best.mesh.segments,
               degree=best.degree, n_collocation=best.n, max_segment_error=best.max_segment_error,
               solve_time_s=sum(s.solve_time_s for s in rounds) + (rounds.dropped.solve_time_s
                                                                   if getattr(rounds, "dropped", None) else 0.0),
               build_time_s=sum(s.build_time_s for s in rounds),
               wall_time_s=time.perf_counter() - t_start,
               difference_to_paper_percent=(100.0 * (best.energy_J / 1000.0 - target) / target
                                            if target and best.converged else None),
               rounds=[s.summary() for s in rounds], checks=checks, motion=motion)
    return rep, best


def _plot_fig6_abc(out: Path, sols: dict):
    plt = _plt()
    styles = ["-", "--", ":", "-."]
    fig = plt.figure(figsize=(12, 8))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    axp = fig.add_subplot(2, 2, 2)
    axv = fig.add_subplot(2, 2, 4)
    axw = fig.add_subplot(2, 2, 3)
    colors = ["tab:red", "tab:green", "tab:blue"]
    for k, ((a, b, kin), s) in enumerate(sols.items()):
        if not np.all(np.isfinite(s.X)):
            continue
        ls = styles[k % len(styles)]
        tf = np.linspace(s.t0, s.tf, 1501)
        X, _ = s.at(tf)
        lab = rf"$\alpha$={a:g}$^\circ$, $\beta$={b:g}$^\circ$ ({kin}): {s.energy_J / 1000:.4f} kJ"
        ax3.plot(X[:, 0], X[:, 2], X[:, 4], "k" + ls, label=lab)
        for j, name in enumerate("xyz"):
            axp.plot(tf, X[:, 2 * j], ls, color=colors[j], label=f"{name} ({lab.split(':')[0]})" if k < 4 else None)
            axv.plot(tf, X[:, 2 * j + 1], ls, color=colors[j])
        axw.plot(tf, X[:, 12], ls, color="k", lw=1, label=lab.split(":")[0] + " w1")
        axw.plot(tf, X[:, 13], ls, color="0.6", lw=1, label=lab.split(":")[0] + " w2")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("(a) minimum-energy trajectories")
    ax3.legend(fontsize=7)
    axp.set_title("(b) position")
    axp.set_ylabel("[m]")
    axp.legend(fontsize=7, ncol=2)
    axv.set_title("(c) velocity")
    axv.set_ylabel("[m/s]")
    axv.set_xlabel("t [s]")
    axw.set_title("rotor speeds w1, w2")
    axw.set_ylabel("[rad/s]")
    axw.set_xlabel("t [s]")
    axw.legend(fontsize=7)
    for a_ in (axp, axv, axw):
        a_.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "fig6_abc.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------- sweep
def _key(alpha_deg: float) -> str:
    return f"{alpha_deg:+09.4f}"


def _worker_model(params_file, speed_unit) -> FastHex:
    """Start of a sweep worker process: exit with the parent (:func:`_exit_with_parent`), one BLAS
    thread, the model."""
    _exit_with_parent()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    return _load_model(params_file, speed_unit)


def _exit_with_parent() -> None:
    """In a worker: end this process when the sweep's parent is gone (killed with SIGKILL, say), instead
    of solving on as an orphan. A daemon thread polls the parent PID every second."""
    import threading

    parent = os.getppid()

    def watch():
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=watch, daemon=True).start()


def _sweep_worker(wid: int, chain: list, done: dict, params_file, speed_unit, n: int, beta_deg: float, out: str,
                  cold_mesh: tuple, scheme: str, kinematics: str, queue):
    """Walk ``chain`` (alpha in deg, ordered outward), warm-starting each solve from the last converged one."""
    try:
        model = _worker_model(params_file, speed_unit)
        traj = Path(out) / "trajectories"
        last = None
        for a in chain:
            k = _key(a)
            if k in done:
                rec = done[k]
                f = traj / f"alpha{k}.npz"
                if rec.get("converged") and f.is_file():
                    last = ocp.Solution.load_npz(f)
                continue
            problem = ocp.OcpProblem.paper(model, math.radians(a), math.radians(beta_deg))
            t0 = time.perf_counter()
            start, warm_from = "cold", None
            if last is not None:
                sol = _warm_solve(model, problem, n, last, scheme, kinematics)
                start, warm_from = "warm", math.degrees(last.alpha)
                if not sol.converged:              # try again from the paper's guess with mesh refinement
                    retry = _cold_solve(model, problem, n, cold_mesh, scheme, kinematics)
                    if retry.converged or not math.isfinite(sol.energy_J):
                        sol, start, warm_from = retry, "cold_retry", None
            else:
                sol = _cold_solve(model, problem, n, cold_mesh, scheme, kinematics)
            wall = time.perf_counter() - t0
            f = traj / f"alpha{k}.npz"
            if np.all(np.isfinite(sol.X)):
                _save_atomic(sol, f)
            rec = sol.summary()
            rec.update(alpha_deg=a, start=start, warm_from_deg=warm_from, worker=wid, wall_time_s=wall, **{"pass": 1},
                       file=str(f.relative_to(out)) if f.is_file() else None)
            queue.put(("result", rec))
            if sol.converged:
                last = sol
    except Exception as e:  # noqa: BLE001 (reported to the parent, which says so and exits non-zero)
        import traceback

        queue.put(("error", f"worker {wid}: {e!r}\n{traceback.format_exc()}"))
    queue.put(("done", wid))


#: The sweep's "radau" scheme: refinement tolerance (the energy command's default) and IPOPT's wall-time
#: limit per solve (a tumbling optimum can take minutes; a solve past the limit is "iteration_limit").
SWEEP_TOL = 1e-6
SWEEP_RADAU_IPOPT = {"max_wall_time": 900.0}


def _cold_solve(model, problem, n, cold_mesh, scheme, kinematics="paper"):
    """A solve from the paper's guess: node counts cold_mesh then n; "radau": refinement from the
    20-node Gauss solution."""
    if scheme == "radau":
        lg = ocp.solve_mesh(model, problem, (20,), scheme="lg", kinematics=kinematics)[-1]
        return ocp.refine(model, problem, lg if lg.converged else None, tol=SWEEP_TOL, ipopt=SWEEP_RADAU_IPOPT,
                          kinematics=kinematics)[-1]
    return ocp.solve_mesh(model, problem, tuple(m for m in cold_mesh if m < n) + (n,), scheme=scheme,
                          kinematics=kinematics)[-1]


def _warm_solve(model, problem, n, guess: ocp.Solution, scheme, kinematics="paper"):
    """A solve from a neighbouring optimum ("radau": refinement starting on the neighbour's mesh)."""
    if scheme == "radau":
        return ocp.refine(model, problem, guess, guess.mesh, tol=SWEEP_TOL,
                          ipopt={**SWEEP_RADAU_IPOPT, **ocp.WARM_IPOPT}, kinematics=kinematics)[-1]
    return ocp.solve(model, problem, n, guess, scheme=scheme, ipopt=ocp.WARM_IPOPT, kinematics=kinematics)


def _save_atomic(sol: ocp.Solution, f: Path) -> None:
    tmp = f.with_name(f".{f.stem}.tmp.npz")
    sol.save_npz(tmp)
    os.replace(tmp, f)


def _polish_worker(wid: int, chain: list, done: dict, polished: set, params_file, speed_unit, n: int, beta_deg: float,
                   out: str, scheme: str, kinematics: str, queue):
    """Second pass over ``chain`` (outward): re-solve each alpha warm-started from its mirror -alpha and from
    its (already polished) inner neighbour, and keep the lowest-energy converged solution. The problem is
    not convex: a chain of warm starts can stay on a family of local optima that the other side left."""
    try:
        model = _worker_model(params_file, speed_unit)
        traj = Path(out) / "trajectories"
        inner = None
        for a in chain:
            k = _key(a)
            f = traj / f"alpha{k}.npz"
            if k in polished or k not in done:
                inner = k
                continue
            t0 = time.perf_counter()
            rec = dict(done[k])
            best = ocp.Solution.load_npz(f) if f.is_file() else None
            if best is not None and not best.converged:
                best = None
            problem = ocp.OcpProblem.paper(model, math.radians(a), math.radians(beta_deg))
            tried, improved_from = [], None
            for src in ([_key(-a)] if _key(-a) != k else []) + ([inner] if inner else []):
                g = traj / f"alpha{src}.npz"
                if not g.is_file():
                    continue
                guess = ocp.Solution.load_npz(g)
                if not guess.converged:
                    continue
                sol = _warm_solve(model, problem, n, guess, scheme, kinematics)
                tried.append(dict(from_deg=guess_deg(src), status=sol.status,
                                  energy_kJ=sol.energy_J / 1000.0 if sol.converged else None,
                                  solve_time_s=sol.solve_time_s))
                if sol.converged and (best is None or sol.energy_J < best.energy_J - 1e-3):
                    best, improved_from = sol, guess_deg(src)
                    _save_atomic(sol, f)
                    rec.update(sol.summary())
                    rec.update(start="polish", warm_from_deg=improved_from)
            rec.update(alpha_deg=a, worker=wid, pass_=2, improved=improved_from is not None,
                       pass1_energy_kJ=done[k].get("energy_kJ"), polish_tries=tried,
                       polish_time_s=time.perf_counter() - t0, file=str(f.relative_to(out)) if f.is_file() else None)
            rec["pass"] = rec.pop("pass_")
            queue.put(("result", rec))
            inner = k
    except Exception as e:  # noqa: BLE001 (reported to the parent, which says so and exits non-zero)
        import traceback

        queue.put(("error", f"worker {wid}: {e!r}\n{traceback.format_exc()}"))
    queue.put(("done", wid))


def guess_deg(key: str) -> float:
    return float(key)


def _sweep_alphas(args, model) -> list[float]:
    a = np.arange(args.alpha_min, args.alpha_max + 1e-9, args.step_deg)
    extra = [math.degrees(model.alpha_case4()), math.degrees(model.alpha_case31())] if args.critical else []
    vals = sorted({round(float(v), 4) for v in list(a) + extra})
    return vals


def _read_jsonl(path: Path) -> dict:
    """The last record of every alpha in a sweep's JSON lines (a polish record supersedes its pass-1 one)."""
    done = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue                                 # a line cut by an interruption: redone
            done[_key(rec["alpha_deg"])] = rec
    return done


def _run_phase(label: str, target, worker_args: list, jsonl: Path, done: dict, n_total: int, n_before: int,
               out: Path) -> int:
    """Start one process per argument tuple, append every result the workers report to ``jsonl`` (one JSON
    line each, flushed), print progress. Returns 0, 1 on a worker error, 130 when interrupted."""
    import multiprocessing as mp

    import signal

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()

    def _terminated(signum, frame):     # kill PID / a CI timeout: the same clean stop as Ctrl-C
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _terminated)
    procs = [ctx.Process(target=target, args=tuple(a) + (queue,), daemon=True) for a in worker_args]
    for p_ in procs:
        p_.start()
    running, n_done, errors = len(procs), 0, []
    todo = n_total - n_before
    if jsonl.is_file() and jsonl.stat().st_size and not jsonl.read_bytes().endswith(b"\n"):
        with open(jsonl, "a") as fh:             # a line cut by an interruption stays alone on its line
            fh.write("\n")
    t_start = time.perf_counter()
    try:
        with open(jsonl, "a") as fh:
            while running:
                kind, payload = queue.get()
                if kind == "done":
                    running -= 1
                elif kind == "error":
                    errors.append(payload)
                    print(payload, file=sys.stderr)
                else:
                    fh.write(json.dumps(_clean(payload)) + "\n")
                    fh.flush()
                    old = done.get(_key(payload["alpha_deg"]), {})
                    done[_key(payload["alpha_deg"])] = payload
                    n_done += 1
                    el = time.perf_counter() - t_start
                    eta = el / n_done * (todo - n_done)
                    e = payload["energy_kJ"]
                    e = "None" if e is None else f"{e:.4f}"
                    if payload.get("pass") == 2:
                        e = (f"{old.get('energy_kJ') or float('nan'):.4f} -> {e}" if payload.get("improved")
                             else f"{e} (kept)")
                    print(f"[{label} {n_before + n_done:3d}/{n_total}] alpha = {payload['alpha_deg']:+9.4f} deg: "
                          f"{payload['status']:11s} E = {e} kJ ({payload['start']}, {payload['solve_time_s']:.2f} s, "
                          f"{payload['iterations']} it; elapsed {el:.0f} s, ~{eta:.0f} s to go)", flush=True)
    except KeyboardInterrupt:
        print(f"\ninterrupted: {n_done} new results are in {jsonl}; run again with --out {out} to resume",
              file=sys.stderr)
        for p_ in procs:
            p_.terminate()
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    for p_ in procs:
        p_.join()
    if errors:
        print(f"sweep: {len(errors)} worker error(s); finished points are kept, rerun with --out {out}",
              file=sys.stderr)
        return 1
    return 0


def _read_passes(path: Path) -> tuple[dict, set]:
    """(the pass-1 record of every alpha, the keys that have a polish record)."""
    first, polished = {}, set()
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            k = _key(rec["alpha_deg"])
            if rec.get("pass", 1) == 2:
                polished.add(k)
            else:
                first[k] = rec
    return first, polished


def sweep(args) -> int:
    model = _model(args)
    out = _out_dir(args, "sweep")
    (out / "trajectories").mkdir(exist_ok=True)
    jsonl = out / "sweep.jsonl"
    done = _read_jsonl(jsonl)
    other = sorted({r.get("kinematics", "paper") for r in done.values()} - {args.kinematics})
    if other:
        print(f"fasthex sweep: {out} holds a sweep with --kinematics {other[0]}, not {args.kinematics}: resume it with "
              f"--kinematics {other[0]} or give another --out", file=sys.stderr)
        return 2
    alphas = _sweep_alphas(args, model)
    todo = [a for a in alphas if _key(a) not in done]
    print(f"sweep: {len(alphas)} values of alpha in [{alphas[0]}, {alphas[-1]}] deg, beta = {args.beta_deg} deg, "
          f"n = {args.n}, {args.scheme}, kinematics {args.kinematics}; {len(alphas) - len(todo)} already done in "
          f"{out}, "
          f"{len(todo)} to go, "
          f"{args.workers} worker(s)")
    # chains walking outward from alpha = 0: worker 0 takes alpha >= 0, worker 1 alpha < 0
    pos = [a for a in alphas if a >= 0.0]
    neg = sorted([a for a in alphas if a < 0.0], reverse=True)
    chains = [pos, neg] if args.workers >= 2 else [pos + neg]
    t_start = time.perf_counter()
    common = (args.params, args.speed_unit, args.n, args.beta_deg, str(out))
    if todo:
        rc = _run_phase("sweep", _sweep_worker, [(i, ch, done) + common + ((20,), args.scheme, args.kinematics)
                                                 for i, ch in enumerate(chains)], jsonl, done, len(alphas),
                        len(alphas) - len(todo), out)
        if rc:
            return rc
    t_pass1 = time.perf_counter() - t_start
    if args.polish:
        _, polished = _read_passes(jsonl)
        left = [a for a in alphas if _key(a) not in polished]
        if left:
            print(f"polish: {len(left)} values of alpha re-solved from their mirror -alpha and inner neighbour")
            rc = _run_phase("polish", _polish_worker, [(i, ch, done, polished) + common + (args.scheme, args.kinematics)
                                                       for i, ch in enumerate(chains)], jsonl, done, len(alphas),
                            len(alphas) - len(left), out)
            if rc:
                return rc
    wall = time.perf_counter() - t_start
    first, _ = _read_passes(jsonl)
    checks = _check_sweep(out, alphas, done, args) if args.check else {}
    rep = _sweep_summary(model, alphas, done, args, checks)
    rep["figures_pass1"] = _sweep_summary(model, alphas, first, args)["figures"]
    rep.update(wall_time_s_this_run=wall, wall_time_s_pass1_this_run=t_pass1,
               wall_time_s_pass1_solves_sum=sum(r.get("wall_time_s", 0.0) for r in first.values()),
               wall_time_s_polish_sum=sum(r.get("polish_time_s", 0.0) for r in done.values()),
               workers=args.workers, output=str(out))
    write_json(out / "sweep.json", _clean(rep))
    s = rep["figures"]
    print(f"minimum {s['min_energy_kJ']:.4f} kJ at alpha = {s['min_alpha_deg']:g} deg (paper 1.6495 kJ at 0); "
          f"mean |dE| per 1 deg step {s['mean_abs_step_J_per_deg']:.1f} J (paper 70.5); E(3.4785 deg) = "
          f"{s['case4_energy_kJ']} kJ (paper 1.7191); alpha = -86.5215 deg: {s['case31_status']}"
          f"{'' if s['case31_energy_kJ'] is None else ', %.4f kJ' % s['case31_energy_kJ']}")
    if checks:
        fl = s["flyable"]
        print(f"open-loop check: {s['n_flyable']} of {s['n_checked']} optima end within {FLYABLE_M} m of the target "
              f"flown with the {args.kinematics!r} kinematics they were optimised with, {s['n_flyable_physical']} "
              f"flown "
              f"by the physical (quaternion) rigid body"
              + (f"; on those: minimum {fl['min_energy_kJ']:.4f} kJ at {fl['min_alpha_deg']:g} deg, mean |dE| per "
                 f"1 deg step {fl['mean_abs_step_J_per_deg']} J over {fl['n_steps']} steps" if s["n_flyable"] else ""))
    if not args.no_plot:
        _plot_sweep(out, alphas, done, model, first, args.step_deg)
    return 0


#: An optimum counts as flyable when its input, integrated open loop (DOP853) for the whole flight, ends
#: within this distance of the target (about 1 % of the 11.7 m flight).
FLYABLE_M = 0.1


def _check_one(job):
    """Worker: integrate one sweep optimum's input with the model's kinematics and fly it with the physical
    (quaternion) rigid body; (key, check dict)."""
    key, file, params_file, speed_unit = job
    model = _load_model(params_file, speed_unit)
    sol = ocp.Solution.load_npz(file)
    problem = ocp.OcpProblem.paper(model, sol.alpha, sol.beta)
    xf = problem.xf
    t0 = time.perf_counter()
    try:
        _, (end,) = ocp.simulate(model, sol, [sol.tf])
        err = float(np.linalg.norm(end[[0, 2, 4]] - xf[[0, 2, 4]]))
    except RuntimeError as e:          # the integration itself failed (blew up): not flyable
        err = float("inf")
        print(f"  alpha = {key}: {e}", flush=True)
    phys = ocp.fly_physical(model, sol, problem)
    tf = np.linspace(sol.t0, sol.tf, 30001)
    X, U = sol.at(tf)
    return key, dict(ode_end_position_error_m=err, physical_end_position_error_m=phys["end_position_error_m"],
                     physical_end_attitude_error_deg=phys["end_attitude_error_deg"],
                     energy_eq15_fine_kJ=model.energy(tf, X[:, 12:], U) / 1000.0,
                     check_time_s=time.perf_counter() - t0)


def _check_sweep(out: Path, alphas, done, args) -> dict:
    """Fly every converged optimum open loop (resumable: checks.jsonl, one line per optimum and file)."""
    from multiprocessing import get_context

    path = out / "checks.jsonl"
    checks = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue                 # a line cut by an interruption
            checks[(r["key"], r["file"], r["energy_kJ"])] = r
    jobs, have = [], {}
    for a in alphas:
        r = done.get(_key(a))
        if not (r and r.get("converged") and r.get("file")):
            continue
        ident = (_key(a), r["file"], r["energy_kJ"])
        if ident in checks and "physical_end_position_error_m" in checks[ident]:
            have[_key(a)] = checks[ident]
        else:
            jobs.append((_key(a), str(out / r["file"]), args.params, args.speed_unit))
    if jobs:
        print(f"open-loop check: {len(jobs)} optima to integrate ({len(have)} already checked)", flush=True)
        t0 = time.perf_counter()
        with get_context("spawn").Pool(args.workers) as pool, path.open("a") as f:
            for i, (key, c) in enumerate(pool.imap_unordered(_check_one, jobs), 1):
                r = done[key]
                rec = dict(key=key, file=r["file"], energy_kJ=r["energy_kJ"], alpha_deg=r["alpha_deg"], **c)
                f.write(json.dumps(_clean(rec)) + "\n")
                f.flush()
                have[key] = rec
                if i % 10 == 0 or i == len(jobs):
                    print(f"  checked {i}/{len(jobs)} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return have


def _sweep_summary(model, alphas, done, args, checks=None) -> dict:
    rows = [done[_key(a)] for a in alphas if _key(a) in done]
    conv = [r for r in rows if r.get("converged")]
    ints = sorted([r for r in conv if abs(r["alpha_deg"] - round(r["alpha_deg"])) < 1e-9], key=lambda r: r["alpha_deg"])
    fig = {}
    if conv:
        best = min(conv, key=lambda r: r["energy_kJ"])
        fig.update(min_energy_kJ=best["energy_kJ"], min_alpha_deg=best["alpha_deg"])
    steps = [abs(b["energy_kJ"] - a["energy_kJ"]) * 1000.0 for a, b in zip(ints, ints[1:])
             if abs(b["alpha_deg"] - a["alpha_deg"] - args.step_deg) < 1e-9]
    fig["mean_abs_step_J_per_deg"] = float(np.mean(steps)) / args.step_deg if steps else None
    fig["median_abs_step_J_per_deg"] = float(np.median(steps)) / args.step_deg if steps else None
    e0 = next((r["energy_kJ"] for r in ints if r["alpha_deg"] == 0.0), None)
    if e0 is not None:
        slopes = [(r["energy_kJ"] - e0) * 1000.0 / abs(r["alpha_deg"]) for r in ints if r["alpha_deg"] != 0.0]
        fig["mean_secant_from_0_J_per_deg"] = float(np.mean(slopes)) if slopes else None
        fig["range_J_per_deg"] = ((max(r["energy_kJ"] for r in ints) - e0) * 1000.0
                                  / max(abs(r["alpha_deg"]) for r in ints))
    k4, k31 = _key(round(math.degrees(model.alpha_case4()), 4)), _key(round(math.degrees(model.alpha_case31()), 4))
    r4, r31 = done.get(k4), done.get(k31)
    fig["case4_energy_kJ"] = r4["energy_kJ"] if r4 and r4.get("converged") else None
    fig["case4_status"] = r4["status"] if r4 else "not run"
    fig["case31_status"] = r31["status"] if r31 else "not run"
    fig["case31_energy_kJ"] = r31["energy_kJ"] if r31 and r31.get("converged") else None
    near = [r for r in rows if -88.0 <= r["alpha_deg"] <= -85.0]
    fig["near_case31"] = [dict(alpha_deg=r["alpha_deg"], status=r["status"], energy_kJ=r["energy_kJ"]) for r in near]
    # symmetry: E(alpha) vs E(-alpha)
    sym = [(r["alpha_deg"], r["energy_kJ"], done[_key(-r["alpha_deg"])]["energy_kJ"]) for r in ints
           if r["alpha_deg"] > 0 and _key(-r["alpha_deg"]) in done and done[_key(-r["alpha_deg"])].get("converged")]
    if sym:
        d = np.array([abs(a - b) / min(a, b) for _, a, b in sym])
        fig["symmetry_max_relative_difference"] = float(d.max())
        fig["symmetry_median_relative_difference"] = float(np.median(d))
    if checks:
        for r in rows:
            c = checks.get(_key(r["alpha_deg"]))
            if c:
                r.update(ode_end_position_error_m=c["ode_end_position_error_m"],
                         physical_end_position_error_m=c.get("physical_end_position_error_m"),
                         energy_eq15_fine_kJ=c["energy_eq15_fine_kJ"])
        fly = {r["alpha_deg"]: r for r in conv if r.get("ode_end_position_error_m", math.inf) <= FLYABLE_M}
        fly_phys = [r["alpha_deg"] for r in conv
                    if (r.get("physical_end_position_error_m") if r.get("physical_end_position_error_m") is not None
                        else math.inf) <= FLYABLE_M]
        fint = sorted((r for r in fly.values() if abs(r["alpha_deg"] - round(r["alpha_deg"])) < 1e-9),
                      key=lambda r: r["alpha_deg"])
        fsteps = [abs(b["energy_kJ"] - a["energy_kJ"]) * 1000.0 for a, b in zip(fint, fint[1:])
                  if abs(b["alpha_deg"] - a["alpha_deg"] - args.step_deg) < 1e-9]
        fbest = min(fly.values(), key=lambda r: r["energy_kJ"]) if fly else None
        fig.update(n_checked=len(checks), n_flyable=len(fly), n_flyable_physical=len(fly_phys),
                   flyable_physical_alpha_deg=sorted(fly_phys), flyable_threshold_m=FLYABLE_M,
                   flyable=dict(min_energy_kJ=fbest["energy_kJ"] if fbest else None,
                                min_alpha_deg=fbest["alpha_deg"] if fbest else None,
                                mean_abs_step_J_per_deg=float(np.mean(fsteps)) / args.step_deg if fsteps else None,
                                n_steps=len(fsteps),
                                alpha_deg=sorted(fly)))
    times = [r["solve_time_s"] for r in rows]
    fig.update(n_points=len(alphas), n_done=len(rows), n_converged=len(conv),
               not_converged=[dict(alpha_deg=r["alpha_deg"], status=r["status"])
                              for r in rows if not r.get("converged")],
               solve_time_s_median=float(np.median(times)) if times else None,
               solve_time_s_max=float(np.max(times)) if times else None)
    return dict(n_collocation=args.n if args.scheme != "radau" else "adaptive", scheme=args.scheme,
                kinematics=args.kinematics,
                beta_deg=args.beta_deg, step_deg=args.step_deg,
                convention=model.p.coefficient_speed_unit,
                paper=dict(min_energy_kJ=PAPER["sweep_min_kJ"], min_alpha_deg=0.0, J_per_deg=PAPER["sweep_J_per_deg"],
                           case4_energy_kJ=PAPER["sweep_case4_kJ"], case31="no feasible solution (iteration limit)"),
                figures=fig, points=rows)


def _plot_sweep(out: Path, alphas, done, model, first=None, step: float = 1.0):
    plt = _plt()
    rows = [done[_key(a)] for a in alphas if _key(a) in done]
    ok = [r for r in rows if r.get("converged")]
    bad = [r for r in rows if not r.get("converged")]
    fig, ax = plt.subplots(figsize=(9, 5))
    if first:
        f1 = [first[_key(a)] for a in alphas if _key(a) in first and first[_key(a)].get("converged")]
        ax.plot([r["alpha_deg"] for r in f1], [r["energy_kJ"] for r in f1], ".", color="0.65", ms=4,
                label="first pass (warm starts outward from 0)")
    # the line joins neighbours only (a partial sweep or the critical angles leave gaps)
    xs, ys = [], []
    for r in ok:
        if xs and r["alpha_deg"] - xs[-1] > 1.5 * step:
            xs.append(np.nan)
            ys.append(np.nan)
        xs.append(r["alpha_deg"])
        ys.append(r["energy_kJ"])
    ax.plot(xs, ys, "k.-", lw=1, ms=4, label="converged (best)")
    if bad:
        ax.plot([r["alpha_deg"] for r in bad], [0.0] * len(bad), "rx", label="no solution (status in sweep.json)")
    if ok:                                   # keep the curve readable: mark points far above it at the top
        e = np.array([r["energy_kJ"] for r in ok])
        top = min(e.max(), 4.0 * float(np.median(e))) * 1.05
        ax.set_ylim(0.0, top)
        for r in ok:
            if r["energy_kJ"] > top:
                ax.annotate(f"{r['energy_kJ']:.1f} kJ at {r['alpha_deg']:g} deg", (r["alpha_deg"], top),
                            xytext=(5, -12), textcoords="offset points", fontsize=7, color="tab:red",
                            arrowprops=dict(arrowstyle="->", color="tab:red"))
    for a, lab in ((math.degrees(model.alpha_case4()), "case 4"), (math.degrees(model.alpha_case31()), "case 3.1")):
        ax.axvline(a, color="0.6", ls="--", lw=0.8)
        ax.text(a, ax.get_ylim()[1], lab, fontsize=7, va="top")
    ax.set_xlabel(r"$\alpha$ [deg]  ($\beta$ = 0)")
    ax.set_ylabel(r"$\mathcal{E}_r$ [kJ]")
    ax.set_title("(d) minimum energy over the tilt angle")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig6_d.png", dpi=120)
    plt.close(fig)
    print(f"wrote {out / 'fig6_d.png'}")
    # (e) ten of the optimal trajectories
    fig = plt.figure(figsize=(8, 6))
    ax3 = fig.add_subplot(projection="3d")
    have = [r for r in ok if r.get("file") and abs(r["alpha_deg"] - round(r["alpha_deg"])) < 1e-9]
    picks = [have[int(i)] for i in np.unique(np.linspace(0, len(have) - 1, 10).round())] if have else []
    cmap = plt.get_cmap("viridis")
    for i, r in enumerate(picks):
        a = r["alpha_deg"]
        s = ocp.Solution.load_npz(out / r["file"])
        tf = np.linspace(s.t0, s.tf, 600)
        X, _ = s.at(tf)
        ax3.plot(X[:, 0], X[:, 2], X[:, 4], color=cmap(i / 9), lw=1, label=rf"$\alpha$={a:g}$^\circ$")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("(e) ten optimal trajectories")
    ax3.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig6_e.png", dpi=120)
    plt.close(fig)
    print(f"wrote {out / 'fig6_e.png'}")


# ---------------------------------------------------------------------------------- CLI
def _mesh(text: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--mesh wants node counts like 20,40,60, got {text!r}") from None
    if not vals or any(v < 3 for v in vals):
        raise argparse.ArgumentTypeError(f"--mesh node counts must be >= 3, got {text!r}")
    return vals


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fasthex", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="{singularities,energy,sweep}")

    def common(p):
        p.add_argument("--out", type=Path, help="output directory (default bags/fasthex/<subcommand>_<date-time>/)")
        p.add_argument("--params", type=Path, help="FAST-Hex parameter file (default params/fasthex/fasthex.yaml)")
        p.add_argument("--speed-unit", choices=("rad/s", "rev/s"),
                       help="unit convention of c_f, c_tau (overrides the file's coefficient_speed_unit)")
        p.add_argument("--no-plot", action="store_true", help="skip the PNG plots")

    s = sub.add_parser("singularities", help="rank, underactuation degree and det F(alpha, beta); Fig. 3",
                       description="Rank and delta_A of F(alpha, beta) at the four singular cases of section II-B, the "
                       "critical angles, and delta_A / det F over alpha in [-90, 90] deg with beta = 0 (Fig. 3). "
                       "Writes singularities.json and fig3_underactuation.png.")
    common(s)
    s.add_argument("--step-deg", type=_finite, default=0.05, help="alpha grid step for Fig. 3, deg (default 0.05)")
    e = sub.add_parser("energy", help="minimum-energy trajectories (problem 19) with mesh refinement; Fig. 6 (a)-(c)",
                       description="Solve problem (19) for each --case and each --kinematics with mesh refinement "
                       "(--mesh), then the adaptive Radau refinement; check every optimum by integrating its input "
                       "(the model's kinematics, and the physical quaternion rigid body); write energy.json "
                       "(a side-by-side 'summary'), trajectories (NPZ per level, CSV of the finest) and fig6_abc.png. "
                       "Exit status: 0 every refinement within --tol; 3 every solve converged but some refinement "
                       "ended outside --tol (said as NOTE in the output, energy.json outcome 'not_within_tol'); 1 a "
                       "solve failed; 2 bad input.")
    common(e)
    e.add_argument("--case", type=_parse_case, action="append",
                   help="ALPHA,BETA in deg (repeatable; default: 0,0 and 55,15, the paper's two cases)")
    e.add_argument("--mesh", type=_mesh, default=[20, 40, 60],
                   help="node counts of the mesh refinement (default 20,40,60)")
    e.add_argument("--scheme", choices=("lg", "lgl"), default="lg",
                   help="collocation of the --mesh levels: lg = Legendre-Gauss nodes (default), lgl = "
                   "Legendre-Gauss-Lobatto")
    e.add_argument("--no-refine", dest="refine", action="store_false",
                   help="skip the converged solve (adaptive multi-segment Radau refinement from the first level)")
    e.add_argument("--tol", type=_finite, default=1e-6,
                   help="refinement tolerance: every segment's ODE end-state error, scaled (default 1e-6)")
    e.add_argument("--rounds", type=int, default=6, help="at most this many refinements (default 6)")
    e.add_argument("--kinematics", type=_parse_kinematics, default=list(ocp.KINEMATICS),
                   help="attitude model(s) to optimise, comma-separated: paper = eq. (18) as printed (body rates "
                   "integrated as Euler-angle rates), euler = ZYX Euler angles driven by the body rates (physically "
                   "consistent). Default paper,euler: both, side by side. Every optimum is also flown by the "
                   "physical (quaternion) rigid body")

    w = sub.add_parser("sweep", help="minimum energy over alpha, beta = 0; Fig. 6 (d)-(e); resumable",
                       description="Problem (19) for alpha from --alpha-min to --alpha-max in --step-deg steps (plus "
                       "the critical angles 3.4785 and -86.5215 deg), beta = --beta-deg, on --n nodes; two worker "
                       "processes walk outward from alpha = 0, each solve warm-started from its neighbour. One JSON "
                       "line per finished solve in sweep.jsonl: rerun with the same --out to resume.")
    common(w)
    w.add_argument("--n", type=int, default=40, help="collocation nodes per solve (default 40, as the paper)")
    w.add_argument("--step-deg", type=_finite, default=1.0, help="alpha step, deg (default 1)")
    w.add_argument("--alpha-min", type=_finite, default=-89.0, help="deg (default -89)")
    w.add_argument("--alpha-max", type=_finite, default=89.0, help="deg (default 89)")
    w.add_argument("--beta-deg", type=_finite, default=0.0, help="deg (default 0)")
    w.add_argument("--no-critical", dest="critical", action="store_false",
                   help="do not add the critical angles of cases 4 and 3.1")
    w.add_argument("--scheme", choices=ocp.SCHEMES, default="lg",
                   help="collocation: lg = Legendre-Gauss nodes (default, on --n nodes as the paper), lgl = "
                   "Legendre-Gauss-Lobatto, radau = adaptive multi-segment Radau refined to every segment's ODE "
                   f"error <= {SWEEP_TOL:g} (--n ignored; minutes per tumbling optimum)")
    w.add_argument("--kinematics", choices=ocp.KINEMATICS, default="paper",
                   help="attitude model: paper = eq. (18) as printed (default, the paper's Fig. 6 (d)), euler = ZYX "
                   "Euler angles driven by the body rates; the open-loop check flies every optimum with both the "
                   "model's kinematics and the physical (quaternion) rigid body. A resumed --out must use the same")
    w.add_argument("--workers", type=int, default=2, choices=(1, 2), help="worker processes (default 2)")
    w.add_argument("--no-check", dest="check", action="store_false",
                   help=f"skip flying every optimum open loop (DOP853; flyable = ends within {FLYABLE_M} m of the "
                   "target; resumable in checks.jsonl)")
    w.add_argument("--no-polish", dest="polish", action="store_false",
                   help="skip the second pass (re-solve each alpha from its mirror and inner neighbour, keep the best)")
    w.add_argument("--resume", action="store_true",
                   help="(the default behaviour with an existing --out; accepted for clarity)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.cmd == "energy" and not args.case:
        args.case = [(0.0, 0.0), (55.0, 15.0)]
    if args.cmd == "sweep":
        if args.resume and not args.out:
            ap.error("--resume needs --out DIR (the directory of the run to resume)")
        if not args.alpha_min <= args.alpha_max:
            ap.error(f"--alpha-min ({args.alpha_min}) must not exceed --alpha-max ({args.alpha_max})")
        if args.step_deg <= 0:
            ap.error("--step-deg must be positive")
        if args.n < 3:
            ap.error("--n must be >= 3")
    if args.cmd == "energy" and not (args.tol > 0 and args.rounds >= 0):
        ap.error("--tol must be positive and --rounds >= 0")
    if args.cmd == "singularities" and args.step_deg <= 0:
        ap.error("--step-deg must be positive")
    try:
        return {"singularities": singularities, "energy": energy, "sweep": sweep}[args.cmd](args)
    except TiltrotorError as e:
        print(f"fasthex {args.cmd}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
