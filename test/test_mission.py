"""The main job end to end (headless): the whole graph flies a short trajectory; the tracking error is
measured on the ground truth; the bag holds every topic at its rate and two independent readers decode
it; a bad waypoint file stops the job before anything starts."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from conftest import SHORT

ROOT = Path(__file__).resolve().parents[1]

def mission(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_short_mission_end_to_end(short_run):
    out, r = short_run
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    for key in ("trajectory", "controller", "seed", "completed", "sim_time_s", "wall_time_s", "real_time_factor",
                "position_rmse_m", "attitude_rmse_rad", "position_max_error_m", "attitude_max_error_rad",
                "eta_f_mean", "saturation_fraction", "bag"):
        assert key in s
    assert s["completed"] and s["sim_time_s"] == pytest.approx(5.0) and s["controller"] == "lqri"
    assert s["verdict"] == "tracked" and s["verdict_reasons"] == [] and s["failsafe_episodes"] == []
    assert s["flight_volume_exit"] is None
    assert r.stdout.strip().splitlines()[-1].startswith("TRACKED")
    assert np.linalg.norm(list(s["position_rmse_m"].values())) < 0.03
    assert s["attitude_max_error_rad"] < np.deg2rad(5)
    for png in ("tracking.png", "errors.png", "actuators.png", "power.png"):
        assert (out / png).stat().st_size > 10_000
    # the bag: every topic with the count of its rate, nothing lost at the start (the start-up handshake
    # makes the plant wait until every publisher matched the recorder), and nothing twice (a lockstep
    # tick is published once)
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    with AnyReader([out / "bag"]) as reader:
        decoded = {}
        for c, _, raw in reader.messages():
            decoded.setdefault(c.topic, []).append(reader.deserialize(raw, c.msgtype))
    # the estimator answers its INITIALIZING ticks (before the first pose) with a status only
    initializing = sum(m.state == 0 for m in decoded["/nuc/estimator_status"])
    ticks = 5 * 100 + 1                                  # t = 0, 0.01, ..., 5.0
    expected = {t: ticks for t in ("/clock", "/pixhawk/imu", "/pixhawk/actuator_state", "/sim/ground_truth",
                                   "/sim/ground_truth_acceleration", "/sim/imu_bias", "/nuc/jerk_command",
                                   "/pixhawk/actuator_command", "/nuc/allocation_status", "/nuc/reference",
                                   "/nuc/controller_status", "/nuc/estimator_status", "/sim/power")}
    expected |= {"/nuc/odometry": ticks - initializing, "/nuc/acceleration": ticks - initializing,
                 "/vicon/omav/pose": 5 * 20,             # measured at 0, 0.05, ..., published 20 ms later
                 "/sim/plant_status": 5 * 10 + 1}        # every 10th tick and the last
    assert 0 < initializing <= 3
    for topic, n in expected.items():
        assert counts[topic] == n, (topic, counts[topic], n)
        assert len(decoded[topic]) == counts[topic]
    # and the summary was judged on every tick too: it is judged from the bag (graph/judge.py)
    assert s["ticks_compared"] == s["ticks_flown"] == ticks and s["bag_read_complete"] and not s["judged_note"]
    refs = decoded["/nuc/reference"]
    assert refs[-1].position.x == pytest.approx(0.4)
    # the energy: the plant's last /sim/power, as the summary says; a 0.4 m hop of 5 s costs about what 5 s of
    # hover cost (the hand-checked hover power of test_energy), a little more
    power = decoded["/sim/power"]
    assert s["energy_j"] == pytest.approx(power[-1].energy, rel=1e-12)
    assert s["rotor_energy_j"] == pytest.approx(list(power[-1].rotor_energy), rel=1e-12)
    assert s["mean_power_w"] == pytest.approx(s["energy_j"] / 5.0, rel=1e-12)
    assert s["peak_power_w"] == pytest.approx(max(m.power for m in power), rel=1e-12)
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.vehicle import Vehicle
    hover = Vehicle.from_params(P.load()).hover_power()
    assert hover * 5.0 < s["energy_j"] < 1.2 * hover * 5.0
    assert s["battery"]["state_of_charge_start"] == 1.0 > s["battery"]["state_of_charge_end"] > 0.99
    with open(out / s["bag"], "rb") as f:
        n = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert n == meta["message_count"]
    # the default layout in lockstep: the recorder and the visualisation in the NUC process
    run = json.loads((out / "run.json").read_text())
    assert run["composed"] == ["estimator", "controller", "allocator", "trajectory", "recorder", "viz"]


@pytest.mark.exclusive
def test_a_real_time_mission_records_from_a_process_of_its_own_and_is_judged_on_every_tick(tmp_path, hop_file):
    """In real time the recorder and the visualisation keep a process of their own (graph/mission.py
    composed): the NUC process holds the NUC nodes only; the flight is tracked, the bag complete and every
    flown tick judged, however many commands the machine's load made late (not asserted: they depend on it)."""
    r = mission("--trajectory", str(hop_file), "--realtime", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["composed"] == ["estimator", "controller", "allocator", "trajectory"]
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["realtime"] and s["verdict"] == "tracked" and s["bag_complete"], s
    assert s["ticks_compared"] == s["ticks_flown"] == 301 and s["bag_read_complete"]
    info = yaml.safe_load((tmp_path / "run" / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts["/tf"] == 3 * 25 + 1 and counts["/pixhawk/imu"] == 301, counts


@pytest.mark.parametrize("problem,fragment", [
    ({"t": 1.0, "position": [0.0, 0.0, 9.0]}, "outside the flight volume"),
    ({"t": -1.0, "position": [0.0, 0.0, 1.0]}, "times must increase"),
])
def test_bad_waypoint_file_stops_before_anything_flies(tmp_path, problem, fragment):
    doc = {"waypoints": [SHORT["waypoints"][0], problem]}
    wp = tmp_path / "bad.yaml"
    wp.write_text(yaml.safe_dump(doc))
    r = mission("--trajectory", str(wp), "--out", str(tmp_path / "run"), timeout=60)
    assert r.returncode == 2 and "bad.yaml" in r.stderr and "waypoint 1" in r.stderr and fragment in r.stderr
    assert not (tmp_path / "run").exists()


def test_the_flight_volume_is_the_geofence_of_the_parameters(tmp_path):
    """One definition of the flight volume (sim.geofence_min/max): a parameter file that lowers its ceiling
    refuses a waypoint file whose hop goes above it, before anything starts; the default volume takes it."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import flight_volume, load_trajectory

    wp = tmp_path / "short.yaml"
    wp.write_text(yaml.safe_dump(SHORT))
    low = tmp_path / "low.yaml"
    low.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"sim": {"geofence_max": [2.0, 2.0, 1.1]}}}}))
    r = mission("--trajectory", str(wp), "--params-file", str(low), "--out", str(tmp_path / "run"), timeout=60)
    assert r.returncode == 2 and "waypoint 1" in r.stderr and "outside the flight volume" in r.stderr, r.stderr
    assert "[2.0, 2.0, 1.1]" in r.stderr and not (tmp_path / "run").exists()
    lo, hi = flight_volume(P.load(extra_files=[low]))
    assert hi.tolist() == [2.0, 2.0, 1.1] and lo.tolist() == list(P.load()["sim.geofence_min"])
    assert load_trajectory(wp).duration == 5.0                     # the default volume holds it


def test_bad_arguments_stop_before_anything_starts(tmp_path):
    """--seed out of range, a binary waypoint file, an --out that cannot be created: one line naming the
    argument and what is allowed, exit 2, no traceback, nothing written."""
    wp = tmp_path / "short.yaml"
    wp.write_text(yaml.safe_dump(SHORT))
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    cases = ((["--trajectory", str(wp), "--seed", "-1", "--out", str(tmp_path / "a")], "--seed -1", tmp_path / "a"),
             (["--trajectory", str(binary), "--out", str(tmp_path / "b")], "not a text file", tmp_path / "b"),
             (["--trajectory", str(wp), "--out", "/proc/tiltrotor_test/run"], "--out /proc/tiltrotor_test/run", None))
    for args, fragment, out in cases:
        r = mission(*args, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        assert fragment in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        if out is not None:
            assert not out.exists()


#: the fastest 3 m dash the feasibility check accepts (0.846 of the rotor speed limit; 1.4 s is refused)
DASH = {"name": "dash", "description": "test: 3 m sideways in 1.5 s, then hold",
        "waypoints": [{"t": 0.0, "position": [-1.5, 0.0, 1.0]},
                      {"t": 1.5, "position": [1.5, 0.0, 1.0], "stop": True},
                      {"t": 3.1, "position": [1.5, 0.0, 1.0]}]}


def test_a_run_beyond_the_bounds_is_degraded_and_a_lost_one_exits_4(tmp_path):
    """The same aggressive dash (about 8 cm off at its stop, 4 cm RMSE) judged by the shipped criteria
    (degraded: exit 0, last line DEGRADED) and by a parameter file whose lost threshold is 5 cm (lost: exit
    4, last line LOST with the figure); completed keeps its meaning in both. Flown with --viz off: no
    visualisation topic in the bag, and its recorder did not wait for one."""
    wp = tmp_path / "dash.yaml"
    wp.write_text(yaml.safe_dump(DASH))
    strict = tmp_path / "strict.yaml"
    strict.write_text("/**:\n  ros__parameters:\n    verdict:\n      lost_position_error: 0.05\n"
                      "      degraded_position_max_error: 0.03\n")
    for extra, code, verdict in (([], 0, "degraded"), (["--params-file", str(strict)], 4, "lost")):
        out = tmp_path / verdict
        r = mission("--trajectory", str(wp), "--out", str(out), "--viz", "off", *extra)
        assert r.returncode == code, r.stdout[-2000:] + r.stderr[-3000:]
        last = r.stdout.strip().splitlines()[-1]
        s = json.loads((out / "summary.json").read_text())
        assert s["completed"] and s["verdict"] == verdict
        assert 0.05 < s["position_max_error_m"] < 0.5
        assert last.startswith(verdict.upper() + ": ") and ("position error" in last or "position RMSE" in last)
        meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        recorded = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
        assert "/sim/ground_truth" in recorded and not recorded & {"/tf", "/tf_static", "/viz/vehicle", "/viz/path"}
        assert s["viz"] is False


def test_a_rotor_failure_scenario_is_flown_recorded_and_judged(tmp_path):
    """The closed-loop graph with rotor 1 stopping at 1 s of a hop: the vehicle is not lost; the scenario and
    the event are in the bag (/sim/scenario, decoded by rosbags) and in summary.json with the event's figures;
    a bad scenario stops the job before anything starts."""
    wp = tmp_path / "short.yaml"
    wp.write_text(yaml.safe_dump(SHORT))
    sc = tmp_path / "fail.yaml"
    sc.write_text(yaml.safe_dump({"name": "fail", "events": [{"t": 1.0, "kind": "rotor_failure", "rotor": 1}]}))
    out = tmp_path / "run"
    r = mission("--trajectory", str(wp), "--scenario", str(sc), "--out", str(out))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["verdict"] in ("tracked", "degraded") and not s["failsafe_episodes"]
    assert s["scenario"]["name"] == "fail" and s["scenario"]["events"][0]["rotor"] == 1
    (e,) = s["scenario_events"]
    assert (e["kind"], e["onset_s"], e["event"]["rotor"]) == ("rotor_failure", 1.0, 1)
    assert e["verdict"] in ("tracked", "degraded") and 0.0 < e["peak_position_error_m"] < 0.1
    assert "event 0 rotor_failure at 1.00 s" in r.stdout
    with AnyReader([out / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/sim/scenario"]
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    assert [(m.index, m.phase, m.kind) for m in got] == [(-1, "loaded", "scenario"), (0, "onset", "rotor_failure")]
    assert json.loads(got[1].detail)["rotor"] == 1 and got[1].header.stamp.sec == 1
    # the reports' readers of that bag: the allocator excluded rotor 1 soon after the onset, and the error
    # series gives the summary's peak; the experiments' reader reads a bag with a scenario too
    from tiltrotor_ros.studies.faults import read_fault_run
    from tiltrotor_ros.tools.experiments import read_run

    x = read_fault_run(out)
    assert x["rotors_excluded"] == [1] and x["tilts_excluded"] == []
    assert 0.0 < x["rotors_excluded_since_s"][0] - 1.0 < 0.1
    assert x["error_m"][x["t"] >= 1.0].max() == pytest.approx(e["peak_position_error_m"], rel=1e-12)
    assert read_run(out)["eta_f"].size > 0
    sc.write_text(yaml.safe_dump({"events": [{"t": 1.0, "kind": "rotor_failure", "rotor": 0}]}))
    r = mission("--trajectory", str(wp), "--scenario", str(sc), "--out", str(tmp_path / "bad"), timeout=60)
    assert r.returncode == 2 and "fail.yaml: event 0 (rotor_failure): field 'rotor'" in r.stderr, r.stderr
    assert not (tmp_path / "bad").exists()


def test_the_stopped_line_says_what_summary_json_says(short_run):
    from tiltrotor_ros.graph.mission import report

    out, _ = short_run
    s = {**json.loads((out / "summary.json").read_text()), "out": str(out), "bag_note": "", "exit_code": 130,
         "stopped": {"reason": "interrupted by SIGINT at t = 5.00 s of the run"}}
    # a Ctrl-C after the last tick leaves a completed flight, one before it an incomplete one
    assert report(s).splitlines()[-1].endswith("summary.json says completed: true")
    assert report({**s, "completed": False}).splitlines()[-1].endswith("summary.json says completed: false")


def test_waiting_for_the_other_host_ends_when_the_plant_has_flown_and_stops_when_another_node_dies():
    from tiltrotor_ros.graph.run import GraphStopped, _await_remote

    class Proc:
        def __init__(self, code):
            self.returncode = code

        def poll(self):
            return self.returncode

    class Procs:
        """As graph/processes.py's: processes by name in start order (the plant last), dead() the first ended."""

        def __init__(self, **codes):
            self.procs = {n: Proc(c) for n, c in codes.items()}

        def dead(self):
            return next(((n, p.returncode) for n, p in self.procs.items() if p.returncode is not None), None)

    class Quiet:
        def check(self):
            pass

        def spin_once(self, timeout_sec=0.0):
            pass

    q = Quiet()
    remote = ["estimator", "controller"]

    def wait(procs, announced=(), timeout=30.0):
        return _await_remote(None, q, q, procs, remote, set(announced), timeout, "192.0.2.2", False)

    # the plant ended its flight (it heard the other host's announcements) before this listener did: judged,
    # also when a node started before it has ended after it
    assert wait(Procs(recorder=None, plant=0)) is None
    assert wait(Procs(viz=0, recorder=None, plant=0)) is None
    # a node that died while waiting stops the run, naming it; so does a plant that failed
    for procs, name in ((Procs(estimator_local=1, plant=None), "estimator_local"), (Procs(plant=1), "plant"),
                        (Procs(plant=-9), "plant")):
        stop = wait(procs)
        assert isinstance(stop, GraphStopped) and stop.kind == "node_died" and name in str(stop), stop
    # nobody dies and nobody comes: the other host is named as missing after the timeout
    stop = wait(Procs(plant=None), announced={"estimator"}, timeout=0.2)
    assert stop.kind == "peer_missing" and "controller" in str(stop) and "estimator," not in str(stop)
