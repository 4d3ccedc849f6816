#!/usr/bin/env bash
# Builds the ROS 2 message package tf2_msgs (ros/tf2_msgs: the messages of /tf and /tf_static) into a venv that
# holds ROS 2 Jazzy as PyPI wheels; no wheel of tf2_msgs exists on PyPI. The venv is the ROS prefix: the rosidl
# generators of the [ros] extra generate the C, C++ and Python code and the type supports from the .msg files, and
# the wheels' start-up hook puts <venv>/lib on LD_LIBRARY_PATH, where the libraries are installed.
#
# Usage: scripts/build-tf2-msgs.sh [VENV]   (default: .venv)
# Idempotent: does nothing when tf2_msgs loads in the venv and was built from the current sources (a stamp holds
# their checksum). Never fails the set-up: when the build cannot be done it prints a warning and exits 0, and the
# ROS bridge then runs without /tf and /tf_static. TF2_MSGS_STRICT=1 makes a failure exit 1.
set -uo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$(cd "${1:-$root/.venv}" 2>/dev/null && pwd) || venv=""
src="$root/ros/tf2_msgs"
strict=${TF2_MSGS_STRICT:-0}

warn() {
  echo "WARNING: tf2_msgs was not built: $*" >&2
  echo "WARNING: eventbot-ros will run without /tf and /tf_static (see docs/ros.md, 'TF')." >&2
  [ "$strict" = 1 ] && exit 1
  exit 0
}

[ -n "$venv" ] && [ -x "$venv/bin/python" ] || warn "no venv at ${1:-$root/.venv}"
py="$venv/bin/python"
stamp="$venv/share/tf2_msgs/eventbot-sources.sha256"
sources_sum=$(cd "$src" && cat package.xml CMakeLists.txt msg/*.msg | sha256sum | cut -d' ' -f1)

# loads the generated module and its type support (the C extension and the libraries it links)
loads() { "$py" -c "from tf2_msgs.msg import TFMessage; TFMessage.__class__.__import_type_support__()" 2>/dev/null; }

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$sources_sum" ] && loads; then
  exit 0
fi
"$py" -c "import rclpy, geometry_msgs.msg" 2>/dev/null || warn "the [ros] extra is not installed in $venv"
[ -f "$venv/share/ament_cmake/cmake/ament_cmakeConfig.cmake" ] \
  && [ -f "$venv/share/rosidl_default_generators/cmake/rosidl_default_generatorsConfig.cmake" ] \
  || warn "the build wheels of the [ros] extra (ament_cmake, rosidl_default_generators) are missing in $venv"

# cmake and a C/C++ compiler: Debian packages, installed when missing (needs root or sudo)
if ! command -v cmake >/dev/null || ! command -v cc >/dev/null || ! command -v c++ >/dev/null; then
  bash "$root/scripts/install-deb.sh" cmake g++ || warn "cmake and g++ are missing and could not be installed"
fi

build=$(mktemp -d "${TMPDIR:-/tmp}/tf2_msgs-build.XXXXXX")
log="$build/build.log"
echo "building tf2_msgs into $venv (about a minute; log: $log)"
start=$SECONDS
(
  # only the venv is the ROS prefix, whatever ROS installation the shell has sourced
  unset AMENT_PREFIX_PATH CMAKE_PREFIX_PATH COLCON_PREFIX_PATH
  cmake -S "$src" -B "$build/tree" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
    -DCMAKE_INSTALL_PREFIX="$venv" -DCMAKE_PREFIX_PATH="$venv" -DPython3_EXECUTABLE="$py" \
    && cmake --build "$build/tree" --parallel "$(nproc 2>/dev/null || echo 2)" \
    && cmake --install "$build/tree"
) >"$log" 2>&1 || {
  tail -n 25 "$log" >&2
  warn "the cmake build failed (full log: $log)"
}
loads || warn "tf2_msgs was installed into $venv but does not load (log: $log)"
echo "$sources_sum" >"$stamp"
rm -rf "$build"
echo "tf2_msgs built and installed into $venv in $((SECONDS - start)) s"
