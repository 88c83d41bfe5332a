"""The link between the world side and the NUC side of a graph that spans hosts (graph/hosts.py): named profiles
(params/links/*.yaml: one-way latency, its jitter, loss, bandwidth) and two ways to put one between the hosts.

- On hosts whose kernel has it, Linux ``tc netem`` on each host's interface (:func:`netem_command`;
  ``python -m tiltrotor_ros.tools.link netem apply|clear``).
- Where it has not (a kernel without sch_netem), :class:`Relay`: a user-space bridge between two (or more)
  interfaces of a namespace in the middle. It takes every frame that arrives on one side and sends it out on the
  other after the profile's delay (normal, its mean the latency, its standard deviation the jitter, never
  negative), its serialisation time at the bandwidth, in arrival order (a frame never overtakes another, as on
  a single link), or drops it with the loss probability. Both directions independently.
"""

from __future__ import annotations

import heapq
import select
import socket
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from tiltrotor_ros.runtime.errors import ParameterError

FIELDS = {"latency_ms": (0.0, 10_000.0), "jitter_ms": (0.0, 10_000.0), "loss_percent": (0.0, 100.0),
          "bandwidth_mbit": (0.001, 100_000.0)}
_ETH_P_ALL = 0x0003
_PACKET_OUTGOING = 4


@dataclass(frozen=True)
class LinkProfile:
    """A link profile: one-way latency and its jitter (ms), loss probability (%) and bandwidth (Mbit/s)."""

    name: str
    description: str
    latency_ms: float
    jitter_ms: float
    loss_percent: float
    bandwidth_mbit: float

    def as_dict(self) -> dict:
        """The profile's fields as a dict."""
        return asdict(self)


def links_dir() -> Path:
    """The directory of the shipped link profiles (params/links/)."""
    from tiltrotor_ros.core.params import params_dir

    return params_dir() / "links"


def library() -> dict[str, Path]:
    """The shipped profiles by name (params/links/)."""
    return {p.stem: p for p in sorted(links_dir().glob("*.yaml"))}


def load_link(name_or_path) -> LinkProfile:
    """The profile of a name of params/links/ or a file; ParameterError naming the file, the field and the fix."""
    from tiltrotor_ros.core.params import read_yaml

    lib = library()
    path = lib.get(str(name_or_path)) or Path(name_or_path)
    if not path.is_file():
        raise ParameterError(f"link profile {name_or_path}: no such file; give one of {', '.join(lib)} "
                             "(params/links/) or a profile file")
    doc = read_yaml(path, "link profile")
    if not isinstance(doc, dict):
        raise ParameterError(f"{path}: a link profile is a mapping of {', '.join(FIELDS)}")
    unknown = sorted(set(doc) - set(FIELDS) - {"name", "description"})
    missing = sorted(set(FIELDS) - set(doc))
    if unknown or missing:
        raise ParameterError(f"{path}: " + "; ".join(
            ([f"unknown field(s) {', '.join(unknown)}"] if unknown else []) +
            ([f"missing field(s) {', '.join(missing)}"] if missing else [])) + f" (fields: {', '.join(FIELDS)})")
    values = {}
    for key, (lo, hi) in FIELDS.items():
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= float(v) <= hi:
            raise ParameterError(f"{path}: {key} = {v!r}: give a number in {lo:g} .. {hi:g}")
        values[key] = float(v)
    return LinkProfile(name=str(doc.get("name", path.stem)), description=str(doc.get("description", "")), **values)


def netem_command(profile: LinkProfile, dev: str) -> list[str]:
    """The ``tc`` command that puts ``profile`` on the outgoing side of interface ``dev`` (on each of the two
    hosts, each one way)."""
    return ["tc", "qdisc", "replace", "dev", dev, "root", "netem", "delay", f"{profile.latency_ms:g}ms",
            f"{profile.jitter_ms:g}ms", "distribution", "normal", "loss", f"{profile.loss_percent:g}%",
            "rate", f"{profile.bandwidth_mbit:g}mbit"]


