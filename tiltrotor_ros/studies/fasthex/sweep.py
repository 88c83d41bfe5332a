"""The FAST-Hex alpha sweep (scripts/fasthex.sh sweep) on the campaign engine's Ray (graph/engine.py: a Ray of this
machine only, or the cluster at --address), every solve a task:

- **pass 1**: two warm-start chains walk outward from alpha = 0 (alpha >= 0 up, alpha < 0 down), each solve
  warm-started from the last converged optimum of its chain: a task depends on its inner neighbour's task;
- **polish** (unless --no-polish): each alpha again from its mirror -alpha's optimum and from its inner
  neighbour's polished one, the lowest energy kept (the problem is not convex): a task depends on those three. The
  alpha >= 0 side takes its mirrors' pass-1 optima, the alpha < 0 side their polished ones (so the negative chain
  follows the positive one a step behind, and each side gets the other's best without a cycle);
- **check** (unless --no-check): every optimum flown open loop, depending on that alpha's final solve.

Ray starts a task as soon as its inputs are there, so the stages overlap wherever the dependencies allow (on a
cluster, many at once). Every result is a file of its own, written here as it arrives: points/<stage>/alpha<key>.json,
and the best trajectory of each alpha trajectories/alpha<key>.npz. A rerun with the same --out resumes from them (an
older sweep's sweep.jsonl and checks.jsonl are read into them once). Ctrl-C (or SIGTERM) cancels the solves, leaves no
process behind and says how to resume."""

from __future__ import annotations

import json
import math
import os
import pickle
import socket
import sys
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.runtime.output import write_json
from tiltrotor_ros.studies.fasthex import ocp
from tiltrotor_ros.studies.fasthex.common import PAPER, clean, model_of, out_dir, plt_agg


# ---------------------------------------------------------------------------------- results on disk
def _key(alpha_deg: float) -> str:
    return f"{alpha_deg:+09.4f}"


STAGES = ("pass1", "polish", "check")


class Store:
    """A sweep's results under ``out``: one JSON file per stage and alpha (points/<stage>/alpha<key>.json, written
    whole or not at all), the best trajectory of each alpha (trajectories/alpha<key>.npz)."""

    def __init__(self, out: Path):
        self.out = out
        self.points = out / "points"

    def path(self, stage: str, key: str) -> Path:
        """The JSON file of the result of ``stage`` at alpha key ``key``."""
        return self.points / stage / f"alpha{key}.json"

    def traj(self, key: str) -> Path:
        """The NPZ file of the best trajectory at alpha key ``key``."""
        return self.out / "trajectories" / f"alpha{key}.npz"

    def read(self, stage: str) -> dict:
        """{key: record} of a stage (a file cut short by an interruption, or unreadable, is left out: redone)."""
        got = {}
        d = self.points / stage
        for f in sorted(d.glob("alpha*.json")) if d.is_dir() else []:
            try:
                rec = json.loads(f.read_text())
            except ValueError:
                continue
            got[_key(rec["alpha_deg"])] = rec
        return got

    def write(self, stage: str, key: str, rec: dict) -> None:
        """Write ``rec`` (made JSON-safe) as the file of ``stage`` and ``key``: whole (a temporary file, renamed)."""
        f = self.path(stage, key)
        f.parent.mkdir(parents=True, exist_ok=True)
        tmp = f.with_name(f".{f.name}.tmp")
        tmp.write_text(json.dumps(clean(rec)))
        os.replace(tmp, f)

    def save(self, key: str, sol: ocp.Solution) -> None:
        """Write ``sol`` as the trajectory of ``key``: whole (a temporary file, renamed)."""
        f = self.traj(key)
        f.parent.mkdir(parents=True, exist_ok=True)
        tmp = f.with_name(f".{f.stem}.tmp.npz")
        sol.save_npz(tmp)
        os.replace(tmp, f)

    def load(self, rec: dict | None) -> ocp.Solution | None:
        """The trajectory a record names (None: none, or not readable)."""
        if not rec or not rec.get("file") or not (self.out / rec["file"]).is_file():
            return None
        try:
            return ocp.Solution.load_npz(self.out / rec["file"])
        except (OSError, ValueError, KeyError):
            return None

    def import_jsonl(self) -> int:
        """An older sweep's sweep.jsonl (and checks.jsonl), one JSON line per result, into points/ (once: the
        files are then renamed *.imported). The number of records read."""
        n = 0
        lines = self.out / "sweep.jsonl"
        if lines.is_file() and not self.points.is_dir():
            for rec in _json_lines(lines):
                self.write("polish" if rec.get("pass", 1) == 2 else "pass1", _key(rec["alpha_deg"]), rec)
                n += 1
            checks = self.out / "checks.jsonl"
            if checks.is_file():
                for rec in _json_lines(checks):
                    self.write("check", rec["key"], rec)
                    n += 1
                checks.rename(checks.with_name(checks.name + ".imported"))
            lines.rename(lines.with_name(lines.name + ".imported"))
        return n


