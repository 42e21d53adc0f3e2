#!/usr/bin/env bash
# The long run (not in CI): the bundled urban mission as a bag,
# looped into propeml_node for an hour at a high rate. Every time the bag
# starts again ROS time jumps back, which the node must notice (time_jumps).
# Every minute the script samples the node's memory (VmRSS) and CPU time
# from /proc and its counters from ~status; at the end it writes
#   build/soak/soak.csv   one row per minute
#   build/soak/soak.png   memory and map size over the run (gnuplot)
# and prints a summary: memory at the start / after the map stopped growing
# / at the end, its growth over the second half, scans dropped per cause,
# time jumps, and the node's ERROR lines.
#
#   scripts/soak.sh                         # 60 min at 8x (the figures of docs/reference.md)
#   PROPEML_SOAK_MINUTES=5 scripts/soak.sh  # a quick look
# Environment: PROPEML_SOAK_MINUTES (60), PROPEML_SOAK_RATE (8),
# PROPEML_SOAK_MISSION (data/missions/urban_seed1), PROPEML_SOAK_CONFIG
# (config/propeml.yaml),
# PROPEML_ROS_PORT (11621), PROPEML_SOAK_OUT (build/soak),
# PROPEML_BUILD_DIR (the build folder, default build-release),
# PROPEML_NO_BUILD=1 (use it as it is).
# Prints a line a minute (memory, map size, scans) while it runs. Also
# records every ~status message (build/soak/status.csv, `rostopic echo -p`):
# the summary gives the longest time between two signal-map refreshes and
# the longest refresh, in ROS time.
# The paper-scale mission (scripts/scale_mission.sh): PROPEML_SOAK_RATE=1
# PROPEML_SOAK_MINUTES=80 PROPEML_SOAK_MISSION=<its directory>.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/roscore.sh
source "$root/scripts/lib/roscore.sh"
minutes=${PROPEML_SOAK_MINUTES:-60}
rate=${PROPEML_SOAK_RATE:-8}
mission=${PROPEML_SOAK_MISSION:-$root/data/missions/urban_seed1}
config=${PROPEML_SOAK_CONFIG:-$root/config/propeml.yaml}
port=${PROPEML_ROS_PORT:-11621}
out=${PROPEML_SOAK_OUT:-$root/build/soak}
build=${PROPEML_BUILD_DIR:-$root/build-release}
mkdir -p "$out"
echo "soak: $minutes min of the bag at ${rate}x into propeml_node (out: $out)"
"$root/scripts/build.sh" "$build"
bin="$build/devel/lib/propeml"

"$bin/mission_to_bag" "$mission" "$out/mission.bag" --params "$out/mission_robots.yaml" \
  >"$out/mission_to_bag.log"
# The node waits transform_timeout_s of ROS time for a cloud's transform: at
# 8x that is 1/8 of it in wall time (0.5 s -> 62 ms), too short for a busy
# machine. The same wall time as at 1x:
timeout_s=$(/usr/bin/python3 -c "print(min(10.0, 0.5 * float('$rate')))")
printf '\n# scripts/soak.sh: the 0.5 s default in wall time at %sx\ntransform_timeout_s: %s\n' "$rate" "$timeout_s" \
  >>"$out/mission_robots.yaml"
set +u
# shellcheck disable=SC1091
source "$build/devel/setup.bash"
set -u
export ROS_HOME="$out/ros_home"
rm -rf "$ROS_HOME"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  roscore_stop
}
trap cleanup EXIT
trap 'exit 130' INT TERM
roscore_start "$port" "$out/roscore.log"
rosparam set /use_sim_time true
roslaunch propeml propeml.launch config:="$config" robots_config:="$out/mission_robots.yaml" output:=screen >"$out/node.log" 2>&1 &
pids=("$!" "${pids[@]}")
node_pid=""
for _ in $(seq 1 300); do
  node_pid=$(pgrep -f "$bin/propeml_node" | head -1 || true)
  [ -n "$node_pid" ] && rosservice list 2>/dev/null | grep -q /propeml/predict_rss && break
  sleep 0.2
