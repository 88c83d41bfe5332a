"""FAST-Hex singularities (scripts/fasthex.sh singularities): where the allocation loses rank over the tilt
angles, against the paper's special cases."""

from __future__ import annotations

import math

import numpy as np

from tiltrotor_ros.runtime.output import write_json
from tiltrotor_ros.studies.fasthex.common import PAPER, clean, model_of, out_dir, plt_agg


# ---------------------------------------------------------------------------------- singularities
def singularities(args) -> int:
    """``fasthex singularities``: rank and delta_A of F at the singular cases of section II-B, the critical angles, and
    delta_A, det F over alpha with beta = 0 (Fig. 3); writes singularities.json and fig3_underactuation.png. Exit
    status 0 when every rank agrees with the paper's, 1 otherwise."""
    model = model_of(args)
    out = out_dir(args, "singularities")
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
    m17 = model_of(args, drag_coefficient=1.7e-2 * model.p.thrust_coefficient, drag_to_thrust_printed=1.7e-2)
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
    write_json(out / "singularities.json", clean(rep))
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
    plt = plt_agg()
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
