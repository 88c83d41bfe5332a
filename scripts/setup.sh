#!/usr/bin/env bash
# Build everything from nothing into .venv (idempotent; a second run with nothing changed skips every
# step). Steps: python -> venv -> deps (scripts/requirements.txt, all pinned) -> msgs (msg_defs/ built
# with CMake into the venv) -> tf2_msgs (msg_defs/tf2_msgs, unless another ROS prefix provides it) -> package
# (tiltrotor_ros installed editable) -> check (imports).
# A step re-runs when its inputs changed (fingerprints in .venv/.setup/); a failing step says which,
# where its log is and how to retry.
#
# --video: also the Debian packages of headless OpenGL (Mesa EGL) that the video renderer needs
# (tiltrotor_ros/views/video.py, docs/video.md), installed with apt-get when missing (as root; otherwise it says the
# command to run). Without it nothing outside .venv is touched.
#
# Environment: PYTHON (default python3.11; the ROS 2 wheels are cp311), SETUP_FORCE=1 redoes every step,
# SETUP_QUIET=1 says only the steps that run (the other scripts call it so: a first run shows its set-up,
# later ones print nothing).
set -euo pipefail

video=""
for arg in "$@"; do
  case "$arg" in
    --video) video=1 ;;
    *) printf 'setup.sh: unknown option %s; the only option is --video (also the OpenGL packages of the video renderer)\n' "$arg" >&2
       exit 2 ;;
  esac
done

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
state="$venv/.setup"
PYTHON="${PYTHON:-python3.11}"

log() { local line; while IFS= read -r line; do printf 'setup.sh: %s\n' "$line"; done <<< "$*"; }  # each line named
quiet_log() { [ -n "${SETUP_QUIET:-}" ] || log "$@"; }  # what is only said when asked for everything

fingerprint() {  # sha256 over the named files and directories (content and relative paths)
  local f
  for f in "$@"; do
    if [ -d "$f" ]; then find "$f" -type f -not -name '*.pyc' -print0 | LC_ALL=C sort -z | xargs -0 sha256sum
    elif [ -e "$f" ]; then sha256sum "$f"
    else echo "missing $f"
    fi
  done | sha256sum | cut -d' ' -f1
}

# run_step NAME FINGERPRINT COMMAND...: run unless the stored fingerprint matches.
run_step() {
  local name="$1" fp="$2"; shift 2
  if [ -z "${SETUP_FORCE:-}" ] && [ -f "$state/$name" ] && [ "$(cat "$state/$name")" = "$fp" ]; then
    quiet_log "$name: up to date"
    return 0
  fi
  log "$name: running"
  mkdir -p "$state/logs"
  local t0=$SECONDS
  if ! "$@" > "$state/logs/$name.log" 2>&1; then
    rm -f "$state/$name"
    echo "----- last lines of $state/logs/$name.log -----" >&2
    tail -n 25 "$state/logs/$name.log" >&2 || true
    echo "---------------------------------------------------" >&2
    log "step '$name' FAILED. Fix the cause shown above and run scripts/setup.sh again: it resumes at this step. To start from nothing: rm -rf .venv && scripts/setup.sh" >&2
    exit 1
  fi
  echo "$fp" > "$state/$name"
  log "$name: done in $((SECONDS - t0)) s"
}

# --- python: the interpreter the wheels need
if ! command -v "$PYTHON" >/dev/null 2>&1; then
  log "step 'python' FAILED: '$PYTHON' not found. The ROS 2 Jazzy wheels on PyPI are built for CPython 3.11: install it (e.g. pyenv install 3.11) or set PYTHON=/path/to/python3.11, then re-run." >&2
  exit 1
fi
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  log "step 'python' FAILED: $PYTHON is $("$PYTHON" -V 2>&1), the ROS 2 Jazzy wheels need CPython 3.11; set PYTHON=/path/to/python3.11 and re-run." >&2
  exit 1
fi