done
[ -n "$node_pid" ] || { echo "propeml_node did not start (log: $out/node.log)"; exit 1; }
rostopic echo -p /propeml/status >"$out/status.csv" 2>"$out/status.log" &
pids=("$!" "${pids[@]}")
rosbag play --loop --clock --quiet --rate "$rate" "$out/mission.bag" >"$out/player.log" 2>&1 &
pids=("$!" "${pids[@]}")
hz=$(getconf CLK_TCK)
fields="scans_received scans_integrated scans_dropped_no_transform scans_dropped_queue_full scans_dropped_bad time_jumps map_known_voxels updates signal_map_refreshes integration_lag_max_s rss_received scans_dropped_bad_stamp signal_map_compute_s signal_map_cells signal_map_radios signal_map_links signal_map_links_reused signal_map_predictions_reused signal_map_blocks_changed signal_map_means_reused signal_map_novelties_reused signal_map_novelties_updated signal_map_sub_blocks_changed"
echo "minute,wall_s,rss_mb,hwm_mb,cpu_s,${fields// /,}" >"$out/soak.csv"
start=$(date +%s)
echo "soak: $minutes min, bag looped at ${rate}x, node pid $node_pid; rows in $out/soak.csv"
for m in $(seq 0 "$minutes"); do
  # the sample of minute m is taken m minutes after the start
  while [ $(( $(date +%s) - start )) -lt $(( m * 60 )) ]; do sleep 1; done
  kill -0 "$node_pid" 2>/dev/null || { echo "soak: the node died at minute $m (log: $out/node.log)"; exit 1; }
  rss_kb=$(awk '/^VmRSS:/ {print $2}' "/proc/$node_pid/status")
  hwm_kb=$(awk '/^VmHWM:/ {print $2}' "/proc/$node_pid/status")
  cpu_ticks=$(awk '{print $14 + $15}' "/proc/$node_pid/stat")
  status=$(timeout 20 rostopic echo -n 1 /propeml/status 2>/dev/null || true)
  row="$m,$(( $(date +%s) - start )),$(( rss_kb / 1024 )),$(( hwm_kb / 1024 )),$(( cpu_ticks / hz ))"
  for f in $fields; do
    v=$(awk -v k="$f:" '$1 == k {print $2; exit}' <<<"$status")
    row="$row,${v:-}"
  done
  echo "$row" >>"$out/soak.csv"
  echo "soak: $row"
done

# Plot: memory (left axis) and known voxels (right axis) per minute.
gnuplot <<GP
set terminal pngcairo size 900,500 font "DejaVu Sans,10" noenhanced
set output "$out/soak.png"
set datafile separator ","
set title "propeml_node: $(basename "$mission") looped at ${rate}x for $minutes min"
set xlabel "wall time [min]"
set ylabel "resident memory [MB]"
set y2label "known voxels [millions]"
set ytics nomirror
set y2tics
set yrange [0:*]
set y2range [0:*]
set key bottom right
set grid
plot "$out/soak.csv" every ::1 using 1:3 with linespoints title "VmRSS [MB]", \
     "" every ::1 using 1:(\$12/1e6) axes x1y2 with lines title "known voxels"
GP

/usr/bin/python3 - "$out/soak.csv" "$out/node.log" "$out/status.csv" <<'PY'
import csv, sys, re
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["scans_received"]]
if len(rows) < 2:
    sys.exit("soak: too few samples with a status")
