"""The campaign engine: each mission of a campaign (graph/campaign.py) is one task on Ray, the main job unchanged.

- **Where.** Without an address, a Ray instance of this machine only: every Ray process binds 127.0.0.1
  (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, Ray's switch for a loopback-only node), no dashboard, and it ends
  with the campaign. With ``address``, a running Ray cluster. Usage statistics are off
  (``RAY_USAGE_STATS_ENABLED=0``) wherever the project starts or joins Ray.
- **A mission** is a task asking for ``cpus_per_mission`` CPUs (default 2: a 2-core host flies one at a time). It
  runs ``scripts/env.sh`` and the main job (tools/mission.py) of the checkout at the same path on the worker's
  host, in a session of its own (mission.log: its output). env.sh reserves a ROS domain on that host (its flock
  pool), so concurrent missions on a host never share one. The task writes mission.json (status completed |
  failed | interrupted | not_flown, the reason, the exit code, host, node, flight, domain, start and end, CPU time)
  and returns it with the summary. A worker that sees the campaign's directory flies into
  runs/.flights/<id>-<flight>/, which the driver moves to runs/<id>/ when it takes the result; one that does not
  (no shared file system) flies into a directory of its own and returns the run directory as an archive.
- **The driver schedules** (:func:`survey`, :func:`_fly_all`): it asks each node who it is before anything
  flies (refusing a node without the checkout or at another commit, skipping one that does not answer), sends
  each mission to the least busy node with a free lane, pinned there, and flies a flight lost with its node again
  on another node (MAX_FLIGHTS), never using that node again.
- **Stopping.** The first Ctrl-C (or SIGTERM) cancels the missions not started and interrupts the running ones
  (they watch for the campaign's stop file; a worker without the campaign's directory gets ray.cancel's
  KeyboardInterrupt): each gets SIGTERM, stops its graph in order (the bag is finished) and is marked
  interrupted; a mission that never started is marked not_flown; nothing is left
  running: a local run waits for every process it started (marked in their environment) to end, a mission
  whose worker dies gets SIGTERM from the kernel too (PR_SET_PDEATHSIG), and after a kill -9 of the campaign a
  watchdog (:class:`Session`) ends what its local Ray left. Rerunning the same command resumes.
"""

from __future__ import annotations

import collections
import io
import ipaddress
import json
import os
import resource
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
import uuid
from pathlib import Path

from tiltrotor_ros.graph.campaign import Mission

TOKEN = ".campaign-token"
#: runs/<FLIGHTS>/<id>-<n>/: the n-th flight of a mission while it flies (a worker that sees the campaign's directory)
FLIGHTS = ".flights"
#: flights of one mission at most: a flight lost with its node is flown again on another node
MAX_FLIGHTS = 3
#: finished missions: a rerun skips them (failed ones only without retry_failed)
FINISHED = ("completed", "failed")
#: the environment of the shell that started the campaign that must not reach a mission: env.sh reserves a
#: domain of its own for each, on its host, and a mission of a campaign is always a one-host run
_NOT_INHERITED = ("ROS_DOMAIN_ID", "TILTROTOR_DOMAIN_LOCK_FD", "TILTROTOR_HOST_ROLE", "ROS_STATIC_PEERS",
                  "FASTRTPS_DEFAULT_PROFILES_FILE")
_SHELL = ('source "$0/scripts/env.sh" >/dev/null || exit 3; '
          'echo "campaign: host $(hostname) ROS_DOMAIN_ID=$ROS_DOMAIN_ID"; '
          'exec python -m tiltrotor_ros.tools.mission "$@"')


class CampaignError(RuntimeError):
    """The engine cannot run the campaign (Ray missing, an address that answers nothing, too few CPUs)."""


def ray_env(local: bool) -> None:
    """The environment Ray is started or joined with (before ray is imported)."""
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    if local:
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"   # every Ray process of this node on 127.0.0.1
        # Ray starts its workers at niceness 15: the missions and solves would yield to any other work on the
        # machine (a mission's real-time flight too) and run slower than the same job started by hand
        os.environ.setdefault("RAY_worker_niceness", "0")
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")


def _orphan_guard():
    """In the mission's process: signals as a fresh process has them (a Ray worker blocks SIGINT), and SIGTERM
    when the worker dies."""
    import ctypes

    signal.pthread_sigmask(signal.SIG_SETMASK, set())
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)       # PR_SET_PDEATHSIG


def _status(code: int | None, summary: dict | None, log_tail: str) -> tuple[str, str]:
    """(status, reason) of a mission that ended with ``code``."""
    if code in (0, 4) and summary is not None:
        return "completed", ""
    stopped = (summary or {}).get("stopped") or {}
    if code in (130, 143) or stopped.get("kind") == "interrupted":
        return "interrupted", stopped.get("reason") or f"exit {code}"
    reason = stopped.get("reason") or (summary or {}).get("error")
    if not reason:
        lines = [ln for ln in log_tail.strip().splitlines() if ln.strip()]
        reason = lines[-1] if lines else "no output"
    return "failed", f"exit {code}: {reason}"


class Board:
    """The campaign's board (a Ray actor of no CPU): tasks say when their mission started (a call they do not
    wait for: a task that waits on Ray gives its CPUs back meanwhile, and Ray would start another mission)."""

    def __init__(self):
        self.where, self.shared = {}, {}

    def started(self, mid, host, shared=True):
        """Note that mission ``mid`` started on ``host`` (``shared``: its worker sees the campaign's directory)."""
        self.where[mid] = host
        self.shared[mid] = shared

    def get(self):
        """The missions started so far: {mission id: host}, a copy."""
        return dict(self.where)

    def unshared(self):
        """The missions started on a worker that does not see the campaign's directory (no stop file there)."""
        return {m for m, s in self.shared.items() if not s}


