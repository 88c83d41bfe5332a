"""The FAST-Hex alpha sweep (scripts/fasthex.sh sweep): warm-started chains of optimal-control solves on
two worker processes, resumable from sweep.jsonl, an optional polish pass, open-loop checks and plots."""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.output import write_json
from tiltrotor_ros.studies.fasthex import ocp
from tiltrotor_ros.studies.fasthex.common import PAPER, clean, load_model, model_of, out_dir, plt_agg
from tiltrotor_ros.studies.fasthex.model import FastHex


# ---------------------------------------------------------------------------------- sweep
def _key(alpha_deg: float) -> str:
    return f"{alpha_deg:+09.4f}"


def _worker_model(params_file, speed_unit) -> FastHex:
    """Start of a sweep worker process: exit with the parent (:func:`_exit_with_parent`), one BLAS
    thread, the model."""
    _exit_with_parent()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    return load_model(params_file, speed_unit)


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
                    fh.write(json.dumps(clean(payload)) + "\n")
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
    model = model_of(args)
    out = out_dir(args, "sweep")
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
    write_json(out / "sweep.json", clean(rep))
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
    model = load_model(params_file, speed_unit)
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
                f.write(json.dumps(clean(rec)) + "\n")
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
    plt = plt_agg()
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
