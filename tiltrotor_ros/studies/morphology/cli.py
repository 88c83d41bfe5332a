"""Morphology design tool (OMAV paper section 3): scripts/morphology.sh evaluate|optimize|sweep|compare.

    evaluate  [--n 6] [--arm-length 0.3] [--theta-deg ...] [--beta-deg ...] [--c-f] [--w-min] [--w-max]
              [--hover-mass KG] [--align-arms] [--step 0.1]          metrics, envelopes, hover sphere
    optimize  --cost 13|14 [--seed 0] [--starts 8] [--step 0.25]     the paper's optimisation
    sweep     [--beta-max-deg 90] [--points 46]                     metrics over beta * [1,-1,1,-1,1,-1] (Fig. 3)
    compare   [--c-tilt-deg 35]                                     Table 2 and Table 3: tiltrotors a) b),
                                                                   fixed-rotor c) tilt-hex, d) omnidirectional

Every subcommand writes DIR/<subcommand>.json and PNG plots (default DIR bags/morphology/<subcommand>_<date-time>/).
Rotor groups: one thruster per arm of c_f w^2 (default 3.86e-4 N/(rad/s)^2 and w_max 250 rad/s: 24.125 N,
so that a hexacopter's f_max along z_B is Table 2's 144.7 N), drag moment 0.0389 m times thrust,
alternating spin. Conventions (pseudo-inverse envelopes, direction grid, volume, mass model): see
tiltrotor_ros/studies/morphology/model.py.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.runtime.output import write_json
from tiltrotor_ros.studies.morphology.model import FixedRotorDesign, Morphology, directions, metrics
from tiltrotor_ros.studies.morphology.optimize import OCTA, fixed_designs, is_octahedron, optimize

ROOT = Path(__file__).resolve().parents[3]
#: Table 2 of the paper, for the comparison
TABLE2 = {"a": {"f_min_N": 72.4, "f_max_N": 144.7, "f_vol_N3": 3.5e6, "tau_min_Nm": 26.5, "tau_max_Nm": 68.4,
                "tau_vol_Nm3": 2.1e5, "eta_f_hover_min": 0.75, "eta_f_hover_max": 1.0, "mass_kg": 4.0,
                "inertia_kgm2": [0.0725, 0.0725, 0.1439]},
          "b": {"f_min_N": 96.5, "f_max_N": 118.2, "f_vol_N3": 4.2e6, "tau_min_Nm": 28.7, "tau_max_Nm": 44.0,
                "tau_vol_Nm3": 1.7e5, "eta_f_hover_min": 0.82, "eta_f_hover_max": 1.0, "mass_kg": 4.0,
                "inertia_kgm2": [0.0959, 0.0959, 0.0972]}}
#: Table 3 (relative to tiltrotor a): inertia {m, Ixx, Iyy, Izz}, force/torque {min, max, vol}, eta_f {min, max}
TABLE3 = {"b": {"inertia": [1.0, 1.33, 1.33, 0.67], "force": [1.33, 0.81, 1.20], "torque": [1.14, 0.66, 0.95],
                "eta_f": [1.09, 1.0]},
          "c": {"inertia": [0.77, 0.99, 0.99, 0.99], "force": [0, 0.81, 0.01], "torque": [0.21, 0.17, 0.01],
                "eta_f": [1.08, 0.97]},
          "d": {"inertia": [0.77, 1.32, 1.32, 0.67], "force": [0.67, 0.58, 0.26], "torque": [0.31, 0.53, 0.17],
                "eta_f": [0.7, 1.0]}}


def _out(args, sub) -> Path:
    out = args.out or ROOT / "bags" / "morphology" / f"{sub}_{datetime.datetime.now():%Y%m%d-%H%M%S}"
    out.mkdir(parents=True, exist_ok=True)
    return out


def _angles(values, n, name):
    if values is None:
        return np.zeros(n)
    if len(values) == 1:
        return np.full(n, np.deg2rad(values[0]))
    if len(values) != n:
        raise ValueError(f"--{name}-deg: give one value or {n} (one per arm), got {len(values)}")
    return np.deg2rad(values)


def _morph(args, theta=None, beta=None, arm_length=None) -> Morphology:
    return Morphology(args.n, arm_length=arm_length or args.arm_length,
                      theta=_angles(args.theta_deg, args.n, "theta") if theta is None else theta,
                      beta=_angles(args.beta_deg, args.n, "beta") if beta is None else beta,
                      c_f=args.c_f, w_min=args.w_min, w_max=args.w_max)


def arm_frame(m: Morphology) -> np.ndarray:
    """The rotation that puts arms 1, 2, 3 on x_B, y_B, z_B when they are orthogonal (octahedron), as the
    paper's Fig. 4 b) shows design b); identity otherwise."""
    P = m.arm_rotations()[:3, :, 0]
    return P if m.n >= 3 and np.allclose(P @ P.T, np.eye(3), atol=1e-6) else np.eye(3)


