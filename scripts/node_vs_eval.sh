#!/usr/bin/env bash
# Does the node learn online as propeml_eval --online says it would? Trains the models on the bundled mine mission
# (propeml_eval --save-models), scores them online on the urban mission
# offline (propeml_eval --online), then plays the urban mission's bag
# (mission_to_bag) into propeml_node from the same models at each RATE and
# prints, per model, the whole-run online MAE of both (all samples) and the
# difference, with the sample counts.
#   scripts/node_vs_eval.sh [RATE ...]        (default: 2)
# Environment: PROPEML_BUILD_DIR (build-release/), PROPEML_NO_BUILD=1 (use
# it as it is), PROPEML_ROS_PORT (11631). Writes into BUILD_DIR/node_vs_eval/.
# Takes ~1 min for the models, then ~300 / RATE + 30 s per rate (after the build).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/roscore.sh
source "$root/scripts/lib/roscore.sh"
build=${PROPEML_BUILD_DIR:-$root/build-release}
out="$build/node_vs_eval"
port=${PROPEML_ROS_PORT:-11631}
rates=("$@")
[ ${#rates[@]} -gt 0 ] || rates=(2)
mkdir -p "$out"
"$root/scripts/build.sh" "$build"
bin="$build/devel/lib/propeml"
mine="$root/data/missions/mine_seed1"
urban="$root/data/missions/urban_seed1"
rm -rf "$out/models"
echo "node_vs_eval: training on $(basename "$mine"), scoring online on $(basename "$urban") (propeml_eval)"
"$bin/propeml_eval" --train "$mine" --eval "$urban" --online --json "$out/eval.json" --save-models "$out/models" \
  >"$out/eval.txt" 2>&1 || { cat "$out/eval.txt"; exit 1; }
"$bin/mission_to_bag" "$urban" "$out/urban.bag" --params "$out/urban_robots.yaml" >"$out/mission_to_bag.log"
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
trap roscore_stop EXIT
for rate in "${rates[@]}"; do
  node_out="$out/node_rate$rate"
  rm -rf "$node_out" && mkdir -p "$node_out"
  export ROS_HOME="$node_out/ros_home"
  echo "node_vs_eval: the bag at ${rate}x into propeml_node (~$((300 / rate + 30)) s; log: $node_out/node.log)"
  roscore_start "$port" "$node_out/roscore.log"
  roslaunch propeml demo.launch bag:="$out/urban.bag" robots_config:="$out/urban_robots.yaml" \
    models_directory:="$out/models" out_dir:="$node_out" rate:="$rate" >"$node_out/node.log" 2>&1 || true
  roscore_stop
done
/usr/bin/python3 - "$out" "${rates[@]}" <<'PY'
import json, re, sys
out, rates = sys.argv[1], sys.argv[2:]
j = json.load(open(out + "/eval.json"))
ev = next(r["models"] for r in j["results"] if r["mission"] == "urban_seed1" and r["mode"] == "online")
node = {}
for rate in rates:
    log = re.sub(r"\x1b\[[0-9;]*m", "", open("%s/node_rate%s/node.log" % (out, rate), errors="replace").read())
    m = re.findall(r"online MAE over the whole run, every model \[dB, all samples\]:(.*)", log)
    if not m:
        sys.exit("rate %s: the node logged no whole-run scores (see %s/node_rate%s/node.log)" % (rate, out, rate))
    counts = re.search(r"\(samples: (\d+) measured, (\d+) augmented\)", m[-1])
    node[rate] = ({k: float(v) for k, v in re.findall(r"(\w+)=([-0-9.]+)", m[-1])},
                  (int(counts.group(1)), int(counts.group(2))) if counts else (0, 0))
n_meas = ev["nn_all"]["n_measured"]
n_all = ev["nn_all"]["n"]
head = "| model | propeml_eval --online | " + " | ".join("node %sx (diff)" % r for r in rates) + " |"
print(head)
print("|---" * (2 + len(rates)) + "|")
for name in ev:
    cells = ["%.2f" % ev[name]["mae_db"]]
    for r in rates:
        v = node[r][0].get(name)
        cells.append("%.2f (%+.2f)" % (v, v - ev[name]["mae_db"]) if v is not None else "-")
    print("| %s | %s |" % (name, " | ".join(cells)))
print("| samples (measured + augmented) | %d + %d | %s |" % (
    n_meas, n_all - n_meas, " | ".join("%d + %d" % node[r][1] for r in rates)))
PY
