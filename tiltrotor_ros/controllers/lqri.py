"""LQRI: the jerk-level linear-quadratic regulator with integral action of the OMAV paper (section 4.2,
appendix A.2-A.4; core/control.py LQRI), its weights from the paper's Table 5 (params/controller.yaml)."""

from tiltrotor_ros.controllers import ControllerKind, register
from tiltrotor_ros.core.spec import reals


def _build(vehicle, params):
    from tiltrotor_ros.core.control import LQRI

    return LQRI.from_params(vehicle, params)


register(ControllerKind(
    "lqri", "jerk-level LQR with integral action (OMAV paper section 4.2)", _build, {
        # Q = diag(k_p, k_p_i, k_v, k_a, k_R, k_R_i, k_omega, k_psi) per axis, R = diag(r_f, r_tau)
        "lqri.k_p": reals(3, "Q weight of the position error", lo=0.0),
        "lqri.k_p_i": reals(3, "Q weight of the position-error integral", lo=0.0),
        "lqri.k_v": reals(3, "Q weight of the velocity error", lo=0.0),
        "lqri.k_a": reals(3, "Q weight of the acceleration error", lo=0.0),
        "lqri.k_R": reals(3, "Q weight of the attitude error", lo=0.0),
        "lqri.k_R_i": reals(3, "Q weight of the attitude-error integral", lo=0.0),
        "lqri.k_omega": reals(3, "Q weight of the angular-velocity error", lo=0.0),
        "lqri.k_psi": reals(3, "Q weight of the angular-acceleration error", lo=0.0),
        "lqri.r_f": reals(3, "R weight of the linear virtual input", lo=0.0, lo_open=True),
        "lqri.r_tau": reals(3, "R weight of the angular virtual input", lo=0.0, lo_open=True),
    }))
