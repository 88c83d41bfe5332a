"""A video of a recorded run, rendered after the flight from its bag (so it costs the lockstep nothing).

The vehicle is posed, frame by frame, from what the run recorded: the core from ``/sim/ground_truth``
(world frame, base_link) and the six arms from the measured tilt angles of ``/pixhawk/actuator_state``,
both at the plant's ticks; each frame shows the tick nearest to its time (the ticks are 10 ms apart,
a 30 fps frame is 33 ms). The model is the plant's own (sim/model.py ``build_mjcf``) with the run's
parameters (run.json: bagio/recording.py ``recorded_params``, as the NUC replay rebuilds them); only its look is
added to: a checker floor, a sky, a brighter headlight and the outline of the flight volume
(``sim.geofence_min`` / ``sim.geofence_max``). The rotor discs are axisymmetric, so their spin is not
drawn.

Each MP4 frame holds two views side by side, each ``size`` pixels: left the chase camera (looks at the
vehicle from a fixed distance, azimuth and elevation: it follows the position, not the yaw, so the
vehicle's rotation shows), right the fixed camera (world-fixed, looking at the centre of the flight volume
from far enough that the whole volume is in view). Frame k shows t0 + k / fps; a run of duration D gives
round(D * fps) frames (at least 1), so the video lasts as long as the flight. H.264 (libx264, yuv420p)
through imageio-ffmpeg's bundled ffmpeg.

Rendering is offscreen with MuJoCo's OpenGL: ``MUJOCO_GL=egl`` (Mesa EGL, headless) unless the user set
MUJOCO_GL before. A context that cannot be created is a VideoError naming the Debian packages
(scripts/setup.sh --video installs them).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["VideoError", "View", "Track", "FrameRenderer", "render_video", "parse_size", "track_of",
           "CHASE", "fixed_view", "video_options", "after_flight"]

GL_PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}
GROUND_TRUTH = "/sim/ground_truth"
ACTUATORS = "/pixhawk/actuator_state"


class VideoError(Exception):
    """A video that cannot be made: the message names the thing and the fix (exit 2)."""


_GL = {"backend": None}       # the GL backend mujoco was imported with, once it is


def _mujoco():
    """mujoco, imported with MUJOCO_GL=egl unless the user chose a backend (mujoco picks it at its first
    import). The variables are set only for that import (MUJOCO_GL, and PYOPENGL_PLATFORM that mujoco's EGL
    module sets), so node processes started later (scripts/run.sh --video checks GL before the flight) get
    the environment they would have had."""
    if _GL["backend"] is None:
        keep = {k: os.environ.get(k) for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
        ours = "mujoco" not in sys.modules and keep["MUJOCO_GL"] is None
        if ours:
            os.environ["MUJOCO_GL"] = "egl"
        # without a choice of the user's, EGL, also when mujoco was imported before with its default
        # (_gl_renderer then makes the EGL context itself)
        backend = (keep["MUJOCO_GL"] or "egl").lower()
        try:
            import mujoco  # noqa: F401
        except Exception as exc:  # noqa: BLE001 - mujoco imports its GL backend's libraries at once
            raise _gl_error(backend, exc) from None
        finally:
            if ours:
                for k, v in keep.items():
                    if v is None:
                        os.environ.pop(k, None)
        _GL["backend"] = backend
    import mujoco

    return mujoco


@dataclass(frozen=True)
class View:
    """A MuJoCo free camera: it looks at ``lookat`` (world, m; None: the vehicle's position in each frame)
    from ``distance`` m, ``azimuth`` deg about world z (0: looking along +x) and ``elevation`` deg (negative:
    looking down). The vertical field of view is the model's (visual/global fovy, 45 deg)."""
    name: str
    lookat: tuple | None
    distance: float
    azimuth: float
    elevation: float


#: 2.2 m from the vehicle, from the south-west (-x, -y), 20 deg down
CHASE = View("chase", None, 2.2, 45.0, -20.0)


def fixed_view(params, fovy_deg: float) -> View:
    """The world-fixed camera: looks at the centre of the flight volume (the geofence box) from the south-west
    corner's side, 25 deg down, at the distance where the box's bounding sphere fills the vertical field of
    view, so every corner is in the picture."""
    lo, hi = np.asarray(params["sim.geofence_min"], float), np.asarray(params["sim.geofence_max"], float)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    return View("fixed", tuple((lo + hi) / 2), radius / math.sin(math.radians(fovy_deg) / 2), 45.0, -25.0)


@dataclass
class Track:
    """The recorded motion at the plant's ticks: times t (s, from the bag's stamps), position (n, 3) and
    attitude as a quaternion w, x, y, z (n, 4) of base_link in the world, and the measured tilt angles at
    their own ticks (ta (m,), tilt (m, 6) rad)."""
    t: np.ndarray
    position: np.ndarray
    quat_wxyz: np.ndarray
    ta: np.ndarray
    tilt: np.ndarray

    def frame_times(self, fps: float) -> np.ndarray:
        """t0 + k / fps for k = 0 .. round(duration * fps) - 1 (at least one frame)."""
        n = max(1, round((self.t[-1] - self.t[0]) * fps))
        return self.t[0] + np.arange(n) / fps

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, quaternion w x y z, tilts) of the ticks nearest to t."""
        i = _nearest(self.t, t)
        tilt = self.tilt[_nearest(self.ta, t)] if len(self.ta) else np.zeros(6)
        return self.position[i], self.quat_wxyz[i], tilt


def _nearest(ts: np.ndarray, t: float) -> int:
    i = int(np.clip(np.searchsorted(ts, t), 1, len(ts) - 1)) if len(ts) > 1 else 0
    return i - 1 if len(ts) > 1 and t - ts[i - 1] <= ts[i] - t else i


def _stamp(m) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def track_of(rec, warn_as="video") -> Track:
    """The Track of a Recording (tiltrotor_ros.bagio.recording); VideoError if it holds no ground truth."""
    msgs = rec.decoded([GROUND_TRUTH, ACTUATORS])
    truth = msgs[GROUND_TRUTH]
    if not truth:
        raise VideoError(f"{rec.path}: no {GROUND_TRUTH} messages in the bag; a video needs the plant's ground "
                         "truth (a bag recorded by scripts/run.sh)")
    p = [m.pose.pose for m in truth]
    act = msgs[ACTUATORS]
    if not act:
        print(f"{warn_as}: warning: {rec.path} has no {ACTUATORS}: the arms are drawn at tilt 0",
              file=sys.stderr, flush=True)
    return Track(t=np.array([_stamp(m) for m in truth]),
                 position=np.array([[q.position.x, q.position.y, q.position.z] for q in p]),
                 quat_wxyz=np.array([[q.orientation.w, q.orientation.x, q.orientation.y, q.orientation.z]
                                     for q in p]),
                 ta=np.array([_stamp(m) for m in act]),
                 tilt=np.array([list(m.tilt_angle) for m in act]).reshape(-1, 6))


def params_of(rec, warn_as="video"):
    """The run's parameters (defaults, its parameter files and -p overrides from run.json); the defaults,
    with a warning, for a bag without run.json."""
    from tiltrotor_ros.core import params as P

    if rec.run is None:
        print(f"{warn_as}: warning: {rec.path} has no run.json beside it: the vehicle is drawn with the default "
              "parameters (params/*.yaml), which may not be the recorded run's", file=sys.stderr, flush=True)
        return P.load()
    from tiltrotor_ros.bagio.recording import recorded_params

    return recorded_params(rec)[0]


def parse_size(text: str, option="--size") -> tuple[int, int]:
    """(width, height) of 'WxH'; VideoError unless both are even integers in 16 .. 4096 (yuv420p halves
    them)."""
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h)) if sep else None
    except ValueError:
        size = None
    if size is None or not all(16 <= v <= 4096 and v % 2 == 0 for v in size):
        raise VideoError(f"{option} {text!r}: give WIDTHxHEIGHT in pixels per view, both even and in 16 .. 4096, "
                         "e.g. 640x480")
    return size


def _look_xml(params, width: int, height: int) -> str:
    """The plant's MJCF with the look of the video: sky, checker floor texture, an offscreen buffer of the
    view's size. Bodies, joints and geoms are the plant's."""
    from tiltrotor_ros.sim.model import build_mjcf

    if params["vehicle.type"] != "omav":
        raise VideoError(f"the video draws the OMAV; a run of the {params['vehicle.type']} has no video (its plots "
                         "and bag are the run's)")
    xml = build_mjcf(params)
    look = f"""  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.55 0.55 0.55" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="video_sky" type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95" rgb2="0.95 0.97 1"
             width="64" height="64"/>
    <texture name="video_grid" type="2d" builtin="checker" rgb1="0.86 0.86 0.84" rgb2="0.74 0.74 0.72"
             width="64" height="64"/>
    <material name="video_floor" texture="video_grid" texrepeat="10 10"/>
  </asset>
  <worldbody>"""
    if xml.count("<worldbody>") != 1:
        raise RuntimeError("sim/model.py build_mjcf: expected one <worldbody> in the MJCF")
    return xml.replace("<worldbody>", look.lstrip(), 1)


class FrameRenderer:
    """Poses the plant's model and renders the views of one frame (an RGB array, views side by side)."""

    def __init__(self, params, size=(640, 480), views=None):
        mujoco = _mujoco()
        self.mj = mujoco
        self.width, self.height = size
        self.model = mujoco.MjModel.from_xml_string(_look_xml(params, self.width, self.height))
        m = self.model
        floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        m.geom_matid[floor] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, "video_floor")
        m.geom_rgba[floor] = 1.0
        self.data = mujoco.MjData(m)
        self.free = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "omav")]
        from tiltrotor_ros.sim.model import TILT_NAMES

        self.tilt = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in TILT_NAMES]
        self.fovy = float(m.vis.global_.fovy)
        self.views = views if views is not None else [CHASE, fixed_view(params, self.fovy)]
        self.box = (np.asarray(params["sim.geofence_min"], float), np.asarray(params["sim.geofence_max"], float))
        self.renderer = _gl_renderer(m, self.height, self.width)

    def close(self):
        """Release the GL renderer and its context."""
        self.renderer.close()

    def pose(self, position, quat_wxyz, tilt):
        """Pose the model: its free joint at ``position`` (world, m) with the attitude quaternion ``quat_wxyz`` (w, x,
        y, z), the arms' tilt joints at ``tilt`` (6,) rad; kinematics only."""
        d = self.data
        d.qpos[self.free:self.free + 3] = position
        d.qpos[self.free + 3:self.free + 7] = quat_wxyz
        d.qpos[self.tilt] = tilt
        self.mj.mj_kinematics(self.model, d)

    def camera(self, view: View):
        """The MuJoCo free camera of ``view``, looking at the posed vehicle's position when ``view.lookat`` is None."""
        cam = self.mj.MjvCamera()
        cam.type = self.mj.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.data.qpos[self.free:self.free + 3] if view.lookat is None else view.lookat
        cam.distance, cam.azimuth, cam.elevation = view.distance, view.azimuth, view.elevation
        return cam

    def frame(self, position, quat_wxyz, tilt) -> np.ndarray:
        """(height, width * views, 3) uint8: the views of the vehicle posed so, left to right."""
        self.pose(position, quat_wxyz, tilt)
        images = []
        for view in self.views:
            self.renderer.update_scene(self.data, self.camera(view))
            self._outline(self.renderer.scene)
            images.append(self.renderer.render())
        return np.concatenate(images, axis=1)

    def _outline(self, scene):
        """The twelve edges of the flight volume, as lines added to the scene."""
        mj = self.mj
        lo, hi = self.box
        corners = [np.where([i & 1, i & 2, i & 4], hi, lo) for i in range(8)]
        for a in range(8):
            for bit in (1, 2, 4):
                if a & bit or scene.ngeom >= scene.maxgeom:
                    continue
                g = scene.geoms[scene.ngeom]
                mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                np.array([0.1, 0.55, 0.2, 1.0], np.float32))
                mj.mjv_connector(g, mj.mjtGeom.mjGEOM_LINE, 2.0, corners[a], corners[a | bit])
                scene.ngeom += 1


