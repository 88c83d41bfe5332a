"""Campaigns (graph/campaign.py, graph/engine.py, scripts/campaign.sh): a campaign file is checked whole before
anything flies; its missions run as Ray tasks, the main job unchanged, on a local Ray that stays on loopback;
concurrent missions get distinct ROS domains; a mission that fails is reported and the others complete; a rerun
resumes (nothing flown twice); Ctrl-C stops it all and leaves no process behind; --address joins a running Ray
head (started here, on loopback, with a second node)."""

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import HOP
from tiltrotor_ros.bagio.bag import has_footer
from tiltrotor_ros.core import params as P
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.graph.campaign import load_campaign

ROOT = Path(__file__).resolve().parents[1]
ray = pytest.importorskip("ray")


def _campaign(tmp_path, doc, name="c.yaml"):
    (tmp_path / "hop.yaml").write_text(yaml.safe_dump(HOP))
    f = tmp_path / name
    f.write_text(yaml.safe_dump(doc, sort_keys=False))
    return f


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.campaign", *map(str, args)],
                          capture_output=True, text=True, **kw)


BAD = [
    ({"name": "x", "matrix": {"trajectories": ["hop.yaml"], "controllers": ["lqr"]}}, "matrix.controllers",
     "one of lqri, pid"),
    ({"name": "x", "matrix": {"trajectory": ["hop.yaml"]}}, "unknown axis trajectory", "the axes are"),
    ({"name": "x", "overrides": {"soft": {"lqri.kp": [1.0, 1.0, 1.0]}},
      "matrix": {"trajectories": ["hop.yaml"], "overrides": ["soft"]}}, "overrides.soft", "did you mean 'lqri.k_p'"),
    ({"name": "x", "overrides": {"soft": {"lqri.k_p": [1.0, 1.0]}},
      "matrix": {"trajectories": ["hop.yaml"], "overrides": ["soft"]}}, "parameter 'lqri.k_p'", "exactly 3"),
    ({"name": "x", "matrix": {"trajectories": ["hop.yaml"], "seeds": [-1]}}, "matrix.seeds", "seed -1"),
    ({"name": "x", "matrix": {"trajectories": "gentle"}}, "matrix.trajectories", "no list of 'lists'"),
    ({"name": "x", "matrix": {"trajectories": ["nofile.yaml"]}}, "matrix.trajectories", "nor a file"),
    ({"name": "x", "matrix": {"trajectories": ["hop.yaml"], "scenarios": ["gale"]}}, "matrix.scenarios",
     "params/scenarios/"),
    ({"name": "x", "options": {"realtime": True}, "matrix": {"trajectories": ["hop.yaml"]}}, "options",
     "unknown option 'realtime'"),
    ({"name": "x", "matrix": {"trajectories": ["hop.yaml"]}, "missions": [{"trajectory": "hop.yaml"}]},
     "missions[0]", "already in the campaign"),
    ({"name": "x", "overrides": {"heavy": {"vehicle.mass": 30.0}},
      "matrix": {"trajectories": ["hop.yaml"], "overrides": ["heavy"]}}, "hop-lqri-s0-heavy would not start",
     "overrides.heavy"),
    ({"name": "two words", "matrix": {"trajectories": ["hop.yaml"]}}, "'name'", "one word"),
    ({"name": "x", "vehicle": "blimp", "matrix": {"trajectories": ["hop"]}}, "vehicle: 'blimp'",
     "one of omav, fasthex"),
    ({"name": "x", "vehicle": "fasthex", "matrix": {"trajectories": ["hop"], "controllers": ["pid"]}},
     "matrix.controllers", "flies with its regulator"),
    ({"name": "x", "vehicle": "fasthex", "matrix": {"trajectories": ["hop"], "scenarios": ["wind_moderate"]}},
     "matrix.scenarios", "scenarios are not offered for the fasthex"),
    ({"name": "x", "vehicle": "fasthex", "matrix": {"trajectories": ["a_figure_eight"]}}, "matrix.trajectories",
     "params/fasthex/trajectories/"),
]


