"""The ROS 2 process environment of this project (no rclpy import here).

The policy: DDS discovery stays on this machine unless a run is given a host role (then it reaches the named
peers only: :func:`apply_discovery`), so every process that calls ``rclpy.init()`` runs with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` unique to its run.
``scripts/env.sh`` sets both for shell scripts; :func:`ensure_local_ros_env` does the same for Python
entry points (the test suite), with the same ID pool and lock protocol: an ID is taken by holding an
``flock`` on ``$TILTROTOR_LOCK_DIR/domain-<id>.lock`` for as long as the process lives.

The one exception is explicit: a graph that spans hosts (``scripts/run.sh --host-role world|nuc --peers
ADDR``, graph/hosts.py) sets ``TILTROTOR_HOST_ROLE`` and ``ROS_STATIC_PEERS``. Discovery stays LOCALHOST and
reaches the named peers only, by unicast (:func:`apply_discovery`); without the role a ``ROS_STATIC_PEERS``
found in the environment is dropped, so no ordinary run talks to another address.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import sys
from pathlib import Path

DOMAIN_POOL = range(1, 102)  # 0 is the ROS default other software uses; Fast DDS allows up to 101
_held = []  # lock files kept open for the life of the process


def lock_dir() -> Path:
    """The directory of the domain ID lock files: $TILTROTOR_LOCK_DIR, else /tmp/tiltrotor_ros-domains."""
    return Path(os.environ.get("TILTROTOR_LOCK_DIR", "/tmp/tiltrotor_ros-domains"))


def reserve_domain_id() -> int:
    """Take a free domain ID of the pool and hold it until this process exits."""
    d = lock_dir()
    d.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % len(DOMAIN_POOL)
    for i in range(len(DOMAIN_POOL)):
        dom = DOMAIN_POOL[(start + i) % len(DOMAIN_POOL)]
        f = open(d / f"domain-{dom}.lock", "a")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held.append(f)
        atexit.register(f.close)        # held to the end, closed quietly then
        return dom
    raise RuntimeError(f"all ROS domain IDs {DOMAIN_POOL.start}..{DOMAIN_POOL.stop - 1} are held by other "
                       f"runs (locks in {d}); wait for one to end or set ROS_DOMAIN_ID")


#: set by the supervisor of one side of a graph that spans hosts (graph/hosts.py)
HOST_ROLE_ENV = "TILTROTOR_HOST_ROLE"
HOST_ROLES = ("world", "nuc")


def use_dds_profile() -> None:
    """Point Fast DDS at the project's profile (params/fastdds.xml: a short heartbeat period, so that a
    process can wait for the acknowledgement of its last messages before it exits; fastdds_hosts.xml, the
    same over UDP only, on a side of a graph that spans hosts) unless the user set a profile file of their
    own. Must run before rclpy is initialised."""
    from tiltrotor_ros.core.params import params_dir

    name = "fastdds_hosts.xml" if host_role() else "fastdds.xml"
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(params_dir() / name))


def host_role() -> str | None:
    """"world" or "nuc" on a side of a graph that spans hosts (TILTROTOR_HOST_ROLE with ROS_STATIC_PEERS), else
    None."""
    role = os.environ.get(HOST_ROLE_ENV)
    return role if role in HOST_ROLES and os.environ.get("ROS_STATIC_PEERS", "").strip() else None


def apply_discovery() -> None:
    """LOCALHOST discovery, always; ROS_STATIC_PEERS only on a side of a graph that spans hosts (host_role), else
    removed from the environment; the Fast DDS profile that goes with it (use_dds_profile)."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if host_role() is None:
        os.environ.pop("ROS_STATIC_PEERS", None)
    use_dds_profile()


def ensure_local_ros_env() -> dict[str, str]:
    """Set the environment of the policy above before rclpy is imported; keep explicit user choices.

    ROS_AUTOMATIC_DISCOVERY_RANGE is always LOCALHOST (static peers only on a host role: :func:`apply_discovery`).
    ROS_DOMAIN_ID is kept when set (validated), else reserved from the pool. Returns the values set.
    """
    apply_discovery()
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    prefix = sys.prefix
    ament = os.environ.get("AMENT_PREFIX_PATH", "")
    if prefix not in ament.split(os.pathsep):
        os.environ["AMENT_PREFIX_PATH"] = prefix + (os.pathsep + ament if ament else "")
    dom = os.environ.get("ROS_DOMAIN_ID")
    if dom:
        if not dom.isdigit() or int(dom) > 101:
            raise RuntimeError(f"ROS_DOMAIN_ID={dom!r} is not a number in 0..101; unset it to get a free one")
    else:
        os.environ["ROS_DOMAIN_ID"] = str(reserve_domain_id())
    return {k: os.environ[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID",
                                       "RMW_IMPLEMENTATION", "AMENT_PREFIX_PATH")}
