#!/usr/bin/env bash
# The load test's ceiling: scripts/load_test.sh on the
# long-range mine world (LiDAR rays up to 40 m, as the map's max_range_m) for
# each robots x rate of a grid, and a table of what the node kept up with.
# A cell "drops" when any scan was dropped (queue full, no transform, bad) or
# not accounted for at the end of the drain.
#
#   scripts/load_ceiling.sh [--robots "3 6"] [--rates "10 20"] [--duration S]
#                           [--resolution M] [--lock FILE] [-- LOAD_TEST_ARGS...]
#
#   --robots LIST     robot counts (default "3 6 9")
#   --rates LIST      scans per robot per second (default "10 20")
#   --duration S      publishing time of each cell [s] (default 30)
#   --resolution M    map/resolution_m (default 0.5)
#   --lock FILE       each cell runs under flock FILE (default /tmp/propeml-build.lock,
#                     so builds do not disturb it; "" for none)
#   -- ARGS           more propeml_load_test arguments (default world: --world mine
#                     --range-m 40 --beams 32 --azimuth 1024, ~30k points a scan)
# Writes each cell's output to $OUT/cell_R_HZ.log (OUT: PROPEML_CEILING_OUT,
# default build/load_ceiling) and the table to $OUT/ceiling.txt. PROPEML_COMMIT: the
# commit named in the table (default: the tree's HEAD). PROPEML_BUILD_DIR: the
# build folder (default build/load), built once unless PROPEML_NO_BUILD=1.
# Prints each cell's row as it finishes (duration + ~20 s a cell).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
robots_list="3 6 9"
rates_list="10 20"
duration=30
resolution=0.5
build=$(realpath -m "${PROPEML_BUILD_DIR:-$root/build/load}")
lock=/tmp/propeml-build.lock
extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --robots) robots_list=$2; shift ;;
    --rates) rates_list=$2; shift ;;
    --duration) duration=$2; shift ;;
    --resolution) resolution=$2; shift ;;
    --lock) lock=$2; shift ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,/^set -euo/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "load_ceiling.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
out=${PROPEML_CEILING_OUT:-$root/build/load_ceiling}
mkdir -p "$out"
world=(--world mine --range-m 40 --beams 32 --azimuth 1024)
lt=(env PROPEML_BUILD_DIR="$build" PROPEML_NO_BUILD=1 "$root/scripts/load_test.sh" --resolution "$resolution"
    --duration "$duration")
build_cmd=(env PROPEML_BUILD_TARGETS="propeml_node propeml_load_test" "$root/scripts/build.sh" "$build"
           -DPROPEML_SIM_SMOKE_TEST=OFF -DPROPEML_BUILD_BENCH=OFF)
if [[ -n $lock ]]; then flock "$lock" "${build_cmd[@]}"; else "${build_cmd[@]}"; fi
commit=${PROPEML_COMMIT:-$(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo unknown)}
{
  echo "load ceiling at $commit: mine world ${world[*]} ${extra[*]}, resolution $resolution m, $duration s per cell, $(nproc) cores"
  printf '%-7s %-6s %-9s %-14s %-14s %-22s %-9s %-10s %s\n' robots Hz "pts/scan" "offered Mpt/s" "integr. Mpt/s" \
    "dropped queue/tf/bad" accounted "max lag s" verdict
} | tee "$out/ceiling.txt"
for r in $robots_list; do
  for hz in $rates_list; do
    log=$out/cell_${r}_${hz}.log
    cmd=("${lt[@]}" -- "${world[@]}" --robots "$r" --rate-hz "$hz" "${extra[@]}")
    status=0
    if [[ -n $lock ]]; then flock "$lock" "${cmd[@]}" >"$log" 2>&1 || status=$?; else "${cmd[@]}" >"$log" 2>&1 || status=$?; fi
    pts=$(awk '/^== propeml load test/ {for (i = 1; i <= NF; ++i) if ($i == "mean") print $(i + 1)}' "$log")
    rate_line=$(grep '^integrated rate' "$log" || true)
    integ=$(awk '{print $3}' <<<"$rate_line")
    offered=$(sed -n 's/.*offered \([0-9.]*\) M points.*/\1/p' <<<"$rate_line")
    drops=$(sed -n 's/^scans dropped *queue full \([0-9]*\), no transform \([0-9]*\), bad \([0-9]*\).*/\1\/\2\/\3/p' "$log")
    acc=$(awk '/^accounted for/ {print $3}' "$log")
    lag=$(sed -n 's/^integration lag.*max \([0-9.]*\) s.*/\1/p' "$log")
    verdict=ok
    if [[ $status != 0 && $status != 3 ]] || [[ -z $drops ]]; then
      verdict="failed ($status, see $log)"
    elif [[ $drops != 0/0/0 || $acc != all ]]; then
      verdict=DROPS
    fi
    printf '%-7s %-6s %-9s %-14s %-14s %-22s %-9s %-10s %s\n' "$r" "$hz" "${pts:-?}" "${offered:-?}" "${integ:-?}" \
      "${drops:-?}" "${acc:-?}" "${lag:-?}" "$verdict" | tee -a "$out/ceiling.txt"
  done
done
echo "table: $out/ceiling.txt"
