"""A campaign: many missions of the main job from one file (scripts/campaign.sh; the engine that flies them is
graph/engine.py, the table and report graph/campaign_report.py).

A campaign file (params/campaigns/*.yaml) is a matrix of missions, trajectories x controllers x seeds x scenarios x
parameter overrides, plus missions listed one by one::

    name: lqri_vs_pid                       # required: a word ([A-Za-z0-9_.-])
    description: ...
    vehicle: omav                           # or fasthex (its trajectories, its regulator; default omav)
    lists:                                  # named lists: any axis may give a list's name instead of a list
      gentle: [a_figure_eight, b_figure_eight_80deg]
    overrides:                              # named parameter sets: dotted keys of params/*.yaml, validated
      soft_position: {lqri.k_p: [5.0, 5.0, 5.0]}
    matrix:
      trajectories: gentle                  # names of params/trajectories/ or waypoint files (relative to this file)
      controllers: [lqri, pid]              # default [lqri]
      seeds: [0, 1, 2]                      # or {count: 10} (0..9) or {from: 5, count: 10}; default [0]
      scenarios: [nominal, wind_moderate]   # params/scenarios/ names or files; nominal = none; default [nominal]
      overrides: [none, soft_position]      # names of the overrides above; none = the defaults; default [none]
    missions:                               # more missions, outside the matrix: each field as one axis value
      - {trajectory: g_pitch_flip, controller: pid}
    options: {viz: false, singularity: true, unwinding: true, nuc_process: one}   # for every mission

Everything is checked before anything flies (ParameterError naming the file, the field and the fix), each
distinct mission as the main job checks it (the trajectory's feasibility with the overridden parameters, the
scenario file). A mission's id is ``<trajectory>-<controller>-s<seed>[-<scenario>][-<override>]``. With
``vehicle: fasthex`` the trajectories are names of params/fasthex/trajectories/ (or files), the one controller is
its regulator (the default of the controllers axis), and there are no scenarios or outside controllers.
"""

from __future__ import annotations

import itertools
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tiltrotor_ros import controllers
from tiltrotor_ros.runtime.errors import ParameterError

AXES = {"trajectories": "trajectory", "controllers": "controller", "seeds": "seed", "scenarios": "scenario",
        "overrides": "override"}
DEFAULTS = {"controllers": ["lqri"], "seeds": [0], "scenarios": ["nominal"], "overrides": ["none"]}
OPTIONS = {"viz": (bool, False), "singularity": (bool, True), "unwinding": (bool, True),
           "nuc_process": (str, "one")}
