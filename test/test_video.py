"""The video of a run (tiltrotor_ros/views/video.py, scripts/replay.sh BAG --video) from a synthetic bag written with
the project's BagWriter: the vehicle flies 1 m along x in 2 s while it yaws and its arms tilt. The MP4 must
decode with the frames and size asked for, and in the fixed camera's view the vehicle's pixels must sit
where a pinhole projection of the ground truth, computed here from the camera's pose and field of view,
puts them. Skipped (with the reason) where no offscreen OpenGL context can be made."""

import math

import numpy as np
import pytest
from scipy import ndimage
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from tiltrotor_msgs.msg import ActuatorState

from tiltrotor_ros.bagio.bag import BagWriter
from tiltrotor_ros.core import params as P
from tiltrotor_ros.tools.replay import main
from tiltrotor_ros.views.video import FrameRenderer, VideoError, check_gl, fixed_view

QOS = [{"history": 1, "depth": 100, "reliability": 1, "durability": 2, "deadline": {"sec": 0, "nsec": 0},
        "lifespan": {"sec": 0, "nsec": 0}, "liveliness": 1, "liveliness_lease_duration": {"sec": 0, "nsec": 0},
        "avoid_ros_namespace_conventions": False}]
DURATION, RATE = 2.0, 100           # s, ticks per second (the plant's)
FPS, W, H = 10, 320, 240            # per view


@pytest.fixture(scope="module", autouse=True)
def gl():
    try:
        check_gl()
    except VideoError as exc:
        pytest.skip(f"no offscreen OpenGL context: {exc}")


def truth(t):
    """position (m), yaw (rad) and the six tilts (rad) at time t."""
    s = t / DURATION
    return np.array([-0.5 + s, 0.3, 1.5]), 0.5 * math.pi * s, 1.2 * s * np.array([1, -1, 1, -1, 1, -1])


def write_bag(directory):
    bag = BagWriter(directory)
    bag.add_topic("/sim/ground_truth", "nav_msgs/msg/Odometry", QOS)
    bag.add_topic("/pixhawk/actuator_state", "tiltrotor_msgs/msg/ActuatorState", QOS)
    for k in range(round(DURATION * RATE) + 1):
        t_ns = k * 1_000_000_000 // RATE
        p, yaw, tilt = truth(t_ns * 1e-9)
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        o.header.frame_id, o.child_frame_id = "world", "base_link"
        o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = (float(v) for v in p)
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        a = ActuatorState()
        a.header.stamp = o.header.stamp
        a.tilt_angle = [float(v) for v in tilt]
        a.rotor_speed = [500.0] * 12
        bag.write("/sim/ground_truth", serialize_message(o), t_ns)
        bag.write("/pixhawk/actuator_state", serialize_message(a), t_ns)
    bag.close()
    return bag.path


def project(point, view, fovy_deg, width, height):
    """Pixel (u right, v down) of a world point in a free camera (look-at, distance, azimuth, elevation)."""
    az, el = math.radians(view.azimuth), math.radians(view.elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(forward, up)
    d = np.asarray(point) - (np.asarray(view.lookat) - view.distance * forward)
    f = (height / 2) / math.tan(math.radians(fovy_deg) / 2)      # pixels per unit of image plane at depth 1
    return np.array([width / 2 + f * (d @ right) / (d @ forward), height / 2 - f * (d @ up) / (d @ forward)])


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    d = tmp_path_factory.mktemp("video")
    mcap = write_bag(d / "bag")
    out = d / "run.mp4"
    assert main([str(mcap), "--video", "--out", str(out), "--fps", str(FPS), "--size", f"{W}x{H}"]) == 0
    return out


def test_the_mp4_has_the_frames_and_size_asked_for(video):
    import imageio.v2 as imageio

    frames = list(imageio.get_reader(video).iter_data())
    assert len(frames) == round(DURATION * FPS)          # frame k at t0 + k / fps, k < round(duration * fps)
    assert {f.shape for f in frames} == {(H, 2 * W, 3)}  # chase | fixed


def test_the_vehicle_is_where_the_ground_truth_projects_in_the_fixed_camera(video):
    import imageio.v2 as imageio

    params = P.load()                       # a bag without run.json is drawn with the default parameters
    fr = FrameRenderer(params, (W, H))
    try:
        empty = fr.frame(np.array([0.0, 0.0, -30.0]), np.array([1.0, 0, 0, 0]), np.zeros(6))[:, W:]  # under the floor
    finally:
        fr.close()
    view = fixed_view(params, fr.fovy)
    frames = list(imageio.get_reader(video).iter_data())
    centroids, expected = [], []
    for k in range(0, len(frames), 3):
        diff = np.abs(frames[k][:, W:].astype(int) - empty.astype(int)).max(axis=2)
        # the pixels that differ in the largest region of them grown by 3 px: the vehicle (the encoder's
        # chroma blur leaves specks along the thin outline of the flight volume, and the outline's near edge
        # crosses the vehicle in front of it late in the path, cutting it in two)
        mask = diff > 40
        labels, n = ndimage.label(ndimage.binary_dilation(mask, iterations=3))
        sizes = ndimage.sum_labels(mask, labels, range(1, n + 1))
        v, u = np.nonzero(mask & (labels == 1 + int(np.argmax(sizes)))) if n else (np.array([]), np.array([]))
        assert len(u) > 30, f"frame {k}: the vehicle is not in the fixed camera's view"
        centroids.append([u.mean() + 0.5, v.mean() + 0.5])                  # pixel centres
        expected.append(project(truth(k / FPS)[0], view, fr.fovy, W, H))
    centroids, expected = np.array(centroids), np.array(expected)
    err = np.linalg.norm(centroids - expected, axis=1)
    assert err.max() < 3.0, f"centroid vs projection, px: {np.round(err, 2).tolist()}"
    assert np.linalg.norm(expected[-1] - expected[0]) > 15        # it moved, so the check could fail
    assert np.linalg.norm(centroids[-1] - centroids[0]) > 15


def test_bad_input_is_refused_with_the_reason(tmp_path, capsys):
    missing = tmp_path / "no_such_run"
    assert main([str(missing), "--video"]) == 2
    assert str(missing) in capsys.readouterr().err
    mcap = write_bag(tmp_path / "bag")
    assert main([str(mcap), "--video", "--size", "641x480"]) == 2
    assert "--size '641x480'" in capsys.readouterr().err
    (tmp_path / "taken.mp4").write_bytes(b"")
    assert main([str(mcap), "--video", "--out", str(tmp_path / "taken.mp4")]) == 2
    assert "exists" in capsys.readouterr().err