def _gl_renderer(model, height, width):
    """mujoco.Renderer, or VideoError naming the packages of the GL backend in use."""
    mujoco = _mujoco()
    backend = _GL["backend"]
    try:
        from mujoco.rendering.classic import gl_context

        if backend != "egl" or getattr(gl_context.GLContext, "__module__", "") == "mujoco.egl":
            return mujoco.Renderer(model, height, width)
        # mujoco was imported before without MUJOCO_GL (e.g. by the plant's code in this process) and chose its
        # default backend, which needs a display: the Renderer gets an EGL context instead, the class that
        # MUJOCO_GL=egl would have chosen (mujoco.egl sets PYOPENGL_PLATFORM on import: restored)
        platform = os.environ.get("PYOPENGL_PLATFORM")
        from mujoco.egl import GLContext

        if platform is None:
            os.environ.pop("PYOPENGL_PLATFORM", None)
        chosen, gl_context.GLContext = gl_context.GLContext, GLContext
        try:
            return mujoco.Renderer(model, height, width)
        finally:
            gl_context.GLContext = chosen
    except Exception as exc:  # noqa: BLE001 - every failure to get a context means the same to the user
        raise _gl_error(backend, exc) from None


def _gl_error(backend: str, exc: Exception) -> VideoError:
    """The VideoError of a GL backend that does not work: what failed and the packages that fix it."""
    pkgs = GL_PACKAGES.get(backend)
    fix = (f"install the Debian packages {pkgs} (scripts/setup.sh --video does it for EGL)" if pkgs else
           "set MUJOCO_GL=egl (headless Mesa EGL; scripts/setup.sh --video installs its packages "
           f"{GL_PACKAGES['egl']})")
    return VideoError(f"cannot create an OpenGL context for MuJoCo with MUJOCO_GL={backend} "
                      f"({type(exc).__name__}: {str(exc).strip() or 'no detail'}); {fix}")