TOP = ("name", "description", "vehicle", "lists", "overrides", "nodes", "matrix", "missions", "options")
_WORD = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class Mission:
    """One mission of a campaign: its coordinates, the parameters it overrides and the options of every mission."""

    id: str
    trajectory: str                          # a name of params/trajectories/ or an absolute file path
    controller: str
    seed: int
    scenario: str | None                     # None: nominal
    override: str                            # "none": the defaults
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    files: list = field(default_factory=list)  # parameter files of its own, absolute (graph/sweep.py's runs)
    nodes: dict = field(default_factory=dict)  # {role: command}: outside nodes (docs/contract.md), named controller
    vehicle: str = "omav"                    # graph/mission.py VEHICLES

    def coords(self) -> dict:
        """The mission's place in the matrix, as the table's first columns."""
        return {"id": self.id, "trajectory": Path(self.trajectory).stem, "controller": self.controller,
                "seed": self.seed, "scenario": Path(self.scenario).stem if self.scenario else "nominal",
                "override": self.override}

    def as_dict(self) -> dict:
        """The mission as a plain dict of its fields (the engine's task argument and a record's spec)."""
        return {"id": self.id, "trajectory": self.trajectory, "controller": self.controller, "seed": self.seed,
                "scenario": self.scenario, "override": self.override, "params": self.params,
                "options": self.options, "files": list(self.files), "nodes": dict(self.nodes), "vehicle": self.vehicle}

    @classmethod
    def from_dict(cls, d: dict) -> "Mission":
        """The mission of a dict made by as_dict()."""
        return cls(**d)

    def params_file_text(self) -> str | None:
        """The ROS 2 parameter file of the override (None without one)."""
        if not self.params:
            return None
        tree: dict = {}
        for key, value in self.params.items():
            node = tree
            *head, last = key.split(".")
            for k in head:
                node = node.setdefault(k, {})
            node[last] = value
        return yaml.safe_dump({"/**": {"ros__parameters": tree}}, sort_keys=True)

    def mission_args(self, run_dir: Path) -> list[str]:
        """The main job's command-line arguments (tools/mission.py) that fly this mission into ``run_dir``; the
        override's parameter file is ``run_dir``/params.yaml (written by the engine)."""
        o = self.options
        args = ["--vehicle", self.vehicle, "--trajectory", self.trajectory, "--controller", self.controller,
                "--seed", str(self.seed),
                *(a for role, command in self.nodes.items() for a in ("--node", f"{role}={command}")),
                "--out", str(run_dir), "--viz", "on" if o["viz"] else "off",
                "--singularity", "on" if o["singularity"] else "off", "--unwinding", "on" if o["unwinding"] else "off",
                "--nuc-process", o["nuc_process"]]
        if self.scenario:
            args += ["--scenario", self.scenario]
        for f in self.files:
            args += ["--params-file", str(f)]
        if self.params:
            args += ["--params-file", str(run_dir / "params.yaml")]
        return args


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: its name, description, the file it was read from and its missions (a list of Mission)."""

    name: str
    description: str
    file: Path
    missions: list


def _fail(path, message, key=None):
    raise ParameterError(message, file=path, key=key)


def _axis_values(path, lists, where, value):
    """The list an axis (or a named list) stands for."""
    if isinstance(value, str):
        if value not in lists:
            _fail(path, f"{where}: {value!r} is not a list, and no list of 'lists' has that name"
                  + (f" (lists: {', '.join(sorted(lists))})" if lists else " (there is no 'lists' section)"))
        value = lists[value]
    if not isinstance(value, list) or not value:
        _fail(path, f"{where} must be a non-empty list (or the name of one of 'lists')")
    return value


def _seeds(path, where, value, lists):
    if isinstance(value, dict):
        unknown = set(value) - {"from", "count"}
        if unknown or "count" not in value:
            _fail(path, f"{where} as a mapping is {{count: N}} or {{from: S, count: N}} (got keys {sorted(value)})")
        start, count = value.get("from", 0), value["count"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (start, count)) or count < 1:
            _fail(path, f"{where}: 'from' and 'count' must be integers, count at least 1")
        value = list(range(start, start + count))
    value = _axis_values(path, lists, where, value)
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= 2 ** 32 - 1:
            _fail(path, f"{where}: seed {s!r} must be an integer in 0 .. {2 ** 32 - 1}")
    return value


def _check_override(path, name, params):
    """The override's dotted keys and values as the schema accepts them (type, size, range; cross checks later)."""
    from tiltrotor_ros.core import params as P

    if not isinstance(params, dict):
        _fail(path, f"overrides.{name} must be a mapping of dotted parameter keys to values (e.g. "
              "{lqri.k_p: [5.0, 5.0, 5.0]})")
    flat: dict[str, Any] = {}
    P._flatten(params, "", flat, path)                       # nested or dotted keys, as in a parameter file
    for key, value in flat.items():
        if key not in P.SCHEMA:
            import difflib

            near = difflib.get_close_matches(key, list(P.SCHEMA), n=1)
            _fail(path, f"overrides.{name}: unknown parameter '{key}'" + (f"; did you mean '{near[0]}'?" if near
                                                                           else ""))
        P._check_value(key, value, f"{path} (overrides.{name})")
    return flat


