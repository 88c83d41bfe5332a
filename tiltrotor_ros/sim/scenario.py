"""Scenarios: timed off-nominal events for the plant (no rclpy), read from ``params/scenarios/*.yaml`` or any
file of the same form, validated before anything starts.

    name: rotor_1_fails
    description: rotor 1 stops at 5 s
    events:
      - {t: 5.0, kind: rotor_failure, rotor: 1}

Rotors are numbered 1..12 and arms 1..6 as in the paper (rotor j and j + 6 on arm j). Event kinds and
their fields (units in brackets; a field with a default may be left out):

- ``rotor_failure``: ``rotor``; ``thrust_fraction`` [0..1), default 0: the thrust (and the drag torque,
  which is proportional to it) drops to this fraction of c_f w^2. At 0 the motor stops: its speed decays
  with the rotor time constant and the ESC reports it; above 0 the rotor turns on (a damaged propeller).
- ``rotor_stuck``: ``rotor``, ``speed`` [rad/s]: the rotor holds this speed whatever it is commanded.
- ``servo_stuck``: ``arm``: the arm's tilt stays at its angle at the event.
- ``servo_slowed``: ``arm``, ``rate_limit`` [rad/s] > 0, ``time_constant`` [s] >= 0: the servo's rate
  limit and first-order time constant change to these (the rate limit at most vehicle.tilt_rate_max).
- ``mocap_dropout``: ``duration`` [s] > 0: no pose is measured.
- ``mocap_latency``: ``duration`` [s] > 0, ``latency`` [s] > 0: poses measured meanwhile arrive this much
  later than sim.mocap.latency.
- ``imu_bias_step``: ``accel`` [m/s^2] and ``gyro`` [rad/s] (3 each, default zeros) added to the biases.
- ``wind``: ``mean`` [m/s] (3, world ENU: the air's velocity); ``turbulence`` (optional), Dryden, seeded
  from sim.seed, one of ``{altitude: m}`` (MIL-F-8785C low altitude, sim/wind.py, with W20 the mean
  wind's horizontal speed), ``{intensity: light | moderate | severe, altitude: m}`` (W20 = 15 / 30 / 45
  knots whatever the mean) or ``{sigma: [u, v, w] m/s, scale_length: [L_u, L_v, L_w] m}``; it needs a
  horizontal mean wind of at least 0.5 m/s; ``duration`` [s] (default: to the end of the run).
- ``gust``: ``amplitude`` [m/s] (3, world), ``duration`` [s] > 0: a 1-cosine gust added to the wind.

A scenario with a wind or a gust turns the aerodynamics on (sim.aero.*: rotor drag and body drag) for the
whole run; without one the plant's physics is the nominal one, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from tiltrotor_ros.runtime.errors import ParameterError

#: fields of each event kind: {field: (kind, default)}; kind "rotor" / "arm" are 1-based indices,
#: "vec3" three finite numbers, "pos" a number > 0, "nonneg" >= 0, "fraction" in [0, 1), "turbulence" a mapping
KINDS = {
    "rotor_failure": {"rotor": ("rotor", None), "thrust_fraction": ("fraction", 0.0)},
    "rotor_stuck": {"rotor": ("rotor", None), "speed": ("nonneg", None)},
    "servo_stuck": {"arm": ("arm", None)},
    "servo_slowed": {"arm": ("arm", None), "rate_limit": ("pos", None), "time_constant": ("nonneg", None)},
    "mocap_dropout": {"duration": ("pos", None)},
    "mocap_latency": {"duration": ("pos", None), "latency": ("pos", None)},
    "imu_bias_step": {"accel": ("vec3", (0.0, 0.0, 0.0)), "gyro": ("vec3", (0.0, 0.0, 0.0))},
    "wind": {"mean": ("vec3", None), "turbulence": ("turbulence", None), "duration": ("pos", math.inf)},
    "gust": {"amplitude": ("vec3", None), "duration": ("pos", None)},
}
INTENSITIES = ("light", "moderate", "severe")
#: the least horizontal mean wind for turbulence (frozen-turbulence speed V of the Dryden filters), m/s
MIN_TURBULENCE_WIND = 0.5


@dataclass(frozen=True)
class Event:
    """One event of a scenario, validated: its kind (a key of KINDS), onset time and fields."""

    index: int                 # position in the file, 0-based
    t: float                   # s sim time of the onset
    kind: str
    fields: dict               # validated fields (indices 0-based: rotor, arm)

    @property
    def duration(self) -> float | None:
        """s, for events that end (None: it lasts to the end of the run)."""
        d = self.fields.get("duration")
        return None if d is None or math.isinf(d) else d

    def describe(self) -> dict:
        """The event as written (indices 1-based), for the bag and the summary."""
        out = {"t": self.t, "kind": self.kind}
        for k, v in self.fields.items():
            if k in ("rotor", "arm"):
                v = v + 1
            elif isinstance(v, float) and math.isinf(v):
                continue
            out[k] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: its name, description, the file it came from and its events (Event, in file order)."""

    name: str
    description: str
    source: str                # the file
    events: tuple = field(default_factory=tuple)

    @property
    def windy(self) -> bool:
        """Whether any event moves the air (the aerodynamics are on then)."""
        return any(e.kind in ("wind", "gust") for e in self.events)

    def describe(self) -> dict:
        """The scenario as written (name, description, file, events), for the bag and the summary."""
        return {"name": self.name, "description": self.description, "file": self.source,
                "events": [e.describe() for e in self.events]}


