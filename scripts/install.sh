#!/usr/bin/env bash
# Install everything viscover needs into ./.venv (Debian 12, Python 3.11): the Debian package
# open3d needs, the pinned Python packages and ROS 2 wheels, the viscover_interfaces messages
# (built with the wheels' CMake), and viscover itself (editable). Safe to run again: it only
# does what is missing or out of date.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=$ROOT/.venv
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo '[install] Debian package libusb-1.0-0 (open3d needs libusb-1.0.so.0)'
  SUDO=''; [ "$(id -u)" = 0 ] || SUDO=sudo
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "[install] virtual environment $VENV"
  "$PY" -m venv "$VENV"
fi
stamp=$VENV/.viscover-requirements
if [ ! -f "$stamp" ] || ! cmp -s requirements.txt "$stamp"; then
  echo '[install] Python packages and ROS 2 wheels (requirements.txt)'
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -r requirements.txt
  cp requirements.txt "$stamp"
fi

# build_interfaces NAME FOLDER: an interface package (rosidl) built with the wheels' CMake into
# the venv, again only when its sources changed (a stamp holds their checksum)
build_interfaces() {
  local name=$1 src=$2 stamp=$VENV/.viscover-$1 sum build
  sum=$(find "$src" -type f | sort | xargs cat | sha1sum | cut -d' ' -f1)
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$sum" ]; then
    return 0
  fi
  echo "[install] $name (rosidl, with the wheels)"
  build=$(mktemp -d)
  (
    export PATH=$VENV/bin:$PATH
    cmake -S "$src" -B "$build" -DCMAKE_PREFIX_PATH="$VENV" \
      -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$VENV/bin/python" \
      -DBUILD_TESTING=OFF >"$build/log" 2>&1 \
    && cmake --build "$build" -j2 >>"$build/log" 2>&1 \
    && cmake --install "$build" >>"$build/log" 2>&1
  ) || { tail -40 "$build/log"; rm -rf "$build"; echo "[install] building $name failed"; exit 1; }
  rm -rf "$build"
  echo "$sum" > "$stamp"
}

# tf2_msgs and nav2_msgs have no wheel: build viscover's fallback copies of their definitions
# (fallback_interfaces/, identical fields) only where no real package can be imported (a
# venv made on a ROS 2 machine with its packages visible uses the real ones)
for pkg in tf2_msgs nav2_msgs; do
  if [ -f "$VENV/.viscover-$pkg" ] || ! "$VENV/bin/python" -c "import $pkg" 2>/dev/null; then
    build_interfaces "$pkg" "fallback_interfaces/$pkg"
  fi
done
build_interfaces viscover_interfaces viscover_interfaces

if ! "$VENV/bin/python" -c 'import viscover_ros, sys; sys.exit(0)' 2>/dev/null \
   || [ ! -x "$VENV/bin/viscover" ]; then
  echo '[install] viscover (editable)'
  "$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
fi

if [ ! -f maps/piazza/points.npy ]; then
  "$VENV/bin/viscover" scene synth --out maps/piazza --seed 0 >/dev/null
fi
echo "[install] done: $VENV"