STOP = ".campaign-stop"


def fly_task(spec: dict, root: str, run_dir: str, token: str, board=None, flight: int = 1) -> dict:
    """Fly one mission (the body of the Ray task): its record (mission.json), with the summary. A worker that sees
    the campaign's directory flies into runs/.flights/<id>-<flight>/ ("staged": the driver moves it to runs/<id>
    when it takes the result, so that a flight it gave up, on a node it lost, never writes over the one it
    kept); one that does not returns the run directory as a .tar ("archive")."""
    mission = Mission.from_dict(spec)
    run_dir = Path(run_dir)
    token_file = run_dir.parent.parent / TOKEN
    shared = token_file.is_file() and token_file.read_text().strip() == token
    here = (run_dir.parent / FLIGHTS / f"{mission.id}-{flight}" if shared
            else Path(tempfile.mkdtemp(prefix="campaign-")) / mission.id)
    host = socket.gethostname()
    record = {"id": mission.id, "spec": spec, "host": host, "node": _node_address(), "flight": flight,
              "shared_directory": shared, "ros_domain_id": None, "nice": os.nice(0), "started": time.time()}
    if not (Path(root) / "scripts" / "env.sh").is_file():
        record.update(status="failed", exit_code=None, ended=time.time(),
                      reason=f"no tiltrotor_ros checkout at {root} on {host}: set it up there at the same path "
                             "(scripts/setup.sh) or run the campaign from where the workers have it")
        record["wall_s"] = 0.0
        return _finish(record, here, shared)
    stop_file = run_dir.parent.parent / STOP if shared else None
    if stop_file is not None and stop_file.exists():     # the campaign stopped while this task waited for a worker
        record.update(status="not_flown", reason="stopped before it started", exit_code=None, ended=time.time(),
                      wall_s=0.0)
        return _finish(record, here, shared)
    if here.exists():
        shutil.rmtree(here)                      # an earlier attempt (interrupted, or failed and retried)
    here.mkdir(parents=True)
    (here / "mission.json").write_text(json.dumps(dict(record, status="running"), indent=2))
    text = mission.params_file_text()
    if text:
        (here / "params.yaml").write_text(text)
    env = {k: v for k, v in os.environ.items() if k not in _NOT_INHERITED}
    log = here / "mission.log"
    interrupted = False
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as out:
        p = subprocess.Popen(["bash", "-c", _SHELL, root, *mission.mission_args(here)], stdout=out,
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=root,
                             start_new_session=True, preexec_fn=_orphan_guard)
        if board is not None:
            board.started.remote(mission.id, f"{host} {record['node']}", shared)
        while True:
            try:
                # short waits: the campaign's stop file is seen within 0.2 s, and ray.cancel's KeyboardInterrupt
                # comes only between Python instructions (on a loaded machine it did not come at all)
                while p.poll() is None:
                    time.sleep(0.2)
                    if stop_file is not None and stop_file.exists():
                        raise KeyboardInterrupt
                code = p.returncode
                break
            except KeyboardInterrupt:            # stop the mission as SIGTERM stops the main job
                interrupted = True
                p.send_signal(signal.SIGTERM)
                code = _wait_through_interrupts(p, 120.0)
                break
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    # the CPU time of the mission and every process it waited for (its nodes): this worker runs one task at a time
    record["cpu_s"] = round(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, 3)
    text = log.read_text(errors="replace")
    tail = text[-4000:]
    for line in text.splitlines()[:5]:
        value = line.rsplit("ROS_DOMAIN_ID=", 1)[-1]
        if line.startswith("campaign: host ") and value.isdigit():
            record["ros_domain_id"] = int(value)
    summary = None
    if (here / "summary.json").is_file():
        try:
            summary = json.loads((here / "summary.json").read_text())
        except ValueError:
            summary = None
    status, reason = _status(code, summary, tail)
    if interrupted and status != "completed":
        status = "interrupted"
    record.update(status=status, reason=reason, exit_code=code, ended=time.time())
    record["wall_s"] = record["ended"] - record["started"]
    record["summary"] = summary
    return _finish(record, here, shared)


def _wait_through_interrupts(p: subprocess.Popen, timeout: float) -> int:
    """Wait up to ``timeout`` s for ``p`` (its graph stopping, its bag finishing), whatever more KeyboardInterrupts
    come meanwhile (a second stop must not cut the bag short); then SIGKILL its session."""
    end = time.monotonic() + timeout
    while True:
        try:
            return p.wait(timeout=max(0.1, end - time.monotonic()))
        except KeyboardInterrupt:
            continue
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            return p.wait()


def _finish(record, here: Path, shared: bool) -> dict:
    here.mkdir(parents=True, exist_ok=True)
    (here / "mission.json").write_text(json.dumps({k: v for k, v in record.items() if k != "summary"}, indent=2))
    if shared:
        record["staged"] = str(here)
    else:
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w") as tar:
            tar.add(here, arcname=here.name)
        record["archive"] = buf.getvalue()
        shutil.rmtree(here.parent, ignore_errors=True)
    return record


