"""FAST-Hex minimum-energy trajectories of the paper's cases (scripts/fasthex.sh energy): solve, refine,
check open loop, table and figure 6 a-c."""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.runtime.output import write_json
from tiltrotor_ros.studies.fasthex import ocp
from tiltrotor_ros.studies.fasthex.common import PAPER, clean, model_of, out_dir, plt_agg
from tiltrotor_ros.studies.fasthex.model import FastHex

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


def parse_case(text: str) -> tuple[float, float]:
    """``--case`` ALPHA,BETA (deg) as a pair of floats; argparse.ArgumentTypeError unless two finite numbers."""
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--case wants ALPHA,BETA in degrees (e.g. 55,15), got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"--case angles must be finite degrees, got {text!r}")
    return a, b


def parse_kinematics(text: str) -> list[str]:
    """``--kinematics`` as a list of attitude models (comma-separated, each in ocp.KINEMATICS, no repeats);
    argparse.ArgumentTypeError otherwise."""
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
    """``fasthex energy``: problem (19) for each --case and --kinematics on the --mesh levels, refined (unless
    --no-refine) and checked open loop; writes energy.json, the trajectories and fig6_abc.png. Exit status 0 every
    refinement within --tol, 3 some ended outside it, 1 a solve failed."""
    model = model_of(args)
    out = out_dir(args, "energy")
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
    write_json(out / "energy.json", clean(rep))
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
    plt = plt_agg()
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
