"""The vehicle as a viewer sees it: the frames of /tf and the shapes of /viz/vehicle (no rclpy).

Frames (REP-103 axes: x forward, y left, z up; names as REP-105 uses them where it has one):

- ``world``: the flight volume's fixed frame (every pose of the graph is in it).
- ``base_link``: the vehicle's body frame at O_B (ground truth); ``base_link_estimate``: the estimator's
  pose of the same frame, a sibling under ``world``, so that both can be shown at once.
- ``arm_i`` (i = 1..6): the tilting rotor group of arm i, at O_B, x along the tilt axis (the arm), turned by
  the measured tilt angle alpha_i about it: R_BA_i Rx(alpha_i), as the MuJoCo model's ``arm_i`` body.
- ``rotor_j`` (j = 1..12): rotor j at (l, 0, +h) (upper, j = 1..6) or (l, 0, -h) (lower, j = 7..12) in the
  frame of its arm, z along its thrust axis (the model's ``rotor_j`` sites). Fixed: /tf_static.

Shapes (in those frames, so that a viewer keeps them attached): the core, the six arms, the twelve rotor
discs coloured by their measured speed, and a thrust arrow on each rotor, thrust_scale m per N of
c_f w^2. The node (nodes/viz.py) turns them into messages; the bag tool draws them from a bag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltrotor_ros.core import so3
from tiltrotor_ros.core.vehicle import Vehicle, rot_x

WORLD, BASE, ESTIMATE = "world", "base_link", "base_link_estimate"

#: Rotor disc radius, m (visual only; the model's propeller geoms have it too): 9-inch propellers.
PROP_RADIUS = 0.114
#: Core body (a cylinder about z_B), m; arm tube diameter, m.
CORE_RADIUS, CORE_HEIGHT, ARM_DIAMETER = 0.09, 0.10, 0.016


def arm_frame(i: int) -> str:
    """Frame name of arm index ``i`` (0-based)."""
    return f"arm_{i + 1}"


def rotor_frame(j: int) -> str:
    """Frame name of rotor index ``j`` (0-based)."""
    return f"rotor_{j + 1}"


@dataclass(frozen=True)
class Transform:
    """``child`` in ``parent``: p_parent = R(q) p_child + t; q is (x, y, z, w)."""
    parent: str
    child: str
    t: tuple
    q: tuple


@dataclass(frozen=True)
class Shape:
    """One visualisation_msgs Marker: ``kind`` is the Marker type name (CYLINDER, ARROW), ``pose`` (t, q xyzw)
    in ``frame``, ``scale`` (3,), ``rgba`` (4,), ``points`` (start and end of an arrow, or ())."""
    ns: str
    id: int
    kind: str
    frame: str
    pose: tuple
    scale: tuple
    rgba: tuple
    points: tuple = ()


def _tq(t, R) -> tuple:
    return tuple(float(x) for x in t), tuple(float(x) for x in so3.quat_xyzw(R))


_IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)
#: a cylinder's axis (z) turned onto x: +90 deg about y
_Z_TO_X = (0.0, float(np.sin(np.pi / 4)), 0.0, float(np.cos(np.pi / 4)))


def speed_colour(fraction: float) -> tuple:
    """RGBA of a rotor at ``fraction`` of its speed range (w - w_min) / (w_max - w_min): blue at the bottom
    through green to red at the top; grey for a rotor that stands (fraction < 0)."""
    if not np.isfinite(fraction) or fraction < 0.0:
        return (0.5, 0.5, 0.5, 0.9)
    u = min(float(fraction), 1.0)
    if u < 0.5:
        r, g, b = 0.0, 2.0 * u, 1.0 - 2.0 * u
    else:
        r, g, b = 2.0 * u - 1.0, 2.0 - 2.0 * u, 0.0
    return (0.15 + 0.85 * r, 0.15 + 0.85 * g, 0.15 + 0.85 * b, 0.8)


class Scene:
    """Frames and shapes of the vehicle of ``params`` (validated Params: vehicle section, viz.thrust_scale)."""

    def __init__(self, params):
        self.vehicle = Vehicle.from_params(params)
        self.arm_length = self.vehicle.arm_length
        self.axial_offset = self.vehicle.rotor_axial_offset
        self.thrust_scale = float(params["viz.thrust_scale"])
        n = self.vehicle.n_arms
        self._static = [Transform(arm_frame(j % n), rotor_frame(j),
                                  (self.arm_length, 0.0, self.axial_offset if j < n else -self.axial_offset),
                                  _IDENTITY_Q) for j in range(self.vehicle.n_rotors)]

    def static_transforms(self) -> list[Transform]:
        """The fixed frames (/tf_static): each rotor on its arm."""
        return list(self._static)

    def arm_transforms(self, tilt) -> list[Transform]:
        """base_link -> arm_i at the tilt angles ``tilt`` (6,), rad."""
        return [Transform(BASE, arm_frame(i), *_tq((0.0, 0.0, 0.0), R_BA @ rot_x(float(a))))
                for i, (R_BA, a) in enumerate(zip(self.vehicle.arm_frames, tilt))]

    def shapes(self, rotor_speed) -> list[Shape]:
        """The vehicle's markers at measured rotor speeds ``rotor_speed`` (12,), rad/s."""
        veh = self.vehicle
        out = [Shape("core", 0, "CYLINDER", BASE, ((0.0, 0.0, 0.0), _IDENTITY_Q),
                     (2 * CORE_RADIUS, 2 * CORE_RADIUS, CORE_HEIGHT), (0.3, 0.3, 0.35, 1.0))]
        length = self.arm_length - CORE_RADIUS
        for i in range(veh.n_arms):
            out.append(Shape("arms", i, "CYLINDER", arm_frame(i), ((CORE_RADIUS + length / 2, 0.0, 0.0), _Z_TO_X),
                             (ARM_DIAMETER, ARM_DIAMETER, length), (0.2, 0.2, 0.2, 1.0)))
        for j, (colour, length) in enumerate(self.rotor_looks(rotor_speed)):
            out.append(Shape("rotors", j, "CYLINDER", rotor_frame(j), ((0.0, 0.0, 0.0), _IDENTITY_Q),
                             (2 * PROP_RADIUS, 2 * PROP_RADIUS, 0.004), colour))
            out.append(Shape("thrust", j, "ARROW", rotor_frame(j), ((0.0, 0.0, 0.0), _IDENTITY_Q),
                             (0.01, 0.02, 0.03), (0.9, 0.6, 0.1, 0.9), ((0.0, 0.0, 0.0), (0.0, 0.0, length))))
        return out

    def rotor_looks(self, rotor_speed) -> list[tuple[tuple, float]]:
        """What the measured rotor speeds ``rotor_speed`` (12,), rad/s, change in the markers: per rotor its
        disc's colour (speed_colour) and its thrust arrow's length (m)."""
        veh = self.vehicle
        span = veh.w_max - veh.w_min
        out = []
        for w in np.asarray(rotor_speed, dtype=float):
            frac = (w - veh.w_min) / span if w > 0.5 * veh.w_min else -1.0
            thrust = veh.c_f * w * w if np.isfinite(w) else 0.0
            out.append((speed_colour(frac), float(self.thrust_scale * thrust)))
        return out


def compose(transforms: dict, frame: str, root: str = WORLD):
    """(R (3, 3), t (3,)) of ``frame`` in ``root`` through ``transforms`` ({child: Transform}), each a parent's
    child; KeyError naming the frame whose parent is unknown."""
    R, t = np.eye(3), np.zeros(3)
    f = frame
    while f != root:
        tf = transforms.get(f)
        if tf is None:
            raise KeyError(f"no transform to frame {f!r} (on the way from {frame!r} to {root!r})")
        Rp = so3.matrix_xyzw(tf.q)
        R, t = Rp @ R, Rp @ t + np.asarray(tf.t, dtype=float)
        f = tf.parent
    return R, t

