"""FAST-Hex analyses of the hexarotor paper: allocation singularities, minimum-energy trajectories, alpha sweep.

    fasthex singularities [--out DIR]   rank, delta_A, det F; Fig. 3
    fasthex energy [--case A,B ...]     problem (19), mesh 20 -> 40 -> 60, refined, --kinematics paper,euler
                                        side by side; Fig. 6 (a)-(c)
    fasthex sweep [--n 40]              alpha in (-90, 90) deg, beta = 0; Fig. 6 (d)-(e)

(scripts/fasthex.sh runs these after setting up the environment.) Each writes JSON and PNG into --out
(default bags/fasthex/<subcommand>_<date-time>/) and prints progress. Parameters: --params FILE (default
params/fasthex/fasthex.yaml), --speed-unit rad/s|rev/s (the unit convention of c_f, c_tau), --kinematics
(paper = eq. 18 as printed, euler = ZYX angles driven by the body rates; every optimum is also flown by the
physical quaternion rigid body). Method and measured numbers: docs/fasthex.md.
The sweep runs every solve as a task on Ray (the campaign engine; --address for a cluster), writes one
JSON file per result (points/) and the trajectories (NPZ); run it again with the same --out to resume
where it stopped.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from tiltrotor_ros.runtime.errors import TiltrotorError
from tiltrotor_ros.studies.fasthex import ocp
from tiltrotor_ros.studies.fasthex.energy import energy, parse_case, parse_kinematics
from tiltrotor_ros.studies.fasthex.singularities import singularities
from tiltrotor_ros.studies.fasthex.sweep import FLYABLE_M, SWEEP_TOL, sweep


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
    """The ``fasthex`` argument parser: the subcommands singularities, energy and sweep with their options."""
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
    e.add_argument("--case", type=parse_case, action="append",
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
    e.add_argument("--kinematics", type=parse_kinematics, default=list(ocp.KINEMATICS),
                   help="attitude model(s) to optimise, comma-separated: paper = eq. (18) as printed (body rates "
                   "integrated as Euler-angle rates), euler = ZYX Euler angles driven by the body rates (physically "
                   "consistent). Default paper,euler: both, side by side. Every optimum is also flown by the "
                   "physical (quaternion) rigid body")

    w = sub.add_parser("sweep", help="minimum energy over alpha, beta = 0; Fig. 6 (d)-(e); resumable",
                       description="Problem (19) for alpha from --alpha-min to --alpha-max in --step-deg steps (plus "
                       "the critical angles 3.4785 and -86.5215 deg), beta = --beta-deg, on --n nodes, every solve a "
                       "task on Ray (a local Ray of --workers CPUs, or the cluster at --address): two chains walk "
                       "outward from alpha = 0, each solve warm-started from its neighbour's optimum (a task "
                       "dependency); the polish pass and the open-loop checks depend on their inputs likewise. One "
                       "JSON file per result under points/: rerun with the same --out to resume.")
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
    w.add_argument("--workers", type=int, help="solves at once: the CPUs of the local Ray instance (default 2, this "
                   "machine's cores); not with --address")
    w.add_argument("--address", help="solve on the running Ray cluster at this address (host:port of its head, as "
                   "`ray start --head` prints it) instead of a local Ray; docs/campaigns.md")
    w.add_argument("--no-check", dest="check", action="store_false",
                   help=f"skip flying every optimum open loop (DOP853; flyable = ends within {FLYABLE_M} m of the "
                   "target; resumable from points/check/)")
    w.add_argument("--no-polish", dest="polish", action="store_false",
                   help="skip the second pass (re-solve each alpha from its mirror and inner neighbour, keep the best)")
    w.add_argument("--resume", action="store_true",
                   help="(the default behaviour with an existing --out; accepted for clarity)")
    return ap


def main(argv=None) -> int:
    """The ``fasthex`` command (usage: module docstring); the subcommand's exit status, 2 for bad input."""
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
        if args.address and args.workers is not None:
            ap.error("--workers sets the size of a local Ray; with --address the cluster's CPUs decide: drop one")
        if args.workers is None:
            args.workers = 2
        elif args.workers < 1:
            ap.error(f"--workers must be at least 1, got {args.workers}")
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
