"""Vehicle report: load and validate the parameters, build the OMAV model, write its key figures.

    python -m tiltrotor_ros.tools.vehicle_report [--params-file F ...] [--out DIR]

Prints the figures and writes DIR/vehicle.json. Used by scripts/run.sh until the flying graph exists.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.runtime.output import write_json


def report(vehicle: Vehicle) -> dict:
    """The key figures of ``vehicle``: mass (kg), weight (N), arms, rotors, a rotor's largest thrust (N), thrust to
    weight, and its hover level and rolled 90 deg (rotor speeds rad/s, tilts rad, within the limits, eta_f, condition
    number)."""
    omega, alpha = vehicle.hover()
    f_max_rotor = vehicle.c_f * vehicle.w_max ** 2
    # best and worst attitude for hover: tilts at 90 deg (x-y hover) vs level
    roll90 = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    omega_side, alpha_side = vehicle.hover(roll90)
    return {
        "mass_kg": vehicle.mass,
        "weight_N": vehicle.weight,
        "n_arms": vehicle.n_arms,
        "n_rotors": vehicle.n_rotors,
        "rotor_thrust_max_N": f_max_rotor,
        "thrust_to_weight": vehicle.n_rotors * f_max_rotor / vehicle.weight,
        "hover_level": {
            "rotor_speed_rad_s": omega.tolist(),
            "tilt_angle_rad": alpha.tolist(),
            "within_limits": vehicle.within_limits(omega),
            "force_efficiency": vehicle.force_efficiency(omega, alpha),
            "condition_number": vehicle.condition_number(alpha),
        },
        "hover_rolled_90deg": {
            "rotor_speed_rad_s": omega_side.tolist(),
            "tilt_angle_rad": alpha_side.tolist(),
            "within_limits": vehicle.within_limits(omega_side),
            "force_efficiency": vehicle.force_efficiency(omega_side, alpha_side),
            "condition_number": vehicle.condition_number(alpha_side),
        },
    }


def main(argv=None) -> int:
    """The ``vehicle_report`` tool (usage: module docstring); 0, or 2 for an invalid parameter file."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params-file", action="append", default=[],
                    help="extra ROS 2 parameter file overriding params/*.yaml (repeatable)")
    ap.add_argument("--out", type=Path, help="directory for vehicle.json")
    args = ap.parse_args(argv)
    try:
        params = P.load(extra_files=args.params_file)
    except ParameterError as e:
        print(f"vehicle_report: {e}", file=sys.stderr)
        return 2
    rep = report(Vehicle.from_params(params))
    lv, sd = rep["hover_level"], rep["hover_rolled_90deg"]
    print(f"OMAV: {rep['mass_kg']} kg, {rep['n_arms']} arms, {rep['n_rotors']} rotors, "
          f"thrust/weight {rep['thrust_to_weight']:.2f}")
    print(f"level hover: w = {lv['rotor_speed_rad_s'][0]:.1f} rad/s (all rotors), eta_f = {lv['force_efficiency']:.3f},"
          f" kappa(A_alpha) = {lv['condition_number']:.3g}")
    print(f"hover rolled 90 deg: w = {sd['rotor_speed_rad_s'][0]:.1f} rad/s, tilt = "
          f"{np.rad2deg(sd['tilt_angle_rad'][0]):.1f} deg (arm 1), eta_f = {sd['force_efficiency']:.3f}, "
          f"kappa = {sd['condition_number']:.3g}")
    if args.out:
        write_json(args.out / "vehicle.json", rep)
    return 0


if __name__ == "__main__":
    sys.exit(main())