def _json_lines(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue                                 # a line cut by an interruption: redone
    return out


# ---------------------------------------------------------------------------------- the tasks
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


_MODELS: dict[bytes, object] = {}


def _worker_model(model):
    """The model a task was given, as the one object of its kind in this worker process: every task gets a fresh
    copy from Ray, and ocp caches its built NLPs per model object (a new object would build each NLP anew)."""
    return _MODELS.setdefault(pickle.dumps(model.p), model)


def _result(rec: dict, solution, carry) -> dict:
    """What a task hands on: its record, its trajectory (None: none finite), and the warm start for the next
    alpha of its chain (the last converged optimum)."""
    return {"record": rec, "solution": solution, "carry": carry}


def _pass1_task(model, a: float, beta_deg: float, n: int, scheme: str, kinematics: str, prev: dict | None) -> dict:
    """Pass 1 at alpha = ``a`` deg: warm-started from the chain's last converged optimum (``prev``, the inner
    neighbour's result; None: the chain's first alpha), from the paper's guess if there is none or that fails."""
    model = _worker_model(model)
    t_start = time.time()
    carry = prev["carry"] if prev else None
    problem = ocp.OcpProblem.paper(model, math.radians(a), math.radians(beta_deg))
    start, warm_from = "cold", None
    if carry is not None:
        sol = _warm_solve(model, problem, n, carry, scheme, kinematics)
        start, warm_from = "warm", round(math.degrees(carry.alpha), 4)
        if not sol.converged:              # try again from the paper's guess with mesh refinement
            retry = _cold_solve(model, problem, n, (20,), scheme, kinematics)
            if retry.converged or not math.isfinite(sol.energy_J):
                sol, start, warm_from = retry, "cold_retry", None
    else:
        sol = _cold_solve(model, problem, n, (20,), scheme, kinematics)
    finite = bool(np.all(np.isfinite(sol.X)))
    rec = sol.summary()
    rec.update(alpha_deg=a, start=start, warm_from_deg=warm_from, host=socket.gethostname(), pid=os.getpid(),
               nice=os.nice(0), wall_time_s=time.time() - t_start, t_start=t_start, t_end=time.time(), **{"pass": 1},
               file=f"trajectories/alpha{_key(a)}.npz" if finite else None)
    return _result(rec, sol if finite else None, sol if sol.converged else carry)


def _polish_task(model, a: float, beta_deg: float, n: int, scheme: str, kinematics: str, own: dict,
                 mirror: dict | None, inner: dict | None) -> dict:
    """The second pass at alpha = ``a``: re-solved warm-started from its mirror's optimum (pass 1's, or polished for
    alpha < 0) and from its inner neighbour's polished one; the lowest-energy converged solution is kept (``own``: its
    pass-1 result)."""
    model = _worker_model(model)
    t_start = time.time()
    rec = dict(own["record"])
    best = own["solution"] if own["solution"] is not None and own["solution"].converged else None
    problem = ocp.OcpProblem.paper(model, math.radians(a), math.radians(beta_deg))
    tried, improved_from = [], None
    for src in (mirror, inner):
        guess = src["solution"] if src else None
        if guess is None or not guess.converged:
            continue
        sol = _warm_solve(model, problem, n, guess, scheme, kinematics)
        from_deg = round(math.degrees(guess.alpha), 4)
        tried.append(dict(from_deg=from_deg, status=sol.status, energy_kJ=sol.energy_J / 1000.0 if sol.converged
                          else None, solve_time_s=sol.solve_time_s))
        if sol.converged and (best is None or sol.energy_J < best.energy_J - 1e-3):
            best, improved_from = sol, from_deg
            rec.update(sol.summary())
            rec.update(start="polish", warm_from_deg=from_deg)
    keep = best if improved_from is not None else own["solution"]
    rec.update(alpha_deg=a, host=socket.gethostname(), pid=os.getpid(), nice=os.nice(0),
               improved=improved_from is not None, pass1_energy_kJ=own["record"].get("energy_kJ"), polish_tries=tried,
               polish_time_s=time.time() - t_start, t_start=t_start, t_end=time.time(),
               file=f"trajectories/alpha{_key(a)}.npz" if keep is not None else None, **{"pass": 2})
    return _result(rec, keep, best)


#: An optimum counts as flyable when its input, integrated open loop (DOP853) for the whole flight, ends
#: within this distance of the target (about 1 % of the 11.7 m flight).
FLYABLE_M = 0.1


def _check_task(model, final: dict) -> dict | None:
    """Fly an alpha's final optimum open loop: its input integrated with the model's kinematics, and flown by
    the physical (quaternion) rigid body. None when that alpha has no converged optimum."""
    model = _worker_model(model)
    rec, sol = final["record"], final["solution"]
    if sol is None or not rec.get("converged"):
        return None
    problem = ocp.OcpProblem.paper(model, sol.alpha, sol.beta)
    xf = problem.xf
    t0 = time.perf_counter()
    try:
        _, (end,) = ocp.simulate(model, sol, [sol.tf])
        err = float(np.linalg.norm(end[[0, 2, 4]] - xf[[0, 2, 4]]))
    except RuntimeError as e:          # the integration itself failed (blew up): not flyable
        err = float("inf")
        print(f"  alpha = {rec['alpha_deg']}: {e}", flush=True)
    phys = ocp.fly_physical(model, sol, problem)
    tf = np.linspace(sol.t0, sol.tf, 30001)
    X, U = sol.at(tf)
    return dict(key=_key(rec["alpha_deg"]), file=rec["file"], energy_kJ=rec["energy_kJ"], alpha_deg=rec["alpha_deg"],
                ode_end_position_error_m=err, physical_end_position_error_m=phys["end_position_error_m"],
                physical_end_attitude_error_deg=phys["end_attitude_error_deg"],
                energy_eq15_fine_kJ=model.energy(tf, X[:, 12:], U) / 1000.0, check_time_s=time.perf_counter() - t0)


def _check_current(check: dict | None, rec: dict) -> bool:
    """Whether a check record is of the optimum a final record names (a re-solve makes it stale)."""
    return bool(check) and check.get("file") == rec.get("file") and check.get("energy_kJ") == rec.get("energy_kJ") \
        and "physical_end_position_error_m" in check


# ---------------------------------------------------------------------------------- the sweep
def _sweep_alphas(args, model) -> list[float]:
    a = np.arange(args.alpha_min, args.alpha_max + 1e-9, args.step_deg)
    extra = [math.degrees(model.alpha_case4()), math.degrees(model.alpha_case31())] if args.critical else []
    vals = sorted({round(float(v), 4) for v in list(a) + extra})
    return vals


def _chains(alphas: list[float]) -> list[list[float]]:
    """The warm-start chains, each walking outward from alpha = 0: alpha >= 0 upward, alpha < 0 downward."""
    return [c for c in ([a for a in alphas if a >= 0.0], sorted([a for a in alphas if a < 0.0], reverse=True)) if c]


class _Plan:
    """What is done (records read back) and what is left to do, stage by stage."""

    def __init__(self, store: Store, alphas, args):
        self.store, self.alphas, self.args = store, alphas, args
        self.first, self.polished, self.checks = (store.read(s) for s in STAGES)
        self.todo = {"pass1": [a for a in alphas if _key(a) not in self.first],
                     "polish": [a for a in alphas if _key(a) not in self.polished] if args.polish else [],
                     "check": []}
        if args.check:
            for a in alphas:
                k = _key(a)
                final = self.final(k)
                if final is None or (final.get("converged") and not _check_current(self.checks.get(k), final)):
                    self.todo["check"].append(a)

    def final(self, k: str) -> dict | None:
        """The record that stands for alpha ``k`` (its polish record supersedes its pass-1 one; with polish asked
        for, None until there is one)."""
        if self.args.polish:
            return self.polished.get(k)
        return self.polished.get(k) or self.first.get(k)

    def done(self) -> dict:
        return {k: self.polished.get(k) or r for k, r in self.first.items()}


def sweep(args) -> int:
    """``fasthex sweep``: problem (19) over alpha on Ray (module docstring), resumed from the files in --out; writes
    sweep.json and the plots. Exit status 0; 1 a task failed; 2 --out holds a sweep of other kinematics, or Ray
    failed; 130 interrupted."""
    model = model_of(args)
    out = out_dir(args, "sweep")
    store = Store(out)
    imported = store.import_jsonl()
    if imported:
        print(f"sweep: read {imported} results of an older sweep's sweep.jsonl / checks.jsonl into {store.points}")
    plan = _Plan(store, _sweep_alphas(args, model), args)
    alphas = plan.alphas
    other = sorted({r.get("kinematics", "paper") for r in plan.done().values()} - {args.kinematics})
    if other:
        print(f"fasthex sweep: {out} holds a sweep with --kinematics {other[0]}, not {args.kinematics}: resume it with "
              f"--kinematics {other[0]} or give another --out", file=sys.stderr)
        return 2
    where = f"the Ray cluster at {args.address}" if args.address else f"a local Ray of {args.workers} CPU(s)"
    print(f"sweep: {len(alphas)} values of alpha in [{alphas[0]}, {alphas[-1]}] deg, beta = {args.beta_deg} deg, "
          f"n = {args.n}, {args.scheme}, kinematics {args.kinematics}, in {out}; to do: "
          + ", ".join(f"{len(plan.todo[s])} {s}" for s in STAGES) + f"; on {where}", flush=True)
    t_start = time.perf_counter()
    timing = {"pass1_s": 0.0}
    if any(plan.todo.values()):
        from tiltrotor_ros.graph import engine

        threads = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
        saved = {v: os.environ.get(v) for v in threads}
        if args.address is None:
            os.environ.update({v: "1" for v in threads})   # one thread per solve: the tasks are the parallelism
        try:
            with engine.Session(args.address, args.workers if args.address is None else None,
                                say=lambda text: print(f"sweep: {text}", file=sys.stderr, flush=True),
                                again="still stopping", grace=20.0) as session:
                rc = _solve_all(session, plan, model, args, timing, t_start)
        except engine.CampaignError as exc:
            print(f"fasthex sweep: {exc}", file=sys.stderr)
            return 2
        finally:                                     # the local Ray has them; this process keeps its own
            for v, old in saved.items():
                if old is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = old
        if rc:
            return rc
    plan = _Plan(store, alphas, args)                 # everything, as the files now hold it
    wall = time.perf_counter() - t_start
    done, first = plan.done(), plan.first
    checks = {k: c for k, c in plan.checks.items() if k in done and _check_current(c, done[k])} if args.check else {}
    rep = _sweep_summary(model, alphas, done, args, checks)
    rep["figures_pass1"] = _sweep_summary(model, alphas, first, args)["figures"]
    rep.update(wall_time_s_this_run=wall, wall_time_s_pass1_this_run=timing["pass1_s"],
               wall_time_s_pass1_solves_sum=sum(r.get("wall_time_s", 0.0) for r in first.values()),
               wall_time_s_polish_sum=sum(r.get("polish_time_s", 0.0) for r in done.values()),
               workers=args.workers if args.address is None else None, address=args.address, output=str(out))
    write_json(out / "sweep.json", clean(rep))
    s = rep["figures"]
    print(f"minimum {s['min_energy_kJ']:.4f} kJ at alpha = {s['min_alpha_deg']:g} deg (paper 1.6495 kJ at 0); "
          f"mean |dE| per 1 deg step {s['mean_abs_step_J_per_deg']:.1f} J (paper 70.5); E(3.4785 deg) = "
          f"{s['case4_energy_kJ']} kJ (paper 1.7191); alpha = -86.5215 deg: {s['case31_status']}"
          f"{'' if s['case31_energy_kJ'] is None else ', %.4f kJ' % s['case31_energy_kJ']}; {wall:.0f} s")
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


def _kept(store: Store, rec: dict, carry=None) -> dict:
    """A result of an earlier run, as a task would have handed it on (``carry``: the warm start to pass on when
    it has no converged optimum of its own)."""
    sol = store.load(rec)
    return _result(rec, sol, sol if sol is not None and sol.converged and rec.get("converged") else carry)


def _solve_all(session, plan: _Plan, model, args, timing: dict, t_start: float) -> int:
    """Submit every task that is left as one graph of dependencies, write each result as it arrives, print
    progress. 0; 1 when a task failed (the finished results are kept); 130 when a signal stopped it."""
    from ray.exceptions import RayError

    ray, store, out = session.ray, plan.store, plan.store.out
    opts = dict(num_cpus=1, max_retries=0)
    if args.address is not None:
        opts["runtime_env"] = {"env_vars": {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}}
    p1, pol, chk = (ray.remote(**opts)(f) for f in (_pass1_task, _polish_task, _check_task))
    m = ray.put(model)
    common = (args.beta_deg, args.n, args.scheme, args.kinematics)
    have: dict[tuple[str, str], object] = {}           # (stage, key) -> a result, or the ref of its task
    refs: dict = {}                                     # ref -> (stage, key)

    def submit(stage, k, remote, *a):
        ref = remote.remote(m, *a)
        have[stage, k] = ref
        refs[ref] = (stage, k)

    for chain in _chains(plan.alphas):
        prev = None
        for a in chain:
            k = _key(a)
            if k in plan.first:                 # (not converged behind a task not done: the next starts cold)
                have["pass1", k] = prev = _kept(store, plan.first[k], prev["carry"] if isinstance(prev, dict) else None)
            else:
                submit("pass1", k, p1, a, *common, prev)
                prev = have["pass1", k]
    if args.polish:
        for chain in _chains(plan.alphas):
            inner = None
            for a in chain:
                k = _key(a)
                if k in plan.polished:
                    have["polish", k] = _kept(store, plan.polished[k])
                else:
                    # alpha < 0: the mirror's polished optimum (_chains gives the alpha >= 0 chain first)
                    stage = "polish" if a < 0 and ("polish", _key(-a)) in have else "pass1"
                    mirror = have.get((stage, _key(-a))) if _key(-a) != k else None
                    submit("polish", k, pol, a, *common, have["pass1", k], mirror, inner)
                inner = have["polish", k]
    for a in plan.todo["check"]:
        k = _key(a)
        if args.polish:
            final = have["polish", k]
        elif k in plan.polished:                        # polished by an earlier run: that stands
            final = _kept(store, plan.polished[k])
        else:
            final = have["pass1", k]
        submit("check", k, chk, final)

    n_total = {s: len(plan.alphas) for s in ("pass1", "polish")}
    n_done = {s: len(plan.alphas) - len(plan.todo[s]) for s in ("pass1", "polish")}
    solves_left = len(plan.todo["pass1"]) + len(plan.todo["polish"])
    counts = {"solves": 0, "checks": 0}
    errors: list[str] = []
    t_run = time.perf_counter()

    def collect(ref):
        stage, k = refs.pop(ref)
        for pre in (("pass1", k), ("polish", k)) if stage != "pass1" else ():
            r = have.get(pre)
            if r is not None and not isinstance(r, dict) and r in refs:    # its inputs first: files in order
                collect(r)
        try:
            res = ray.get(ref)
        except RayError as exc:
            text = str(exc).strip()
            errors.append(f"{stage} alpha = {k} deg: {text.splitlines()[0] if errors else text}")
            print(f"sweep: {errors[-1]}", file=sys.stderr, flush=True)
            return
        if stage == "check":
            if res is not None:
                store.write("check", k, res)
            counts["checks"] += 1
            n = len(plan.todo["check"])
            if counts["checks"] % 10 == 0 or counts["checks"] == n:
                print(f"  checked {counts['checks']}/{n} optima open loop ({time.perf_counter() - t_run:.0f} s)",
                      flush=True)
            return
        rec = res["record"]
        if res["solution"] is not None and (stage == "pass1" or rec.get("improved")):
            store.save(k, res["solution"])
        store.write(stage, k, rec)
        have[stage, k] = res
        n_done[stage] += 1
        counts["solves"] += 1
        if stage == "pass1":
            timing["pass1_s"] = time.perf_counter() - t_start
        el = time.perf_counter() - t_run
        eta = el / counts["solves"] * (solves_left - counts["solves"])
        e = "None" if rec["energy_kJ"] is None else f"{rec['energy_kJ']:.4f}"
        if stage == "polish":
            before = rec.get("pass1_energy_kJ")
            e = f"{before if before is not None else float('nan'):.4f} -> {e}" if rec.get("improved") else f"{e} (kept)"
        print(f"[{stage:6s} {n_done[stage]:3d}/{n_total[stage]}] alpha = {rec['alpha_deg']:+9.4f} deg: "
              f"{rec['status']:11s} E = {e} kJ ({rec['start']}, {rec['solve_time_s']:.2f} s, {rec['iterations']} it; "
              f"elapsed {el:.0f} s, ~{eta:.0f} s to go)", flush=True)

    while refs and not session.stop:
        ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
        for ref in ready:
            if ref in refs:
                collect(ref)
    if session.stop:
        for ref in list(refs):
            ray.cancel(ref, force=True)
        print(f"\ninterrupted ({len(refs)} task(s) not finished): the {counts['solves']} new results are in "
              f"{store.points}; run again with --out {out} to resume", file=sys.stderr, flush=True)
        return 130
    if errors:
        print(f"sweep: {len(errors)} task(s) failed; the finished results are kept, rerun with --out {out}",
              file=sys.stderr)
        return 1
    return 0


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
