"""The campaign engine's cluster path on a Ray cluster of network namespaces this test makes (graph/testbed.py: a
head with no CPU and two workers of one CPU each, joined by a bridge; Ray started as docs/campaigns.md says, with
a token made on the head and copied). The smoke campaign through --address flies missions on both workers, one
of which does not see the campaign's directory (a private tmpfs over it: its runs come back as archives), and
its verdicts and RMSE equal a one-node run's, mission by mission; no Ray or DDS frame appears on the machine's own
interfaces meanwhile, and Ray listens on none of them. A worker killed mid-mission (every process of its
namespace) loses that flight: it is flown again on the other worker, every mission completes once, the report
says which was flown again and why. A driver killed mid-campaign: the same command resumes without flying a
finished mission again. Bad input is refused before anything flies: another Ray version, a node without the
checkout or at another commit, a token that is not the cluster's."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from netns import NEEDS_ROOT, captured
from tiltrotor_ros.graph.testbed import CLUSTER_NET

# alone on the machine: a Ray cluster of one-CPU nodes on two cores, whose start-up and health checks are timed,
# and the first test compares what listens on the machine's own addresses
pytestmark = [NEEDS_ROOT, pytest.mark.full, pytest.mark.exclusive]

ROOT = Path(__file__).resolve().parents[1]


def _campaign(env, ns, *args, timeout=600):
    return subprocess.run(["ip", "netns", "exec", ns, str(ROOT / "scripts" / "campaign.sh"), *args], env=env,
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def _rows(out: Path) -> dict:
    with open(out / "campaign.csv") as f:
        return {r["id"]: r for r in csv.DictReader(f)}


def _nothing_outside(seen: dict) -> None:
    """Nothing of the cluster (its addresses, DDS) on the machine's own interfaces; the capture saw DDS on
    loopback, so it sees frames."""
    assert seen["lo"] > 0, "the capture saw no RTPS on loopback: it would miss traffic"
    assert seen["rtps"] == 0 and seen["testbed"] == 0, seen


def _listening() -> set:
    """Listening TCP and UDP sockets of the root namespace that are not on loopback."""
    r = subprocess.run(["ss", "-lntuH"], capture_output=True, text=True, timeout=30, check=True)
    out = set()
    for line in r.stdout.splitlines():
        local = line.split()[4]
        if not local.startswith(("127.", "[::1]", "::1")):
            out.add(local)
    return out


@contextmanager
def _cluster(tmp_path, workers=2, profile=None):
    """(the testbed, a function that starts Ray on it: the driver's environment)."""
    from tiltrotor_ros.graph import testbed

    with testbed.cluster_hosts(workers, profile) as bed:
        yield bed, lambda mounts=None: testbed.start_ray(bed, ROOT, tmp_path / "homes", mounts=mounts)


@pytest.fixture
def cluster(tmp_path):
    with _cluster(tmp_path) as c:
        yield c


def test_a_campaign_flies_on_both_workers_as_on_one_node_and_nothing_leaves_the_namespaces(tmp_path, cluster):
    bed, start = cluster
    before = _listening()
    outdir = tmp_path / "private"
    outdir.mkdir()
    env = start(mounts={1: [(None, str(outdir))]})    # worker 2 does not see the campaign's directory
    during = _listening()
    with captured(CLUSTER_NET) as seen:
        r = _campaign(env, bed.head, "smoke", "--address", f"{bed.head_addr}:6379", "--cpus-per-mission", "1",
                      "--out", str(outdir / "two"))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    one = subprocess.run([str(ROOT / "scripts" / "campaign.sh"), "smoke", "--cpus-per-mission", "1", "--out",
                          str(tmp_path / "one")], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert one.returncode == 0, one.stdout[-3000:] + one.stderr[-3000:]
    two_rows, one_rows = _rows(outdir / "two"), _rows(tmp_path / "one")
    assert sorted(two_rows) == sorted(one_rows) and len(two_rows) == 5
    # missions on both workers, every run directory in the head's --out (worker 2's came back as archives)
    assert {r["node"] for r in two_rows.values()} == set(bed.worker_addrs), two_rows
    for mid, row in two_rows.items():
        assert row["status"] == "completed" and row["flights"] == "1", row
        assert (outdir / "two" / "runs" / mid / "bag" / "bag.mcap").is_file()
        rec = json.loads((outdir / "two" / "runs" / mid / "mission.json").read_text())
        assert rec["node"] == row["node"] and rec["shared_directory"] == (row["node"] == bed.worker_addrs[0]), rec
        # lockstep: the same flight, seed by seed, whichever node flew it
        assert row["verdict"] == one_rows[mid]["verdict"], (mid, row["verdict"], one_rows[mid]["verdict"])
        assert float(row["position_rmse_norm_m"]) == float(one_rows[mid]["position_rmse_norm_m"]), mid
    assert not (outdir / "two" / "runs" / ".flights").exists()
    # nothing of the cluster on the machine's own interfaces; the capture saw DDS on loopback, so it sees frames
    _nothing_outside(seen)
    assert during == before, f"listening on the machine's own addresses while Ray ran: {sorted(during - before)}"


def _completed(out: Path) -> dict:
    """{mission id: start time} of the completed missions in out/runs/."""
    done = {}
    for f in (out / "runs").glob("*/mission.json"):
        try:
            rec = json.loads(f.read_text())
        except ValueError:
            continue
        if rec.get("status") == "completed":
            done[rec["id"]] = rec["started"]
    return done


def _running_on(runs: Path, node: str, since: float):
    """A mission flying on ``node`` for at least a second, started after ``since`` (its staged flight's
    mission.json), or None."""
    for f in (runs / ".flights").glob("*/mission.json"):
        try:
            rec = json.loads(f.read_text())
        except ValueError:
            continue
        if rec.get("node") == node and rec.get("status") == "running" and since < rec["started"] < time.time() - 1.0:
            return rec["id"]
    return None


def test_a_worker_lost_mid_mission_and_a_driver_killed_lose_nothing_and_fly_nothing_twice(tmp_path, cluster):
    bed, start = cluster
    env = start()
    out = tmp_path / "out"
    args = ["smoke", "--address", f"{bed.head_addr}:6379", "--cpus-per-mission", "1", "--out", str(out)]
    cmd = ["ip", "netns", "exec", bed.head, str(ROOT / "scripts" / "campaign.sh"), *args]

    with captured(CLUSTER_NET) as seen:
        lost, kept, text, code = _kill_the_driver_then_a_worker(bed, env, cmd, out)
    _nothing_outside(seen)
    assert code == 0, text[-4000:]
    rows = _rows(out)
    assert len(rows) == 5 and all(r["status"] == "completed" for r in rows.values()), rows
    for mid, started in kept.items():          # kept from before the kill, not flown again
        assert json.loads((out / "runs" / mid / "mission.json").read_text())["started"] == started
    rec = json.loads((out / "runs" / lost / "mission.json").read_text())
    assert rec["node"] == bed.worker_addrs[1] and rec["flight"] == 2, rec
    assert [x["node"] for x in rec["flights_lost"]] == [bed.worker_addrs[0]], rec
    assert rows[lost]["flights"] == "2" and all(r["flights"] == "1" for m, r in rows.items() if m != lost)
    report = (out / "report.md").read_text()
    assert "## Missions flown again" in report and f"`{lost}`: flight 1 on node {bed.worker_addrs[0]}" in report
    summary = json.loads((out / "campaign.json").read_text())    # the rerun's: what it kept, what it flew
    assert summary["from_before"] >= len(kept) and summary["from_before"] + summary["flown_now"] == 5, summary
    assert not (out / "runs" / ".flights").exists()


def _kill_the_driver_then_a_worker(bed, env, cmd, out):
    """The driver killed once two missions completed; the same command again, and worker 1 killed while it flies
    one of the remaining missions: (that mission, {mission id: start} of those kept, the rerun's output and exit
    code)."""
    from tiltrotor_ros.graph import testbed

    # the driver's output goes to a file: a pipe nobody reads while the test waits would stop the driver once full
    logs = out.parent / "driver-1.log", out.parent / "driver-2.log"
    # the driver killed once two missions have completed: the same command resumes
    with open(logs[0], "w") as log:
        driver = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                                  start_new_session=True)
    end = time.monotonic() + 300
    while time.monotonic() < end and len(_completed(out)) < 2:
        time.sleep(0.5)
    os.killpg(driver.pid, signal.SIGKILL)
    driver.wait(timeout=30)
    kept = _completed(out)
    assert len(kept) >= 2, (kept, logs[0].read_text()[-4000:])

    # the rerun, and worker 1 lost while it flies one of the remaining missions
    since = time.time()
    with open(logs[1], "w") as log:
        driver = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    end, lost = time.monotonic() + 300, None
    while time.monotonic() < end and lost is None and driver.poll() is None:
        lost = _running_on(out / "runs", bed.worker_addrs[0], since)
        time.sleep(0.2)
    assert lost is not None, "no mission flew on worker 1 in the rerun\n" + logs[1].read_text()[-4000:]
    testbed.kill_namespace(bed.workers[0])
    driver.wait(timeout=600)
    return lost, kept, logs[1].read_text(), driver.returncode


def _set_cluster_version(env, ns, addr, version) -> None:
    """Write ``version`` as the cluster's Ray version where a head stores it (GCS, the cluster's metadata: what a
    head of that version writes at its start and every joining process checks)."""
    code = ("import json, sys\n"
            "from ray._raylet import GcsClient\n"
            "from ray._common.usage import usage_constants as uc\n"
            "from ray._private import ray_constants as rc\n"
            "c = GcsClient(address=sys.argv[1])\n"
            "meta = json.loads(c.internal_kv_get(uc.CLUSTER_METADATA_KEY, namespace=rc.KV_NAMESPACE_CLUSTER))\n"
            "meta['ray_version'] = sys.argv[2]\n"
            "c.internal_kv_put(uc.CLUSTER_METADATA_KEY, json.dumps(meta).encode(), overwrite=True,\n"
            "                  namespace=rc.KV_NAMESPACE_CLUSTER)\n")
    subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-c", code, addr, version], env=env, check=True,
                   capture_output=True, timeout=60)


