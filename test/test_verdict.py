"""The verdict of a run (core/verdict.py, params/verdict.yaml): each criterion on its own, against figures
chosen on either side of its bound, and the criteria loaded and checked from the parameter files."""

import numpy as np
import pytest

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.trajectory import flight_volume
from tiltrotor_ros.core.verdict import DEGRADED, LOST, TRACKED, Criteria, judge, outside_volume
from tiltrotor_ros.runtime.errors import ParameterError

C = Criteria()
GOOD = dict(position_rmse_axis=[0.003, 0.004, 0.002], position_max_error=0.02, attitude_rmse_deg=0.5)


def test_within_every_bound_is_tracked():
    assert judge(C, **GOOD) == (TRACKED, [])


@pytest.mark.parametrize("change,verdict,word", [
    ({"position_rmse_axis": [0.003, 0.025, 0.002]}, DEGRADED, "position RMSE y 25.0 mm > 20 mm"),
    ({"position_max_error": 0.15}, DEGRADED, "position error 150 mm > 100 mm"),
    ({"attitude_rmse_deg": 2.5}, DEGRADED, "attitude RMSE 2.50 deg > 2 deg"),
    ({"position_max_error": 0.6}, LOST, "position error 0.600 m > 0.5 m"),
    ({"left_volume": (3.5, [4.54, 0.1, 1.2])}, LOST, "left the flight volume at t = 3.50 s"),
    ({"failsafe_episodes": [{"start_s": 0.11, "end_s": None, "cause": "no command"}]}, LOST, "1 failsafe episode"),
    ({"diverged": True}, LOST, "the plant diverged"),
])
def test_each_criterion_decides_on_its_own(change, verdict, word):
    v, reasons = judge(C, **(GOOD | change))
    assert v == verdict
    assert any(word in r for r in reasons), reasons


def test_a_lost_run_also_lists_what_degraded_it_and_an_unfinished_run_says_so():
    v, reasons = judge(C, position_rmse_axis=[0.9, 0.4, 0.1], position_max_error=3.1, attitude_rmse_deg=40.0,
                       completed=False)
    assert v == LOST
    assert reasons[0].startswith("position error 3.100 m")
    assert any("attitude RMSE" in r for r in reasons) and reasons[-1].startswith("the run did not reach its end")
    # the criteria that can be switched off are off
    off = Criteria(lost_outside_flight_volume=False, lost_on_failsafe=False)
    assert judge(off, **GOOD, left_volume=(1.0, [5.0, 0.0, 1.0]),
                 failsafe_episodes=[{"start_s": 1.0, "cause": "x"}])[0] == TRACKED


def test_outside_volume_finds_the_first_exit():
    t = np.arange(5) * 0.1
    p = np.array([[0, 0, 1], [1.9, 0, 1], [2.1, 0, 1], [0, 0, 1], [0, 0, -0.1]], float)
    assert outside_volume(t, p, flight_volume()) == (0.2, [2.1, 0.0, 1.0])
    assert outside_volume(t[:2], p[:2], flight_volume()) is None


def test_criteria_come_from_the_parameter_files_and_are_checked(tmp_path):
    c = Criteria.from_params(P.load())
    assert c == Criteria()                       # the shipped file states the documented defaults
    f = tmp_path / "v.yaml"
    f.write_text("/**:\n  ros__parameters:\n    verdict:\n      degraded_position_max_error: 0.6\n")
    with pytest.raises(ParameterError, match="degraded run's largest error must be below a lost run's"):
        P.load(extra_files=[f])
    f.write_text("/**:\n  ros__parameters:\n    verdict:\n      lost_position_error: -1.0\n")
    with pytest.raises(ParameterError, match="lost_position_error"):
        P.load(extra_files=[f])