# --- tools: what the message build needs from the system
missing=()
for tool in cmake make cc c++; do command -v "$tool" >/dev/null 2>&1 || missing+=("$tool"); done
if [ ${#missing[@]} -gt 0 ]; then
  log "step 'tools' FAILED: not found: ${missing[*]}. The message package (msg_defs/) is built with CMake and a C/C++ compiler: on Debian, apt-get install cmake make gcc g++ (as root), then re-run." >&2
  exit 1
fi

# --- venv: (re)create when missing or broken
make_venv() { rm -rf "$venv"; "$PYTHON" -m venv "$venv"; }
if [ -n "${SETUP_FORCE:-}" ] || ! "$venv/bin/python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
  log "venv: creating $venv"
  make_venv || { log "step 'venv' FAILED: '$PYTHON -m venv $venv' did not work; check the interpreter has the venv module, then re-run." >&2; exit 1; }
fi
mkdir -p "$state"
py="$venv/bin/python"

# --- deps: exactly the pinned set
install_deps() {
  "$py" -m pip install --disable-pip-version-check --no-input -r scripts/requirements.txt
}
run_step deps "$(fingerprint scripts/requirements.txt scripts/setup.sh)" install_deps

# --- msgs: the rosidl interface packages, built against the venv (the venv is the ROS prefix)
# build_interfaces NAME SRC: (re)build the interface package NAME from SRC into the venv
build_interfaces() {
  local name="$1" src="$2" bdir="$venv/build/$1"
  rm -rf "$bdir" "$venv/share/$name" &&
  "$py" -c 'import glob, shutil, site, sys
for d in site.getsitepackages():
    for p in glob.glob(d + "/" + sys.argv[1] + "*"):
        shutil.rmtree(p, ignore_errors=True)' "$name" &&
  mkdir -p "$bdir" &&
  AMENT_PREFIX_PATH="$venv" cmake -S "$src" -B "$bdir" \
    -DCMAKE_PREFIX_PATH="$venv" -DCMAKE_INSTALL_PREFIX="$venv" \
    -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release &&
  AMENT_PREFIX_PATH="$venv" cmake --build "$bdir" --target install -- -j"$(nproc)"
}
run_step msgs "$(fingerprint msg_defs/msg msg_defs/CMakeLists.txt msg_defs/package.xml msg_defs/cmake scripts/setup.sh "$state/deps")" \
  build_interfaces tiltrotor_msgs "$root/msg_defs"

# --- tf2_msgs: /tf's standard type (tf2_msgs/msg/TFMessage), which the ROS wheels do not ship. Built from
# msg_defs/tf2_msgs unless the venv's Python already imports a tf2_msgs from another ROS prefix (e.g. a sourced
# /opt/ros/jazzy, on AMENT_PREFIX_PATH and PYTHONPATH): a real Jazzy install keeps its own.
other_tf2_msgs() {  # prints where the other tf2_msgs is, if the venv's Python imports one from outside the venv
  "$py" -c 'import os, sys, tf2_msgs.msg as m
where = os.path.dirname(m.__file__)
sys.exit(1 if where.startswith(os.path.realpath(sys.argv[1])) else print(where))' "$venv" 2>/dev/null
}
if tf2_where=$(other_tf2_msgs) && [ -n "$tf2_where" ]; then
  quiet_log "tf2_msgs: using the one at $tf2_where"
else
  run_step tf2_msgs "$(fingerprint msg_defs/tf2_msgs msg_defs/cmake scripts/setup.sh "$state/deps")" \
    build_interfaces tf2_msgs "$root/msg_defs/tf2_msgs"
fi

# --- package: tiltrotor_ros editable (code edits take effect without re-running setup)
install_package() {
  # (steps run inside `if`, where set -e does not act: every command is chained)
  "$py" -m pip install --disable-pip-version-check --no-input --no-deps --no-build-isolation -e "$root" &&
  # An editable (PEP 660) install skips setup.py's data_files; link them into the prefix as
  # `colcon build --symlink-install` would, so the ament index finds tiltrotor_ros and its params.
  mkdir -p "$venv/share/ament_index/resource_index/packages" "$venv/share/tiltrotor_ros" &&
  ln -sfn "$root/resource/tiltrotor_ros" "$venv/share/ament_index/resource_index/packages/tiltrotor_ros" &&
  ln -sfn "$root/package.xml" "$venv/share/tiltrotor_ros/package.xml" &&
  ln -sfn "$root/params" "$venv/share/tiltrotor_ros/params"
}
run_step package "$(fingerprint setup.py setup.cfg package.xml resource scripts/setup.sh "$state/deps")" install_package

# --- check: the environment imports (cheap; always runs)
check_imports() {
  # shellcheck disable=SC1091
  ( source "$root/scripts/env.sh" && python -c "import rclpy, mujoco, mcap, mcap_ros2, scipy, casadi, imageio, ray, tiltrotor_msgs.msg, tf2_msgs.msg, visualization_msgs.msg, tiltrotor_ros.core.vehicle; from ament_index_python.packages import get_package_share_directory as g; g('tiltrotor_ros'); g('tiltrotor_msgs')" )
}
if ! out=$(check_imports 2>&1); then
  echo "$out" >&2
  log "step 'check' FAILED: the venv does not import rclpy / tiltrotor_msgs / tiltrotor_ros. Run SETUP_FORCE=1 scripts/setup.sh to redo every step, or rm -rf .venv && scripts/setup.sh." >&2
  exit 1
fi

# --- kernels: the compiled per-tick kernels (tiltrotor_ros/core/kernels.py) into numba's cache, so that no flight
# compiles them. About 30 s after kernels.py changed (numba keys its cache on the file), under a second otherwise:
# always runs, says something only when it compiled
warm_kernels() {
  # shellcheck disable=SC1091
  ( source "$root/scripts/env.sh" && python -c "import time; t = time.perf_counter()
from tiltrotor_ros.core import kernels; kernels.warm_up(); print(f'kernels: ready in {time.perf_counter() - t:.1f} s')" )
}
t_kernels=$SECONDS
if ! out=$(warm_kernels 2>&1); then
  echo "$out" >&2
  log "step 'kernels' FAILED: the compiled kernels do not build (output above); numba and llvmlite come from scripts/requirements.txt: SETUP_FORCE=1 scripts/setup.sh reinstalls them." >&2
  exit 1
fi
if [ $((SECONDS - t_kernels)) -ge 3 ]; then log "$out"; else quiet_log "$out"; fi

# --- video (--video only): headless OpenGL for MuJoCo's offscreen renderer (MUJOCO_GL=egl); system packages,
# so no fingerprint: what dpkg says is installed is the state
if [ -n "$video" ]; then
  gl_packages=(libegl1 libegl-mesa0 libgl1-mesa-dri)
  if ! command -v dpkg >/dev/null 2>&1; then
    log "step 'video' FAILED: no dpkg (not Debian/Ubuntu): install the EGL loader and the Mesa EGL and DRI drivers (${gl_packages[*]} on Debian) with the system's package manager" >&2
    exit 1
  fi
  missing=()
  for p in "${gl_packages[@]}"; do
    dpkg -s "$p" 2>/dev/null | grep -q '^Status: install ok installed' || missing+=("$p")
  done
  if [ ${#missing[@]} -eq 0 ]; then
    quiet_log "video: up to date (${gl_packages[*]} installed)"
  elif [ "$(id -u)" -ne 0 ]; then
    log "step 'video' FAILED: missing Debian packages ${missing[*]}; as root run: apt-get install -y --no-install-recommends ${missing[*]} (then scripts/setup.sh --video again)" >&2
    exit 1
  else
    log "video: installing ${missing[*]}"
    mkdir -p "$state/logs"
    # an image without package lists (apt-get update never ran) needs them first
    if ! { apt-get install -y --no-install-recommends "${missing[@]}" || { apt-get update && apt-get install -y --no-install-recommends "${missing[@]}"; }; } > "$state/logs/video.log" 2>&1; then
      tail -n 25 "$state/logs/video.log" >&2 || true
      log "step 'video' FAILED: apt-get install ${missing[*]} did not work (log: $state/logs/video.log); fix the cause shown above and run scripts/setup.sh --video again" >&2
      exit 1
    fi
    log "video: installed ${missing[*]}"
  fi
fi
quiet_log "ready: source scripts/env.sh to use the environment"
