#!/usr/bin/env bash
# Installs every Debian bookworm package propeml needs (build, ROS 1, tests,
# benchmarks, demo). Idempotent: packages already installed are skipped, and
# nothing is downloaded when everything is present.
#
#   scripts/install_deps.sh            # everything
#   PROPEML_DEPS_QUIET=1 scripts/...   # less output
set -euo pipefail

PKGS=(
  # toolchain
  build-essential cmake git pkg-config
  # catkin + ROS 1 core from Debian (ROS_DISTRO=Debian, no /opt/ros)
  catkin python3-catkin-pkg python3-empy ros-cmake-modules ros-environment
  ros-message-generation ros-message-runtime
  libroscpp-dev rosbash python3-roslaunch python3-rosmaster python3-rostest
  python3-rosservice python3-rostopic python3-rosnode python3-rosparam
  python3-rosbag librosbag-dev
  libstd-msgs-dev libgeometry-msgs-dev libsensor-msgs-dev
  libvisualization-msgs-dev libnav-msgs-dev libstd-srvs-dev
  ros-std-msgs ros-geometry-msgs ros-sensor-msgs ros-visualization-msgs
  ros-nav-msgs ros-std-srvs ros-tf2-msgs
  python3-std-msgs python3-geometry-msgs python3-sensor-msgs
  python3-visualization-msgs python3-nav-msgs python3-tf2-msgs python3-std-srvs
  libtf2-dev libtf2-ros-dev libtf2-eigen-dev libtf2-geometry-msgs-dev
  libtf2-msgs-dev libpcl-conversions-dev
  libdiagnostic-updater-dev libdiagnostic-msgs-dev ros-diagnostic-msgs python3-diagnostic-msgs
  # core library dependencies
  libeigen3-dev liboctomap-dev libpcl-dev libceres-dev
  # the top view's drawing (Cairo) and its text's font
  libcairo2-dev fonts-dejavu-core zlib1g-dev
  # command-line tools' argument parsing and JSON
  libcli11-dev nlohmann-json3-dev
  # tests and benchmarks
  libgtest-dev googletest libbenchmark-dev
  # fuzz targets (test/fuzz: clang + libFuzzer, yaml text of the parameter target)
  clang libclang-rt-14-dev libyaml-cpp-dev
  # visualisation (rviz under Xvfb, screenshots)
  rviz xvfb xauth imagemagick
  # mission simulator (scripts/sim): Dr.Jit CPU backend (LLVM 15 crashes it), venv
  libllvm19 python3-venv
  # the soak script's memory plot (scripts/soak.sh)
  gnuplot-nox
)

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#PKGS[@]} Debian packages already installed"
  exit 0
fi

echo "install_deps: installing ${#missing[@]} missing package(s): ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install_deps: done"
