"""How the suite runs (its hooks are those of test/conftest.py): two tiers, turns for the tests that must not share
the machine, a progress line, and the guard on the default tier's length.

Tiers. ``@pytest.mark.full`` marks a long check (a soak, a sweep of paper size, many starts): ``pytest --full``
(``scripts/test.sh --full``) runs those alone; the default run leaves them out.

Turns. The suite runs on pytest-xdist workers (scripts/test.sh: two). A test marked ``@pytest.mark.exclusive``
(its bound depends on the machine's load: real time, a deliberate CPU hog, a timed relay; or it checks the whole
machine, such as what listens on its addresses) runs while no other test runs; ``@pytest.mark.serial("name")``
tests run one at a time among those of the same name (the Ray tests look for
Ray processes anywhere on the machine). The turns are flock(2) locks in a directory the controller makes: a
turnstile that an exclusive test holds while it waits for the room, so that the other worker's next tests queue
behind it and it is not starved.

Progress. Every PROGRESS_S s the controller prints how many tests have ended, the file of the last one, and an
estimate of the time left (from the mean time per test so far).

Guard. With TILTROTOR_SUITE_GUARD=1 (scripts/test.sh sets it when it runs the whole default tier) the run fails
when it took longer than LIMIT_LOOPS calibration loops, the loop timed in the same run, while no test runs: at its
start and at its end, the median of a few each, and the mean of the two (a single sample of a loaded machine
varies: beside two CPU hogs one run measured 0.178 s at its start and 0.108 s at its end). That is 12 minutes on
the machine where one loop took REFERENCE_LOOP_S idle, longer in proportion on a slower or busier one, and never
less on a faster one (see over_limit)."""

from __future__ import annotations

import fcntl
import os
import statistics
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

PROGRESS_S = 30.0
#: one calibration loop, idle, on the machine the suite was sized on (2 cores): median of 5, seconds
REFERENCE_LOOP_S = 0.104
#: the default tier's limit in calibration loops: 12 min on that machine
LIMIT_LOOPS = 12 * 60 / REFERENCE_LOOP_S
TURNS_ENV = "TILTROTOR_TEST_TURNS"
GUARD_ENV = "TILTROTOR_SUITE_GUARD"
LIMIT_ENV = "TILTROTOR_SUITE_LIMIT_LOOPS"       # another limit (the guard's own test)


def calibration_loop() -> float:
    """Seconds for a fixed piece of Python and small-array work, the kind the suite does between its processes."""
    import numpy as np

    t0 = time.perf_counter()
    acc, v = 0, np.zeros(3)
    for i in range(1_000_000):
        acc += (i * 7) % 13
        if i % 64 == 0:
            v = v + np.float64(i)
    assert acc > 0 and v[0] > 0
    return time.perf_counter() - t0


def calibrate(n: int = 5) -> float:
    return statistics.median(calibration_loop() for _ in range(n))


def over_limit(wall_s: float, loop_s: float, limit_loops: float) -> str | None:
    """Why a run of ``wall_s`` seconds is over the limit when one loop took ``loop_s``; None within it. A loop
    faster than REFERENCE_LOOP_S counts as REFERENCE_LOOP_S: much of the suite is real time, start-ups and waits,
    which a faster processor does not shorten, so the limit never falls below the reference machine's."""
    allowed = limit_loops * max(loop_s, REFERENCE_LOOP_S)
    if wall_s <= allowed:
        return None
    return (f"the default suite took {wall_s / 60:.1f} min, over its limit of {allowed / 60:.1f} min on this machine "
            f"({limit_loops:.0f} calibration loops of {max(loop_s, REFERENCE_LOOP_S):.3f} s, measured {loop_s:.3f} s; "
            f"{REFERENCE_LOOP_S} s on the reference machine, where the limit is 12 min, and never less): make the "
            "slowest tests above shorter or move a long check to the full tier (@pytest.mark.full)")


_CONFIG: dict = {}          # the controller's config (None in a worker)


def _controller(config) -> bool:
    return not hasattr(config, "workerinput")


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true", default=False,
                     help="run the long checks (tests marked full) instead of the default tier")


