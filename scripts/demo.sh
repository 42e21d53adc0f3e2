#!/usr/bin/env bash
# The README's main job, headless, end to end:
#  1. builds propeml (installing missing Debian packages);
#  2. trains the 11 models on the bundled mine mission (propeml_eval; also
#     prints how they transfer to the urban mission offline and online);
#  3. converts the bundled urban mission (a new environment) into a rosbag;
#  4. plays it into propeml_node (demo.launch, its own roscore), which starts
#     from the mine's models and learns online: prints the online MAE per
#     minute of mission time, and at the end writes the final signal-strength
#     map as a PNG top view (build/demo/node/signal_map.png) and the adapted
#     models.
# Environment: PROPEML_DEMO_RATE (playback rate, default 2), PROPEML_ROS_PORT
# (roscore port, default 11611), PROPEML_DEMO_GUI=true for rviz.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out="$root/build/demo"
rate=${PROPEML_DEMO_RATE:-2}
port=${PROPEML_ROS_PORT:-11611}
gui=${PROPEML_DEMO_GUI:-false}
mkdir -p "$out"
"$root/scripts/build.sh" "$root/build-release" >"$out/build.log" 2>&1 || {
  tail -50 "$out/build.log"; echo "build failed (log: build/demo/build.log)"; exit 1; }
bin="$root/build-release/devel/lib/propeml"

echo "== 1. learning offline: train on the mine, score on the urban corridors (propeml_eval)"
rm -rf "$out/models" && mkdir -p "$out/models"
"$bin/propeml_eval" --train "$root/data/missions/mine_seed1" --eval "$root/data/missions/urban_seed1" \
  --online --json "$out/eval.json" --save-models "$out/models"
echo
echo "== 2. the urban mission as a rosbag (mission_to_bag)"
"$bin/mission_to_bag" "$root/data/missions/urban_seed1" "$out/urban.bag" --params "$out/urban_robots.yaml"
echo
echo "== 3. propeml_node on the bag at ${rate}x, starting from the mine's models"
rm -rf "$out/node" && mkdir -p "$out/node"
set +u
# shellcheck disable=SC1091
source "$root/build-release/devel/setup.bash"
set -u
export ROS_MASTER_URI="http://localhost:$port" ROS_HOME="$out/node/ros_home"
if rosnode list >/dev/null 2>&1; then
  echo "a ROS master already runs on port $port: set PROPEML_ROS_PORT to a free port"; exit 1
fi
roscore -p "$port" >"$out/node/roscore.log" 2>&1 &
core_pid=$!
trap 'kill $core_pid 2>/dev/null; wait $core_pid 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do rosnode list >/dev/null 2>&1 && break; sleep 0.2; done
start=$(date +%s)
# The node logs to the screen; the player ends the launch when the bag is done.
roslaunch propeml demo.launch bag:="$out/urban.bag" robots_config:="$out/urban_robots.yaml" \
  models_directory:="$out/models" out_dir:="$out/node" rate:="$rate" gui:="$gui" 2>&1 |
  tee "$out/node/node.log" | grep --line-buffered -E "propeml: (online MAE|update|base|relay|signal map top|models saved)" |
  sed -u 's/\x1b\[[0-9;]*m//g; s/^\[ *INFO\] \(\[[0-9.]*\(, [0-9.]*\)\?\]: \)\?//' || true
echo
echo "== summary ($(( $(date +%s) - start )) s wall)"
grep -h "online MAE minute" "$out/node/node.log" | sed 's/\x1b\[[0-9;]*m//g; s/.*propeml: //' || true
grep -h -E "online MAE over the whole run|last signal map|scans integrated" "$out/node/node.log" |
  sed 's/\x1b\[[0-9;]*m//g; s/.*propeml: //' || true
if [ -s "$out/node/signal_map.png" ]; then
  echo "final signal-strength map (top view): $out/node/signal_map.png"
  echo "its cells (CSV):                       $out/node/signal_map.csv"
  echo "models after online learning:          $out/node/models_adapted/"
else
  echo "the node wrote no signal map PNG (see $out/node/node.log)"; exit 1
fi
