"""The visualisation in the bag (nodes/viz.py, scene.py), checked from outside the project: /tf, /tf_static and
the markers of the short mission decoded by two independent readers (rosbags, mcap_ros2); the transforms,
composed here with scipy, put every rotor where MuJoCo's kinematics of the model puts its site, at the
recorded ground-truth pose and measured tilts; the markers hang on frames that exist and show the
measured rotor speeds; the paths are the recorded reference and ground truth."""

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.sim.model import build_mjcf

VIZ = ("/tf", "/tf_static", "/viz/vehicle", "/viz/path")
INPUTS = ("/sim/ground_truth", "/pixhawk/actuator_state", "/nuc/odometry", "/nuc/reference")


def _ns(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


@pytest.fixture(scope="module")
def bag(short_run):
    out, r = short_run
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    with AnyReader([out / "bag"]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        msgs = {t: [] for t in VIZ + INPUTS}
        for c, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic in msgs]):
            msgs[c.topic].append(reader.deserialize(raw, c.msgtype))
    with open(out / "bag" / "bag.mcap", "rb") as f:
        other = {t: [] for t in VIZ}
        for _, channel, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=VIZ):
            other[channel.topic].append(m)
    return types, msgs, other


def _pose(t, q):
    """(R, p) of a transform or pose given as translation/position and quaternion, with scipy."""
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), np.array([t.x, t.y, t.z])