def unpack(record: dict, runs: Path) -> bool:
    """The run directory of a finished flight into runs/<id>: moved from its staged directory (a worker that sees
    the campaign's directory), or unpacked from its archive (one that does not). False when the staged directory
    is not here (the worker's copy of the campaign's directory is another file system's)."""
    staged, data = record.get("staged"), record.pop("archive", None)
    target = runs / record["id"]
    if staged is not None:
        if not Path(staged).is_dir():
            return False
        record.pop("staged")
        if target.exists():
            shutil.rmtree(target)
        os.replace(staged, target)
        return True
    if data is None:
        return True
    if target.exists():
        shutil.rmtree(target)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
        if hasattr(tarfile, "data_filter"):
            tar.extractall(runs, filter="data")
        else:                       # Python 3.11 before 3.11.4: no filters; only plain files and folders inside
            for member in tar.getmembers():
                parts = Path(member.name).parts
                if member.name.startswith("/") or ".." in parts or not parts or parts[0] != record["id"] or not (
                        member.isfile() or member.isdir()):
                    raise CampaignError(f"the run archive of mission {record['id']} holds {member.name!r}, which "
                                        "is not a file or folder of its run directory: not unpacked")
            tar.extractall(runs)
    return True


def read_record(run_dir: Path) -> dict | None:
    """The mission record of ``run_dir`` (its mission.json), or None when it is missing or not valid JSON."""
    f = run_dir / "mission.json"
    if not f.is_file():
        return None
    try:
        return json.loads(f.read_text())
    except ValueError:
        return None


def _split(address: str) -> tuple[str, int] | None:
    """(host, port) of a "host:port" address (None for another form, e.g. ray://)."""
    host, _, port = address.rpartition(":")
    if "://" in address or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


#: the token of the local Ray instances this process starts (see start)
_OWN_TOKEN = [secrets.token_hex(32)]


def start(address: str | None, num_cpus: int | None, temp_dir: Path | None):
    """Start a local Ray (or join the cluster at ``address``): the ray module. A head on a loopback address is a
    Ray of this machine only: joined with the loopback switch too (else Ray would look for it at the machine's
    network address)."""
    hostport = _split(address) if address else None
    ray_env(local=address is None or (hostport is not None and _loopback(hostport[0])))
    given = os.environ.get("RAY_AUTH_TOKEN")
    if address is None and not os.environ.get("RAY_AUTH_TOKEN_PATH") and given in (None, "", _OWN_TOKEN[0]):
        # a local Ray has token authentication on by default and, without a token, writes a new one into
        # ~/.ray/auth_token (readable by other local users there): the campaign's own instance gets a token of its
        # own in the environment instead (its workers inherit it), one per process (Ray's loader keeps the first
        # it read), and nothing is written into the home. (RAY_AUTH_MODE is left to Ray, which refreshes its
        # configuration when it turns token authentication on itself.)
        os.environ["RAY_AUTH_TOKEN"] = _OWN_TOKEN[0]
    path = os.environ.get("RAY_AUTH_TOKEN_PATH")
    have_token = bool(os.environ.get("RAY_AUTH_TOKEN") or (Path(path).is_file() if path else
                                                            (Path.home() / ".ray" / "auth_token").is_file()))
    if address and "RAY_AUTH_MODE" not in os.environ and have_token:
        # Ray sends its token only to a cluster it found itself; one named by address gets it when asked for
        os.environ["RAY_AUTH_MODE"] = "token"
    if address and os.environ.get("RAY_AUTH_MODE", "").lower() == "token" and not have_token:
        # (Ray itself aborts the process, with a C++ stack, when it is told to use a token it cannot find)
        where = path or Path.home() / ".ray" / "auth_token"
        raise CampaignError(f"--address {address}: RAY_AUTH_MODE=token but no Ray token here ({where} is "
                            "missing and RAY_AUTH_TOKEN is not set): copy the head's ~/.ray/auth_token here, as "
                            "on every node (docs/campaigns.md)")
    if hostport is not None:            # Ray retries an address that answers nothing for minutes: ask first
        try:
            socket.create_connection(hostport, timeout=5.0).close()
        except OSError as exc:
            raise CampaignError(f"--address {address}: nothing answers there ({exc.strerror or exc}); start the "
                                "head first (ray start --head, docs/campaigns.md) or check the address") from None
    try:
        import ray
    except ImportError:
        raise CampaignError("Ray is not installed in this environment: run scripts/setup.sh (it installs ray, "
                            "pinned)") from None
    if hostport is not None:
        _check_cluster(address)
    kw = dict(log_to_driver=False, logging_level="ERROR", namespace="tiltrotor_campaign")
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, _temp_dir=str(temp_dir) if temp_dir else None,
                     **kw)
        else:
            ray.init(address=address, **kw)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        raise CampaignError(f"cannot start or join {where}: {str(exc).strip().splitlines()[0]}"
                            + ("; is a head running there (ray start --head)?" if address else "")) from None
    return ray


def _check_cluster(address: str) -> None:
    """Ask the head at ``address`` (host:port) for its Ray and Python versions before joining: CampaignError when
    it refuses this machine's token or runs another version (Ray's own refusals say neither clearly)."""
    import platform

    import ray

    try:
        from ray._common.usage.usage_lib import get_cluster_metadata
        from ray._raylet import GcsClient
        from ray.exceptions import AuthenticationError
    except ImportError:                    # another Ray layout: ray.init checks the versions itself
        return
    try:
        meta = get_cluster_metadata(GcsClient(address=address))
    except AuthenticationError:
        raise CampaignError(f"--address {address}: the cluster refused this machine's Ray token (missing, or not "
                            "the cluster's): copy the head's ~/.ray/auth_token to ~/.ray/auth_token here (or export "
                            "RAY_AUTH_TOKEN with its content), as on every node (docs/campaigns.md)") from None
    except Exception:                      # noqa: BLE001 - ray.init says what is wrong
        return
    theirs = (str(meta.get("ray_version")), str(meta.get("python_version")))
    ours = (ray.__version__, platform.python_version())
    if theirs != ours:
        raise CampaignError(f"--address {address}: the cluster runs Ray {theirs[0]} on Python {theirs[1]}, this "
                            f"environment Ray {ours[0]} on Python {ours[1]}: start every node from the project's "
                            "environment (source scripts/env.sh; ray start ...), which pins Ray, on the same Python")