def check_gl() -> None:
    """VideoError unless an offscreen GL context can be made (before a flight whose video is asked for)."""
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    _gl_renderer(model, 16, 16).close()


class Progress:
    """frames done / total, elapsed and ETA on stderr: in place on a terminal (at most 5 updates a second),
    otherwise a line at each quarter."""

    def __init__(self, total: int, label="video", stream=None):
        self.total, self.label = total, label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.monotonic()
        self.next_at, self.quarter = 0.0, 0

    def update(self, done: int):
        """Report ``done`` of the total frames: on a terminal in place (at most every 0.2 s, and at the end), otherwise
        a line at each quarter passed."""
        now = time.monotonic()
        el = now - self.t0
        eta = el / done * (self.total - done) if done else float("nan")
        text = (f"{self.label}: {done}/{self.total} frames ({100 * done / self.total:.0f}%), {el:.0f} s, "
                + (f"ETA {eta:.0f} s" if done < self.total else f"{done / max(el, 1e-9):.1f} frames/s"))
        if self.tty:
            if now >= self.next_at or done == self.total:
                self.stream.write("\r" + text + "\033[K" + ("\n" if done == self.total else ""))
                self.stream.flush()
                self.next_at = now + 0.2
        elif 4 * done >= (self.quarter + 1) * self.total:
            self.quarter = 4 * done // self.total
            print(text, file=self.stream, flush=True)