def test_another_ray_version_and_a_token_not_the_clusters_are_refused_before_anything_flies(tmp_path, cluster):
    import ray

    bed, start = cluster
    env = start()
    address = f"{bed.head_addr}:6379"
    args = ["smoke", "--address", address, "--cpus-per-mission", "1"]

    # a token that is not the cluster's, then none at all (a home without ~/.ray/auth_token)
    for name, token in (("wrong", "0" * 64), ("none", None)):
        home = tmp_path / f"home_{name}"
        (home / ".ray").mkdir(parents=True)
        if token:
            (home / ".ray" / "auth_token").write_text(token)
        r = _campaign(dict(env, HOME=str(home)), bed.head, *args, "--out", str(tmp_path / name), timeout=180)
        assert r.returncode == 2, (name, r.stdout[-2000:] + r.stderr[-2000:])
        said = ("the cluster refused this machine's Ray token" if token else
                f"RAY_AUTH_MODE=token but no Ray token here ({home / '.ray' / 'auth_token'} is missing")
        assert f"--address {address}: {said}" in r.stderr, r.stderr[-2000:]
        assert "Traceback" not in r.stderr and not (tmp_path / name).exists()

    _set_cluster_version(env, bed.head, address, "2.59.0")
    r = _campaign(env, bed.head, *args, "--out", str(tmp_path / "version"), timeout=180)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    assert f"the cluster runs Ray 2.59.0 on Python {sys.version.split()[0]}, this environment Ray {ray.__version__}" \
        in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and not (tmp_path / "version").exists()


