#!/usr/bin/env bash
# ctest ros.node_interface, ros.bad_messages, ros.time_jump, ros.online_scores: writes a
# 30 s bag (online_scores: 40 s) of the bundled urban mission and its robots yaml, then
# runs the rostest NAME.test (test_NAME.cpp; its own roscore on a free port).
#   run.sh BUILD_DIR OUT_DIR [NAME]   (NAME: node_interface, the default, bad_messages, time_jump, keyed_scans,
#                                      pose_graph or online_scores)
set -euo pipefail
build=$1
out=$2
name=${3:-node_interface}
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
mkdir -p "$out"
# catkin's setup scripts read unset variables
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
export ROS_HOME="$out/ros_home"
window=30
extra=()
if [ "$name" = online_scores ]; then
  window=40  # four online updates of 10 s
  extra=(mine:="$root/data/missions/mine_seed1")
fi
bag=$out/urban$window.bag
"$build/devel/lib/propeml/mission_to_bag" "$root/data/missions/urban_seed1" "$bag" \
  --duration-s $window --params "$out/urban${window}_robots.yaml" > "$out/mission_to_bag.log"
robots=$out/urban${window}_robots.yaml
if [ "$name" = bad_messages ] || [ "$name" = time_jump ]; then
  # two more robots, placed by a PoseStamped and an Odometry topic (the bad poses go there)
  robots=$out/urban30_robots_bad_messages.yaml
  /usr/bin/python3 - "$out/urban30_robots.yaml" "$robots" <<'PY'
import sys, yaml
p = yaml.safe_load(open(sys.argv[1]))
p["robots"] += [{"id": "posebot", "pose_source": "pose"}, {"id": "odombot", "pose_source": "odometry"}]
yaml.safe_dump(p, open(sys.argv[2], "w"))
PY
fi
# rostest starts its own master on a random port and writes a JUnit file.
rm -rf "$out/results"
rostest --text --results-filename "$name.xml" --results-base-dir "$out/results" \
  "$root/test/ros/rostest/$name.test" \
  bag:="$bag" robots_config:="$robots" \
  mission:="$root/data/missions/urban_seed1" window_s:=$window "${extra[@]}"
# rostest's exit code and catkin_test_results ignore skipped tests (a failed
# fixture skips them all): every test must have run and passed. Every test:
# as many results as the source declares (a binary that dies early, or a
# test left out, leaves fewer).
expected=$(grep -cE '^TEST(_F)?\(' "$root/test/ros/rostest/test_$name.cpp")
/usr/bin/python3 - "$out/results" "$expected" "$name" <<'PY'
import sys, glob, xml.etree.ElementTree as ET
files = glob.glob(sys.argv[1] + "/**/*.xml", recursive=True)
expected = int(sys.argv[2])
total = bad = 0
for f in files:
    for case in ET.parse(f).getroot().iter("testcase"):
        total += 1
        if case.get("result", "completed") != "completed":
            bad += 1
            print(f"{case.get('name')}: result {case.get('result')}")
        for tag in ("failure", "error", "skipped"):
            for e in case.findall(tag):
                bad += 1
                print(f"{case.get('name')}: {tag}: {(e.get('message') or '').strip()}")
print(f"rostest {sys.argv[3]}: {total} of {expected} tests ran, {bad} failed/skipped")
sys.exit(1 if bad or total != expected else 0)
PY