def _node_address() -> str | None:
    """The address this Ray node is known by in its cluster (None outside Ray)."""
    try:
        import ray

        return ray.util.get_node_ip_address()
    except Exception:                                  # noqa: BLE001 - outside a Ray worker
        return None


def checkout_id(root) -> dict:
    """What identifies the checkout at ``root``: whether it is there, its git commit (None when it is not a git
    checkout or git is missing) and a digest of its uncommitted changes to tracked files (None when there are
    none)."""
    import hashlib

    root = Path(root)
    out = {"checkout": (root / "scripts" / "env.sh").is_file(), "commit": None, "changes": None}
    if not out["checkout"]:
        return out
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=30)
        if head.returncode == 0:
            out["commit"] = head.stdout.strip()
            diff = subprocess.run(["git", "-C", str(root), "diff", "HEAD", "--binary"], capture_output=True,
                                  timeout=60)
            if diff.returncode == 0 and diff.stdout:
                out["changes"] = hashlib.sha256(diff.stdout).hexdigest()[:12]
    except (OSError, subprocess.TimeoutExpired):
        pass
    return out


def probe_task(root: str) -> dict:
    """The body of the task a campaign sends to each node before anything flies: the node's host name and
    address, its Ray and Python versions, and its checkout at ``root`` (:func:`checkout_id`)."""
    import platform

    import ray

    return {"host": socket.gethostname(), "node": ray.util.get_node_ip_address(), "ray": ray.__version__,
            "python": platform.python_version(), **checkout_id(root)}


def _short(commit: str | None, changes: str | None) -> str:
    if commit is None:
        return "no git commit"
    return commit[:12] + (f" with uncommitted changes {changes}" if changes else "")


def survey(ray, root: Path, cpus_per_mission: float, timeout: float, say=print) -> dict[str, dict]:
    """The nodes of the cluster that can fly missions: {node id: probe answer with "cpus" and "lanes" (missions
    at once)}. Each live node with at least ``cpus_per_mission`` CPUs is asked (:func:`probe_task`); a node that
    does not answer within ``timeout`` s is named and skipped. CampaignError, before anything flies, for a node
    without the checkout at ``root`` or with another commit of it (naming the node and both commits), and when no
    node is left."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    here = checkout_id(root)
    alive = [n for n in ray.nodes() if n.get("Alive")]
    able = [n for n in alive if n["Resources"].get("CPU", 0.0) >= cpus_per_mission]
    if not able:
        biggest = max([n["Resources"].get("CPU", 0.0) for n in alive] or [0.0])
        raise CampaignError(f"--cpus-per-mission {cpus_per_mission:g}: no node of the cluster has that many CPUs "
                            f"(the largest has {biggest:g}); ask for fewer")
    probe = ray.remote(num_cpus=0, max_retries=0)(probe_task)
    refs = {probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)).remote(
        str(root)): n for n in able}
    ready, late = ray.wait(list(refs), num_returns=len(refs), timeout=timeout)
    nodes, problems, failed = {}, [], []
    for ref in late:
        n = refs[ref]
        say(f"node {n['NodeManagerAddress']} did not answer within {timeout:g} s (unreachable, or too slow to "
            "start a worker): skipped; its missions fly on the other nodes")
        ray.cancel(ref, force=True)
    for ref in ready:
        n = refs[ref]
        try:
            info = ray.get(ref)
        except Exception as exc:                        # noqa: BLE001 - a node that failed its probe is not used
            why = str(exc).strip().splitlines()[0][:200]
            failed.append(f"node {n['NodeManagerAddress']}: {why}")
            say(f"node {n['NodeManagerAddress']} failed its probe ({why}): skipped")
            continue
        where = f"node {info['node']} (host {info['host']})"
        if not info["checkout"]:
            problems.append(f"{where} has no tiltrotor_ros checkout at {root}: set it up there at the same path "
                            "(git clone, scripts/setup.sh)")
        elif here["commit"] and info["commit"] and (info["commit"], info["changes"]) != (
                here["commit"], here["changes"]):
            fix = ("check out the same commit on every node (git -C ROOT checkout COMMIT)"
                   if info["commit"] != here["commit"] else
                   "commit the changes and check that commit out on every node, or give every node the same ones")
            problems.append(f"{where} has {root} at {_short(info['commit'], info['changes'])}, this checkout is "
                            f"at {_short(here['commit'], here['changes'])}: {fix}")
        elif here["commit"] != info["commit"]:
            say(f"{where}: cannot compare its checkout with this one ({_short(info['commit'], None)} there, "
                f"{_short(here['commit'], None)} here): flying on it anyway")
        cpus = n["Resources"].get("CPU", 0.0)
        nodes[n["NodeID"]] = dict(info, cpus=cpus, lanes=int(cpus // cpus_per_mission + 1e-9))
    if problems:
        raise CampaignError("; ".join(problems))
    if not nodes and failed:
        raise CampaignError("no node of the cluster can fly: every probe failed (" + "; ".join(failed) + "); "
                            "check the project's environment there (scripts/setup.sh)")
    if not nodes:
        raise CampaignError(f"no node of the cluster answered within {timeout:g} s; check the nodes (ray status) "
                            "or give a longer --node-timeout")
    return nodes


MARK = "TILTROTOR_CAMPAIGN_RUN"


def _table() -> dict[int, tuple[int, int]]:
    """{pid: (parent pid, start time)} of this host's processes."""
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                out[int(d.name)] = (int(fields[1]), int(fields[19]))
            except (OSError, IndexError, ValueError):
                continue
    return out


