"""The node contract (docs/contract.md): a node of the user's in place of a built-in one (scripts/run.sh --node),
the example controller of examples/se3_controller flown, checked (scripts/check_node.sh) and compared in a
campaign, and what the run and the check say of nodes that break the contract."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

from conftest import HOP
from tiltrotor_ros.graph.run import outside_readers

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "se3_controller"
SE3 = f"{sys.executable} -m se3_controller.node"
BROKEN = f"{sys.executable} {ROOT / 'test' / 'broken_node.py'}"


def _env():
    """This environment with the example's package on PYTHONPATH (as its README says to run it)."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(EXAMPLE), os.environ.get("PYTHONPATH")])))


def _mission(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=_env())


def _check(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.check_node", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=_env())


@pytest.fixture(scope="module")
def strict(tmp_path_factory):
    """Parameter files that make the contract's limits short, by the broken mode they are for: a tick answered after
    30 ms is past its deadline, 10 of them in a row end the run; for a silent node also an announcement within 3 s
    (only for it: beside two CPU hogs a node that does announce itself can take longer than that to start)."""
    d = tmp_path_factory.mktemp("strict")
    files = {}
    for name, graph in (("strict", {}), ("silent", {"graph": {"outside_announce_timeout": 3.0}})):
        files[name] = d / f"{name}.yaml"
        files[name].write_text(yaml.safe_dump({"/**": {"ros__parameters": {
            **graph, "sim": {"lockstep_deadline": 0.03, "lockstep_deadline_ticks": 10}}}}))
    return lambda mode: files["silent" if mode == "silent" else "strict"]


def test_an_outside_node_waits_for_the_nodes_that_will_subscribe_to_its_topics():
    nodes = ["recorder", "estimator", "controller", "allocator", "trajectory", "viz"]
    one = ("estimator", "allocator", "trajectory", "recorder", "viz")       # the NUC process without the controller
    # in the NUC process the recorder records what the allocator takes: the allocator stands for it
    assert outside_readers("controller", nodes, one, feeds_viz=True) == \
        "allocator@/nuc/jerk_command,recorder@/nuc/controller_status"
    # each node in its own process: the recorder subscribes itself
    assert outside_readers("controller", nodes, (), feeds_viz=True) == \
        "allocator@/nuc/jerk_command,recorder@/nuc/jerk_command,recorder@/nuc/controller_status"
    # the visualisation fed by the recorder has no subscription of its own; a listened topic adds the listener
    assert outside_readers("trajectory", nodes, (), feeds_viz=True, listened=("/nuc/reference",)) == \
        "controller@/nuc/reference,recorder@/nuc/reference,run_listener@/nuc/reference"
    assert outside_readers("trajectory", nodes, (), feeds_viz=False) == \
        "controller@/nuc/reference,viz@/nuc/reference,recorder@/nuc/reference"


@pytest.mark.parametrize("args, says", [
    (["--node", "planner=python3"], "--node planner=...: no such role; one of estimator, controller"),
    (["--node", "controller="], "--node controller=: give the command"),
    (["--node", "controller=no_such_program_here --x"], "no_such_program_here is not on PATH"),
    (["--node", "controller=./no/such/file.py"], "is not an executable file"),
    (["--node", "controller"], "--node controller: give ROLE=COMMAND"),
    (["--node", "controller=python3", "--node", "controller=python3"], "given twice"),
    (["--node", "controller=python3", "--controller", "pid"], "name it with a name that is not a built-in one"),
    (["--controller", "se3"], "--controller 'se3': one of lqri, pid"),
])
def test_bad_node_options_are_refused_before_anything_starts(tmp_path, hop_file, args, says):
    r = _mission("--trajectory", hop_file, "--out", tmp_path / "run", *args, timeout=60)
    assert r.returncode == 2 and says in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and not (tmp_path / "run").exists()


def _example_law():
    sys.path.insert(0, str(EXAMPLE))
    try:
        from se3_controller.controller import Gains, SE3Controller
    finally:
        sys.path.remove(str(EXAMPLE))
    return Gains, SE3Controller


def test_the_example_law_holds_the_weight_and_tracks_without_ros(monkeypatch):
    """The example's law on its own: at rest on the reference its wrench is the weight (in the body frame of a
    tilted vehicle too) and its rate zero; in the plant's closed loop without ROS (sim/loop.py, the law in place of
    the LQRI, on the estimator) it holds a hover within a millimetre."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from tiltrotor_ros.controllers import ControllerKind
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.control import JerkCommand, Reference
    from tiltrotor_ros.core.vehicle import Vehicle
    from tiltrotor_ros.sim import loop
    from tiltrotor_ros.sim.loop import hold

    Gains, SE3Controller = _example_law()
    v = Vehicle.from_params(P.load())
    c = SE3Controller(v.mass, v.inertia, v.com_offset, v.gravity, Gains())
    z = np.zeros(3)
    R = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    ref = Reference(p=np.array([1.0, 2.0, 1.5]), v=z, a=z, j=z, R=R, omega=z, psi=z, zeta=z)
    out = c.update(0.0, ref.p, z, z, R, z, z, ref)
    np.testing.assert_allclose(c.wrench(R, z, z, z)[0], v.mass * R.T @ [0.0, 0.0, v.gravity])
    np.testing.assert_allclose(out.force_rate, 0.0, atol=1e-9)
    np.testing.assert_allclose(out.torque_rate, 0.0, atol=1e-9)
    assert out.position_error == 0.0 and out.attitude_error < 1e-6

    class Law:                                   # the sim loop's controller interface (tiltrotor_ros/controllers/)
        def __init__(self):
            self.c = SE3Controller(v.mass, v.inertia, v.com_offset, v.gravity, Gains())

        def update(self, t, s, r):
            o = self.c.update(t, s.p, s.v, s.a, s.R, s.omega, s.psi, r)
            return JerkCommand(o.jerk_body, o.angular_jerk_body, o.force_rate, o.torque_rate, np.zeros(24))

        def saturated(self):
            return False

    kind = ControllerKind("se3", "", lambda vehicle, params: Law())
    monkeypatch.setattr(loop, "make_controller", kind.build)
    params = P.load().with_overrides({"sim.initial.position": (0.0, 0.0, 1.3)})
    ticks, _ = loop.simulate(params, 3.0, hold((0.0, 0.0, 1.3)), estimator=True)
    from tiltrotor_ros.sim.metrics import tracking_errors

    pos, att = tracking_errors(ticks)
    assert np.abs(pos[100:]).max() < 0.005 and np.rad2deg(np.abs(att[100:]).max()) < 0.5


@pytest.mark.parametrize("trajectory, ticks", [
    ("hop", 301),                                       # the test hop (3 s)
    pytest.param("a_figure_eight", 2941, marks=pytest.mark.full),   # the paper's trajectory (a), 29.4 s
])
def test_the_example_controller_flies_in_place_of_the_built_in_one(tmp_path, hop_file, trajectory, ticks):
    out = tmp_path / "run"
    r = _mission("--trajectory", hop_file if trajectory == "hop" else trajectory, "--node", f"controller={SE3}",
                 "--controller", "se3", "--viz", "off", "--out", out, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["verdict"] == "tracked" and s["verdict_reasons"] == [], s["verdict_reasons"]
    assert s["controller"] == "se3" and s["ticks_compared"] == s["ticks_flown"] == ticks
    assert s["outside_nodes"] == {"controller": {"command": SE3.split(), "log": "controller.log"}}
    assert r.stdout.strip().splitlines()[-1].startswith("TRACKED")
    # its own output in the run directory; the NUC process held the other nodes
    assert "ready: announced on /graph/ready" in (out / "controller.log").read_text()
    run = json.loads((out / "run.json").read_text())
    assert "controller" not in run["composed"] and "allocator" in run["composed"]
    # the bag holds its answers: one per tick, from it (its status names it)
    with AnyReader([out / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/nuc/controller_status", "/nuc/jerk_command")]
        msgs = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(connections=conns)]
    assert {m.controller for t, m in msgs if t == "/nuc/controller_status"} == {"se3"}
    assert sum(t == "/nuc/jerk_command" for t, _ in msgs) == ticks


@pytest.mark.full
@pytest.mark.exclusive
def test_the_example_controller_flies_in_real_time(tmp_path, hop_file):
    """Real time: the plant paces to the wall clock and flies the newest command it has; the outside controller
    answers through DDS like the built-in one (the figures of a real-time run depend on the machine: the run
    completes and is judged, not lost)."""
    out = tmp_path / "run"
    r = _mission("--trajectory", hop_file, "--node", f"controller={SE3}", "--controller", "se3", "--viz", "off",
                 "--realtime", "--out", out)
    s = json.loads((out / "summary.json").read_text())
    assert r.returncode == 0 and s["completed"] and s["verdict"] in ("tracked", "degraded"), \
        r.stdout[-2000:] + r.stderr[-2000:]
    # how many of the 301 ticks get a command in time depends on the load (301 idle, 225 beside two CPU hogs): that
    # the vehicle was flown by them is the verdict's
    assert s["realtime"] and s["controller"] == "se3" and s["commands_accepted"] > 0
    assert "ready: announced" in (out / "controller.log").read_text()


def test_the_example_controller_conforms(hop_seed7, tmp_path):
    run, _ = hop_seed7
    r = _check("controller", SE3, "--bag", run, "--out", tmp_path / "check")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "CONFORMS" in r.stdout
    c = json.loads((tmp_path / "check" / "check.json").read_text())
    assert c["conforms"] and c["answered"] == c["ticks"] == 301 and c["reasons"] == []
    assert 0 < c["latency_s"]["p50"] <= c["latency_s"]["p99"] <= c["latency_s"]["max"]
    assert c["outputs"]["/nuc/jerk_command"] == 301


@pytest.mark.parametrize("mode, says", [
    ("nan", "on /nuc/jerk_command with NaN or infinite values"),
    ("wrong_type", "publishes /nuc/jerk_command as std_msgs/msg/String"),
    ("silent", "it did not announce itself on /graph/ready within 3 s"),
    pytest.param("late", "10 answers in a row after sim.lockstep_deadline = 0.03 s", marks=pytest.mark.full),
])
def test_a_broken_copy_fails_the_check_with_its_reason(hop_seed7, tmp_path, strict, mode, says):
    run, _ = hop_seed7
    r = _check("controller", f"{BROKEN} {mode}", "--bag", run, "--out", tmp_path / "check", "--params-file",
               strict(mode))
    assert r.returncode == 1, r.stdout[-3000:] + r.stderr[-3000:]
    assert "DOES NOT CONFORM" in r.stdout and says in r.stdout, r.stdout[-3000:]
    c = json.loads((tmp_path / "check" / "check.json").read_text())
    assert not c["conforms"] and any(says in x for x in c["reasons"]), c["reasons"]


def test_the_check_refuses_bad_input(tmp_path, hop_seed7):
    run, _ = hop_seed7
    r = _check("planner", SE3, "--bag", run, "--out", tmp_path / "a", timeout=60)
    assert r.returncode == 2 and "role 'planner'" in r.stderr
    r = _check("controller", "no_such_program_here", "--bag", run, "--out", tmp_path / "b", timeout=60)
    assert r.returncode == 2 and "is not on PATH" in r.stderr
    r = _check("controller", SE3, "--bag", tmp_path / "nothing", "--out", tmp_path / "c", timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]


@pytest.mark.parametrize("mode, kind, says", [
    ("exit", "node_died", "exited with 3"),
    ("silent", "contract", "did not announce itself on /graph/ready within 3 s"),
    pytest.param("wrong_type", "contract", "publishes /nuc/jerk_command as std_msgs/msg/String",
                 marks=pytest.mark.full),
    pytest.param("late", "late", "the answers came too late", marks=pytest.mark.full),
])
def test_a_broken_outside_node_stops_the_run_naming_it(tmp_path, hop_file, strict, mode, kind, says):
    out = tmp_path / "run"
    r = _mission("--trajectory", hop_file, "--node", f"controller={BROKEN} {mode}", "--viz", "off", "--params-file",
                 strict(mode), "--out", out)
    assert r.returncode == 1, r.stdout[-2000:] + r.stderr[-3000:]
    stopped = [x for x in r.stdout.splitlines() if x.startswith("STOPPED:")]
    assert stopped and f"the outside controller ({BROKEN} {mode})" in stopped[0], r.stdout[-3000:]
    assert says in stopped[0], stopped[0]
    s = json.loads((out / "summary.json").read_text())
    assert not s["completed"] and s["stopped"]["kind"] == kind and s["stopped"]["node"] == "controller"
    assert says in s["stopped"]["reason"] and s["outside_nodes"]["controller"]["command"][-1] == mode
    # a bag begun is finished; a run stopped before the recorder opened one (a node that exits or shows a wrong
    # type within a second, under load) has none. After ticks were flown there is one.
    assert s["bag_complete"] or not (out / "bag" / "bag.mcap").exists()
    if mode == "late":
        assert s["bag_complete"]
    if mode == "exit":                   # its output is quoted from its log
        assert "broken: exiting with 3" in s["stopped"]["reason"]


def test_an_outside_node_that_fails_after_the_flight_is_named(tmp_path, hop_file):
    """A node that flies the whole trajectory and exits with an error when it is stopped: the flight is whole
    (completed, judged, the bag finished), the run is not (exit 1, the node and its code named)."""
    out = tmp_path / "run"
    r = _mission("--trajectory", hop_file, "--node", f"controller={BROKEN} unclean", "--viz", "off", "--out", out)
    assert r.returncode == 1, r.stdout[-2000:] + r.stderr[-3000:]
    stopped = [x for x in r.stdout.splitlines() if x.startswith("STOPPED:")]
    assert stopped and stopped[0].startswith(f"STOPPED: the outside controller ({BROKEN} unclean) exited with 3 "
                                             "after the flight's end"), r.stdout[-3000:]
    assert r.stdout.strip().endswith("summary.json says completed: true"), r.stdout[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["verdict"] == "tracked" and s["bag_complete"], s
    assert s["stopped"]["kind"] == "node_died" and s["stopped"]["node"] == "controller"
    assert s["stopped"]["node_exit_codes"]["controller"] == 3 and "broken: stopped" in s["stopped"]["reason"]
    assert s["ticks_compared"] == s["ticks_flown"] == 301


@pytest.mark.full
@pytest.mark.serial("ray")
def test_a_campaign_compares_the_example_with_lqri_and_pid(tmp_path):
    (tmp_path / "hop.yaml").write_text(yaml.safe_dump(HOP))
    short = dict(HOP, name="short", waypoints=[dict(w, position=[-p for p in w["position"][:2]] + w["position"][2:])
                                               for w in HOP["waypoints"]])
    (tmp_path / "back.yaml").write_text(yaml.safe_dump(short))
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump({"name": "se3_vs_paper", "nodes": {"se3": {"controller": SE3}},
                                 "matrix": {"trajectories": ["hop.yaml", "back.yaml"],
                                            "controllers": ["lqri", "pid", "se3"]}}))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.campaign", str(f), "--out", str(out),
                        "--num-cpus", "2", "--cpus-per-mission", "1"], capture_output=True, text=True, timeout=900,
                       env=_env())
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    import csv

    with open(out / "campaign.csv") as fh:
        rows = {x["id"]: x for x in csv.DictReader(fh)}
    assert sorted(rows) == sorted(f"{t}-{c}-s0" for t in ("hop", "back") for c in ("lqri", "pid", "se3"))
    assert all(x["status"] == "completed" and x["verdict"] == "tracked" for x in rows.values()), rows
    s = json.loads((out / "runs" / "hop-se3-s0" / "summary.json").read_text())
    assert s["controller"] == "se3" and "controller" in s["outside_nodes"]
    report = (out / "report.md").read_text()
    assert all(c in report for c in ("lqri", "pid", "se3"))


def test_the_example_campaign_file_is_valid():
    from tiltrotor_ros.graph.campaign import load_campaign

    c = load_campaign(ROOT / "examples" / "campaigns" / "se3_vs_paper.yaml")
    se3 = [m for m in c.missions if m.controller == "se3"]
    assert len(c.missions) == 6 and len(se3) == 2
    assert all(m.nodes == {"controller": "python3 -m se3_controller.node"} for m in se3)
    assert "--node" in se3[0].mission_args(Path("/tmp/x"))
