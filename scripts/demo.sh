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
# Takes ~10 min on a fresh clone of a 2-core machine (the build), then ~10 s
# of training and 300 s / PROPEML_DEMO_RATE of playback (~2.5 min at 2x).
# Environment: PROPEML_DEMO_RATE (playback rate, default 2), PROPEML_ROS_PORT
# (roscore port, default 11611), PROPEML_DEMO_GUI=true for rviz,
# PROPEML_BUILD_DIR (build-release/), PROPEML_NO_BUILD=1 (use it as it is).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/roscore.sh
source "$root/scripts/lib/roscore.sh"
out="$root/build/demo"
rate=${PROPEML_DEMO_RATE:-2}
port=${PROPEML_ROS_PORT:-11611}
gui=${PROPEML_DEMO_GUI:-false}
build=${PROPEML_BUILD_DIR:-$root/build-release}
mkdir -p "$out"
t0=$SECONDS
echo "== 0. building propeml (the core, the tools, propeml_node; scripts/build.sh, log: $build/build.log)"
"$root/scripts/build.sh" "$build"
bin="$build/devel/lib/propeml"

echo
echo "== 1. learning offline: train on the mine, score on the urban corridors (propeml_eval, ~10 s)"
rm -rf "$out/models" && mkdir -p "$out/models"
"$bin/propeml_eval" --train "$root/data/missions/mine_seed1" --eval "$root/data/missions/urban_seed1" \
  --online --json "$out/eval.json" --save-models "$out/models"
echo
echo "== 2. the urban mission as a rosbag (mission_to_bag)"
"$bin/mission_to_bag" "$root/data/missions/urban_seed1" "$out/urban.bag" --params "$out/urban_robots.yaml"
echo
echo "== 3. propeml_node on the bag at ${rate}x (its 300 s in ~$((300 / rate + 20)) s), starting from the mine's models"
rm -rf "$out/node" && mkdir -p "$out/node"
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
export ROS_HOME="$out/node/ros_home"
roscore_start "$port" "$out/node/roscore.log"
trap roscore_stop EXIT
start=$(date +%s)
# The node logs to the screen; the player ends the launch when the bag is done.
roslaunch propeml demo.launch bag:="$out/urban.bag" robots_config:="$out/urban_robots.yaml" \
  models_directory:="$out/models" out_dir:="$out/node" rate:="$rate" gui:="$gui" 2>&1 |
  tee "$out/node/node.log" | grep --line-buffered -E "propeml: (online MAE|update|base|relay|signal map top|models saved)" |
  sed -u 's/\x1b\[[0-9;]*m//g; s/^\[ *INFO\] \(\[[0-9.]*\(, [0-9.]*\)\?\]: \)\?//' || true
echo
echo "== summary (the node: $(( $(date +%s) - start )) s wall; the demo: $((SECONDS - t0)) s)"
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
