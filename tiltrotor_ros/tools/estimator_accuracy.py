"""Estimator accuracy with the estimator in the loop (no ROS): hover and a slow figure-eight, default
sensor noise, RMSE against the plant's ground truth, bias errors, and the Savitzky-Golay delay.

    python -m tiltrotor_ros.tools.estimator_accuracy [--seconds 30] [--out FILE.json]
"""

from __future__ import annotations

import sys

import numpy as np

from tiltrotor_ros.core import params as P
from tiltrotor_ros.sim.loop import estimation_errors, figure_eight, fly, hold
from tiltrotor_ros.tools.common import finish, seconds_and_out


def main(argv=None) -> int:
    args = seconds_and_out(__doc__, 30.0, "sim seconds per case", argv, name="--seconds")
    params = P.load()
    rows = []
    for name, ref in (("hover", hold()), ("figure_eight", figure_eight)):
        ticks, est = fly(params, args.seconds, ref, estimator=True)
        pos, att, vel = estimation_errors(ticks)
        last = ticks[-1]
        row = {"case": name, "seconds": args.seconds, "position_rmse_m": pos, "attitude_rmse_deg": float(np.rad2deg(att)),
               "velocity_rmse_m_s": vel,
               "accel_bias_error_max": float(np.abs(last.estimate.accel_bias - last.obs.accel_bias).max()),
               "gyro_bias_error_max": float(np.abs(last.estimate.gyro_bias - last.obs.gyro_bias).max()),
               "savgol_delay_s": est.savgol_delay}
        rows.append(row)
        print(f"{name:13s} position {pos * 1e3:.2f} mm, attitude {row['attitude_rmse_deg']:.3f} deg, velocity "
              f"{vel * 1e2:.2f} cm/s; bias errors accel {row['accel_bias_error_max']:.1e} m/s^2, gyro "
              f"{row['gyro_bias_error_max']:.1e} rad/s; SG delay {est.savgol_delay * 1e3:.2f} ms", flush=True)
    return finish(args, rows)


if __name__ == "__main__":
    sys.exit(main())
