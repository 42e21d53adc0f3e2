#!/usr/bin/env bash
# Load test of propeml_node: 3 robots x 10 Hz x ~32k-point scans (tf robots,
# clouds in robotK/lidar), RSS reports, predict_rss calls while the scans
# stream in. Starts its OWN roscore on a private port (never 11311), the node
# with config/propeml.yaml + test/load/load_test_robots.yaml, runs
# propeml_load_test, prints its figures and stops everything it started.
#
#   scripts/load_test.sh [--one-ray-per-end-voxel] [--resolution M] [--duration S]
#                      [--port P] [-- LOAD_TEST_ARGS...]
#
#   --one-ray-per-end-voxel  map/one_ray_per_end_voxel true (default: false, as config/propeml.yaml)
#   --resolution M           map/resolution_m (default 0.5)
#   --duration S             publishing time [s] (default 60)
#   --port P                 the private roscore's port (default 11411)
#   -- ARGS                  passed to propeml_load_test (e.g. --world mine --predict-hz 0;
#                            see propeml_load_test --help)
#
# Environment: PROPEML_BUILD_DIR (the build folder, default build/load; only
# propeml_node and propeml_load_test are built, by scripts/build.sh),
# PROPEML_NO_BUILD=1 (use it as it is).
# Takes the build, then --duration plus ~20 s; prints the figures at the end.
# Logs: $ROS_HOME (default /tmp/ros_load): roscore.log, propeml_node.log, ROS logs.
# The executables are run by path: rosrun ignores everything below <package>/build/.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

one_ray=false
resolution=0.5
duration=60
port=11411
build=${PROPEML_BUILD_DIR:-$root/build/load}
extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --one-ray-per-end-voxel) one_ray=true ;;
    --resolution) resolution=$2; shift ;;
    --duration) duration=$2; shift ;;
    --port) port=$2; shift ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,/^set -euo/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "load_test.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
# shellcheck source=lib/roscore.sh
source "$root/scripts/lib/roscore.sh"

# ---- build (only the two targets)
PROPEML_BUILD_TARGETS="propeml_node propeml_load_test" "$root/scripts/build.sh" "$build" \
  -DPROPEML_SIM_SMOKE_TEST=OFF -DPROPEML_BUILD_BENCH=OFF
node_exe=$build/devel/lib/propeml/propeml_node
test_exe=$build/devel/lib/propeml/propeml_load_test
for f in "$node_exe" "$test_exe" "$build/devel/setup.bash"; do
  [[ -e $f ]] || { echo "load_test.sh: $f is missing (build first)" >&2; exit 1; }
done

# ---- environment: the build's devel space, a private master, private logs
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
export ROS_HOME=${ROS_HOME:-/tmp/ros_load}
mkdir -p "$ROS_HOME"

node_pid=""
cleanup() {
  propeml_stop_group "$node_pid"
  node_pid=""
  roscore_stop
}
trap cleanup EXIT
trap 'exit 130' INT TERM

echo "== load_test.sh: resolution $resolution m, one_ray_per_end_voxel $one_ray, $duration s, master port $port"
echo "   before: $(uptime); compilers running: $(pgrep -c cc1plus || true)"
roscore_start "$port" "$ROS_HOME/roscore.log"

# ---- the node's parameters: the defaults file, the robots, the options
rosparam load "$root/config/propeml.yaml" /propeml
rosparam load "$root/test/load/load_test_robots.yaml" /propeml
# rosparam (PyYAML, YAML 1.1) reads an exponent without a sign (2.4e9) as a
# string, which the node refuses: re-set such a value as a float.
if [[ $(python3 -c "import yaml, sys; print(type(yaml.safe_load(open(sys.argv[1]))['features']['carrier_frequency_hz']).__name__)" \
        "$root/config/propeml.yaml") == str ]]; then
  carrier=$(rosparam get /propeml/features/carrier_frequency_hz)
  echo "   note: config/propeml.yaml's features/carrier_frequency_hz ($carrier) loads as a string with rosparam; set as a float"
  rosparam set /propeml/features/carrier_frequency_hz "$(python3 -c "import sys; print(float(sys.argv[1]))" "$carrier")"
fi
rosparam set /propeml/map/resolution_m "$resolution"
rosparam set /propeml/map/one_ray_per_end_voxel "$one_ray"
if awk -v r="$resolution" 'BEGIN { exit !(r > 1.0) }'; then
  rosparam set /propeml/signal_map/resolution_m "$resolution"  # must be >= map.resolution_m
fi

setsid "$node_exe" __name:=propeml >"$ROS_HOME/propeml_node.log" 2>&1 &
node_pid=$!

status=0
"$test_exe" --duration-s "$duration" --node /propeml --node-pid "$node_pid" "${extra[@]}" || status=$?
echo "   after: $(uptime); compilers running: $(pgrep -c cc1plus || true)"
if ! kill -0 "$node_pid" 2>/dev/null; then
  echo "load_test.sh: the node is not running any more; its log:" >&2
  tail -30 "$ROS_HOME/propeml_node.log" >&2
  status=1
fi
echo "   node warnings (last 5 of $(grep -c 'WARN\|ERROR' "$ROS_HOME/propeml_node.log" || true)):"
grep 'WARN\|ERROR' "$ROS_HOME/propeml_node.log" | tail -5 | cut -c1-240 || true
exit "$status"
