"""A picture of the vehicle at one instant of a recorded run, drawn with matplotlib from the bag's own
visualisation (/tf, /tf_static, /viz/vehicle, /viz/path: nodes/viz.py): what Foxglove or RViz would show,
without either. ``scripts/bag.sh snapshot BAG [--t SECONDS] [--out PNG]``.

Left: the vehicle close up (core, arms at their tilt, rotor discs coloured by speed, thrust arrows); right:
the flight so far (reference and flown path over the path window) with the vehicle in it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tiltrotor_ros.bagio.recording import Recording, RecordingError
from tiltrotor_ros.views.scene import BASE, Transform, compose

VIZ_TOPICS = ("/tf", "/tf_static", "/viz/vehicle", "/viz/path")


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _transform(m) -> Transform:
    t, q = m.transform.translation, m.transform.rotation
    return Transform(m.header.frame_id, m.child_frame_id, (t.x, t.y, t.z), (q.x, q.y, q.z, q.w))


def frame_at(rec: Recording, t: float | None):
    """(stamp ns, {child: Transform}, vehicle MarkerArray, path MarkerArray or None) of the visualisation frame
    nearest ``t`` s (None: the middle of the run). RecordingError if the bag has no visualisation."""
    from rclpy.serialization import deserialize_message

    from tiltrotor_ros.bagio.bag import message_class

    missing = [tp for tp in ("/tf", "/tf_static", "/viz/vehicle") if tp not in rec.types]
    if missing:
        raise RecordingError(f"{rec.path}: no {', '.join(missing)} in this bag; it was recorded without the "
                             "visualisation node (scripts/run.sh --viz off, or a version before it): fly it again "
                             "with --viz on")
    vehicle, tf, static, paths = [], {}, {}, []
    classes = {tp: message_class(rec.types[tp]) for tp in VIZ_TOPICS if tp in rec.types}
    for _, topic, data in rec.messages:
        if topic not in classes:
            continue
        m = deserialize_message(data, classes[topic])
        if topic == "/viz/vehicle" and m.markers:
            vehicle.append((_ns(m.markers[0].header.stamp), m))
        elif topic == "/tf" and m.transforms:
            tf[_ns(m.transforms[0].header.stamp)] = m
        elif topic == "/tf_static":
            static.update({x.child_frame_id: _transform(x) for x in m.transforms})
        elif topic == "/viz/path" and m.markers:
            paths.append((_ns(m.markers[0].header.stamp), m))
    frames = [(s, m) for s, m in vehicle if s in tf]
    if not frames:
        raise RecordingError(f"{rec.path}: its /viz/vehicle and /tf messages have no stamp in common; nothing to draw")
    stamps = np.array([s for s, _ in frames])
    want = 0.5 * (stamps[0] + stamps[-1]) if t is None else t * 1e9
    k = int(np.argmin(np.abs(stamps - want)))
    stamp, markers = frames[k]
    transforms = dict(static)
    transforms.update({x.child_frame_id: _transform(x) for x in tf[stamp].transforms})
    path = max(((s, m) for s, m in paths if s <= stamp), default=(None, None), key=lambda x: x[0])[1]
    return stamp, transforms, markers, path


def _circle(R, p, radius, n=24) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n)
    return p + radius * (np.outer(np.cos(a), R[:, 0]) + np.outer(np.sin(a), R[:, 1]))


def _draw_vehicle(ax, transforms, markers, lw=1.0):
    """Each marker in world coordinates through ``transforms``; returns the world position of base_link."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from tiltrotor_ros.core import so3

    for m in markers.markers:
        R_f, t_f = compose(transforms, m.header.frame_id)
        q, o = m.pose.orientation, m.pose.position
        R = R_f @ so3.matrix_xyzw((q.x, q.y, q.z, q.w))
        p = R_f @ np.array([o.x, o.y, o.z]) + t_f
        rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
        if m.type == m.CYLINDER and m.scale.z > 4 * m.scale.x:          # a tube: its axis
            a, b = p - 0.5 * m.scale.z * R[:, 2], p + 0.5 * m.scale.z * R[:, 2]
            ax.plot(*np.stack([a, b]).T, color=rgba, lw=3 * lw)
        elif m.type == m.CYLINDER:                                     # a disc, or the core seen as two
            for dz in ((0.0,) if m.scale.z < 0.01 else (-0.5 * m.scale.z, 0.5 * m.scale.z)):
                ring = _circle(R, p + dz * R[:, 2], 0.5 * m.scale.x)
                ax.add_collection3d(Poly3DCollection([ring], facecolor=rgba, edgecolor=(0, 0, 0, 0.3), lw=0.3 * lw))
        elif m.type == m.ARROW and len(m.points) == 2:
            a, b = (R @ np.array([pt.x, pt.y, pt.z]) + p for pt in m.points)
            ax.plot(*np.stack([a, b]).T, color=rgba, lw=1.5 * lw)
            ax.scatter(*b, color=rgba, s=6 * lw)
    return compose(transforms, BASE)[1]


def _box(ax, centre, half):
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        set_lim(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def draw(rec: Recording, out: Path, t: float | None = None) -> dict:
    """Draw the frame nearest ``t`` (s; None: mid-run) of ``rec`` into the PNG ``out``; {t_s, out, frames}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stamp, transforms, markers, path = frame_at(rec, t)
    fig = plt.figure(figsize=(12, 5.6))
    near = fig.add_subplot(1, 2, 1, projection="3d")
    centre = _draw_vehicle(near, transforms, markers)
    _box(near, centre, 0.45)
    near.view_init(elev=28, azim=-60)
    near.set_title(f"t = {stamp * 1e-9:.2f} s: arms at the measured tilt, rotor discs by speed\n"
                   "(blue slow, red fast), thrust arrows", fontsize=9)
    wide = fig.add_subplot(1, 2, 2, projection="3d")
    pts = [centre]
    if path is not None:
        for strip in path.markers:
            xyz = np.array([[p.x, p.y, p.z] for p in strip.points])
            if len(xyz):
                c = (strip.color.r, strip.color.g, strip.color.b, strip.color.a)
                wide.plot(*xyz.T, color=c, lw=1.2, label=strip.ns)
                pts.append(xyz)
    _draw_vehicle(wide, transforms, markers, lw=0.5)
    allp = np.vstack(pts)
    half = max(0.6, 0.6 * float(np.ptp(allp, axis=0).max()))
    _box(wide, 0.5 * (allp.min(axis=0) + allp.max(axis=0)), half)
    wide.view_init(elev=28, azim=-60)
    if path is not None:
        wide.legend(loc="upper left", fontsize=8)
    wide.set_title("reference and flown path (trailing window)", fontsize=9)
    fig.suptitle(f"{rec.path.parent.parent.name if rec.run_dir else rec.path.name}: /tf, /viz/vehicle, /viz/path",
                 fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return {"t_s": stamp * 1e-9, "out": str(out)}
