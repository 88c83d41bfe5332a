"""The controller registry (tiltrotor_ros/controllers/): what it refuses, that the schema and the command lines
take their controllers from it, and that a new built-in controller is one new module plus its section of
params/controller.yaml: a toy controller added that way to a copy of the repository flies the whole graph."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from tiltrotor_ros import controllers
from tiltrotor_ros.controllers import ControllerKind, register
from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.spec import real

ROOT = Path(__file__).resolve().parents[1]

TOY = '''"""Toy: the PID of core/control.py with every gain scaled by toy.scale."""

from tiltrotor_ros.controllers import ControllerKind, register
from tiltrotor_ros.core.spec import real


def _build(vehicle, params):
    from tiltrotor_ros.core.control import PID

    gains = params.section("pid")
    s = params["toy.scale"]
    return PID(vehicle, **{k: [s * g for g in gains[k]] for k in ("k_p", "k_p_i", "k_v", "k_R", "k_R_i", "k_omega")},
               k_track=gains["k_track"], dt_nominal=1.0 / params["sim.control_rate"],
               integrator_limit_position=params["controller.integrator_limit_position"],
               integrator_limit_attitude=params["controller.integrator_limit_attitude"])


register(ControllerKind("toy", "the PID, every gain scaled", _build,
                        {"toy.scale": real("factor on every PID gain", lo=0.0, lo_open=True)}))
'''
TOY_SECTION = "    toy:\n      scale: 1.1\n"


def test_the_schema_takes_its_controllers_from_the_registry():
    names = controllers.names()
    assert names[:2] == controllers.PAPER == ("lqri", "pid")
    assert P.SCHEMA["controller.type"].choices == names
    for kind in controllers.kinds().values():
        assert kind.params and all(P.SCHEMA[k] is spec for k, spec in kind.params.items())
    # and the default files give every key of every section
    params = P.load()
    assert set(params.section("lqri")) == {k.split(".", 1)[1] for k in controllers.kinds()["lqri"].params}


@pytest.mark.parametrize("kind, says", [
    (ControllerKind("LQR", "", None), "lower-case identifier"),
    (ControllerKind("lqri", "", None), "registered twice"),
    (ControllerKind("mine", "", None, {"lqri.k_p": real("x")}), "outside its section mine.*"),
])
def test_register_refuses(kind, says):
    before = controllers.names()
    with pytest.raises(ValueError, match=says):
        register(kind)
    assert controllers.names() == before


def test_the_mission_refuses_a_controller_that_is_not_registered(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--controller", "toy", "--out",
                        str(tmp_path / "run")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--controller 'toy': one of lqri, pid" in r.stderr, r.stderr[-2000:]
    assert not (tmp_path / "run").exists()


def _copy_of_the_repository(dst: Path) -> Path:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split("\0")
    for f in filter(None, files):
        if (ROOT / f).is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dst / f)
    # and numba's cache of the compiled kernels (made by scripts/setup.sh, not tracked): valid for the copied
    # sources, whose times the copy keeps
    cache = ROOT / "tiltrotor_ros" / "core" / "__pycache__"
    (dst / "tiltrotor_ros" / "core" / "__pycache__").mkdir(exist_ok=True)
    for f in cache.glob("kernels.*.nb*"):
        shutil.copy2(f, dst / "tiltrotor_ros" / "core" / "__pycache__" / f.name)
    git = ["git", "-c", "user.name=test", "-c", "user.email=test@localhost"]
    subprocess.run([*git, "init", "-q"], cwd=dst, check=True)
    subprocess.run([*git, "add", "-A"], cwd=dst, check=True)
    subprocess.run([*git, "commit", "-q", "-m", "copy"], cwd=dst, check=True)
    return dst


def test_a_new_controller_is_one_module_and_its_section(tmp_path, hop_file, monkeypatch):
    repo = _copy_of_the_repository(tmp_path / "repo")
    (repo / "tiltrotor_ros" / "controllers" / "toy.py").write_text(TOY)
    with open(repo / "params" / "controller.yaml", "a") as f:
        f.write(TOY_SECTION)
    changed = subprocess.run(["git", "status", "--porcelain"], cwd=repo, capture_output=True, text=True,
                             check=True).stdout.splitlines()
    assert sorted(changed) == [" M params/controller.yaml", "?? tiltrotor_ros/controllers/toy.py"]
    # the copy's package, for this process and the graph's nodes
    monkeypatch.setenv("PYTHONPATH", str(repo))
    monkeypatch.setenv("TILTROTOR_ROOT", str(repo))
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(hop_file),
                        "--controller", "toy", "--viz", "off", "--out", str(out)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["controller"] == "toy" and s["completed"] and s["verdict"] == "tracked"
    # the node flew it: every controller status of the bag names it
    with AnyReader([out / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/nuc/controller_status"]
        kinds = {reader.deserialize(raw, c.msgtype).controller for c, _, raw in reader.messages(connections=conns)}
    assert kinds == {"toy"}
