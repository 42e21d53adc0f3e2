#!/usr/bin/env bash
# ctest ros.node_interface: writes a 30 s bag of the bundled urban mission
# and its robots yaml, then runs the rostest (its own roscore on a free port).
#   run.sh BUILD_DIR OUT_DIR
set -euo pipefail
build=$1
out=$2
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
mkdir -p "$out"
# catkin's setup scripts read unset variables
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
export ROS_HOME="$out/ros_home"
"$build/devel/lib/propeml/mission_to_bag" "$root/data/missions/urban_seed1" "$out/urban30.bag" \
  --duration-s 30 --params "$out/urban30_robots.yaml" > "$out/mission_to_bag.log"
# rostest starts its own master on a random port and writes a JUnit file.
rm -rf "$out/results"
rostest --text --results-filename node_interface.xml --results-base-dir "$out/results" \
  "$root/test/ros/rostest/node_interface.test" \
  bag:="$out/urban30.bag" robots_config:="$out/urban30_robots.yaml" \
  mission:="$root/data/missions/urban_seed1" window_s:=30
# rostest's exit code and catkin_test_results ignore skipped tests (a failed
# fixture skips them all): every test must have run and passed. Every test:
# as many results as the source declares (a binary that dies early, or a
# test left out, leaves fewer).
expected=$(grep -cE '^TEST(_F)?\(' "$root/test/ros/rostest/test_node_interface.cpp")
/usr/bin/python3 - "$out/results" "$expected" <<'PY'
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
print(f"rostest node_interface: {total} of {expected} tests ran, {bad} failed/skipped")
sys.exit(1 if bad or total != expected else 0)
PY