@pytest.mark.parametrize("doc,field,fix", BAD, ids=[b[1].split()[0] for b in BAD])
def test_a_bad_campaign_file_is_refused_naming_the_file_and_the_field(tmp_path, doc, field, fix):
    f = _campaign(tmp_path, doc)
    r = _cli(f, "--out", tmp_path / "out", timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert str(f) in r.stderr and field in r.stderr and fix in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_the_matrix_is_every_combination_and_an_override_is_a_parameter_file(tmp_path):
    f = _campaign(tmp_path, {
        "name": "m", "lists": {"both": ["lqri", "pid"]},
        "overrides": {"soft": {"lqri": {"k_p": [20.0, 20.0, 20.0]}}},
        "matrix": {"trajectories": ["hop.yaml", "hover"], "controllers": "both", "seeds": {"from": 3, "count": 2},
                   "scenarios": ["nominal", "wind_moderate"], "overrides": ["none", "soft"]},
        "missions": [{"trajectory": "g_pitch_flip", "controller": "pid", "seed": 9}]})
    c = load_campaign(f)
    ids = [m.id for m in c.missions]
    assert len(ids) == len(set(ids)) == 2 * 2 * 2 * 2 * 2 + 1
    assert "hop-pid-s4-wind_moderate-soft" in ids and "hover-lqri-s3" in ids and ids[-1] == "g_pitch_flip-pid-s9"
    m = next(m for m in c.missions if m.id == "hop-pid-s4-wind_moderate-soft")
    assert (m.trajectory, m.controller, m.seed, m.scenario) == (str(tmp_path / "hop.yaml"), "pid", 4, "wind_moderate")
    pf = tmp_path / "p.yaml"
    pf.write_text(m.params_file_text())
    assert tuple(P.load(extra_files=[pf])["lqri.k_p"]) == (20.0, 20.0, 20.0)
    args = m.mission_args(tmp_path / "run")
    assert args[args.index("--params-file") + 1] == str(tmp_path / "run" / "params.yaml")
    assert args[args.index("--scenario") + 1] == "wind_moderate" and args[args.index("--viz") + 1] == "off"
    assert "--params-file" not in next(x for x in c.missions if x.id == "hover-lqri-s3").mission_args(tmp_path)


def test_a_fasthex_campaign_flies_its_regulator_on_its_trajectories(tmp_path):
    """vehicle: fasthex: the trajectories are the FAST-Hex's, the controllers axis defaults to its regulator, and every
    mission is flown with --vehicle fasthex (checked like the main job: a tilt override that is singular is refused)."""
    c = load_campaign(ROOT / "examples" / "campaigns" / "fasthex_tilts.yaml")
    assert [m.id for m in c.missions] == ["hop-regulator-s0-flat", "hop-regulator-s0-tilt30", "hop-regulator-s0-paper"]
    args = c.missions[2].mission_args(tmp_path / "run")
    assert args[args.index("--vehicle") + 1] == "fasthex" and args[args.index("--controller") + 1] == "regulator"
    assert c.missions[0].as_dict()["vehicle"] == "fasthex"
    f = _campaign(tmp_path, {"name": "x", "vehicle": "fasthex",
                             "overrides": {"sideways": {"vehicle.fasthex.alpha_deg": 90.0}},
                             "matrix": {"trajectories": ["hop"], "overrides": ["sideways"]}})
    with pytest.raises(ParameterError, match="hop-regulator-s0-sideways would not start: .*case 1"):
        load_campaign(f)


@pytest.mark.full
def test_the_fasthex_example_campaign_flies(tmp_path):
    r = _cli(ROOT / "examples" / "campaigns" / "fasthex_tilts.yaml", "--out", tmp_path / "out", timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rows = list(csv.DictReader((tmp_path / "out" / "campaign.csv").open()))
    assert {row["id"]: row["status"] for row in rows} == {f"hop-regulator-s0-{o}": "completed"
                                                          for o in ("flat", "tilt30", "paper")}
    assert all(json.loads((tmp_path / "out" / "runs" / row["id"] / "summary.json").read_text())["vehicle"] == "fasthex"
               for row in rows)


def _ray_listeners():
    """(address, process name) of every listening TCP socket of a Ray process on this machine."""
    out = subprocess.run(["ss", "-Htlnp"], capture_output=True, text=True).stdout
    found = []
    for line in out.splitlines():
        m = re.search(r'users:\(\("([^"]+)"', line)
        name = m.group(1) if m else ""
        if name in ("gcs_server", "raylet") or name.startswith("ray::"):
            found.append((line.split()[3], name))
    return found


def _pids_naming(path) -> list[int]:
    key = str(path).encode()
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if key in (d / "cmdline").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def _pids_with_env(entry: str) -> list[int]:
    """PIDs of this machine's processes whose environment holds ``entry`` (NAME=value): all that a process started
    with it left behind, whatever their titles (Ray's agents rename themselves)."""
    key = entry.encode()
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if key in (d / "environ").read_bytes().split(b"\0"):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def _ray_processes() -> set:
    """(pid, start time) of every Ray process on this machine, by the names Ray gives them (its agents overwrite
    their environment with their titles, so they cannot be told apart by it), and the Python scripts of Ray's
    package it runs beside them (its autoscaler monitor, log monitor and dashboard agents: a monitor left
    behind by the head's test was seen still running 17 min later)."""
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                args = (d / "cmdline").read_bytes().split(b"\0")
                title = args[0].decode(errors="replace")
                start = (d / "stat").read_text().rsplit(")", 1)[1].split()[19]
            except (OSError, IndexError):
                continue
            script = any(b"/site-packages/ray/" in a and a.endswith(b".py") for a in args[1:3])
            if title.startswith("ray::") or title.endswith(("/raylet", "/gcs_server")) or script:
                out.add((int(d.name), start))
    return out


def _wait_for(cond, timeout, what, proc=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the campaign ended (exit {proc.returncode}) before {what}: "
                                 + proc.stdout.read()[-2000:] + proc.stderr.read()[-2000:])
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _rows(out):
    with open(out / "campaign.csv") as f:
        return {r["id"]: r for r in csv.DictReader(f)}


@pytest.mark.serial("ray")
def test_a_campaign_on_a_local_ray_completes_resumes_and_reports_a_failed_mission(tmp_path):
    f = _campaign(tmp_path, {"name": "four", "matrix": {"trajectories": ["hop.yaml"], "controllers": ["lqri", "pid"],
                                                        "seeds": [0, 1]}})
    out = tmp_path / "out"
    mark = f"TILTROTOR_TEST_MARK={os.urandom(8).hex()}"
    rays = _ray_processes()
    p = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.tools.campaign", str(f), "--out", str(out),
                          "--num-cpus", "2", "--cpus-per-mission", "1"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=dict(os.environ, TILTROTOR_TEST_MARK=mark[20:]))
    try:
        # the mission made to fail: its recorder is killed once it runs (a node that crashes)
        # (a mission flies in runs/.flights/<id>-<flight>/ until the campaign takes its result)
        victim = _wait_for(lambda: [q for q in _pids_naming(out / "runs" / ".flights" / "hop-pid-s0-1" / "bag")], 240,
                           "hop-pid-s0's recorder", p)
        listeners = _ray_listeners()
        os.kill(victim[0], signal.SIGKILL)
        stdout, stderr = p.communicate(timeout=400)
    finally:
        p.kill()
    assert p.returncode == 1, stdout[-3000:] + stderr[-3000:]
    assert listeners and all(a.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:")) for a, _ in listeners), listeners
    rows = _rows(out)
    assert sorted(rows) == ["hop-lqri-s0", "hop-lqri-s1", "hop-pid-s0", "hop-pid-s1"]
    assert {i: r["status"] for i, r in rows.items()} == {"hop-lqri-s0": "completed", "hop-lqri-s1": "completed",
                                                         "hop-pid-s0": "failed", "hop-pid-s1": "completed"}
    assert "recorder" in rows["hop-pid-s0"]["reason"] and rows["hop-pid-s0"]["exit_code"] == "1", rows["hop-pid-s0"]
    for i in ("hop-lqri-s0", "hop-lqri-s1", "hop-pid-s1"):
        s = json.loads((out / "runs" / i / "summary.json").read_text())
        assert s["completed"] and rows[i]["verdict"] == s["verdict"] and float(rows[i]["sim_time_s"]) == 3.0
        assert has_footer(out / "runs" / i / "bag" / "bag.mcap")
    recs = [json.loads((out / "runs" / i / "mission.json").read_text()) for i in rows]
    overlapping = [(a, b) for k, a in enumerate(recs) for b in recs[k + 1:]
                   if a["started"] < b["ended"] and b["started"] < a["ended"]]
    assert overlapping, "no two missions ran at once on 2 CPUs with 1 CPU each"
    assert all(a["ros_domain_id"] != b["ros_domain_id"] for a, b in overlapping), recs
    assert all(isinstance(r["ros_domain_id"], int) and r["ros_domain_id"] != int(os.environ["ROS_DOMAIN_ID"])
               for r in recs)
    assert {r["nice"] for r in recs} == {os.nice(0)}, "the missions do not run at the campaign's priority"
    assert "FAILED" in stdout and "NOT ALL COMPLETED: 3 of 4 completed, 1 failed" in stdout, stdout
    assert "had not ended" not in stderr, stderr[-3000:]     # its local Ray and missions all ended in time
    assert (out / "report.md").is_file() and (out / "rmse_by_controller.png").is_file()
    assert (out / "verdicts.png").is_file()
    s = json.loads((out / "campaign.json").read_text())
    assert (s["completed"], s["failed"], s["flown_now"]) == (3, 1, 4) and s["missions_per_hour"] > 0
    assert not _pids_with_env(mark), "processes the campaign started still run"
    assert not _ray_processes() - rays, "Ray processes of the campaign still run"
    before = {i: (out / "runs" / i / "mission.json").stat().st_mtime_ns for i in rows}

    # a rerun resumes: nothing is flown again (the failed mission stays failed)
    r = _cli(f, "--out", out, "--num-cpus", "2", "--cpus-per-mission", "1", timeout=300)
    assert r.returncode == 1 and "0 flown" in r.stdout, r.stdout[-3000:] + r.stderr[-3000:]
    assert {i: (out / "runs" / i / "mission.json").stat().st_mtime_ns for i in rows} == before
    # and flies the failed one again when asked
    r = _cli(f, "--out", out, "--num-cpus", "2", "--cpus-per-mission", "1", "--retry-failed", timeout=300)
    assert r.returncode == 0 and "DONE: 4 of 4 completed" in r.stdout and "1 flown" in r.stdout, r.stdout[-3000:]
    assert _rows(out)["hop-pid-s0"]["status"] == "completed"


@pytest.mark.serial("ray")
def test_ctrl_c_stops_a_campaign_finishes_its_bags_and_leaves_nothing_running(tmp_path):
    # a minute of hover: the missions are in flight whenever the interruption comes, however loaded the machine
    (tmp_path / "long_hover.yaml").write_text(yaml.safe_dump({
        "name": "long_hover", "description": "test: hover for a minute",
        "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.3]}, {"t": 60.0, "position": [0.0, 0.0, 1.3]}]}))
    # four missions on two CPUs: two fly, two wait for a CPU and never start
    f = _campaign(tmp_path, {"name": "stop", "matrix": {"trajectories": ["long_hover.yaml"],
                                                        "controllers": ["lqri", "pid"], "seeds": [0, 1]}})
    out = tmp_path / "out"
    mark = f"TILTROTOR_TEST_MARK={os.urandom(8).hex()}"
    rays = _ray_processes()
    p = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.tools.campaign", str(f), "--out", str(out),
                          "--num-cpus", "2", "--cpus-per-mission", "1"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         env=dict(os.environ, TILTROTOR_TEST_MARK=mark[20:]))
    try:
        flights = out / "runs" / ".flights"
        _wait_for(lambda: len({q for d in flights.glob("*") for q in _pids_naming(d / "bag")}) >= 2
                  and all("sim " in (d / "mission.log").read_text() for d in flights.glob("*")
                          if (d / "mission.log").exists()), 240, "two missions in flight", p)
        os.killpg(p.pid, signal.SIGINT)                  # as a terminal's Ctrl-C: the whole process group
        stdout, stderr = p.communicate(timeout=300)
    finally:
        p.kill()
    assert p.returncode == 130, stdout[-3000:] + stderr[-3000:]
    assert "STOPPED by SIGINT" in stdout and f"Resume with: scripts/campaign.sh {f} --out {out}" in stdout, stdout
    assert not _pids_with_env(mark), "processes the campaign started (missions, nodes) still run"
    assert not _ray_processes() - rays, "Ray processes of the campaign still run"
    rows = _rows(out)
    flying = [i for i, r in rows.items() if (out / "runs" / i / "bag").exists()]
    assert len(flying) >= 2 and all(rows[i]["status"] == "interrupted" for i in flying), rows
    waiting = [i for i in rows if i not in flying]
    assert len(waiting) == 4 - len(flying) and all(rows[i]["status"] == "not_flown" for i in waiting), rows
    counts = json.loads((out / "campaign.json").read_text())
    assert counts["interrupted"] == len(flying) and counts["not_flown"] == len(waiting), counts
    for i in flying:
        assert has_footer(out / "runs" / i / "bag" / "bag.mcap"), i
        assert json.loads((out / "runs" / i / "summary.json").read_text())["stopped"]["kind"] == "interrupted"


@pytest.mark.full
@pytest.mark.serial("ray")
def test_address_flies_on_a_running_ray_head(tmp_path):
    """A Ray head started here on loopback with a token of its own, as a user starts one from the project's
    environment; the campaign joins it with --address (a second node on the same host is refused by Ray on
    loopback: "Multi-node Ray clusters are not supported", so this cluster has one node)."""
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_AUTH_MODE="token",
               RAY_AUTH_TOKEN=os.urandom(16).hex())
    ray_bin = Path(sys.executable).parent / "ray"
    temp = Path(f"/tmp/trhead-{os.getpid()}")
    port = 6400 + os.getpid() % 1000
    rays = _ray_processes()
    head = subprocess.run([ray_bin, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                           "--num-cpus", "2", "--include-dashboard", "false", "--disable-usage-stats",
                           "--temp-dir", str(temp)], capture_output=True, text=True, env=env, timeout=120)
    client = {k: v for k, v in env.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}   # as a user's shell
    try:
        assert head.returncode == 0, head.stdout + head.stderr
        f = _campaign(tmp_path, {"name": "remote", "matrix": {"trajectories": ["hop.yaml"],
                                                               "controllers": ["lqri", "pid"]}})
        out = tmp_path / "out"
        r = _cli(f, "--out", out, "--address", f"127.0.0.1:{port}", timeout=400, env=client)
        assert r.returncode == 0 and "DONE: 2 of 2 completed" in r.stdout, r.stdout[-3000:] + r.stderr[-3000:]
        assert f"on the Ray cluster at 127.0.0.1:{port}" in r.stdout
        a, b = (json.loads((out / "runs" / i / "mission.json").read_text()) for i in ("hop-lqri-s0", "hop-pid-s0"))
        assert a["status"] == b["status"] == "completed"
        # the default request, 2 CPUs, on a node of 2: one mission at a time (a task waiting on Ray would give
        # its CPUs back meanwhile: a first version asked an actor every second, and two missions flew at once)
        assert a["ended"] <= b["started"] or b["ended"] <= a["started"], (a, b)
        # a request larger than any node of the cluster is refused before anything flies
        r = _cli(f, "--out", tmp_path / "big", "--address", f"127.0.0.1:{port}", "--cpus-per-mission", "3",
                 timeout=120, env=client)
        assert r.returncode == 2 and "no node of the cluster has that many CPUs (the largest has 2)" in r.stderr, \
            r.stderr
        assert not (tmp_path / "big" / "runs").exists() or not any((tmp_path / "big" / "runs").iterdir())
    finally:
        for q, _ in _ray_processes() - rays:                     # the test's head and its agents
            try:
                os.kill(q, signal.SIGKILL)
            except ProcessLookupError:
                pass
        _wait_for(lambda: not _ray_processes() - rays, 60, "the test's Ray head to stop")
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.serial("ray")
def test_an_address_that_answers_nothing_is_said_at_once(tmp_path):
    f = _campaign(tmp_path, {"name": "none", "matrix": {"trajectories": ["hop.yaml"]}})
    r = _cli(f, "--out", tmp_path / "out", "--address", "127.0.0.1:9", timeout=60)
    assert r.returncode == 2 and "--address 127.0.0.1:9: nothing answers there" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_worker_that_does_not_see_the_campaign_directory_sends_the_run_back(tmp_path):
    """fly_task (the body of a Ray task, called here without Ray) on a host where --out is not the campaign's
    (its token differs): it flies into a directory of its own and returns the run as an archive; unpack puts
    it where the campaign keeps it."""
    from tiltrotor_ros.graph import engine

    f = _campaign(tmp_path, {"name": "far", "matrix": {"trajectories": ["hop.yaml"]}})
    (m,) = load_campaign(f).missions
    runs = tmp_path / "out" / "runs"
    runs.mkdir(parents=True)
    (tmp_path / "out" / engine.TOKEN).write_text("the campaign's")
    env = {k: v for k, v in os.environ.items()}
    try:
        rec = engine.fly_task(m.as_dict(), str(ROOT), str(runs / m.id), "another campaign's")
    finally:
        os.environ.clear()
        os.environ.update(env)
    assert rec["status"] == "completed" and rec["archive"] and not (runs / m.id).exists(), rec.get("reason")
    engine.unpack(rec, runs)
    assert "archive" not in rec
    s = json.loads((runs / m.id / "summary.json").read_text())
    assert s["completed"] and s["sim_time_s"] == 3.0 and has_footer(runs / m.id / "bag" / "bag.mcap")
    assert json.loads((runs / m.id / "mission.json").read_text())["status"] == "completed"


@pytest.mark.parametrize("filters", [True, False], ids=["tarfile filters", "Python before 3.11.4"])
def test_a_returned_run_archive_is_unpacked_only_inside_its_run_directory(tmp_path, monkeypatch, filters):
    """engine.unpack puts a worker's run archive under runs/<id>/, with tarfile's data filter where this Python
    has one and with its own check where it has not (Debian's 3.11.2): a member outside is refused."""
    import io
    import tarfile

    from tiltrotor_ros.graph import engine

    if not filters:
        monkeypatch.delattr(tarfile, "data_filter", raising=False)

    def archive(names):
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w") as tar:
            for name in names:
                info = tarfile.TarInfo(name)
                info.size = len(name)
                tar.addfile(info, io.BytesIO(name.encode()))
        return buf.getvalue()

    runs = tmp_path / "runs"
    runs.mkdir()
    rec = {"id": "m1", "archive": archive(["m1/summary.json", "m1/bag/bag.mcap"])}
    engine.unpack(rec, runs)
    assert (runs / "m1" / "bag" / "bag.mcap").read_text() == "m1/bag/bag.mcap" and "archive" not in rec
    with pytest.raises((engine.CampaignError, tarfile.TarError)):
        engine.unpack({"id": "m2", "archive": archive(["m2/ok", "../outside"])}, runs)
    assert not (tmp_path / "outside").exists()


@pytest.mark.serial("ray")
def test_a_local_ray_writes_no_token_into_the_home(tmp_path):
    """Ray's local instance has token authentication on and writes a new token into ~/.ray/auth_token when it
    finds none (readable by the other local users there); the campaign's gives it one in its environment."""
    home = tmp_path / "home"
    home.mkdir()
    code = ("import pathlib, sys\nfrom tiltrotor_ros.graph import engine\n"
            "ray = engine.start(None, 1, pathlib.Path(sys.argv[1]))\n"
            "f = ray.remote(lambda: 42)\nprint('task', ray.get(f.remote()))\nray.shutdown()\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
    r = subprocess.run([sys.executable, "-c", code, f"/tmp/trtok-{os.getpid()}"], capture_output=True, text=True,
                       timeout=180, env=dict(env, HOME=str(home)))
    shutil.rmtree(f"/tmp/trtok-{os.getpid()}", ignore_errors=True)
    assert r.returncode == 0 and "task 42" in r.stdout, r.stdout[-2000:] + r.stderr[-3000:]
    assert not (home / ".ray").exists(), sorted(str(p) for p in home.rglob("*"))


def test_a_checkout_is_known_by_its_commit_and_its_uncommitted_changes(tmp_path):
    from tiltrotor_ros.graph.engine import checkout_id

    repo = tmp_path / "repo"
    (repo / "scripts").mkdir(parents=True)
    assert checkout_id(repo) == {"checkout": False, "commit": None, "changes": None}     # no scripts/env.sh
    (repo / "scripts" / "env.sh").write_text("# env\n")
    assert checkout_id(repo) == {"checkout": True, "commit": None, "changes": None}      # not a git checkout
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(git + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "."], check=True)
    subprocess.run(git + ["commit", "-q", "-m", "one"], check=True)
    head = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert checkout_id(repo) == {"checkout": True, "commit": head, "changes": None}
    (repo / "scripts" / "env.sh").write_text("# env, edited\n")
    a = checkout_id(repo)
    (repo / "scripts" / "env.sh").write_text("# env, edited otherwise\n")
    b = checkout_id(repo)
    assert a["commit"] == b["commit"] == head and None not in (a["changes"], b["changes"])
    assert a["changes"] != b["changes"], "two different edits of the same commit look alike"


def test_a_staged_flight_is_taken_only_when_it_finished_and_never_over_a_finished_run(tmp_path):
    from tiltrotor_ros.graph.engine import FLIGHTS, _adopt_staged, read_record

    runs = tmp_path / "runs"

    def flight(mid, n, status):
        d = runs / FLIGHTS / f"{mid}-{n}"
        d.mkdir(parents=True)
        (d / "mission.json").write_text(json.dumps({"id": mid, "flight": n, "status": status}))

    flight("m", 1, "interrupted")
    flight("m", 2, "running")
    flight("m-b", 1, "completed")          # another mission whose id starts with this one's
    _adopt_staged(runs, "m", finished_only=True)
    assert read_record(runs / "m") is None                    # the newest flight of m is still running
    _adopt_staged(runs, "m", finished_only=False)            # the driver gives it up: taken as it is
    assert read_record(runs / "m")["flight"] == 2 and read_record(runs / "m-b") is None
    flight("m", 3, "completed")
    _adopt_staged(runs, "m", finished_only=True)
    assert read_record(runs / "m")["flight"] == 3
    flight("m", 4, "completed")
    _adopt_staged(runs, "m", finished_only=True)             # m has a finished run: kept
    assert read_record(runs / "m")["flight"] == 3
    _adopt_staged(runs, "m-b", finished_only=True)
    assert read_record(runs / "m-b")["status"] == "completed"


def test_the_cluster_costs_tool_refuses_bad_input_before_it_makes_anything(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.cluster_costs", "--profiles", "wired,nosuch",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    said = "link profile nosuch: no such file" if os.geteuid() == 0 else "run this as root"
    assert said in r.stderr and "Traceback" not in r.stderr and not (tmp_path / "out").exists(), r.stderr


def _ray_worker_above(pid: int) -> int | None:
    """The Ray worker process (title ray::...) that ``pid`` descends from, or None."""
    while pid > 1:
        try:
            if (Path("/proc") / str(pid) / "cmdline").read_bytes().startswith(b"ray::"):
                return pid
            pid = int((Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            return None
    return None


@pytest.mark.full
@pytest.mark.serial("ray")
def test_a_mission_whose_ray_worker_dies_is_flown_again_on_the_same_live_node(tmp_path):
    f = _campaign(tmp_path, {"name": "crash", "matrix": {"trajectories": ["hop.yaml"], "controllers": ["lqri"],
                                                         "seeds": [0, 1]}})
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.tools.campaign", str(f), "--out", str(out),
                          "--num-cpus", "1", "--cpus-per-mission", "1"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        # the first flight of hop-lqri-s0 in the air: its Ray worker (the mission's parent) killed, the node lives
        mission = _wait_for(lambda: _pids_naming(out / "runs" / ".flights" / "hop-lqri-s0-1" / "bag"), 240,
                            "hop-lqri-s0's first flight", p)
        worker = _ray_worker_above(mission[0])
        assert worker is not None, mission
        os.kill(worker, signal.SIGKILL)
        stdout, stderr = p.communicate(timeout=400)
    finally:
        p.kill()
    assert p.returncode == 0, stdout[-3000:] + stderr[-3000:]
    rows = _rows(out)
    assert {i: r["status"] for i, r in rows.items()} == {"hop-lqri-s0": "completed", "hop-lqri-s1": "completed"}
    rec = json.loads((out / "runs" / "hop-lqri-s0" / "mission.json").read_text())
    assert rec["flight"] == 2 and len(rec["flights_lost"]) == 1 and rows["hop-lqri-s0"]["flights"] == "2", rec
    assert rec["node"] == rec["flights_lost"][0]["node"] == "127.0.0.1", rec      # the same node, still alive
    assert "not used again" not in stdout and "flight 1 of hop-lqri-s0 lost on node 127.0.0.1" in stdout, stdout
    assert rows["hop-lqri-s1"]["flights"] == "1" and not (out / "runs" / ".flights").exists()


def test_a_node_timeout_that_is_not_a_number_of_seconds_is_refused(tmp_path):
    f = _campaign(tmp_path, {"name": "t", "matrix": {"trajectories": ["hop.yaml"]}})
    for bad in ("0", "-5", "inf", "nan", "1e300"):
        r = _cli(f, "--out", tmp_path / "out", "--node-timeout", bad, timeout=120)
        assert r.returncode == 2 and "--node-timeout" in r.stderr and "Traceback" not in r.stderr, (bad, r.stderr)
        assert not (tmp_path / "out").exists()