def _marked(value: str) -> set[tuple[int, int]]:
    """(pid, start time) of every process under the mark (the missions and their nodes inherit it; Ray's
    processes overwrite their environment with their titles, so they are found as descendants instead)."""
    key = f"{MARK}={value}".encode()
    out = set()
    for pid, (_, start) in _table().items():
        if pid != os.getpid():
            try:
                if key in (Path("/proc") / str(pid) / "environ").read_bytes().split(b"\0"):
                    out.add((pid, start))
            except OSError:
                continue
    return out


def _descendants(root: int | None = None) -> set[tuple[int, int]]:
    """(pid, start time) of every process below ``root`` (default this one: a local Ray, its workers, the
    missions, their nodes)."""
    table = _table()
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    out, todo = set(), [os.getpid() if root is None else root]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add((c, table[c][1]))
            todo.append(c)
    return out


def _reap(known: set[tuple[int, int]], value: str, timeout: float) -> list[int]:
    """Wait up to ``timeout`` s for ``known`` processes and those under the mark to end (a mission finishes its
    bag, Ray stops its processes in its own time); then SIGKILL what is left. The PIDs that were still there."""
    def alive():
        table = _table()
        return {(p, t) for p, t in known | _marked(value) if table.get(p, (0, None))[1] == t}
    end = time.monotonic() + timeout
    while time.monotonic() < end and alive():
        time.sleep(0.5)
    left = alive()
    _kill(left, signal.SIGKILL)
    return sorted(p for p, _ in left)


class Progress:
    """What the driver prints: missions done / running / failed of the total, and an ETA."""

    def __init__(self, total: int, skipped: int, stream=None):
        self.total, self.skipped = total, skipped
        stream = sys.stdout if stream is None else stream
        self.done = self.failed = 0
        self.running: dict[str, str] = {}
        self.walls: list[float] = []
        self.t0 = time.monotonic()
        self.stream = stream
        self._last = 0.0
        self.tty = stream.isatty()

    def line(self) -> str:
        """The progress line: missions done (and from before), running and failed of the total, the elapsed s and
        an ETA in min from the mean wall time of the missions finished."""
        left = self.total - self.skipped - self.done - self.failed
        eta = "?"
        if self.walls:
            per = sum(self.walls) / len(self.walls)
            lanes = max(1, len(self.running))
            eta = f"{max(0.0, (left - 0.5 * len(self.running)) * per / lanes) / 60:.1f} min"
        before = f" ({self.skipped} from before)" if self.skipped else ""
        return (f"campaign: {self.done + self.skipped}/{self.total} done{before}, {len(self.running)} running, "
                f"{self.failed} failed; {time.monotonic() - self.t0:.0f} s, ETA {eta}")

    def show(self, force=False):
        """Print the progress line, at most once a second on a terminal (in place) and once every 10 s otherwise,
        or at once with ``force``."""
        now = time.monotonic()
        if force or now - self._last > (1.0 if self.tty else 10.0):
            self._last = now
            self.stream.write(("\r\033[K" if self.tty else "") + self.line() + ("" if self.tty else "\n"))
            self.stream.flush()

    def say(self, text: str):
        """Print ``text`` on a line of its own, then the progress line."""
        self.stream.write(("\r\033[K" if self.tty else "") + text + "\n")
        self.show(force=True)


class Session:
    """A Ray to run tasks on, for the length of a ``with`` block: the cluster at ``address``, or (None) a Ray of
    this machine only that ends with the block and leaves no process behind, even when this process is killed
    (a watchdog process, :func:`_watch`, ends what is left). SIGINT and SIGTERM do not raise meanwhile: the first
    signal's number is in ``stop`` (the caller stops its tasks); a second one prints ``again``.

    ``ray``: the module, started. ``left``: after the block, the PIDs of a local Ray still alive ``grace`` s after
    the end (then killed)."""

    def __init__(self, address=None, num_cpus=None, *, say=print, again="still stopping", grace=60.0):
        self.address, self.num_cpus, self.say, self.again, self.grace = address, num_cpus, say, again, grace
        self.stop: list[int] = []
        self.left: list[int] = []
        self.ray = None

    def __enter__(self) -> "Session":
        self.temp = Path(tempfile.mkdtemp(prefix="trray-", dir="/tmp")) if self.address is None else None
        self._watchdog = None
        if self.temp is not None:
            os.environ[MARK] = uuid.uuid4().hex      # inherited by the local Ray and every process it starts
            self._watchdog = _start_watchdog(self.temp, os.environ[MARK], self.grace)
        try:
            self.ray = start(self.address, self.num_cpus, self.temp)
        except BaseException:
            self._end_local(set())
            raise
        self._old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self._old:
            signal.signal(s, self._on_signal)
        return self

    def _on_signal(self, signum, _frame):
        if self.stop:
            self.say(f"{signal.Signals(signum).name} again: {self.again}")
        self.stop.append(signum)

    def __exit__(self, *exc) -> bool:
        below = _descendants() if self.temp is not None else set()
        if self._watchdog is not None:       # it ends when told, after the reaping: not one to wait for
            below = {(p, t) for p, t in below if p != self._watchdog.pid}
        self.ray.shutdown()
        for s, h in self._old.items():
            signal.signal(s, h)
        self._end_local(below)
        return False

    def _end_local(self, below) -> None:
        if self.temp is None:
            return
        self.left = _reap(below, os.environ.pop(MARK), self.grace)
        shutil.rmtree(self.temp, ignore_errors=True)
        if self._watchdog is not None:       # told that all ended well: it ends too
            self._watchdog.stdin.close()
            try:
                self._watchdog.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self._watchdog.kill()


