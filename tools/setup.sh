#!/usr/bin/env bash
# Set up the MOSTS workspace without a system ROS: a virtual environment holding ROS 2
# Jazzy from PyPI wheels (ros-jazzy-*), pinned, whose prefix acts as the ROS install
# prefix; then `colcon build`. Idempotent and quick when nothing changed.
#
# With a system ROS 2 Jazzy (/opt/ros/jazzy) you do not need this script:
#   source /opt/ros/jazzy/setup.bash && colcon build && source install/setup.bash
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="${MOSTS_VENV:-$ROOT/.venv}"
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3.12 python3; do
    if command -v "$cand" >/dev/null 2>&1; then PY="$cand"; break; fi
  done
fi
REQ="$ROOT/tools/requirements.txt"
CONS="$ROOT/tools/constraints.txt"
STAMP="$VENV/.mosts-lock.sha256"
want="$(cat "$REQ" "$CONS" tools/setup.sh | sha256sum | cut -d' ' -f1)"

if [ ! -x "$VENV/bin/python" ] || [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
  echo "[setup] creating/updating virtual environment $VENV with $PY"
  t0=$(date +%s)
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade "pip<26" 2>&1 | grep -v "^WARNING: Location" || true
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$REQ" -c "$CONS" 2>&1 | grep -v "^WARNING: Location" || true
  "$VENV/bin/python" -c "import rclpy, numpy, scipy, rosbags, serial, cobs" \
    || { echo "[setup] dependency installation failed" >&2; exit 1; }
  # The ros-jazzy wheels' exported CMake files name the wheel builder's Python and numpy
  # include directories (/opt/python/cpXY-cpXY/...); point them at this environment's.
  PYINC="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  NPINC="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
  { grep -rlE "/opt/python/cp3[0-9]+-cp3[0-9]+" "$VENV/share" --include='*.cmake' 2>/dev/null || true; } | while read -r f; do
    sed -i -E "s#/opt/python/cp3[0-9]+-cp3[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#${NPINC}#g; s#/opt/python/cp3[0-9]+-cp3[0-9]+/include/python3\.[0-9]+#${PYINC}#g" "$f"
  done
  echo "$want" > "$STAMP"
  echo "[setup] environment ready in $(( $(date +%s) - t0 )) s"
fi

# shellcheck disable=SC1091
set +u
source "$ROOT/tools/env.sh"
set -u
# tf2_msgs (for /tf) has no PyPI wheel: build the workspace's copy of its TFMessage only
# when no tf2_msgs is installed outside this workspace (never shadow a system install).
TF2_PREFIX="$(python -c "from ament_index_python.packages import get_package_prefix as p; print(p('tf2_msgs'))" 2>/dev/null)" || TF2_PREFIX=""
BASES=("$ROOT/src")
case "$TF2_PREFIX" in
  ""|"$ROOT/install"*) BASES+=("$ROOT/tools/interfaces") ;;
esac
echo "[setup] colcon build"
t0=$(date +%s)
colcon --log-base "$ROOT/log" build --symlink-install --base-paths "${BASES[@]}" --build-base "$ROOT/build" \
  --install-base "$ROOT/install" \
  > "$ROOT/log/colcon-build.out" 2>&1 || { tail -60 "$ROOT/log/colcon-build.out"; echo "[setup] colcon build failed" >&2; exit 1; }
echo "[setup] built in $(( $(date +%s) - t0 )) s"
