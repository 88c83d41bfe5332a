"""The suite's own machinery (test/suite.py), run on small suites of its own in a pytest of their own: the tiers
select what they say, the turns keep an exclusive test alone and serial tests one at a time, and the guard fails a
run over its limit and passes one within it."""

import os
import subprocess
import sys
from pathlib import Path

from suite import over_limit

HERE = Path(__file__).resolve().parent


def _pytest(tmp_path, *args, env=None):
    base = {k: v for k, v in os.environ.items()
            if not k.startswith(("PYTEST_", "TILTROTOR_TEST_TURNS", "TILTROTOR_SUITE_"))}
    base["PYTHONPATH"] = os.pathsep.join([str(HERE), base.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-p", "suite", *args, str(tmp_path)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path, env={**base, **(env or {})})


def test_the_tiers_select_the_full_tests_or_the_others(tmp_path):
    (tmp_path / "test_t.py").write_text(
        "import pytest\n\ndef test_short():\n    pass\n\n@pytest.mark.full\ndef test_long():\n    pass\n")
    r = _pytest(tmp_path, "-v")
    assert r.returncode == 0 and "test_short PASSED" in r.stdout and "test_long" not in r.stdout, r.stdout
    assert "1 deselected" in r.stdout
    r = _pytest(tmp_path, "-v", "--full")
    assert r.returncode == 0 and "test_long PASSED" in r.stdout and "test_short" not in r.stdout, r.stdout


def test_an_exclusive_test_runs_alone_and_serial_ones_one_at_a_time(tmp_path):
    """Two workers; each test writes when it started and ended; the exclusive test's interval overlaps no other,
    and the two serial tests' intervals do not overlap each other."""
    log = tmp_path / "log"
    (tmp_path / "test_t.py").write_text(f"""
import os, time
import pytest

def _hold(name):
    t0 = time.time()
    time.sleep(0.4)
    with open({str(log)!r}, "a") as f:
        f.write(f"{{name}} {{t0}} {{time.time()}}\\n")

@pytest.mark.parametrize("i", range(6))
def test_plain(i):
    _hold(f"plain{{i}}")

@pytest.mark.exclusive
def test_alone():
    _hold("alone")

@pytest.mark.serial("x")
@pytest.mark.parametrize("i", range(2))
def test_serial(i):
    _hold(f"serial{{i}}")
""")
    r = _pytest(tmp_path, "-n", "2", "-q")
    assert r.returncode == 0, r.stdout + r.stderr
    spans = {n: (float(a), float(b)) for n, a, b in (ln.split() for ln in log.read_text().splitlines())}
    assert len(spans) == 9

    def overlap(p, q):
        return spans[p][0] < spans[q][1] and spans[q][0] < spans[p][1]

    assert not [n for n in spans if n != "alone" and overlap("alone", n)], spans
    assert not overlap("serial0", "serial1"), spans
    # and the plain tests did share the machine (the turns do not serialise everything)
    assert any(overlap(f"plain{i}", f"plain{j}") for i in range(6) for j in range(i + 1, 6)), spans


def test_the_guard_fails_a_run_over_its_limit_and_passes_one_within_it(tmp_path):
    (tmp_path / "test_t.py").write_text("import time\n\ndef test_slow():\n    time.sleep(0.5)\n")
    r = _pytest(tmp_path, env={"TILTROTOR_SUITE_GUARD": "1", "TILTROTOR_SUITE_LIMIT_LOOPS": "0.01"})
    assert r.returncode == 1 and "suite: FAILED: the default suite took" in r.stdout, r.stdout
    assert "1 passed" in r.stdout                   # the tests themselves passed: the length failed the run
    r = _pytest(tmp_path, env={"TILTROTOR_SUITE_GUARD": "1", "TILTROTOR_SUITE_LIMIT_LOOPS": "1e6"})
    assert r.returncode == 0 and "within its limit" in r.stdout, r.stdout
    r = _pytest(tmp_path, env={"TILTROTOR_SUITE_LIMIT_LOOPS": "0.01"})          # not the whole default tier
    assert r.returncode == 0 and "limit" not in r.stdout, r.stdout


def test_the_limit_scales_with_the_calibration_loop_and_never_falls_below_the_reference():
    from suite import REFERENCE_LOOP_S

    at_ref = 7200 * REFERENCE_LOOP_S                                 # 7200 loops of the reference machine
    assert over_limit(at_ref - 1, REFERENCE_LOOP_S, 7200) is None
    why = over_limit(at_ref + 1, REFERENCE_LOOP_S, 7200)
    assert why is not None and f"{at_ref / 60:.1f} min" in why, why
    assert over_limit(2 * at_ref - 1, 2 * REFERENCE_LOOP_S, 7200) is None   # a machine half as fast: twice the time
    assert over_limit(2 * at_ref + 1, 2 * REFERENCE_LOOP_S, 7200) is not None
    # a faster machine keeps the reference's limit (real-time flights and waits do not shorten), not half of it
    assert over_limit(at_ref - 1, REFERENCE_LOOP_S / 2, 7200) is None
    assert over_limit(at_ref + 1, REFERENCE_LOOP_S / 2, 7200) is not None