def _start_watchdog(temp: Path, mark: str, grace: float) -> subprocess.Popen:
    """A process of its own session that waits for this one to end (its stdin closes) and then ends what a local
    Ray left: see :func:`_watch`."""
    return subprocess.Popen([sys.executable, "-c", "import sys; from tiltrotor_ros.graph.engine import _watch; "
                             "_watch(sys.argv[1], sys.argv[2], float(sys.argv[3]))", str(temp), mark, str(grace)],
                            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, start_new_session=True,
                            env={k: v for k, v in os.environ.items() if k != MARK})


def _holding(temp: str) -> set[tuple[int, int]]:
    """(pid, start time) of the processes with a file open under ``temp`` (a local Ray's processes: its agents
    and workers overwrite their environment with their titles, but keep their logs open)."""
    out = set()
    for pid, (_, st) in _table().items():
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                if os.readlink(f"/proc/{pid}/fd/{fd}").startswith(temp + "/"):
                    out.add((pid, st))
                    break
            except OSError:
                continue
    return out


#: s that the watchdog gives a local Ray's own processes after its SIGTERM (two of Ray's agents outlive their
#: raylet by about 20 s, SIGTERM or not); the missions get the whole grace to finish their bags
RAY_GRACE_S = 3.0


def _kill(procs, sig) -> None:
    for pid, _ in procs:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def _watch(temp: str, mark: str, grace: float) -> None:
    """The watchdog's body: block until the driver's pipe closes (it ended, well or killed); then SIGTERM the
    local Ray's processes (found by the files they hold under ``temp``) and SIGKILL those left RAY_GRACE_S
    later; give the driver's missions (under ``mark``; they have had SIGTERM from their dying worker) ``grace``
    s, SIGKILL the rest, remove ``temp``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)       # a Ctrl-C for the driver is not for this one
    driver = os.getppid()
    sys.stdin.buffer.read()
    me = {os.getpid(), driver}
    ray_procs = {(p, t) for p, t in _holding(temp) if p not in me}
    _kill(ray_procs, signal.SIGTERM)
    t0 = time.monotonic()
    def alive(procs, table):
        return {(p, t) for p, t in procs if p not in me and table.get(p, (0, None))[1] == t}

    while True:
        table = _table()
        ray_left = alive(ray_procs | _holding(temp), table)
        if ray_left and time.monotonic() > t0 + RAY_GRACE_S:
            _kill(ray_left, signal.SIGKILL)
        left = ray_left | alive(_marked(mark), table)
        if not left or time.monotonic() > t0 + grace:
            break
        time.sleep(0.5)
    _kill(left, signal.SIGKILL)
    shutil.rmtree(temp, ignore_errors=True)


#: s each node of a cluster gets to answer the campaign's survey before it is skipped (it starts a worker)
NODE_TIMEOUT_S = 60.0


def _adopt_staged(runs: Path, mid: str, finished_only: bool) -> None:
    """Move the newest staged flight of mission ``mid`` (runs/.flights/<id>-<n>/) to runs/<id>: one that finished
    (completed or failed: its driver ended before it took the result), or with ``finished_only`` False any one
    (a flight its driver is giving up)."""
    current = read_record(runs / mid)
    flights = {int(f.name.rsplit("-", 1)[1]): f for f in (runs / FLIGHTS).glob(f"{mid}-*")
               if f.name.rsplit("-", 1)[0] == mid and f.name.rsplit("-", 1)[1].isdigit()}
    if not flights:
        return
    newest = flights[max(flights)]
    rec = read_record(newest)
    if rec is None or (finished_only and rec.get("status") not in FINISHED):
        return
    if current is not None and current.get("status") in FINISHED and not (
            rec.get("status") in FINISHED and rec.get("started", 0) > current.get("started", 0)):
        return           # a finished run is replaced only by a later finished flight (--retry-failed)
    target = runs / mid
    if target.exists():
        shutil.rmtree(target)
    os.replace(newest, target)


def run(missions: list[Mission], out: Path, *, address=None, cpus_per_mission=2.0, num_cpus=None,
        retry_failed=False, root: Path | None = None, node_timeout: float = NODE_TIMEOUT_S) -> dict:
    """Fly ``missions`` into out/runs/ on Ray: {"records": {id: mission.json}, "flown", "skipped", "wall_s",
    "interrupted": signal number or None, "left_running": PIDs of a local run still alive 60 s after the end,
    then killed}. ``node_timeout``: s a node gets to answer the survey (:func:`survey`)."""
    root = Path(root or os.environ.get("TILTROTOR_ROOT") or Path(__file__).resolve().parents[2])
    runs = out / "runs"
    records, todo = {}, []
    for m in missions:
        _adopt_staged(runs, m.id, finished_only=True)    # a flight that finished after its driver had gone
        rec = read_record(runs / m.id)
        # a record written before missions named their vehicle flew the OMAV
        if rec is not None and {"vehicle": "omav", **(rec.get("spec") or {})} != m.as_dict():
            raise CampaignError(f"{runs / m.id} holds mission {m.id} as an earlier campaign file defined it (other "
                                "parameters or options); give another --out, or delete that directory to fly it anew")
        if rec is None and (runs / m.id / "bag").exists():
            raise CampaignError(f"{runs / m.id} holds a run that this engine did not fly (no mission.json); delete it "
                                "or give another --out (nothing was overwritten)")
        if rec is not None and rec.get("status") in FINISHED and not (retry_failed and rec["status"] == "failed"):
            records[m.id] = rec
        else:
            todo.append(m)
    prog = Progress(len(missions), len(records))
    t0, t0_epoch = time.monotonic(), time.time()
    if not todo:                                      # all finished before: no Ray needed
        prog.show(force=True)
        return {"records": records, "flown": 0, "skipped": prog.skipped, "wall_s": time.monotonic() - t0,
                "t_start_epoch": t0_epoch, "interrupted": None, "left_running": []}
    submitted: set[str] = set()
    session = Session(address, num_cpus, say=lambda text: prog.say(f"campaign: {text}"),
                      again="still stopping the running missions (each finishes its bag)")
    try:
        with session:
            _fly_all(session, todo, out, runs, root, cpus_per_mission, records, prog, node_timeout, submitted)
    finally:
        for m in todo:                                 # a task that ended with its worker: said as interrupted
            if m.id in records or m.id not in submitted:
                continue
            _adopt_staged(runs, m.id, finished_only=False)
            rec = read_record(runs / m.id)
            if rec is not None and rec.get("status") == "running":
                rec.update(status="interrupted", reason="its Ray worker ended before the mission did")
                (runs / m.id / "mission.json").write_text(json.dumps(rec, indent=2))
                records[m.id] = rec
        if submitted:
            shutil.rmtree(runs / FLIGHTS, ignore_errors=True)   # flights given up (lost with their node)
        (out / STOP).unlink(missing_ok=True)
    prog.show(force=True)
    if prog.tty:
        prog.stream.write("\n")
    stop = session.stop
    return {"records": records, "flown": len(todo), "skipped": prog.skipped, "wall_s": time.monotonic() - t0,
            "t_start_epoch": t0_epoch, "interrupted": stop[0] if stop else None, "left_running": session.left}


def _fly_all(session: Session, todo: list[Mission], out: Path, runs: Path, root: Path, cpus_per_mission: float,
             records: dict, prog: Progress, node_timeout: float, submitted: set) -> None:
    """The missions of ``todo`` as tasks of ``session``, until all are collected or a signal stops them. The driver
    schedules: each mission goes to a node of :func:`survey` with a free lane (the least busy), pinned there; a
    flight lost with its node or its worker is flown again, up to MAX_FLIGHTS flights, and a node that died is not
    used again (a worker that crashed on a live node leaves the node in use). ``submitted``: the ids sent to Ray."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    ray, stop = session.ray, session.stop
    nodes = survey(ray, root, cpus_per_mission, node_timeout, say=lambda text: prog.say(f"campaign: {text}"))
    runs.mkdir(parents=True, exist_ok=True)       # only now: bad input writes nothing
    (out / STOP).unlink(missing_ok=True)          # an earlier run's stop
    shutil.rmtree(runs / FLIGHTS, ignore_errors=True)    # an earlier driver's unfinished flights (run() took the rest)
    token_file = out / TOKEN
    if not token_file.is_file():
        token_file.write_text(uuid.uuid4().hex)
    token = token_file.read_text().strip()

    here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
    board = ray.remote(num_cpus=0)(Board).options(scheduling_strategy=here).remote()   # on the driver's node
    task = ray.remote(num_cpus=cpus_per_mission, max_retries=0)(fly_task)
    queue = collections.deque((m, 1) for m in todo)
    lost: dict[str, list] = {}                    # mission id -> its flights lost with their node
    running: dict = {}                            # ref -> (mission, node id, flight)
    retired: dict = {}                            # node id -> its survey answer: the nodes no longer used
    busy = dict.fromkeys(nodes, 0)

    def submit():
        while queue and not stop:
            free = [n for n in nodes if busy[n] < nodes[n]["lanes"]]
            if not free:
                return
            nid = min(free, key=lambda n: (busy[n] / nodes[n]["lanes"], nodes[n]["node"]))
            m, flight = queue.popleft()
            submitted.add(m.id)
            ref = task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(nid, soft=False)).remote(
                m.as_dict(), str(root), str(runs / m.id), token, board, flight)
            running[ref] = (m, nid, flight)
            busy[nid] += 1

    def land(ref, cancelled=False):
        m, nid, flight = running.pop(ref)
        if nid in busy:
            busy[nid] -= 1
        got = _collect(ray, ref, m, records, runs, prog, cancelled=cancelled, lost=lost.get(m.id, []))
        if got is None:
            return
        why, node_died = got
        node = nodes.get(nid) or retired.get(nid) or {"node": "?", "host": "?"}
        lost.setdefault(m.id, []).append({"flight": flight, "node": node["node"], "host": node["host"],
                                          "reason": why})
        if node_died or not _alive(ray, nid):      # a worker that crashed on a live node: the node stays
            retired[nid] = nodes.pop(nid, node)
            busy.pop(nid, None)
            prog.say(f"campaign: node {node['node']} (host {node['host']}) lost flight {flight} of {m.id} ({why}): "
                     f"not used again; {len(nodes)} node(s) left")
        else:
            prog.say(f"campaign: flight {flight} of {m.id} lost on node {node['node']} (host {node['host']}): {why}")
        if flight < MAX_FLIGHTS and nodes:
            queue.appendleft((m, flight + 1))
        elif flight >= MAX_FLIGHTS:
            _give_up(m, runs, records, prog, lost[m.id], f"lost with its node or worker in {flight} flights")

    submit()
    prog.show(force=True)
    while (running or queue) and not stop:
        if not running:                           # queued missions and no node left: not flown (a rerun flies them)
            while queue:
                m, _ = queue.popleft()
                records[m.id] = {"id": m.id, "spec": m.as_dict(), "status": "not_flown", "exit_code": None,
                                 "reason": "no node of the cluster was left to fly it", "flights": len(
                                     lost.get(m.id, [])), **({"flights_lost": lost[m.id]} if m.id in lost else {})}
                prog.say(f"  {m.id}: not flown: no node of the cluster left")
            break
        ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
        for ref in ready:
            land(ref)
        submit()
        try:
            where = ray.get(board.get.remote(), timeout=5)
        except Exception:                                  # noqa: BLE001 - progress only
            where = {}
        prog.running = {k: v for k, v in where.items() if k not in records}
        prog.show()
    if not stop:
        return
    prog.say(f"campaign: {signal.Signals(stop[0]).name}: {len(queue)} mission(s) not started; the {len(running)} "
             "running stop their graph and finish their bag")
    for m, _ in queue:
        records[m.id] = {"id": m.id, "spec": m.as_dict(), "status": "not_flown", "exit_code": None,
                         "reason": "the campaign stopped before it started"}
    queue.clear()
    (out / STOP).write_text(f"{signal.Signals(stop[0]).name}\n")   # the running missions see it
    try:
        begun, unshared = ray.get([board.get.remote(), board.unshared.remote()], timeout=10)
    except Exception:                                  # noqa: BLE001 - then cancel every one
        begun, unshared = {}, {m.id for m, _, _ in running.values()}
    for ref, (m, _, _) in running.items():
        # one not started yet does not start; a running one on a worker without the campaign's directory gets
        # ray.cancel's KeyboardInterrupt; one that sees the directory has the stop file (a cancel as well would
        # only come as a second interruption while it finishes its bag)
        if m.id not in begun or m.id in unshared:
            ray.cancel(ref)
    end = time.monotonic() + 180           # a mission stops its graph within seconds (the main job)
    while running and time.monotonic() < end:
        ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
        for ref in ready:
            land(ref, cancelled=True)