def pytest_configure(config):
    config.addinivalue_line("markers", "full: a long check, run by --full (scripts/test.sh --full) instead of the "
                            "default tier")
    config.addinivalue_line("markers", "exclusive: runs while no other test runs (its bound depends on the "
                            "load, or it checks the machine)")
    config.addinivalue_line("markers", "serial(name): one test at a time among those of the same name")
    if not _controller(config):
        return
    if TURNS_ENV not in os.environ:              # inherited by the workers, which start after this hook
        os.environ[TURNS_ENV] = tempfile.mkdtemp(prefix="tr-turns-")
    _CONFIG["config"] = config
    config._suite = {"t0": time.monotonic(), "loops": [], "done": 0, "total": None, "last_print": time.monotonic(),
                     "file": ""}
    if os.environ.get(GUARD_ENV) == "1":
        config._suite["loops"].append(calibrate())
    if config.pluginmanager.hasplugin("xdist"):
        config.pluginmanager.register(_XdistTotal(config._suite), "suite-xdist-total")


class _XdistTotal:
    def __init__(self, state):
        self.state = state

    def pytest_xdist_node_collection_finished(self, node, ids):
        self.state["total"] = len(ids)


def pytest_collection_modifyitems(config, items):
    full = config.getoption("--full")
    keep = [i for i in items if (i.get_closest_marker("full") is not None) == full]
    dropped = [i for i in items if i not in keep]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = keep


def pytest_collection_finish(session):
    state = getattr(session.config, "_suite", None)
    if state is not None and session.items:
        state["total"] = len(session.items)


@contextmanager
def _flock(path: Path, mode: int):
    with open(path, "a") as f:
        fcntl.flock(f, mode)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@contextmanager
def _turn(item):
    turns = os.environ.get(TURNS_ENV)
    if not turns or not os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    d = Path(turns)
    serial = item.get_closest_marker("serial")
    if item.get_closest_marker("exclusive") is not None:
        with _flock(d / "turnstile", fcntl.LOCK_EX), _flock(d / "room", fcntl.LOCK_EX):
            yield
        return
    with open(d / "room", "a") as room:
        with _flock(d / "turnstile", fcntl.LOCK_EX):         # queue behind an exclusive test that waits
            fcntl.flock(room, fcntl.LOCK_SH)
        try:
            if serial is None:
                yield
            else:
                with _flock(d / f"serial-{serial.args[0]}", fcntl.LOCK_EX):
                    yield
        finally:
            fcntl.flock(room, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Each test, its fixtures' set-up and tear-down included, in its turn."""
    with _turn(item):
        yield


def pytest_runtest_logreport(report):
    if report.when != "teardown":
        return
    config = _CONFIG.get("config")
    if config is None:                           # a worker: its controller counts
        return
    state = config._suite
    state["done"] += 1
    state["file"] = report.nodeid.split("::")[0]
    now = time.monotonic()
    if now - state["last_print"] < PROGRESS_S:
        return
    state["last_print"] = now
    spent = now - state["t0"]
    total, done = state["total"], state["done"]
    left = f"; about {(total - done) * spent / done / 60:.1f} min left" if total and done < total else ""
    tr = config.pluginmanager.get_plugin("terminalreporter")
    line = f"suite: {done}/{total or '?'} tests in {spent / 60:.1f} min (last in {state['file']}){left}"
    if tr is not None:
        tr.write("\n")
        tr.write_line(line)


def pytest_sessionfinish(session, exitstatus):
    state = getattr(session.config, "_suite", None)
    if state is None or os.environ.get(GUARD_ENV) != "1" or session.config.getoption("--full"):
        return
    wall = time.monotonic() - state["t0"]
    state["loops"].append(calibrate())
    loop = statistics.fmean(state["loops"])
    limit = float(os.environ.get(LIMIT_ENV, LIMIT_LOOPS))
    why = over_limit(wall, loop, limit)
    tr = session.config.pluginmanager.get_plugin("terminalreporter")
    say = tr.write_line if tr is not None else print
    if why is None:
        say(f"suite: {wall / 60:.1f} min, within its limit of {limit * max(loop, REFERENCE_LOOP_S) / 60:.1f} min "
            f"on this machine "
            f"(calibration loop {loop:.3f} s: {' and '.join(f'{x:.3f}' for x in state['loops'])} s at the start "
            f"and the end)")
    else:
        say("suite: FAILED: " + why)
        if session.exitstatus == 0:
            session.exitstatus = 1