def f(r, k): return float(r[k])
voxels = [f(r, "map_known_voxels") for r in rows]
# the map stops growing: the first sample whose known voxels are >= 99 % of the last
grown = next(i for i, v in enumerate(voxels) if v >= 0.99 * voxels[-1])
half = rows[len(rows) // 2]
last = rows[-1]
mins = f(last, "minute") - f(half, "minute")
growth = (f(last, "rss_mb") - f(half, "rss_mb")) / mins * 60 if mins > 0 else float("nan")
log = open(sys.argv[2], errors="replace").read()
errors = [l for l in log.splitlines() if "[ERROR]" in l]
print(f"soak summary over {last['minute']} min ({last['wall_s']} s wall):")
print(f"  memory: {rows[0]['rss_mb']} MB at minute {rows[0]['minute']}, {rows[grown]['rss_mb']} MB when the map "
      f"stopped growing (minute {rows[grown]['minute']}), {last['rss_mb']} MB at the end, peak {last['hwm_mb']} MB")
print(f"  memory growth over the second half: {growth:+.1f} MB per hour")
print(f"  map: {voxels[-1]:.0f} known voxels; scans received {last['scans_received']}, integrated {last['scans_integrated']}")
bad_stamp = int(last.get("scans_dropped_bad_stamp") or 0)
dropped = bad_stamp + sum(int(last[k]) for k in ("scans_dropped_no_transform", "scans_dropped_queue_full", "scans_dropped_bad"))
cleared = int(last["scans_received"]) - int(last["scans_integrated"]) - dropped
print(f"  dropped: no transform {last['scans_dropped_no_transform']}, queue full {last['scans_dropped_queue_full']}, "
      f"bad {last['scans_dropped_bad']}, stamped ahead of ROS time (a loop's last cloud after the jump) {bad_stamp}; "
      f"queued at a time jump or in flight at the end: {cleared}; "
      f"max integration lag {float(last['integration_lag_max_s']):.2f} s (ROS time)")
print(f"  time jumps (bag loops): {last['time_jumps']}; learning updates {last['updates']}; "
      f"signal-map refreshes {last['signal_map_refreshes']}; node CPU {last['cpu_s']} s")
# the refreshes from every ~status message: the longest gap between two
# (a time jump of a bag loop starts the count of gaps again)
try:
    st = list(csv.DictReader(open(sys.argv[3])))
except OSError:
    st = []
gap, longest, prev_t, prev_n = 0.0, 0.0, None, None
links = reused = predicted_reused = means_reused = novelty_reused = 0  # summed over the refreshes seen (one ~status message each)
for r in st:
    try:
        t, n = float(r["%time"]) * 1e-9, int(r["field.signal_map_refreshes"])
        longest = max(longest, float(r["field.signal_map_compute_s"]))
    except (KeyError, ValueError):
        continue
    if prev_t is not None and t < prev_t:  # ROS time went back
        prev_t, prev_n = None, None
    if prev_n is None or n != prev_n:
        if prev_n is not None and n > prev_n > 0:  # (not the wait for the first refresh)
            gap = max(gap, t - last_change)
        last_change = t
        try:
            links += int(r["field.signal_map_links"])
            reused += int(r["field.signal_map_links_reused"])
            predicted_reused += int(r["field.signal_map_predictions_reused"])
            means_reused += int(r.get("field.signal_map_means_reused", 0) or 0)
            novelty_reused += int(r.get("field.signal_map_novelties_reused", 0) or 0) + \
                int(r.get("field.signal_map_novelties_updated", 0) or 0)
        except (KeyError, ValueError):
            pass
    prev_t, prev_n = t, n
if st:
    print(f"  signal map: longest time between two refreshes {gap:.1f} s, longest refresh {longest:.2f} s "
          f"(ROS time, from {len(st)} ~status messages; the first refresh after the start not counted)")
    if links:
        print(f"  signal map: of the links of the refreshes seen, {100.0 * reused / links:.1f} % took their features "
              f"over from the refresh before, {100.0 * predicted_reused / links:.1f} % their prediction too; "
              f"of the others predicted anew, {100.0 * means_reused / links:.1f} % of all links their mean, "
              f"{100.0 * novelty_reused / links:.1f} % their novelty term or search")
print(f"  node ERROR lines: {len(errors)}")
for l in errors[:5]:
    print("    " + re.sub(r"\x1b\[[0-9;]*m", "", l))
PY
echo "plot: $out/soak.png"
