"""scripts/env.sh and tiltrotor_ros.runtime.rosenv: localhost-only discovery, and a domain ID unique to each run."""

import fcntl
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV_SH = ROOT / "scripts" / "env.sh"
SHOW = 'echo "$ROS_DOMAIN_ID|$ROS_AUTOMATIC_DISCOVERY_RANGE|$RMW_IMPLEMENTATION|$AMENT_PREFIX_PATH"'


def clean_env(lock_dir, **extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", "AMENT_PREFIX_PATH",
                        "TILTROTOR_DOMAIN_LOCK_FD")}
    env["TILTROTOR_LOCK_DIR"] = str(lock_dir)
    env.update(extra)
    return env


def source_and_run(cmd, env, timeout=30):
    return subprocess.run(["bash", "-c", f'source "{ENV_SH}" && {cmd}'], env=env, capture_output=True, text=True,
                          timeout=timeout)


def hold(lock_dir, ids):
    files = []
    lock_dir.mkdir(parents=True, exist_ok=True)
    for i in ids:
        f = open(lock_dir / f"domain-{i}.lock", "a")
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        files.append(f)
    return files


def test_sets_localhost_rmw_prefix_and_a_pool_id(tmp_path):
    r = source_and_run(SHOW, clean_env(tmp_path))
    assert r.returncode == 0, r.stderr
    dom, rng, rmw, prefix = r.stdout.strip().split("|")
    assert rng == "LOCALHOST" and rmw == "rmw_fastrtps_cpp"
    assert 1 <= int(dom) <= 101
    assert str(ROOT / ".venv") in prefix.split(":")


def test_discovery_range_is_forced_to_localhost(tmp_path):
    r = source_and_run(SHOW, clean_env(tmp_path, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET"))
    assert r.stdout.split("|")[1] == "LOCALHOST"


def test_explicit_choices_are_kept(tmp_path):
    r = source_and_run(SHOW, clean_env(tmp_path, ROS_DOMAIN_ID="42", RMW_IMPLEMENTATION="rmw_cyclonedds_cpp"))
    assert r.stdout.split("|")[:3] == ["42", "LOCALHOST", "rmw_cyclonedds_cpp"]


@pytest.mark.parametrize("bad", ["abc", "150", "-1"])
def test_invalid_explicit_domain_is_refused(tmp_path, bad):
    r = source_and_run(SHOW, clean_env(tmp_path, ROS_DOMAIN_ID=bad))
    assert r.returncode != 0 and "ROS_DOMAIN_ID" in r.stderr and "0..101" in r.stderr


def test_id_held_elsewhere_is_never_handed_out(tmp_path):
    # every ID but 57 is held by "other runs": the shell must get 57, whatever its PID
    held = hold(tmp_path, [i for i in range(1, 102) if i != 57])
    try:
        r = source_and_run(SHOW, clean_env(tmp_path))
        assert r.returncode == 0, r.stderr
        assert r.stdout.split("|")[0] == "57"
        held += hold(tmp_path, [57])
        r = source_and_run(SHOW, clean_env(tmp_path))
        assert r.returncode != 0 and "all ROS domain IDs 1..101 are in use" in r.stderr
    finally:
        for f in held:
            f.close()


def test_concurrent_runs_get_distinct_ids_released_at_exit(tmp_path):
    procs = [subprocess.Popen(["bash", "-c", f'source "{ENV_SH}" && echo $ROS_DOMAIN_ID && read -r _'],
                              env=clean_env(tmp_path), stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
             for _ in range(6)]
    try:
        ids = [int(p.stdout.readline()) for p in procs]   # each blocks in `read` holding its lock
        assert len(set(ids)) == len(ids)
    finally:
        for p in procs:
            p.stdin.close()
            p.wait(timeout=30)
    hold(tmp_path, ids)   # would raise BlockingIOError if any lock outlived its run


def test_python_side_shares_the_pool(tmp_path):
    held = hold(tmp_path, [i for i in range(1, 102) if i != 13])
    try:
        code = "from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env as e; print(e()['ROS_DOMAIN_ID'])"
        r = subprocess.run([sys.executable, "-c", code], env=clean_env(tmp_path), capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == "13"
    finally:
        for f in held:
            f.close()


def test_this_test_process_runs_under_the_rule():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_DOMAIN_ID"].isdigit()


def test_a_node_without_a_run_domain_refuses_to_start():
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"          # and would be forced back to LOCALHOST
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.nodes.allocator"], env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "ROS_DOMAIN_ID is not set" in r.stderr and "scripts/env.sh" in r.stderr


def test_an_explicit_id_is_reserved_and_sharing_it_is_said(tmp_path):
    held = hold(tmp_path, [42])
    try:
        r = source_and_run(SHOW, clean_env(tmp_path, ROS_DOMAIN_ID="42"))
        assert r.returncode == 0 and r.stdout.split("|")[0] == "42"
        assert "another run on this machine holds ROS_DOMAIN_ID=42" in r.stderr
    finally:
        for f in held:
            f.close()
    r = source_and_run(SHOW, clean_env(tmp_path, ROS_DOMAIN_ID="42"))
    assert r.returncode == 0 and "warning" not in r.stderr


def test_a_script_sourcing_it_again_keeps_the_inherited_reservation(tmp_path):
    """scripts/run.sh from a shell that sourced env.sh: same ID, no 'another run' warning; while a
    genuinely different holder of that ID still gets the warning."""
    inner = f'bash -c \'source "{ENV_SH}" && echo "$ROS_DOMAIN_ID"\''
    r = source_and_run(f'echo "$ROS_DOMAIN_ID"; {inner}', clean_env(tmp_path))
    outer_id, inner_id = r.stdout.split()
    assert r.returncode == 0 and outer_id == inner_id and "another run" not in r.stderr, r.stderr
    held = hold(tmp_path, [int(outer_id)])
    try:                                  # the same ID, explicit, without the descriptor: said
        r = source_and_run("true", clean_env(tmp_path, ROS_DOMAIN_ID=outer_id))
        assert r.returncode == 0 and "another run on this machine holds" in r.stderr
    finally:
        for f in held:
            f.close()
