"""The FAST-Hex paper's comparisons, flown in the graph (scripts/energy.sh fasthex, and the first part of
scripts/energy.sh flown).

(1) The regulator (core/regulator.py) flies the paper's boundary problem (params/fasthex/trajectories/boundary.yaml:
origin to [4, 6, 8] m and 45 deg of yaw in 15 s, rest to rest) at alpha = 55, beta = 15 deg (the paper's
closed-loop flight, Fig. 6a) and at alpha = beta = 0, from hover, metered by the plant: its energy against the
minimum-energy optimum of problem (19) at the same tilt (the paper: 3.0745 against 2.6404 kJ, a ratio of 1.1644).
(2) The optima themselves, written as sampled trajectory files (core/trajectory.py), flown closed loop by the
regulator from hover (the estimator starts from rest; the optimum's own initial state, every rotor at the boundary
speed, is no equilibrium: docs/fasthex_flown.md): the energy spent against the energy planned, and the tracking.

The optima come from ``--ocp DIR`` (directories written by scripts/fasthex.sh energy with the euler kinematics;
the refined Radau optimum of each case is taken) or are solved here with that command (the (55, 15) case takes
about 15 min on two cores; progress is printed). The physically consistent model (euler) is the one flown: the
paper's printed eq. (18) does not fly (docs/fasthex.md).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import yaml

from tiltrotor_ros.runtime.errors import TiltrotorError

#: the tilts of the comparisons (deg) and the paper's figures for them (section IV)
CASES = ((55.0, 15.0), (0.0, 0.0))
PAPER = {"regulator_kJ": 3.0745, "optimum_kJ": {(0.0, 0.0): 1.6933, (55.0, 15.0): 2.6404}, "ratio": 1.1644}
#: samples per second of the optimum's trajectory file (besides the optimum's own segment edges, dense at the ends)
SAMPLE_RATE = 20.0
#: the flight volume of the optima's flights (they climb far above the target: docs/fasthex_flown.md)
VOLUME = ([-6.0, -6.0, -0.9], [12.0, 14.0, 30.0])
#: the optima's boundary layers: this long at each end, the rotors come from and go to the boundary speed
BOUNDARY_LAYER_S = 0.25


def planned_power(model, sol, n: int = 30001) -> tuple[np.ndarray, np.ndarray]:
    """(t s, the six motors' electrical power W) of the optimum ``sol`` on a fine grid (eqs. 12, 14)."""
    t = np.linspace(sol.t0, sol.tf, n)
    X, U = sol.at(t)
    return t, np.sum(model.p.motor.power(X[:, 12:], U), axis=1)


def boundary_layers(t, power, hover_w: float) -> dict:
    """What the first and last BOUNDARY_LAYER_S of a flight's power ``power`` (W at times ``t``) cost (J), and the
    same time hovering upright (``hover_w``)."""
    from scipy.integrate import trapezoid

    t = np.asarray(t, float)
    m = (t <= t[0] + BOUNDARY_LAYER_S) | (t >= t[-1] - BOUNDARY_LAYER_S)
    e = sum(trapezoid(power[k], t[k]) for k in (t <= t[0] + BOUNDARY_LAYER_S, t >= t[-1] - BOUNDARY_LAYER_S))
    return {"seconds": 2 * BOUNDARY_LAYER_S, "energy_j": float(e), "hover_j": 2 * BOUNDARY_LAYER_S * hover_w,
            "samples": int(m.sum())}


def _tag(a: float, b: float) -> str:
    return f"alpha{a:+08.4f}_beta{b:+08.4f}"


def find_optimum(dirs, a: float, b: float):
    """The refined euler optimum of (a, b) deg among the energy output directories ``dirs`` (the one with the most
    points), or None."""
    from tiltrotor_ros.studies.fasthex import ocp

    found = optimum_file(dirs, a, b)
    return ocp.Solution.load_npz(found) if found else None


def optimum_file(dirs, a: float, b: float) -> Path | None:
    """The file of :func:`find_optimum`'s optimum, or None."""
    found = sorted((f for d in dirs for f in Path(d).glob(f"trajectory_{_tag(a, b)}_euler_radau_n*.npz")),
                   key=lambda f: int(f.stem.rsplit("_n", 1)[1]))
    return found[-1] if found else None


def speed_floor(npz: Path) -> float:
    """The lower rotor-speed bound (rad/s) of the problem an optimum file was solved with: the fasthex.speed_min of
    the parameter file its energy.json names (0: the paper's, problem (19))."""
    import json

    from tiltrotor_ros.studies.fasthex.model import load_params

    rep = json.loads((npz.parent / "energy.json").read_text())
    return float(load_params(rep["params_file"]).speed_min)


def solve_optima(out: Path, missing) -> None:
    """Solve the ``missing`` cases with scripts/fasthex.sh energy (euler kinematics) into ``out``."""
    from tiltrotor_ros.studies.fasthex import cli

    argv = ["energy", "--kinematics", "euler", "--no-plot", "--out", str(out)]
    for a, b in missing:
        argv += ["--case", f"{a:g},{b:g}"]
    print(f"fasthex: solving problem (19) for {', '.join(f'({a:g}, {b:g})' for a, b in missing)} deg "
          "(scripts/fasthex.sh energy --kinematics euler)", flush=True)
    code = cli.main(argv)
    if code not in (0, 3):
        raise TiltrotorError(f"the optimal-control solve failed (exit {code}); see {out}")


def optimum_samples(model, sol) -> list[dict]:
    """The samples of a sampled trajectory file of the optimum ``sol`` (euler kinematics): position, velocity,
    acceleration (eq. 18), jerk (its derivative, from the rotor speeds and their rates), the attitude and the body
    rates, at SAMPLE_RATE and at the optimum's segment edges; at rest at both ends."""
    from scipy.spatial.transform import Rotation

    from tiltrotor_ros.studies.fasthex.model import euler_to_R

    p = model.p
    F = model.allocation(sol.alpha, sol.beta)
    F1 = F[:3]
    t = np.unique(np.round(np.concatenate([np.linspace(sol.t0, sol.tf, int(round((sol.tf - sol.t0) * SAMPLE_RATE)) + 1),
                                           np.asarray(sol.edges if sol.edges is not None else [])]), 9))
    X, U = sol.at(t)
    rows = []
    for i, (ti, x, eta) in enumerate(zip(t, X, U)):
        R = euler_to_R(x[6], x[8], x[10])
        om = x[[7, 9, 11]]
        w = x[12:]
        f_b = F1 @ w ** 2
        acc = p.c_f / p.mass * (R @ f_b) - np.array([0.0, 0.0, p.gravity])
        jerk = p.c_f / p.mass * (R @ (np.cross(om, f_b) + F1 @ (2.0 * w * eta)))
        rest = i in (0, len(t) - 1)
        rows.append({"t": float(ti), "position": [float(v) for v in x[[0, 2, 4]]],
                     "velocity": [0.0] * 3 if rest else [float(v) for v in x[[1, 3, 5]]],
                     "acceleration": [0.0] * 3 if rest else [float(v) for v in acc],
                     "jerk": [0.0] * 3 if rest else [float(v) for v in jerk],
                     "rpy_deg": [float(v) for v in Rotation.from_matrix(R).as_euler("xyz", degrees=True)],
                     "angular_velocity": [0.0] * 3 if rest else [float(v) for v in om]})
    return rows


def _params_file(path: Path, a: float, b: float, extra: dict | None = None) -> Path:
    tree = {"vehicle": {"fasthex": {"alpha_deg": float(a), "beta_deg": float(b)}}, **(extra or {})}
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": tree}}, sort_keys=False))
    return path


def _fly(out: Path, name: str, trajectory: str, params_file: Path) -> dict:
    from tiltrotor_ros.graph.mission import MissionSpec, fly_mission

    spec = MissionSpec.build(trajectory, vehicle="fasthex", params_files=[params_file])
    print(f"fasthex: flying {name}", flush=True)
    s = fly_mission(spec, out=out / "runs" / name, progress=False)
    if s.get("exit_code") in (130, 143):
        raise KeyboardInterrupt
    print(f"fasthex: {name}: {s.get('verdict')}, {(s.get('energy_j') or float('nan')) / 1e3:.4f} kJ, position max "
          f"{(s.get('position_max_error_m') or float('nan')) * 1e3:.1f} mm", flush=True)
    return s


def _figures(s: dict) -> dict:
    keys = ("energy_j", "mean_power_w", "peak_power_w", "position_rmse_m", "position_max_error_m",
            "attitude_max_error_rad", "verdict", "completed")
    return {k: s.get(k) for k in keys}


def fasthex(out: Path, ocp_dirs=(), cases=CASES) -> tuple[dict, list[str], dict]:
    """Fly both comparisons of ``cases`` (tilts in deg) into ``out``; (summary, problems, the optima's planned power
    curves by case)."""
    from tiltrotor_ros.studies.fasthex.model import FastHex, load_params

    model = FastHex(load_params())
    out.mkdir(parents=True, exist_ok=True)
    files = {c: optimum_file(ocp_dirs, *c) for c in cases}
    missing = [c for c, f in files.items() if f is None]
    if missing:
        solve_optima(out / "ocp", missing)
        files.update({c: optimum_file([out / "ocp"], *c) for c in missing})
    sols = {c: find_optimum([f.parent], *c) if f else None for c, f in files.items()}
    problems = [f"no optimum for ({a:g}, {b:g})" for (a, b), s in sols.items() if s is None]
    regulated, optima, curves = {}, {}, {}
    for a, b in cases:
        key = f"{a:g},{b:g}"
        pf = _params_file(out / f"tilt_{a:g}_{b:g}.yaml", a, b)
        s = _fly(out, f"regulator_{a:g}_{b:g}", "boundary", pf)
        sol = sols[(a, b)]
        ocp_j = sol.energy_J if sol is not None else None
        regulated[key] = {**_figures(s), "run": f"runs/regulator_{a:g}_{b:g}", "optimum_energy_j": ocp_j,
                          "ratio_to_optimum": s["energy_j"] / ocp_j if ocp_j and s.get("energy_j") else None}
        if s.get("verdict") != "tracked" or not s.get("completed"):
            problems.append(f"the regulator at ({a:g}, {b:g}): {s.get('verdict')}")
        if sol is None:
            continue
        curves[key] = planned_power(model, sol)
        hover = hover_power(model, a, b)
        f = out / f"optimum_{a:g}_{b:g}.yaml"
        f.write_text(yaml.safe_dump({"name": f"fasthex_optimum_{a:g}_{b:g}",
                                     "description": f"the minimum-energy optimum of problem (19) at alpha = {a:g}, "
                                                    f"beta = {b:g} deg (euler kinematics, {sol.n} points)",
                                     "samples": optimum_samples(model, sol)}, sort_keys=False, default_flow_style=None))
        pf = _params_file(out / f"optimum_{a:g}_{b:g}_params.yaml", a, b, {"sim": {
            "geofence_min": VOLUME[0], "geofence_max": VOLUME[1]}})
        s = _fly(out, f"optimum_{a:g}_{b:g}", str(f), pf)
        optima[key] = {**_figures(s), "run": f"runs/optimum_{a:g}_{b:g}", "planned_energy_j": sol.energy_J,
                       "points": sol.n, "flown_over_planned": s["energy_j"] / sol.energy_J if s.get("energy_j")
                       else None, "planned_boundary_layers": boundary_layers(*curves[key], hover),
                       "ocp_file": str(files[(a, b)]), "speed_min_rad_s": speed_floor(files[(a, b)])}
        if not s.get("completed"):                # a flight that did not finish; a verdict is a result
            problems.append(f"the optimum at ({a:g}, {b:g}) did not complete")
    doc = {"paper": {"regulator_kJ": PAPER["regulator_kJ"], "ratio": PAPER["ratio"],
                     "optimum_kJ": {f"{a:g},{b:g}": v for (a, b), v in PAPER["optimum_kJ"].items()}},
           "convention": model.p.coefficient_speed_unit,
           "boundary_rotor_speed_rad_s": model.p.mission.boundary_rotor_speed,
           "hover_power_w": {f"{a:g},{b:g}": hover_power(model, a, b) for a, b in cases},
           "regulator": regulated, "optimum_flown": optima}
    return doc, problems, curves


def hover_power(model, a: float, b: float) -> float:
    """The electrical power (W) of the upright hover at tilt (a, b) deg (sim/fasthex.py FastHexBody.hover)."""
    from tiltrotor_ros.sim.fasthex import FastHexBody, TiltProfile

    body = FastHexBody(model, TiltProfile.fixed(math.radians(a), math.radians(b)))
    return float(np.sum(model.p.motor.steady_power(body.hover()[0])))


def _num(x, scale: float = 1.0, fmt: str = ".4f") -> str:
    """``x * scale`` formatted, or "-" for a figure a flight that did not finish lacks."""
    return "-" if x is None else format(x * scale, fmt)


def report_lines(doc: dict) -> list[str]:
    """The FAST-Hex part of the report (markdown lines)."""
    L = ["## FAST-Hex", "",
         f"c_f, c_tau per ({doc['convention']})^2 (docs/fasthex.md); every flight by the graph with the regulator "
         "(core/regulator.py), lockstep, seed 0, metered by the plant (docs/energy.md).", "",
         "### (1) The regulator on the boundary problem, against the optimum", "",
         "| tilt (deg) | regulator [kJ] | optimum (19) [kJ] | ratio | paper | upright hover x 15 s [kJ] | "
         "pos max [mm] | verdict |", "|---|---|---|---|---|---|---|---|"]
    for key, r in doc["regulator"].items():
        paper = f"{doc['paper']['regulator_kJ']:.4f} / {doc['paper']['optimum_kJ'][key]:.4f} = " \
                f"{doc['paper']['ratio']:.4f}" if key == "55,15" else f"- / {doc['paper']['optimum_kJ'][key]:.4f}"
        L.append(f"| ({key.replace(',', ', ')}) | {_num(r['energy_j'], 1e-3)} | {_num(r['optimum_energy_j'], 1e-3)} | "
                 f"{_num(r['ratio_to_optimum'])} | {paper} | {doc['hover_power_w'][key] * 15 / 1e3:.4f} | "
                 f"{_num(r['position_max_error_m'], 1e3, '.1f')} | {r['verdict']} |")
    L += ["", "### (2) The optima flown by the regulator", "",
          "| tilt (deg) | planned [kJ] | of it: first and last 0.25 s [kJ] (hover: [kJ]) | flown [kJ] | "
          "flown / planned | pos RMSE x/y/z [mm] | pos max [mm] | att max [deg] | verdict |",
          "|---|---|---|---|---|---|---|---|---|"]
    for key, r in doc["optimum_flown"].items():
        p = r["position_rmse_m"] or {}
        rmse = "/".join(f"{p[a] * 1e3:.1f}" for a in "xyz") if p else "-"
        bl = r["planned_boundary_layers"]
        floor = f", w >= {r['speed_min_rad_s']:g} rad/s" if r["speed_min_rad_s"] else ""
        att = r["attitude_max_error_rad"]
        L.append(f"| ({key.replace(',', ', ')}{floor}) | {r['planned_energy_j'] / 1e3:.4f} | "
                 f"{bl['energy_j'] / 1e3:.4f} ({bl['hover_j'] / 1e3:.4f}) | {_num(r['energy_j'], 1e-3)} | "
                 f"{_num(r['flown_over_planned'])} | {rmse} | {_num(r['position_max_error_m'], 1e3, '.1f')} | "
                 f"{_num(None if att is None else math.degrees(att), 1.0, '.2f')} | {r['verdict']} |")
    return L


def main_fasthex(out: Path, ocp_dirs) -> tuple[dict, list[str], dict]:
    """(summary, problems, planned power curves) of the FAST-Hex comparisons; KeyboardInterrupt passes through."""
    for d in ocp_dirs:
        if not Path(d).is_dir():
            raise TiltrotorError(f"--ocp {d}: not a directory; give an output directory of scripts/fasthex.sh energy")
    return fasthex(out, ocp_dirs)


if __name__ == "__main__":
    print("run it as scripts/energy.sh fasthex", file=sys.stderr)
    sys.exit(2)