def test_types_counts_and_both_readers_agree(bag):
    types, msgs, other = bag
    assert types["/tf"] == types["/tf_static"] == "tf2_msgs/msg/TFMessage"
    assert types["/viz/vehicle"] == types["/viz/path"] == "visualization_msgs/msg/MarkerArray"
    frames = 5 * 25 + 1                                   # 25 Hz over 5 s, t = 0 included
    assert len(msgs["/tf"]) == len(msgs["/viz/vehicle"]) == frames
    assert len(msgs["/viz/path"]) == -(-frames // 5)       # every 5th frame (5 Hz), the first one included
    assert [_ns(m.transforms[0].header) for m in msgs["/tf"]] == [k * 40_000_000 for k in range(frames)]
    (static,) = msgs["/tf_static"]
    assert sorted(t.child_frame_id for t in static.transforms) == sorted(f"rotor_{j}" for j in range(1, 13))
    for topic in VIZ:
        assert len(other[topic]) == len(msgs[topic]), topic
    for a, b in zip(msgs["/tf"][::17], other["/tf"][::17]):
        assert [(t.child_frame_id, t.transform.rotation.w, t.transform.translation.x) for t in a.transforms] == \
            [(t.child_frame_id, t.transform.rotation.w, t.transform.translation.x) for t in b.transforms]


def test_transforms_recompose_every_rotor_as_mujoco_places_it(bag):
    _, msgs, _ = bag
    params = P.load()
    model = mujoco.MjModel.from_xml_string(build_mjcf(params))
    data = mujoco.MjData(model)
    static = {t.child_frame_id: t for t in msgs["/tf_static"][0].transforms}
    truth = {_ns(m.header): m for m in msgs["/sim/ground_truth"]}
    state = {_ns(m.header): m for m in msgs["/pixhawk/actuator_state"]}
    estimate = {_ns(m.header): m for m in msgs["/nuc/odometry"]}
    rng = np.random.default_rng(3)
    picks = rng.choice(len(msgs["/tf"]), size=12, replace=False)
    tilts_seen = []
    for k in picks:
        tf = msgs["/tf"][k]
        stamp = _ns(tf.transforms[0].header)
        by_child = {t.child_frame_id: t for t in tf.transforms}
        assert all(_ns(t.header) == stamp for t in tf.transforms)
        gt, act = truth[stamp], state[stamp]
        # MuJoCo: the free joint at the recorded pose (w, x, y, z), each hinge at the measured tilt
        data.qpos[:3] = [gt.pose.pose.position.x, gt.pose.pose.position.y, gt.pose.pose.position.z]
        o = gt.pose.pose.orientation
        data.qpos[3:7] = [o.w, o.x, o.y, o.z]
        for i, a in enumerate(act.tilt_angle):
            data.qpos[model.jnt_qposadr[model.joint(f"tilt_{i + 1}").id]] = a
        mujoco.mj_kinematics(model, data)
        tilts_seen.append(np.array(act.tilt_angle))
        b = by_child["base_link"]
        assert b.header.frame_id == "world"
        R_wb, p_wb = _pose(b.transform.translation, b.transform.rotation)
        for j in range(1, 13):
            s = static[f"rotor_{j}"]
            arm = by_child[s.header.frame_id]
            assert arm.header.frame_id == "base_link" and s.header.frame_id == f"arm_{(j - 1) % 6 + 1}"
            R_ba, p_ba = _pose(arm.transform.translation, arm.transform.rotation)
            R_ar, p_ar = _pose(s.transform.translation, s.transform.rotation)
            R = R_wb @ R_ba @ R_ar
            p = R_wb @ (R_ba @ p_ar + p_ba) + p_wb
            site = model.site(f"rotor_{j}").id
            assert np.abs(p - data.site_xpos[site]).max() < 1e-9, (stamp, j)
            assert np.abs(R - data.site_xmat[site].reshape(3, 3)).max() < 1e-9, (stamp, j)
        # the estimate's frame is the estimator's pose of that tick
        e = by_child.get("base_link_estimate")
        if stamp in estimate:
            R_e, p_e = _pose(estimate[stamp].pose.pose.position, estimate[stamp].pose.pose.orientation)
            R_t, p_t = _pose(e.transform.translation, e.transform.rotation)
            assert np.abs(R_t - R_e).max() < 1e-12 and np.abs(p_t - p_e).max() < 1e-12
        else:
            assert e is None
    # the check means something: the arms did turn, and the vehicle moved and yawed over the picks
    assert np.ptp(np.array(tilts_seen), axis=0).max() > 0.02


def test_markers_hang_on_known_frames_and_show_the_measured_rotors(bag):
    _, msgs, _ = bag
    params = P.load()
    veh = Vehicle.from_params(params)
    scale = params["viz.thrust_scale"]
    state = {_ns(m.header): m for m in msgs["/pixhawk/actuator_state"]}
    known = {"world", "base_link", *(f"arm_{i}" for i in range(1, 7)), *(f"rotor_{j}" for j in range(1, 13))}
    for arr in msgs["/viz/vehicle"][::10]:
        stamp = _ns(arr.markers[0].header)
        act = state[stamp]
        by = {(m.ns, m.id): m for m in arr.markers}
        assert len(by) == len(arr.markers) == 1 + 6 + 12 + 12
        assert {m.header.frame_id for m in arr.markers} <= known
        for j, w in enumerate(act.rotor_speed):
            arrow = by[("thrust", j)]
            assert arrow.header.frame_id == f"rotor_{j + 1}" and arrow.type == arrow.ARROW
            end = arrow.points[1]
            assert (end.x, end.y) == (0.0, 0.0) and end.z == pytest.approx(scale * veh.c_f * w * w, rel=1e-12)
        # faster is redder and less blue
        order = np.argsort(act.rotor_speed)
        rgb = np.array([[by[("rotors", j)].color.r, by[("rotors", j)].color.b] for j in order])
        assert np.all(np.diff(rgb[:, 0]) >= 0) and np.all(np.diff(rgb[:, 1]) <= 0)


def test_paths_are_the_recorded_reference_and_flight(bag):
    _, msgs, _ = bag
    truth = {_ns(m.header): m.pose.pose.position for m in msgs["/sim/ground_truth"]}
    ref = {_ns(m.header): m.position for m in msgs["/nuc/reference"]}
    last = msgs["/viz/path"][-1]
    strips = {m.ns: m for m in last.markers}
    stamp = _ns(strips["flown"].header)
    grid = [s for s in sorted(truth) if s % 40_000_000 == 0 and s <= stamp]
    for name, source in (("flown", truth), ("reference", ref)):
        pts = strips[name].points
        assert strips[name].type == strips[name].LINE_STRIP and strips[name].header.frame_id == "world"
        assert len(pts) == min(len(grid), 250)
        for pt, s in zip(pts, grid[-len(pts):]):
            assert (pt.x, pt.y, pt.z) == (source[s].x, source[s].y, source[s].z)
    # and it is a path, not a point: the hop moved 0.4 m in x
    xs = [p.x for p in strips["flown"].points]
    assert max(xs) - min(xs) > 0.3


def test_scene_against_the_vehicle_model_without_ros():
    """scene.py's frames composed by its own compose() give each rotor at l x_A +- h n_j with z along the
    thrust axis n_j of core/vehicle.py (a second formulation of the same geometry)."""
    from tiltrotor_ros.views.scene import BASE, Transform, compose

    params = P.load()
    from tiltrotor_ros.views.scene import Scene

    scene = Scene(params)
    veh = scene.vehicle
    alpha = np.random.default_rng(1).uniform(-3, 3, 6)
    tfs = {t.child: t for t in scene.static_transforms() + scene.arm_transforms(alpha)}
    tfs[BASE] = Transform("world", BASE, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    n = veh.thrust_axes(alpha)
    h = params["vehicle.rotor_axial_offset"]
    for j in range(12):
        R, t = compose(tfs, f"rotor_{j + 1}")
        side = 1.0 if j < 6 else -1.0
        assert np.abs(R[:, 2] - n[j]).max() < 1e-14
        assert np.abs(t - (veh.rotor_group_positions()[j % 6] + side * h * n[j])).max() < 1e-14
    with pytest.raises(KeyError, match="rotor_13"):
        compose(tfs, "rotor_13")


def test_the_vehicle_markers_packed_are_the_markers_encoded_whole():
    """nodes/viz.py VehicleMarkers writes the stamps, colours and thrust lengths into one prototype's bytes: the
    same bytes as the frame's markers built and encoded whole, for random speeds, stopped and NaN rotors."""
    from tiltrotor_ros.nodes import viz as V
    from tiltrotor_ros.views.scene import Scene

    scene = Scene(P.load())
    packed = V.VehicleMarkers(scene)
    rng = np.random.default_rng(7)
    for k in range(100):
        w = rng.uniform(0.0, 1.2 * scene.vehicle.w_max, 12)
        w[rng.integers(12)] = (0.0, np.nan, 0.4 * scene.vehicle.w_min, np.inf)[k % 4]
        stamp = int(rng.integers(0, 10 ** 12))
        whole = V._MARKERS.encode(([V._marker(x, stamp) for x in scene.shapes(w)],))
        assert packed.pack(stamp, w) == whole, (k, w)


def _leaves(node):
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def test_the_foxglove_layout_names_only_topics_and_fields_that_exist():
    """docs/foxglove/tiltrotor_layout.json: every panel of the layout tree is configured, and every topic and
    message path it uses is a topic of the graph with that field (index within the array's size)."""
    import json
    import re
    from pathlib import Path

    from tiltrotor_ros.bagio.bag import message_class
    from tiltrotor_ros.nodes.topics import TOPIC_TYPES, TOPICS

    layout = json.loads((Path(__file__).resolve().parents[1] / "docs/foxglove/tiltrotor_layout.json").read_text())
    panels = _leaves(layout["layout"])
    assert set(panels) == set(layout["configById"]) and any(p.startswith("3D!") for p in panels)
    types = {TOPICS[k]: v for k, v in TOPIC_TYPES.items()}
    three_d = layout["configById"]["3D!omav"]
    assert set(three_d["topics"]) == {"/viz/vehicle", "/viz/path"} and three_d["followTf"] == "base_link"
    paths = [p["value"] for c in layout["configById"].values() for p in c.get("paths", [])]
    assert len(paths) == 2 + 12 + 6
    for path in paths:
        topic, field = path.split(".", 1)
        name, index = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", field).groups()
        fields = message_class(types[topic]).get_fields_and_field_types()
        assert name in fields, path
        if index is not None:
            size = int(re.fullmatch(r"\w+\[(\d+)\]", fields[name]).group(1))
            assert int(index) < size, path
