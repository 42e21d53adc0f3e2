#!/usr/bin/env bash
# Configures and builds propeml (Release) in a build folder, after installing
# any missing Debian package.
#   scripts/build.sh [BUILD_DIR] [extra cmake arguments...]
# BUILD_DIR: default $PROPEML_BUILD_DIR, else build-release/. rosrun ignores
# executables below <package>/build/, so the Release build (the one to
# rosrun) must not live there; the sanitizer builds of scripts/test.sh do
# (build/asan, build/tsan).
# Environment (every script that builds goes through here):
#   PROPEML_BUILD_DIR=DIR     the build folder when none is given
#   PROPEML_BUILD_TARGETS=".." only these targets (default: all)
#   PROPEML_NO_BUILD=1        build nothing: use BUILD_DIR as it is (it must
#                             hold a configured build)
# Prints what it builds and how long that takes, then the build's progress
# (cmake's "[ NN%]" line every 10 % or 30 s) and the time it took; the whole
# output is in BUILD_DIR/build.log (its tail is printed on a failure).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:-${PROPEML_BUILD_DIR:-$root/build-release}}
shift || true
if [[ ${PROPEML_NO_BUILD:-0} == 1 ]]; then
  [[ -f $build/CMakeCache.txt ]] || { echo "build.sh: PROPEML_NO_BUILD=1 but $build holds no build" >&2; exit 1; }
  echo "build.sh: PROPEML_NO_BUILD=1: using $build as it is"
  exit 0
fi
PROPEML_DEPS_QUIET=1 "$root/scripts/install_deps.sh"
mkdir -p "$build"
log=$build/build.log
what=${PROPEML_BUILD_TARGETS:-everything (core, tools, node, tests, benchmarks)}
if [[ -f $build/CMakeCache.txt ]]; then
  echo "build.sh: building $what in $build (incremental: seconds to minutes)"
else
  echo "build.sh: building $what in $build: a first build, ~10 min on 2 cores for everything" \
    "(ccache makes a rebuild faster)"
fi
start=$SECONDS
# A folder configured with another C++ compiler than the one asked for: cmake
# would wipe its cache itself and re-run with the compiler alone, losing the
# other -D options (the python below among them, and the configure fails).
# Start that folder's configuration afresh instead.
for arg in "$@"; do
  [[ $arg == -DCMAKE_CXX_COMPILER=* && -f $build/CMakeCache.txt ]] || continue
  want=$(command -v "${arg#*=}" || echo "${arg#*=}")
  have=$(sed -n 's/^CMAKE_CXX_COMPILER:[A-Z]*=//p' "$build/CMakeCache.txt")
  # (a cache made with -DCMAKE_CXX_COMPILER=clang++ holds the bare name: resolve it on PATH as `want` is)
  [[ -n $have && $have != /* ]] && have=$(command -v "$have" || echo "$have")
  if [[ -n $have && $(readlink -f "$have") != $(readlink -f "$want") ]]; then
    echo "build.sh: $build was configured with $have, not ${arg#*=}: configuring it afresh"
    rm -rf "$build/CMakeCache.txt" "$build/CMakeFiles"
  fi
done
# Debian's ROS (ROS_DISTRO=Debian); catkin_pkg lives in Debian's python3, not pyenv's.
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release \
  -DPYTHON_EXECUTABLE=/usr/bin/python3 -DPython3_EXECUTABLE=/usr/bin/python3 "$@" >"$log" 2>&1 || {
  tail -n 40 "$log"; echo "build.sh: configure failed (log: $log)"; exit 1; }
# cmake's output to the log; its "[ NN%]" lines on the screen every 10 % or 30 s
progress() {
  local line pct last_pct=-10 last_t=$SECONDS
  while IFS= read -r line; do
    printf '%s\n' "$line" >>"$log"
    [[ $line =~ ^\[\ *([0-9]+)%\] ]] || continue
    pct=${BASH_REMATCH[1]}
    if ((pct >= last_pct + 10 || SECONDS - last_t >= 30)); then
      echo "build.sh: [$(printf '%3d' "$pct")%] $((SECONDS - start)) s: ${line#*] }"
      last_pct=$pct
      last_t=$SECONDS
    fi
  done
}
# shellcheck disable=SC2086
if ! cmake --build "$build" -j"$(nproc)" ${PROPEML_BUILD_TARGETS:+--target $PROPEML_BUILD_TARGETS} 2>&1 | progress; then
  tail -n 50 "$log"
  echo "build.sh: build failed after $((SECONDS - start)) s (log: $log)"
  exit 1
fi
echo "build.sh: built in $((SECONDS - start)) s"
