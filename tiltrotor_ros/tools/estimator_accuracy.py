"""Estimator accuracy with the estimator in the loop (no ROS): hover and a slow figure-eight flown on the
estimate, then the fast figure-eight (c) and the roll flip (f) flown on ground truth with the estimator
beside them (so that a control failure cannot hide an estimation error). Default sensor noise; RMSE against
the plant's ground truth, rejected poses and resets, bias errors, and the Savitzky-Golay delay.

    python -m tiltrotor_ros.tools.estimator_accuracy [--seconds 30] [--out FILE.json]

(--seconds sets the hover and slow figure-eight cases; (c) and (f) fly their whole trajectory.)
"""

from __future__ import annotations

import sys

import numpy as np

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.trajectory import library, load_trajectory
from tiltrotor_ros.sim.loop import figure_eight, hold, simulate
from tiltrotor_ros.sim.metrics import estimation_errors
from tiltrotor_ros.tools.common import finish, seconds_and_out


def cases(params, seconds):
    """(name, params, seconds, reference, fly on the estimate)."""
    yield "hover", params, seconds, hold(), True
    yield "figure_eight", params, seconds, figure_eight, True
    for name in ("c_fast_figure_eight", "f_roll_flip"):
        traj = load_trajectory(library()[name])
        p = params.with_overrides(traj.start())
        yield name, p, traj.duration + 0.5, traj.sample, False


def main(argv=None) -> int:
    """The ``estimator_accuracy`` tool (usage: module docstring); returns 0."""
    args = seconds_and_out(__doc__, 30.0, "sim seconds of the hover and slow figure-eight cases", argv,
                           name="--seconds")
    rows = []
    for name, p, seconds, ref, on_estimate in cases(P.load(), args.seconds):
        ticks, est = simulate(p, seconds, ref, estimator=True, fly_on_estimate=on_estimate)
        pos, att, vel = estimation_errors(ticks)
        last = ticks[-1]
        row = {"case": name, "seconds": seconds, "flown_on": "estimate" if on_estimate else "ground truth",
               "position_rmse_m": pos, "attitude_rmse_deg": float(np.rad2deg(att)), "velocity_rmse_m_s": vel,
               "mocap_rejected": est.counters.mocap_rejected_outliers, "resets": est.counters.resets,
               "accel_bias_error_max": float(np.abs(last.estimate.accel_bias - last.obs.accel_bias).max()),
               "gyro_bias_error_max": float(np.abs(last.estimate.gyro_bias - last.obs.gyro_bias).max()),
               "savgol_delay_s": est.savgol_delay}
        rows.append(row)
        print(f"{name:20s} position {pos * 1e3:.2f} mm, attitude {row['attitude_rmse_deg']:.3f} deg, velocity "
              f"{vel * 1e2:.2f} cm/s; poses rejected {row['mocap_rejected']}, resets {row['resets']}; bias errors "
              f"accel {row['accel_bias_error_max']:.1e} m/s^2, gyro {row['gyro_bias_error_max']:.1e} rad/s; "
              f"SG delay {est.savgol_delay * 1e3:.2f} ms", flush=True)
    return finish(args, rows)


if __name__ == "__main__":
    sys.exit(main())