def default_output(rec) -> Path:
    """video.mp4 in the run directory; beside the .mcap (same stem) for a bag without one."""
    return rec.run_dir / "video.mp4" if rec.run_dir is not None else rec.path.with_suffix(".mp4")


def render_video(source, out=None, fps: float = 30.0, size=(640, 480), progress=True, warn_as="video") -> dict:
    """Render the run at ``source`` (a run directory, its bag/ or the .mcap; tiltrotor_ros.bagio.recording.load) to
    ``out`` (default: default_output). Written under a temporary name and renamed when complete, so a failed
    render leaves no partial video. VideoError (or RecordingError) on bad input; an existing ``out`` is not
    overwritten. Returns what was done: out, frames, fps, size, render and total wall times."""
    import imageio.v2 as imageio

    from tiltrotor_ros.bagio.recording import load

    if not (math.isfinite(fps) and 1 <= fps <= 240):
        raise VideoError(f"--fps {fps:g}: give a frame rate in 1 .. 240")
    rec = load(source, warn_as=warn_as)
    out = Path(out) if out is not None else default_output(rec)
    if out.suffix.lower() != ".mp4":
        raise VideoError(f"--out {out}: the video is an MP4; give a file name ending in .mp4")
    if out.exists():
        raise VideoError(f"{out} exists; delete it or give another --out (nothing was overwritten)")
    if not out.parent.is_dir():
        raise VideoError(f"--out {out}: no directory {out.parent}; create it or give another --out")
    track = track_of(rec, warn_as)
    fr = FrameRenderer(params_of(rec, warn_as), size)
    times = track.frame_times(fps)
    tmp = out.with_name(out.stem + ".partial" + out.suffix)
    bar = Progress(len(times), warn_as) if progress else None
    t0, render_s = time.monotonic(), 0.0
    try:
        with imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                                macro_block_size=2, ffmpeg_log_level="error", output_params=["-crf", "20"]) as w:
            for k, t in enumerate(times):
                r0 = time.monotonic()
                image = fr.frame(*track.at(t))
                render_s += time.monotonic() - r0
                w.append_data(image)
                if bar:
                    bar.update(k + 1)
        tmp.replace(out)
    finally:
        fr.close()
        tmp.unlink(missing_ok=True)
    wall = time.monotonic() - t0
    return {"out": str(out), "frames": len(times), "fps": fps, "size": [fr.width * len(fr.views), fr.height],
            "views": [v.name for v in fr.views], "duration_s": len(times) / fps, "render_s": render_s,
            "wall_s": wall, "frames_per_s": len(times) / wall if wall > 0 else float("nan")}