def test_a_node_without_the_checkout_or_at_another_commit_is_refused_naming_both(tmp_path, cluster):
    from tiltrotor_ros.graph.engine import checkout_id

    bed, start = cluster
    here = checkout_id(ROOT)
    if here["commit"] is None or not (ROOT / ".git").is_dir():
        pytest.skip("needs the project as a git checkout with its .git directory")
    other = tmp_path / "other"          # the same tree, one commit further: another commit of the checkout
    subprocess.run(["git", "clone", "-q", "--no-checkout", str(ROOT), str(other)], check=True, timeout=120)
    subprocess.run(["git", "-C", str(other), "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q",
                    "--allow-empty", "-m", "another commit"], check=True, timeout=60)
    theirs = subprocess.run(["git", "-C", str(other), "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=True).stdout.strip()
    # worker 1 sees .git of that clone over the checkout's; worker 2 sees no scripts/ (no checkout there)
    env = start(mounts={0: [(str(other / ".git"), str(ROOT / ".git"))], 1: [(None, str(ROOT / "scripts"))]})
    r = _campaign(env, bed.head, "smoke", "--address", f"{bed.head_addr}:6379", "--cpus-per-mission", "1",
                  "--out", str(tmp_path / "out"), timeout=300)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    w1, w2 = bed.worker_addrs
    assert f"node {w1} (host " in r.stderr and f"at {theirs[:12]}" in r.stderr, r.stderr[-3000:]
    assert f"this checkout is at {here['commit'][:12]}" in r.stderr, r.stderr[-3000:]
    assert f"node {w2} (host " in r.stderr and f"has no tiltrotor_ros checkout at {ROOT}" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_over_bad_wifi_a_node_that_cannot_be_reached_is_named_and_skipped(tmp_path):
    with _cluster(tmp_path, workers=3, profile="bad-wifi") as (bed, start):
        env = start()
        bed.cut(2)                              # worker 3 joined, then its link went down
        t0 = time.monotonic()
        r = _campaign(env, bed.head, "smoke", "--address", f"{bed.head_addr}:6379", "--cpus-per-mission", "1",
                      "--out", str(tmp_path / "out"), "--node-timeout", "20")
        wall = time.monotonic() - t0
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    w1, w2, w3 = bed.worker_addrs
    assert f"campaign: node {w3} did not answer within 20 s" in r.stdout and "skipped" in r.stdout, r.stdout[-3000:]
    rows = _rows(tmp_path / "out")
    assert len(rows) == 5 and all(x["status"] == "completed" for x in rows.values()), rows
    assert {x["node"] for x in rows.values()} == {w1, w2}, rows
    assert wall < 300, f"the campaign took {wall:.0f} s: it waited for the node it could not reach"
    # the profile was on the links: the relay dropped frames on the way (5 % loss)
    counts = bed.relay["forwarded_dropped"]
    assert sum(d for _, d in counts.values()) > 0 and counts["p0>p1"][0] > 0, counts