class Relay:
    """A user-space link between the interfaces ``ports`` (two or more, of this process's network namespace, without
    addresses, set promiscuous) with ``profile`` on every path between two of them. With more than two it is a
    learning switch: a frame for a station it has seen goes out on that station's port only, any other (broadcast,
    multicast, a station not seen yet) on every other port, each copy delayed, serialised and dropped on its own.
    ``stats``: frames forwarded and dropped per direction ("a>b")."""

    def __init__(self, ports, profile: LinkProfile, seed: int = 0):
        ports = list(ports)
        if len(ports) < 2 or len(set(ports)) != len(ports):
            raise ValueError(f"a relay joins two or more different interfaces, not {ports}")
        self.profile = profile
        self.rng = np.random.default_rng(seed)
        self.socks = {}
        for name in ports:
            s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
            s.bind((name, 0))
            s.setblocking(False)
            self.socks[name] = s
        self.ports = ports
        self.queues: dict[str, list] = {p: [] for p in ports}   # by the interface the frames go out on
        self.last_due = dict.fromkeys(ports, 0.0)
        self.stats = {f"{a}>{b}": [0, 0] for a in ports for b in ports if a != b}
        self.stations: dict[bytes, str] = {}                     # MAC address -> the port it was seen on
        self._n = 0

    def _arrive(self, src: str, frame: bytes, now: float) -> None:
        if len(frame) > 42 and frame[12:14] == b"\x08\x00" and frame[23] == 17 and not (
                (frame[20] & 0x1F) << 8 | frame[21]):
            # IPv4 UDP (its first fragment: the one with the UDP header): a veth hands the sender's frames over
            # with the UDP checksum left to the hardware (checksum offload), which this relay is not: send them
            # without one (0: none, allowed in IPv4)
            off = 14 + (frame[14] & 0x0F) * 4
            frame = frame[:off + 6] + b"\x00\x00" + frame[off + 8:]
        if not frame[6] & 1:
            self.stations[frame[6:12]] = src
        known = self.stations.get(frame[0:6]) if not frame[0] & 1 else None
        for dst in ([known] if known is not None and known != src else [p for p in self.ports if p != src]):
            self._send_later(src, dst, frame, now)

    def _send_later(self, src: str, dst: str, frame: bytes, now: float) -> None:
        key = f"{src}>{dst}"
        p = self.profile
        if self.rng.random() * 100.0 < p.loss_percent:
            self.stats[key][1] += 1
            return
        delay = max(0.0, self.rng.normal(p.latency_ms, p.jitter_ms) if p.jitter_ms > 0 else p.latency_ms) * 1e-3
        wire = len(frame) * 8 / (p.bandwidth_mbit * 1e6)
        due = max(now + delay, self.last_due[dst]) + wire     # in order, one frame at a time on the wire
        self.last_due[dst] = due
        self._n += 1
        heapq.heappush(self.queues[dst], (due, self._n, frame))
        self.stats[key][0] += 1

    def run(self, until=lambda: False) -> dict:
        """Forward until ``until()`` is true (checked at least every 50 ms); returns ``stats``."""
        by_fd = {s.fileno(): name for name, s in self.socks.items()}
        while not until():
            now = time.monotonic()
            for dst, q in self.queues.items():
                while q and q[0][0] <= now:
                    _, _, frame = heapq.heappop(q)
                    try:
                        self.socks[dst].send(frame)
                    except OSError:
                        pass                      # a full device queue: the frame is lost, as on a real link
            due = [q[0][0] for q in self.queues.values() if q]
            timeout = min([0.05] + [max(0.0, d - time.monotonic()) for d in due])
            ready, _, _ = select.select(list(self.socks.values()), [], [], timeout)
            now = time.monotonic()
            for s in ready:
                src = by_fd[s.fileno()]
                while True:
                    try:
                        frame, addr = s.recvfrom(65535)
                    except BlockingIOError:
                        break
                    if addr[2] != _PACKET_OUTGOING:           # not what this relay sent out itself
                        self._arrive(src, frame, now)
        return self.stats
