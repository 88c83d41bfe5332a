"""PID: the acceleration-level PID of the OMAV paper differentiated to jerk (section 4.3, eqs. 30-31;
core/control.py PID), its gains from the paper's Table 5 (params/controller.yaml)."""

from tiltrotor_ros.controllers import ControllerKind, register
from tiltrotor_ros.core.spec import real, reals


def _build(vehicle, params):
    from tiltrotor_ros.core.control import PID

    return PID.from_params(vehicle, params)


register(ControllerKind(
    "pid", "acceleration-level PID differentiated to jerk (OMAV paper section 4.3)", _build, {
        # diagonal per axis
        "pid.k_p": reals(3, "position gain", "1/s^2", lo=0.0),
        "pid.k_p_i": reals(3, "position-integral gain", "1/s^3", lo=0.0),
        "pid.k_v": reals(3, "velocity gain", "1/s", lo=0.0),
        "pid.k_R": reals(3, "attitude gain", "1/s^2", lo=0.0),
        "pid.k_R_i": reals(3, "attitude-integral gain", "1/s^3", lo=0.0),
        "pid.k_omega": reals(3, "angular-velocity gain", "1/s", lo=0.0),
        "pid.k_track": real("rate at which the measured accelerations are pulled onto the command (0: eq. 31 "
                            "only)", "1/s", lo=0.0),
    }))
