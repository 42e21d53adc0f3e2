#!/usr/bin/env bash
# Configures and builds propeml (Release) in a build folder, after installing
# any missing Debian package.
#   scripts/build.sh [BUILD_DIR] [extra cmake arguments...]
# The default BUILD_DIR is build-release/: rosrun ignores executables below
# <package>/build/, so the Release build (the one to rosrun) must not live
# there; the sanitizer builds of scripts/test.sh do (build/asan, build/tsan).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/install_deps.sh"
build=${1:-$root/build-release}
shift || true
# Debian's ROS (ROS_DISTRO=Debian); catkin_pkg lives in Debian's python3, not pyenv's.
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release \
  -DPYTHON_EXECUTABLE=/usr/bin/python3 -DPython3_EXECUTABLE=/usr/bin/python3 "$@"
# PROPEML_BUILD_TARGETS: only these targets (default: all)
# shellcheck disable=SC2086
cmake --build "$build" -j"$(nproc)" ${PROPEML_BUILD_TARGETS:+--target $PROPEML_BUILD_TARGETS}
