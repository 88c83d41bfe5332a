"""The machine's wake-up lateness (tools/bench_jitter.py, scripts/bench.sh jitter): what a sleep loop must
show whatever the machine's load, and bad arguments refused before anything is measured."""

import json
import subprocess
import sys

import pytest

from tiltrotor_ros.tools.bench_jitter import measure


@pytest.mark.exclusive
def test_a_sleep_is_never_early_and_the_figures_are_ordered():
    r = measure(0.3, 0.002)
    # a sleep returns no earlier than asked: no wake-up is early, so at most seconds / period of them fit
    assert 0 < r["wakeups"] <= 0.3 / 0.002 + 1
    lm = r["late_ms"]
    assert 0.0 <= lm["p50"] <= lm["p99"] <= lm["p99_9"] <= lm["max"]
    over = list(r["late_over_ms"].values())
    assert over == sorted(over, reverse=True) and over[0] <= r["wakeups"]
    assert r["per_minute_over_5_ms"] == r["late_over_ms"]["5"] * 60.0 / 0.3


def test_the_command_writes_its_json_and_refuses_bad_arguments(tmp_path):
    out = tmp_path / "j.json"
    run = lambda *a: subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.bench_jitter", *a],  # noqa: E731
                                    capture_output=True, text=True, timeout=60)
    r = run("--seconds", "0.2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["wakeups"] > 0 and "late by p50" in r.stdout
    for args, says in ((["--seconds", "0"], "--seconds"), (["--period-ms", "-1"], "--period-ms"),
                       (["--out", str(tmp_path)], "cannot be written")):
        r = run(*args)
        assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert "sleeping" not in r.stdout                      # refused before measuring