def video_options(fps: float, size_text: str) -> tuple[int, int]:
    """The size of ``size_text`` once the options and the GL context are known to work: scripts/run.sh --video
    checks them before the flight (VideoError, exit 2: nothing flown)."""
    if not (math.isfinite(fps) and 1 <= fps <= 240):
        raise VideoError(f"--video-fps {fps:g}: give a frame rate in 1 .. 240")
    size = parse_size(size_text, "--video-size")
    check_gl()
    return size


def after_flight(run_dir, fps: float, size) -> str:
    """Render ``run_dir``/video.mp4 after a flight; the line to print, which says why if it was not made (a
    failed video does not change the flight's outcome: its summary and plots are already written)."""
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.bagio.recording import RecordingError

    try:
        r = render_video(run_dir, Path(run_dir) / "video.mp4", fps, size, warn_as="run: video")
    except (VideoError, RecordingError, ParameterError) as exc:
        return f"video: not made: {exc}"
    except KeyboardInterrupt:
        return "video: not made: interrupted (scripts/replay.sh RUN_DIR --video renders it from the bag)"
    return (f"video: {r['frames']} frames, {r['size'][0]}x{r['size'][1]} at {r['fps']:g} fps in {r['wall_s']:.1f} s: "
            f"{r['out']}")
