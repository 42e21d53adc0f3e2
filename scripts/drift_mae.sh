#!/usr/bin/env bash
# The online MAE of the node when the robots' SLAM drifts, on the bundled
# urban mission: trains the models on the mine mission (propeml_eval
# --save-models), then plays three bags of the urban mission into
# propeml_node from those models, each made by mission_to_bag --keyed (every
# scan a keyframe, the robots placed by their keyframes: pose_source
# keyframes) and differing only in the poses:
#   true       no drift (--drift-scale 0 --drift-yaw-walk-deg 0)
#   drifted    the default drift (io/drift.h: 1.5 % of the distance, a yaw
#              walk of 0.3 deg/sqrt(m), seed 1), no correction ever
#   corrected  the same drift, with the back end's corrections at the loop
#              closures and at each robot's last keyframe
# robot1 is out of range in [100, 160) s in all three (a late burst). Prints,
# per case, the whole-run online MAE of the default model (nn_all) and of
# simple_path_loss, with the sample counts and the node's refresh counters.
#   scripts/drift_mae.sh [RATE]        (default: 4)
# Environment: PROPEML_BUILD_DIR (build-release/), PROPEML_NO_BUILD=1 (use
# it as it is), PROPEML_ROS_PORT (11641), PROPEML_DRIFT_ARGS (more
# mission_to_bag arguments for drifted and corrected, e.g. "--drift-scale 0.05
# --drift-yaw-walk-deg 1"; then it writes into BUILD_DIR/drift_mae_custom/).
# Writes into BUILD_DIR/drift_mae/.
# Takes ~1 min for the models, then ~300 / RATE + 30 s per case.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/roscore.sh
source "$root/scripts/lib/roscore.sh"
build=${PROPEML_BUILD_DIR:-$root/build-release}
drift_args=${PROPEML_DRIFT_ARGS:-}
out="$build/drift_mae"
[ -z "$drift_args" ] || out="$build/drift_mae_custom"
port=${PROPEML_ROS_PORT:-11641}
rate=${1:-4}
mkdir -p "$out"
"$root/scripts/build.sh" "$build"
bin="$build/devel/lib/propeml"
mine="$root/data/missions/mine_seed1"
urban="$root/data/missions/urban_seed1"
if [ ! -d "$out/models" ]; then
  echo "drift_mae: training on $(basename "$mine") (propeml_eval --save-models)"
  "$bin/propeml_eval" --train "$mine" --eval "$urban" --save-models "$out/models" >"$out/eval.txt" 2>&1 ||
    { cat "$out/eval.txt"; exit 1; }
fi
declare -A flags=(
  [true]="--drift-scale 0 --drift-yaw-walk-deg 0 --no-corrections"
  [drifted]="--no-corrections $drift_args"
  [corrected]="$drift_args"
)
cases=(true drifted corrected)
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
trap roscore_stop EXIT
for c in "${cases[@]}"; do
  case_out="$out/$c"
  rm -rf "$case_out" && mkdir -p "$case_out"
  # shellcheck disable=SC2086
  "$bin/mission_to_bag" "$urban" "$case_out/urban.bag" --params "$case_out/robots.yaml" --keyed \
    --out-of-range robot1:100:160 ${flags[$c]} >"$case_out/mission_to_bag.log"
  export ROS_HOME="$case_out/ros_home"
  echo "drift_mae: $c: the bag at ${rate}x into propeml_node (~$((300 / rate + 30)) s; log: $case_out/node.log)"
  roscore_start "$port" "$case_out/roscore.log"
  roslaunch propeml demo.launch bag:="$case_out/urban.bag" robots_config:="$case_out/robots.yaml" \
    models_directory:="$out/models" out_dir:="$case_out" rate:="$rate" >"$case_out/node.log" 2>&1 || true
  roscore_stop
done
/usr/bin/python3 - "$out" "${cases[@]}" <<'PY'
import re, sys
out, cases = sys.argv[1], sys.argv[2:]
print("| poses | nn_all online MAE [dB] | simple_path_loss [dB] | samples (measured + augmented) | keyframes moved | samples re-placed / re-featurised |")
print("|---|---|---|---|---|---|")
for c in cases:
    log = re.sub(r"\x1b\[[0-9;]*m", "", open("%s/%s/node.log" % (out, c), errors="replace").read())
    m = re.findall(r"online MAE over the whole run, every model \[dB, all samples\]:(.*)", log)
    if not m:
        sys.exit("%s: the node logged no whole-run scores (see %s/%s/node.log)" % (c, out, c))
    scores = {k: float(v) for k, v in re.findall(r"(\w+)=([-0-9.]+)", m[-1])}
    counts = re.search(r"\(samples: (\d+) measured, (\d+) augmented\)", m[-1])
    moved = re.findall(r"pose-graph update of robot \w+: (\d+) keyframes moved", log)
    refresh = re.findall(r"samples followed the corrections: (\d+) re-placed, (\d+) re-featurised", log)
    re_placed = sum(int(a) for a, _ in refresh)
    re_feat = sum(int(b) for _, b in refresh)
    print("| %s | %.2f | %.2f | %s + %s | %d | %d / %d |" % (
        c, scores.get("nn_all", float("nan")), scores.get("simple_path_loss", float("nan")),
        counts.group(1) if counts else "?", counts.group(2) if counts else "?", sum(int(x) for x in moved),
        re_placed, re_feat))
PY
