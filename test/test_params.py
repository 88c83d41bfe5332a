"""Parameter loading: the shipped files are complete and valid; every kind of bad input is refused with
a message naming the file, the key, the value and what is allowed."""

import math
import re

import pytest
import yaml

from tiltrotor_ros.core import params as P
from tiltrotor_ros.runtime.errors import ParameterError


def write(tmp_path, name, params, node="/**"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    return path


def nested(dotted: dict) -> dict:
    out: dict = {}
    for key, value in dotted.items():
        d = out
        *head, last = key.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = value
    return out


def load_with(tmp_path, overrides: dict, node="/**"):
    return P.load(extra_files=[write(tmp_path, "user.yaml", nested(overrides), node)])


def test_default_files_set_every_key_once():
    seen = {}
    for path in P.default_files():
        tree = yaml.safe_load(path.read_text())
        for block in tree.values():
            flat = {}
            P._flatten(block["ros__parameters"], "", flat, path)
            for key in flat:
                assert key not in seen, f"{key} set in {seen.get(key)} and {path}"
                seen[key] = path
    assert set(seen) == set(P.SCHEMA)


def test_defaults_load_and_carry_table_values():
    p = P.load()
    assert p["vehicle.mass"] == 4.27 and p["vehicle.inertia"] == (0.086, 0.088, 0.16)   # Table 4
    assert p["vehicle.rotor_thrust_coefficient"] == 7.1e-6 and p["vehicle.rotor_speed_max"] == 1250.0
    assert p["lqri.k_p"] == (200.0,) * 3 and p["lqri.r_f"] == (1.0, 1.0, 0.2)            # Table 5
    assert p["pid.k_R"] == (3.5,) * 3 and p["allocation.k_alpha"] == 1000.0
    assert p.source("vehicle.mass").endswith("vehicle.yaml")
    assert p.section("sim.mocap") == {"position_std": 5.0e-4, "attitude_std": 1.7e-3, "latency": 0.02}


def test_every_assumed_vehicle_value_is_marked():
    text = (P.params_dir() / "vehicle.yaml").read_text()
    for key in ("rotor_drag_coefficient", "rotor_time_constant", "tilt_time_constant", "tilt_rate_max",
                "rotor_speed_min"):
        line = next(line for line in text.splitlines() if line.strip().startswith(key + ":"))
        following = text.split(line, 1)[1].split("\n      ", 1)[0]
        assert "ASSUMPTION" in line + following, key


def test_user_file_overrides_and_records_its_source(tmp_path):
    p = load_with(tmp_path, {"vehicle.mass": 4.5, "sim.seed": 7})
    assert p["vehicle.mass"] == 4.5 and p["sim.seed"] == 7
    assert p.source("vehicle.mass").endswith("user.yaml")
    assert p["vehicle.arm_length"] == 0.3


def test_blocks_of_other_nodes_are_ignored_for_a_named_node(tmp_path):
    f = write(tmp_path, "user.yaml", nested({"sim.seed": 9}), node="plant")
    assert P.load(extra_files=[f], node_name="plant")["sim.seed"] == 9
    assert P.load(extra_files=[f], node_name="/plant")["sim.seed"] == 9
    assert P.load(extra_files=[f], node_name="controller")["sim.seed"] == 0


def test_unknown_key_names_file_key_and_suggestion(tmp_path):
    with pytest.raises(ParameterError) as e:
        load_with(tmp_path, {"vehicle.mas": 4.0})
    msg = str(e.value)
    assert "user.yaml" in msg and "'vehicle.mas'" in msg and "did you mean 'vehicle.mass'" in msg
    assert e.value.key == "vehicle.mas" and e.value.value == 4.0
    with pytest.raises(ParameterError, match="known sections"):
        load_with(tmp_path, {"nonsense.x": 1})


@pytest.mark.parametrize("key,value,fragment", [
    ("vehicle.mass", 4, "write 4.0"),                       # int for a double: ROS 2 rejects it too
    ("vehicle.mass", "heavy", "is a string"),
    ("sim.lockstep", 1, "is an integer"),
    ("sim.seed", True, "is a boolean"),
    ("sim.seed", 1.5, "is a double"),
    ("vehicle.inertia", [0.1, 0.1, 1], "element is an integer"),
    ("vehicle.inertia", 0.1, "expected a list"),
    ("vehicle.mass", [4.0], "single value"),
])
def test_wrong_type(tmp_path, key, value, fragment):
    with pytest.raises(ParameterError) as e:
        load_with(tmp_path, {key: value})
    msg = str(e.value)
    assert fragment in msg and f"'{key}'" in msg and "user.yaml" in msg and "allowed:" in msg


@pytest.mark.parametrize("key,value,allowed", [
    ("vehicle.mass", -1.0, "> 0"),
    ("vehicle.mass", 0.0, "> 0"),
    ("vehicle.arm_inclination_deg", [0.0, 0.0, 90.0, 0.0, 0.0, 0.0], "< 90"),
    ("vehicle.rotor_spin", [1, -1, 1, -1, 1, -1, -1, 1, -1, 1, -1, 2], "one of -1, 1"),
    ("controller.type", "mpc", "one of 'lqri', 'pid'"),
    ("vehicle.rotor_time_constant", math.inf, "must be finite"),
    ("vehicle.mass", math.nan, "must be finite"),
])
def test_out_of_range(tmp_path, key, value, allowed):
    with pytest.raises(ParameterError) as e:
        load_with(tmp_path, {key: value})
    assert allowed in str(e.value) and f"'{key}'" in str(e.value)


@pytest.mark.parametrize("key,size", [("vehicle.arm_angles_deg", 5), ("vehicle.rotor_spin", 13),
                                      ("sim.initial.tilt_angle", 0), ("vehicle.inertia", 2)])
def test_inconsistent_sizes(tmp_path, key, size):
    elem = 1 if key == "vehicle.rotor_spin" else 0.0
    with pytest.raises(ParameterError) as e:
        load_with(tmp_path, {key: [elem] * size})
    spec = P.SCHEMA[key]
    assert f"has {size} entries, needs {spec.size}" in str(e.value)


def test_missing_key_is_named(tmp_path):
    files = [f for f in P.default_files() if f.name != "estimator.yaml"]
    with pytest.raises(ParameterError) as e:
        P.load(files)
    assert "'estimator.savgol_window'" in str(e.value) and "missing" in str(e.value)


@pytest.mark.parametrize("overrides,fragment", [
    ({"vehicle.rotor_speed_min": 1300.0}, "rotor_speed_min must be below rotor_speed_max"),
    ({"sim.imu_rate": 300.0}, "whole number of steps"),
    ({"sim.mocap_rate": 2000.0}, "whole number of steps"),
    ({"vehicle.mass": 20.0}, "cannot lift"),
    ({"vehicle.inertia": [0.01, 0.01, 0.1]}, "triangle inequality"),
    ({"estimator.savgol_window": 2, "estimator.savgol_order": 3}, "order must be below"),
    ({"estimator.coast_after": 2.0}, "coast_after must be shorter"),
    ({"viz.rate": 30.0}, "visualisation rate must divide the control rate"),
    ({"viz.path_rate": 10.0}, "path rate must divide the visualisation rate"),
])
def test_cross_field_constraints_name_every_key(tmp_path, overrides, fragment):
    with pytest.raises(ParameterError) as e:
        load_with(tmp_path, overrides)
    msg = str(e.value)
    assert fragment in msg
    for key in overrides:
        assert f"'{key}'" in msg and "user.yaml" in msg


@pytest.mark.parametrize("text,fragment", [
    ("vehicle: {mass: 4.0}\n", "no single 'ros__parameters'"),
    ("[1, 2]\n", "not a mapping"),
    ("", "empty"),
    ("/**:\n  ros__parameters:\n    vehicle: {mass: 4.0\n", "not valid YAML"),
    ("/**:\n  ros__parameters: 3\n", "is not a mapping"),
])
def test_malformed_files(tmp_path, text, fragment):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ParameterError) as e:
        P.load(extra_files=[f])
    assert fragment in str(e.value) and "bad.yaml" in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match=re.escape(str(tmp_path / "nope.yaml")) + ".*file not found"):
        P.load(extra_files=[tmp_path / "nope.yaml"])


def test_overrides_are_validated():
    p = P.load()
    assert p.with_overrides({"sim.seed": 3})["sim.seed"] == 3
    with pytest.raises(ParameterError, match="'sim.seed'"):
        p.with_overrides({"sim.seed": -3})
    with pytest.raises(ParameterError, match="rotor_speed_min must be below"):
        p.with_overrides({"vehicle.rotor_speed_max": 100.0})
