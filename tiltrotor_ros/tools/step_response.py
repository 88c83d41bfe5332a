"""Hover and 1 m step of both controllers in closed loop with the plant core (ground-truth state, as
the controller issue allows), no ROS.

    python -m tiltrotor_ros.tools.step_response [--seconds 20] [--out FILE.json]
"""

from __future__ import annotations

import sys

import numpy as np

from tiltrotor_ros import controllers
from tiltrotor_ros.core import params as P
from tiltrotor_ros.sim.loop import hold, simulate
from tiltrotor_ros.sim.metrics import tracking_errors
from tiltrotor_ros.tools.common import finish, seconds_and_out


def main(argv=None) -> int:
    """The ``step_response`` tool (usage: module docstring); returns 0."""
    args = seconds_and_out(__doc__, 20.0, "sim seconds of the step case (hover: 10 s)", argv, name="--seconds")
    rows = []
    for kind in controllers.names():
        params = P.load().with_overrides({"controller.type": kind})
        pos, att = tracking_errors(simulate(params, 10.0, hold())[0])
        hover_pos = float(np.sqrt((pos ** 2).sum(1).mean()))
        hover_att = float(np.rad2deg(np.sqrt((att ** 2).sum(1).mean())))
        pos, att = tracking_errors(simulate(params, args.seconds, hold((1.0, 0.0, 1.0)))[0])
        x = pos[:, 0] + 1.0                                  # position along the step, 0 -> 1 m
        t = np.arange(len(x)) / params["sim.control_rate"]
        outside = np.flatnonzero(np.abs(pos).max(axis=1) > 0.02)
        settle = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(t) else float("nan")
        row = {"controller": kind, "hover_position_rmse_m": hover_pos, "hover_attitude_rmse_deg": hover_att,
               "step_overshoot_m": float(x.max() - 1.0), "step_settling_time_2cm_s": settle,
               "step_final_error_m": float(np.abs(pos[-1]).max()),
               "step_max_attitude_error_deg": float(np.rad2deg(np.abs(att).max()))}
        rows.append(row)
        print(f"{kind:5s} hover: {hover_pos * 1e3:.3f} mm, {hover_att:.4f} deg | 1 m step: overshoot "
              f"{row['step_overshoot_m'] * 1e2:.1f} cm, settles (2 cm) at {settle:.2f} s, final error "
              f"{row['step_final_error_m'] * 1e3:.2f} mm, max attitude error "
              f"{row['step_max_attitude_error_deg']:.2f} deg",
              flush=True)
    return finish(args, rows)


if __name__ == "__main__":
    sys.exit(main())