# ---------------------------------------------------------------------------------------------- plots
def plot_design(path: Path, design, title: str, R0=None, hover_mass=None, step=0.1):
    """Write the PNG ``path`` of ``design``: its force envelope (N) coloured by eta_f, its torque envelope (N m) holding
    ``hover_mass`` (kg; default the design's mass) along z_B, and eta_f over the hover directions; on the direction
    grid of ``step``, in the body axes rotated by ``R0``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = directions(step)
    m = design.mass if hover_mass is None else hover_mass
    rf = design.force_envelope(d, R0)
    rt = design.torque_envelope(d, np.array([0, 0, m * design.gravity]), R0)
    eta = design.eta_f_hover(d, R0)
    fig = plt.figure(figsize=(14, 4.6))
    for k, (pts, c, lab) in enumerate(((d * rf[:, None], eta, "force envelope [N]"),
                                       (d * rt[:, None], None, "torque envelope at z_B hover [N m]"),
                                       (d, eta, "hover directions: eta_f"))):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=rt / max(rt.max(), 1e-9) if c is None else c, s=2,
                        cmap="viridis", vmin=0, vmax=1)
        ax.set_title(lab, fontsize=9)
        ax.set_xlabel("x_B")
        ax.set_ylabel("y_B")
        ax.set_zlabel("z_B")
        lim = np.abs(pts).max() or 1.0
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(-lim, lim)
        fig.colorbar(sc, ax=ax, shrink=0.6, label="eta_f" if c is not None else "|tau| / tau_max")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------- subcommands
def cmd_evaluate(args) -> int:
    """``evaluate``: the metrics of one morphology; writes evaluate.json and evaluate.png, prints the figures; 0."""
    m = _morph(args)
    R0 = arm_frame(m) if args.align_arms else None
    res = metrics(m, directions(args.step), R0=R0, hover_mass=args.hover_mass)
    out = _out(args, "evaluate")
    write_json(out / "evaluate.json", res)
    plot_design(out / "evaluate.png", m, f"n = {m.n}, L = {m.arm_length} m", R0, args.hover_mass, args.step)
    _print(res)
    return 0


def _print(res):
    keys = ("f_min_N", "f_max_N", "f_mean_N", "f_vol_N3", "tau_min_Nm", "tau_max_Nm", "tau_vol_Nm3",
            "eta_f_hover_min", "eta_f_hover_max", "mass_kg", "inertia_kgm2")
    for k in keys:
        v = res[k]
        print(f"  {k:16s} " + (", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else f"{v:.4g}"))


def cmd_optimize(args) -> int:
    """``optimize``: minimise cost (13) or (14) over theta and beta from --starts starts; writes optimize.json (the
    optimum's metrics, arm directions, whether they form an octahedron) and optimize.png; 0."""
    n, L = args.n, args.arm_length
    t0 = time.monotonic()
    print(f"optimising cost ({args.cost}) over theta, beta ({2 * n} variables) from {args.starts} starts", flush=True)
    x, cost, costs, evals = optimize(args.cost, n, L, args.c_f, args.w_min, args.w_max, args.starts, args.seed,
                                     args.step)
    m = Morphology(n, arm_length=L, theta=x[:n], beta=x[n:], c_f=args.c_f, w_min=args.w_min, w_max=args.w_max)
    res = metrics(m, directions(0.1))
    P = m.arm_rotations()[:, :, 0]
    res |= {"cost": args.cost, "cost_value": cost, "cost_of_each_start": costs, "evaluations": evals,
            "wall_time_s": time.monotonic() - t0,
            "arm_directions": P.tolist(),
            "arm_direction_dot_products": np.round(P @ P.T, 4).tolist(),
            "octahedron": is_octahedron(P)}
    out = _out(args, "optimize")
    write_json(out / "optimize.json", res)
    plot_design(out / "optimize.png", m, f"optimum of cost ({args.cost})")
    print(f"optimum (cost {res['cost_value']:.3f}, {res['evaluations']} evaluations, {res['wall_time_s']:.0f} s):")
    print("  theta_deg " + ", ".join(f"{v:.2f}" for v in res["theta_deg"]))
    print("  beta_deg  " + ", ".join(f"{v:.2f}" for v in res["beta_deg"]))
    _print(res)
    return 0


def cmd_sweep(args) -> int:
    """``sweep``: the metrics over beta * [1, -1, 1, ...] for beta from 0 to --beta-max-deg (Fig. 3), and the beta of
    the largest f_min; writes sweep.json and sweep.png; 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = directions(args.step)
    betas = np.linspace(0.0, args.beta_max_deg, args.points)
    rows = []
    for k, b in enumerate(betas):
        m = _morph(args, theta=np.zeros(args.n), beta=np.deg2rad(b) * (-1.0) ** np.arange(args.n))
        rows.append({"beta_deg": float(b), **{key: v for key, v in metrics(m, dirs, hover_mass=args.hover_mass).items()
                                            if key.startswith(("f_", "tau_", "eta_f"))}})
        if k % 10 == 0:
            print(f"  beta {b:5.1f} deg: f_min {rows[-1]['f_min_N']:.1f} N, tau_min {rows[-1]['tau_min_Nm']:.1f} N m",
                  flush=True)
    out = _out(args, "sweep")
    from scipy.optimize import minimize_scalar

    fmin = max(rows, key=lambda r: r["f_min_N"])
    h = betas[1] - betas[0] if len(betas) > 1 else 1.0
    alt = (-1.0) ** np.arange(args.n)
    peak = minimize_scalar(lambda b: -_morph(args, theta=np.zeros(args.n), beta=np.deg2rad(b) * alt)
                           .force_envelope(dirs).min(), bounds=(fmin["beta_deg"] - h, fmin["beta_deg"] + h),
                           method="bounded", options={"xatol": 1e-3})
    res = {"n": args.n, "arm_length_m": args.arm_length, "rows": rows, "beta_of_largest_f_min_deg": float(peak.x),
           "largest_f_min_N": float(-peak.fun), "octahedron_beta_deg": OCTA}
    write_json(out / "sweep.json", res)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for key, lab in (("min", "min"), ("max", "max"), ("mean", "mean")):
        ax[0].plot(betas, [r[f"f_{key}_N"] for r in rows], label=lab)
        ax[1].plot(betas, [r[f"tau_{key}_Nm"] for r in rows], label=lab)
    a0, a1 = ax[0].twinx(), ax[1].twinx()
    a0.plot(betas, [r["f_vol_N3"] for r in rows], "k--", label="volume")
    a1.plot(betas, [r["tau_vol_Nm3"] for r in rows], "k--", label="volume")
    a0.set_ylabel("force envelope volume [N^3]")
    a1.set_ylabel("torque envelope volume [N^3 m^3]")
    ax[0].set_ylabel("force envelope [N]")
    ax[1].set_ylabel("torque envelope at z_B hover [N m]")
    for a in ax:
        a.set_xlabel("beta [deg] (beta * [1, -1, 1, -1, 1, -1])")
        a.axvline(OCTA, color="grey", lw=0.8)
        a.legend(loc="upper left")
    fig.suptitle(f"n = {args.n}, L = {args.arm_length} m; grey: {OCTA:.2f} deg")
    fig.tight_layout()
    fig.savefig(out / "sweep.png", dpi=90)
    plt.close(fig)
    print(f"largest f_min {res['largest_f_min_N']:.2f} N at beta = {res['beta_of_largest_f_min_deg']:.2f} deg "
          f"(octahedron: {OCTA:.2f} deg); wrote {out / 'sweep.png'}")
    return 0


def cmd_compare(args) -> int:
    """``compare``: tiltrotors a) and b) against Table 2, and b), c), d) relative to a) against Table 3; writes
    compare.json and a PNG per design, prints both tables; 0."""
    dirs = directions(args.step)
    out = _out(args, "compare")
    L_env, L_in = args.arm_length, args.inertia_arm_length
    designs = {"a": Morphology(6, arm_length=L_env),
               "b": Morphology(6, arm_length=L_env, beta=np.deg2rad(OCTA) * (-1.0) ** np.arange(6))}
    res = {"conventions": {"envelope_and_mass_arm_length_m": L_env, "inertia_arm_length_m": L_in,
                           "design_b_frame": "arms 1-3 on the body axes (Fig. 4 b)", "directions": len(dirs),
                           "c_tilt_deg": args.c_tilt_deg}, "table2": {}, "table3": {}}
    for k, m in designs.items():
        R0 = arm_frame(m)
        r = metrics(m, dirs, R0=R0)
        J = Morphology(6, arm_length=L_in, beta=m.beta).inertia
        r["inertia_kgm2"] = [float(J[0, 0]), float(J[1, 1]), float(J[2, 2])]
        r["mass_at_inertia_arm_length_kg"] = Morphology(6, arm_length=L_in).mass
        res["table2"][k] = {"got": r, "paper": TABLE2[k],
                            "relative_difference": {q: (float(np.max(np.abs(np.array(r[q]) / np.array(v) - 1)))
                                                        if v else None) for q, v in TABLE2[k].items()}}
        plot_design(out / f"design_{k}.png", m, f"tiltrotor {k})", R0)
    fixed = fixed_designs(args.c_tilt_deg, designs["a"].f_max, L_env)
    allm = {"a": res["table2"]["a"]["got"], "b": res["table2"]["b"]["got"]}
    for k, d in fixed.items():
        allm[k] = metrics(d, dirs)
        J = FixedRotorDesign(d.name, np.asarray(d.positions) * (L_in / L_env), d.axes, d.spin, d.f_max, d.bidirectional,
                             arm_length=L_in).inertia
        allm[k]["inertia_kgm2"] = [float(J[0, 0]), float(J[1, 1]), float(J[2, 2])]
        plot_design(out / f"design_{k}.png", d, d.name)
    ref = allm["a"]
    ra = lambda m, q: m[q] / ref[q] if ref[q] else float("nan")  # noqa: E731
    for k in ("b", "c", "d"):
        m = allm[k]
        got = {"inertia": [m["mass_kg"] / ref["mass_kg"]]
               + [x / y for x, y in zip(m["inertia_kgm2"], ref["inertia_kgm2"])],
               "force": [ra(m, "f_min_N"), ra(m, "f_max_N"), ra(m, "f_vol_N3")],
               "torque": [ra(m, "tau_min_Nm"), ra(m, "tau_max_Nm"), ra(m, "tau_vol_Nm3")],
               "eta_f": [ra(m, "eta_f_hover_min"), ra(m, "eta_f_hover_max")]}
        res["table3"][k] = {"got": got, "paper": TABLE3[k], "metrics": m}
    write_json(out / "compare.json", res)
    print(f"Table 2 (envelopes and mass at L = {L_env} m, inertia at L = {L_in} m; b) with arms 1-3 on the body axes):")
    for k in ("a", "b"):
        g, p = res["table2"][k]["got"], TABLE2[k]
        print(f"  {k}) " + "; ".join(f"{q} {_fmt(g[q])} ({_fmt(v)})" for q, v in p.items()))
    print("Table 3 relative to a) (paper in brackets):")
    for k in ("b", "c", "d"):
        g, p = res["table3"][k]["got"], TABLE3[k]
        print(f"  {k}) " + "; ".join(f"{q} {_fmt(g[q])} ({_fmt(p[q])})" for q in g))
    return 0


def _fmt(v):
    if isinstance(v, list):
        return "{" + ", ".join(f"{x:.3g}" for x in v) + "}"
    return f"{v:.4g}"


def main(argv=None) -> int:
    """The morphology tool (usage: module docstring); the subcommand's exit status, 2 for bad input."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p, step=0.1):
        p.add_argument("--n", type=int, default=6, help="number of arms")
        p.add_argument("--arm-length", type=float, default=0.3, help="arm length L, m")
        p.add_argument("--theta-deg", type=float, nargs="+", help="theta per arm (one value: all), deg")
        p.add_argument("--beta-deg", type=float, nargs="+", help="beta per arm (one value: all), deg")
        p.add_argument("--c-f", type=float, default=3.86e-4, help="thrust coefficient per group, N/(rad/s)^2")
        p.add_argument("--w-min", type=float, default=0.0, help="rad/s")
        p.add_argument("--w-max", type=float, default=250.0, help="rad/s")
        p.add_argument("--hover-mass", type=float,
                       help="hover force of the torque envelope, kg (default: the mass model's)")
        p.add_argument("--step", type=float, default=step, help="direction grid step (0.1: 7490 directions)")
        p.add_argument("--out", type=Path, help="output directory")

    p = sub.add_parser("evaluate", help="metrics and plots of one morphology")
    common(p)
    p.add_argument("--align-arms", action="store_true", help="express in the frame with arms 1-3 on the body axes")
    p = sub.add_parser("optimize", help="minimise cost (13) or (14) over theta and beta")
    common(p, step=0.25)
    p.add_argument("--cost", type=int, choices=(13, 14), required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--starts", type=int, default=8, help="random starting points of the local searches")
    p = sub.add_parser("sweep", help="metrics over beta * [1, -1, ...] (Fig. 3)")
    common(p)
    p.add_argument("--beta-max-deg", type=float, default=90.0)
    p.add_argument("--points", type=int, default=46)
    p = sub.add_parser("compare", help="Table 2 and Table 3")
    common(p)
    p.set_defaults(arm_length=0.5)
    p.add_argument("--inertia-arm-length", type=float, default=0.3,
                   help="arm length of the inertia (the paper's Table 2 inertia is at 0.3 m, its envelopes and mass "
                        "at 0.5 m)")
    p.add_argument("--c-tilt-deg", type=float, default=35.0, help="tilt of design c)'s rotors about their arms, deg")
    args = ap.parse_args(argv)
    try:
        commands = {"evaluate": cmd_evaluate, "optimize": cmd_optimize, "sweep": cmd_sweep, "compare": cmd_compare}
        return commands[args.cmd](args)
    except ValueError as exc:            # bad morphology input (ShapeError and NonFiniteError are ValueErrors)
        print(f"morphology: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