def library() -> dict[str, Path]:
    """The scenarios shipped in params/scenarios/, by name (file stem)."""
    from tiltrotor_ros.core.params import params_dir

    return {p.stem: p for p in sorted((params_dir() / "scenarios").glob("*.yaml"))}


def resolve(name_or_path: str) -> Path:
    """A scenario name of params/scenarios/ or a file path."""
    lib = library()
    return lib[name_or_path] if name_or_path in lib else Path(name_or_path)


def _fail(path, msg, i=None, kind=None):
    where = "" if i is None else f"event {i}{f' ({kind})' if kind else ''}: "
    raise ParameterError(f"{where}{msg}", file=path)


def _number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_field(path, i, kind, name, how, v):
    def bad(what):
        _fail(path, f"field '{name}' must be {what} (got {v!r})", i, kind)

    if how in ("rotor", "arm"):
        n = 12 if how == "rotor" else 6
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= n:
            bad(f"an integer 1..{n} ({how}s are numbered as in the paper)")
        return v - 1
    if how == "vec3":
        if not (isinstance(v, list) and len(v) == 3 and all(_number(x) for x in v)):
            bad("a list of three finite numbers")
        return tuple(float(x) for x in v)
    if how == "turbulence":
        return _check_turbulence(path, i, kind, v)
    if not _number(v):
        bad("a finite number")
    v = float(v)
    if how == "pos" and v <= 0.0:
        bad("greater than 0")
    if how == "nonneg" and v < 0.0:
        bad("at least 0")
    if how == "fraction" and not 0.0 <= v < 1.0:
        bad("in [0, 1) (0: the rotor stops; use rotor_stuck for a rotor that keeps a speed)")
    return v


def _check_turbulence(path, i, kind, v):
    keys = set(v) if isinstance(v, dict) else set()
    if keys in ({"altitude"}, {"intensity", "altitude"}):
        if "intensity" in v and v["intensity"] not in INTENSITIES:
            _fail(path, f"turbulence intensity must be one of {', '.join(INTENSITIES)} (got {v['intensity']!r})",
                  i, kind)
        if not _number(v["altitude"]) or v["altitude"] <= 0:
            _fail(path, f"turbulence altitude must be a number of metres > 0 (got {v['altitude']!r})", i, kind)
        return {**({"intensity": v["intensity"]} if "intensity" in v else {}), "altitude": float(v["altitude"])}
    if keys == {"sigma", "scale_length"}:
        out = {}
        for k in ("sigma", "scale_length"):
            x = v[k]
            if not (isinstance(x, list) and len(x) == 3 and all(_number(y) and y >= 0 for y in x)):
                _fail(path, f"turbulence {k} must be three numbers >= 0 (u, v, w) (got {x!r})", i, kind)
            out[k] = tuple(float(y) for y in x)
        if any(s > 0 and L <= 0 for s, L in zip(out["sigma"], out["scale_length"])):
            _fail(path, "turbulence scale_length must be > 0 where sigma is", i, kind)
        return out
    _fail(path, f"field 'turbulence' must be {{altitude}}, {{intensity, altitude}} or {{sigma, scale_length}} (got "
                f"{v!r})", i, kind)


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file (errors name the file, the event and the field)."""
    from tiltrotor_ros.core.params import read_yaml

    path = Path(path)
    doc = read_yaml(path, "a scenario YAML file or a name from params/scenarios/ "
                          f"({', '.join(library()) or 'none there'})")
    if not isinstance(doc, dict) or not isinstance(doc.get("events"), list) or not doc["events"]:
        _fail(path, "needs a mapping with a non-empty list 'events'")
    unknown = set(doc) - {"name", "description", "events"}
    if unknown:
        _fail(path, f"unknown key(s) {sorted(unknown)}; allowed: name, description, events")
    events = []
    for i, ev in enumerate(doc["events"]):
        if not isinstance(ev, dict):
            _fail(path, "must be a mapping with t, kind and the kind's fields", i)
        kind = ev.get("kind")
        if kind not in KINDS:
            _fail(path, f"kind must be one of {', '.join(KINDS)} (got {kind!r})", i)
        t = ev.get("t")
        if not _number(t) or t < 0:
            _fail(path, f"t must be a number of seconds >= 0 (got {t!r})", i, kind)
        spec = KINDS[kind]
        extra = set(ev) - {"t", "kind"} - set(spec)
        if extra:
            _fail(path, f"unknown field(s) {sorted(extra)}; allowed: t, kind, {', '.join(spec)}", i, kind)
        fields = {}
        for name, (how, default) in spec.items():
            if name in ev:
                fields[name] = _check_field(path, i, kind, name, how, ev[name])
            elif default is None and how != "turbulence":
                _fail(path, f"missing field '{name}'", i, kind)
            elif default is not None:
                fields[name] = default
        if kind == "wind" and fields.get("turbulence") is not None \
                and math.hypot(*fields["mean"][:2]) < MIN_TURBULENCE_WIND:
            _fail(path, f"turbulence needs a horizontal mean wind of at least {MIN_TURBULENCE_WIND} m/s (the Dryden "
                        "filters' frozen-turbulence speed)", i, kind)
        events.append(Event(i, float(t), kind, fields))
    winds = sorted((e for e in events if e.kind == "wind"), key=lambda e: e.t)
    for a, b in zip(winds, winds[1:]):
        if a.duration is None or a.t + a.duration > b.t:
            _fail(path, f"wind events overlap (event {a.index} still blows at t = {b.t:g} s): give the first a "
                        "duration that ends before the next starts", b.index, b.kind)
    name = doc.get("name", path.stem)
    return Scenario(str(name), str(doc.get("description", "")), str(path), tuple(events))