def load_campaign(path) -> Campaign:
    """The campaign of ``path``, every mission expanded and checked (ParameterError naming the file and field)."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import library as trajectories
    from tiltrotor_ros.sim import scenario as S

    path = Path(path)
    doc = P.read_yaml(path, "a campaign file (params/campaigns/*.yaml)")
    if not isinstance(doc, dict):
        _fail(path, "a campaign file is a mapping with 'name' and 'matrix' and/or 'missions' (docs/campaigns.md)")
    unknown = sorted(set(doc) - set(TOP))
    if unknown:
        _fail(path, f"unknown field(s) {', '.join(unknown)}; a campaign has {', '.join(TOP)}")
    name = doc.get("name")
    if not isinstance(name, str) or not _WORD.match(name):
        _fail(path, "'name' must be one word of letters, digits, _ . - (it names the campaign's output)")
    description = doc.get("description", "")
    if not isinstance(description, str):
        _fail(path, "'description' must be text")
    lists = doc.get("lists") or {}
    if not isinstance(lists, dict) or not all(isinstance(v, list) and v for v in lists.values()):
        _fail(path, "'lists' must map names to non-empty lists")
    overrides = doc.get("overrides") or {}
    if not isinstance(overrides, dict):
        _fail(path, "'overrides' must map names to parameter sets")
    for o in overrides:
        if not isinstance(o, str) or not _WORD.match(o) or o == "none":
            _fail(path, f"overrides: {o!r} cannot name a parameter set (one word; 'none' means the defaults)")
    override_params = {o: _check_override(path, o, p) for o, p in overrides.items()}
    override_params["none"] = {}
    options = dict(doc.get("options") or {})
    for k in options:
        if k not in OPTIONS:
            _fail(path, f"options: unknown option {k!r}; options are {', '.join(OPTIONS)} (campaigns fly lockstep: "
                  "there is no realtime option)")
    for k, (kind, default) in OPTIONS.items():
        v = options.setdefault(k, default)
        if not isinstance(v, kind):
            _fail(path, f"options.{k} must be {'true or false' if kind is bool else 'text'} (got {v!r})")
    if options["nuc_process"] not in ("one", "per-node"):
        _fail(path, f"options.nuc_process must be one or per-node (got {options['nuc_process']!r})")

    from tiltrotor_ros.graph.mission import VEHICLES

    vehicle = doc.get("vehicle", "omav")
    if not isinstance(vehicle, str) or vehicle not in VEHICLES:
        _fail(path, f"vehicle: {vehicle!r} is no vehicle; one of {', '.join(VEHICLES)}")
    fasthex = vehicle != "omav"

    def named_or_file(where, what, value, names, folder, nominal=False):
        """A name of params/<folder>/ as it is, or a file relative to the campaign file as an absolute path."""
        either = f"{'nominal, ' if nominal else ''}a name of params/{folder}/"
        if not isinstance(value, str):
            _fail(path, f"{where}: {what} {value!r} must be {either} or a file")
        if value in names:
            return value
        f = (path.parent / value).resolve()
        if not f.is_file():
            _fail(path, f"{where}: {what} {value!r} is neither {either} ({', '.join(sorted(names))}) nor a file "
                  f"(relative to the campaign file: {f})")
        return str(f)

    library, scenarios = trajectories(vehicle), S.library()

    def trajectory(where, t):
        return named_or_file(where, "trajectory", t, library, "trajectories" if not fasthex else
                             f"{vehicle}/trajectories")

    def scenario(where, s):
        if fasthex and s not in ("nominal", None):
            _fail(path, f"{where}: scenario {s!r}: scenarios are not offered for the {vehicle}; leave them out")
        return None if s in ("nominal", None) else named_or_file(where, "scenario", s, scenarios, "scenarios", True)

    node_sets = _node_sets(path, doc.get("nodes"))

    def controller(where, c):
        if fasthex:
            if c != "regulator":
                _fail(path, f"{where}: controller {c!r}: the {vehicle} flies with its regulator; give 'regulator' or "
                            "leave the controllers out")
            return c
        if c not in controllers.names() and c not in node_sets:
            _fail(path, f"{where}: controller {c!r}; one of {', '.join(controllers.names())} (tiltrotor_ros/"
                        "controllers/)" + (f" or of 'nodes' ({', '.join(node_sets)})" if node_sets else
                                           ", or the name of a set of outside nodes under 'nodes'"))
        return c

    def override(where, o):
        if o not in override_params:
            _fail(path, f"{where}: override {o!r} is not defined under 'overrides' (defined: "
                  f"{', '.join(sorted(override_params))})")
        return o

    check = {"trajectory": trajectory, "controller": controller, "scenario": scenario, "override": override}
    points = []                                        # (trajectory, controller, seed, scenario, override, where)
    matrix = doc.get("matrix")
    if matrix is not None:
        if not isinstance(matrix, dict):
            _fail(path, "'matrix' must be a mapping of axes: " + ", ".join(AXES))
        bad = sorted(set(matrix) - set(AXES))
        if bad:
            _fail(path, f"matrix: unknown axis {', '.join(bad)}; the axes are {', '.join(AXES)}")
        if "trajectories" not in matrix:
            _fail(path, "matrix: 'trajectories' is required (the other axes have defaults)")
        axes = {}
        for axis, one in AXES.items():
            where = f"matrix.{axis}"
            raw = matrix.get(axis, ["regulator"] if fasthex and axis == "controllers" else DEFAULTS.get(axis))
            values = _seeds(path, where, raw, lists) if axis == "seeds" else _axis_values(path, lists, where, raw)
            axes[axis] = values if axis == "seeds" else [check[one](where, v) for v in values]
        for t, c, s, sc, o in itertools.product(*(axes[a] for a in AXES)):
            points.append((t, c, s, sc, o, "matrix"))
    missions = doc.get("missions") or []
    if not isinstance(missions, list):
        _fail(path, "'missions' must be a list of missions, each a mapping with a trajectory")
    for i, m in enumerate(missions):
        where = f"missions[{i}]"
        if not isinstance(m, dict) or "trajectory" not in m:
            _fail(path, f"{where} must be a mapping with at least 'trajectory'")
        bad = sorted(set(m) - set(AXES.values()))
        if bad:
            _fail(path, f"{where}: unknown field {', '.join(bad)}; a mission has {', '.join(AXES.values())}")
        seed = _seeds(path, where + ".seed", [m.get("seed", 0)], {})[0]
        default = "regulator" if fasthex else "lqri"
        points.append((trajectory(where, m["trajectory"]), controller(where, m.get("controller", default)), seed,
                       scenario(where, m.get("scenario", "nominal")), override(where, m.get("override", "none")),
                       where))
    if not points:
        _fail(path, "no missions: give a 'matrix' (with trajectories) and/or 'missions'")

    out, seen = [], {}
    for t, c, s, sc, o, where in points:
        mid = f"{Path(t).stem}-{c}-s{s}" + (f"-{Path(sc).stem}" if sc else "") + ("" if o == "none" else f"-{o}")
        if mid in seen:
            _fail(path, f"{where}: mission {mid} is already in the campaign ({seen[mid]}); each mission once")
        seen[mid] = where
        out.append(Mission(mid, t, c, s, sc, o, override_params[o], options, nodes=node_sets.get(c, {}),
                           vehicle=vehicle))
    _check_each(path, out)
    return Campaign(name, description, path, out)


def _node_sets(path, doc) -> dict[str, dict[str, str]]:
    """The campaign's 'nodes': {name: {role: command}}, each command checked as the main job checks --node
    (graph/mission.py outside_nodes); a name of the controllers axis flies with its set, under that name."""
    from tiltrotor_ros.graph.mission import outside_nodes

    if doc is None:
        return {}
    if not isinstance(doc, dict):
        _fail(path, "'nodes' must map names to sets of outside nodes, e.g. {se3: {controller: 'python3 -m ...'}}")
    out = {}
    for name, roles in doc.items():
        if not isinstance(name, str) or not _WORD.match(name) or name in controllers.names():
            _fail(path, f"nodes: {name!r} cannot name a set of outside nodes (one word, not a built-in controller: "
                        f"{', '.join(controllers.names())})")
        if not isinstance(roles, dict) or not roles or not all(isinstance(c, str) for c in roles.values()):
            _fail(path, f"nodes.{name} must map roles to commands (text), e.g. {{controller: 'python3 -m ...'}}")
        try:
            outside_nodes(roles)
        except ParameterError as exc:
            _fail(path, f"nodes.{name}: {exc}")
        out[name] = dict(roles)
    return out


def _check_each(path, missions):
    """Each distinct (trajectory, override, scenario) as the main job checks it before it flies (graph/mission.py
    prepare: the merged parameters and their cross checks, the trajectory's feasibility, the scenario file)."""
    from tiltrotor_ros.core.params import params_dir
    from tiltrotor_ros.graph.mission import VEHICLES, prepare

    done = set()
    with tempfile.TemporaryDirectory(prefix="campaign-check-") as tmp:
        for m in missions:
            key = (m.trajectory, m.override, m.scenario)
            if key in done:
                continue
            done.add(key)
            files = [params_dir() / VEHICLES[m.vehicle]] if VEHICLES[m.vehicle] else []
            text = m.params_file_text()
            if text:
                f = Path(tmp) / f"{m.override}.yaml"
                f.write_text(text)
                files.append(f)
            try:
                prepare(m.trajectory, files, m.scenario)
            except ParameterError as exc:
                text = str(exc)
                for f in files:
                    text = text.replace(str(f), f"overrides.{m.override}")
                raise ParameterError(f"mission {m.id} would not start: {text}", file=path) from None