def _alive(ray, node_id: str) -> bool:
    """Whether Ray counts node ``node_id`` alive (True when it cannot tell)."""
    try:
        return any(n["NodeID"] == node_id and n.get("Alive") for n in ray.nodes())
    except Exception:                                  # noqa: BLE001 - then the node is kept
        return True


def _give_up(m: Mission, runs: Path, records: dict, prog: Progress, lost: list, why: str) -> None:
    rec = {"id": m.id, "spec": m.as_dict(), "status": "failed", "exit_code": None, "reason": why,
           "flights": len(lost), "flights_lost": lost}
    (runs / m.id).mkdir(parents=True, exist_ok=True)
    (runs / m.id / "mission.json").write_text(json.dumps(rec, indent=2))
    records[m.id] = rec
    prog.failed += 1
    prog.say(f"  {m.id}: FAILED: {why}")


def _collect(ray, ref, m: Mission, records, runs: Path, prog: Progress, cancelled=False,
             lost=()) -> tuple[str, bool] | None:
    """Take the result of a finished task into ``records`` (its run directory into runs/<id>); None, or (the
    flight lost with its node or worker, nothing recorded) (what Ray said, whether it says the node died)."""
    from ray.exceptions import NodeDiedError, RayError, RayTaskError, TaskCancelledError

    try:
        rec = ray.get(ref)
        if rec.get("archive") is not None:
            rec["archive_bytes"] = len(rec["archive"])
        if not unpack(rec, runs):
            rec.update(status="failed", reason=f"its run directory stayed on {rec.get('host')} (node "
                       f"{rec.get('node')}): {rec.get('staged')} is not in this --out, though that worker "
                       "took its copy of the campaign's directory for this one")
        # from the end of the flight to its run directory here: the result's way back (and the archive's)
        rec["returned_s"] = round(time.time() - rec["ended"], 3) if rec.get("ended") else None
    except TaskCancelledError:
        _adopt_staged(runs, m.id, finished_only=False)        # one that had started: what its flight left
        rec = read_record(runs / m.id) or {"id": m.id, "spec": m.as_dict(), "status": "not_flown",
                                           "reason": "cancelled before it started", "exit_code": None}
    except RayTaskError as exc:                                  # the engine's task itself raised
        rec = {"id": m.id, "spec": m.as_dict(), "status": "failed", "exit_code": None,
               "reason": f"the Ray task failed: {str(exc).strip().splitlines()[0][:300]}"}
    except RayError as exc:                                      # the worker died, the node went away
        if not cancelled:
            return f"{type(exc).__name__}: {str(exc).strip().split('. ')[0][:200]}", isinstance(exc, NodeDiedError)
        rec = {"id": m.id, "spec": m.as_dict(), "status": "interrupted", "exit_code": None,
               "reason": f"stopped, and its node or worker went away: {type(exc).__name__}"}
    rec.pop("summary", None)
    if lost:
        rec["flights_lost"] = list(lost)
    if cancelled and rec.get("status") not in ("completed", "not_flown"):
        rec["status"] = "interrupted"
    if rec["status"] != "not_flown":                  # the record the run directory keeps, as the campaign took it
        (runs / m.id).mkdir(parents=True, exist_ok=True)
        (runs / m.id / "mission.json").write_text(json.dumps(rec, indent=2))
    records[m.id] = rec
    prog.running.pop(m.id, None)
    again = f", flight {rec.get('flight')}" if lost else ""
    if rec["status"] == "completed":
        prog.done += 1
        prog.walls.append(rec.get("wall_s") or 0.0)
        prog.say(f"  {m.id}: completed in {rec.get('wall_s', 0):.0f} s on {rec.get('host')} node {rec.get('node')} "
                 f"(domain {rec.get('ros_domain_id')}{again})")
    elif rec["status"] == "failed":
        prog.failed += 1
        prog.walls.append(rec.get("wall_s") or 0.0)
        prog.say(f"  {m.id}: FAILED: {rec.get('reason')}")
    else:
        prog.say(f"  {m.id}: {rec['status'].replace('_', ' ')}")
    return None
