#!/usr/bin/env bash
# Smoke test of the mission simulator: installs Sionna RT if needed
# (scripts/sim/run.sh), makes a --quick mission, checks its files and replays it
# with propeml_features. Usage: quick_smoke.sh PROPEML_FEATURES_EXE WORK_DIR
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
exe=$1
work=$2
rm -rf "$work"
"$root/scripts/sim/run.sh" --quick --family urban --seed 2 --threads 1 --out "$work/mission" 2>&1 | tail -2
for f in mission.yaml radios.csv poses.csv scans.csv rss.csv; do
  test -s "$work/mission/$f" || { echo "missing $f"; exit 1; }
done
scans=$(($(wc -l < "$work/mission/scans.csv") - 1))
reports=$(($(wc -l < "$work/mission/rss.csv") - 1))
[ "$scans" -ge 5 ] || { echo "only $scans scans"; exit 1; }
[ "$reports" -ge 20 ] || { echo "only $reports RSS reports"; exit 1; }
"$exe" "$work/mission" --out "$work/samples.csv" 2>"$work/replay.log" || { cat "$work/replay.log"; exit 1; }
cat "$work/replay.log"
samples=$(($(wc -l < "$work/samples.csv") - 1))
[ "$samples" -ge "$reports" ] || { echo "$samples samples < $reports reports"; exit 1; }
# "; 0 rows": a bare "0 rows skipped" would also match "10 rows skipped"
grep -q "; 0 rows skipped at load" "$work/replay.log" || { echo "rows skipped"; exit 1; }
# deterministic: the same seed (one thread) gives the same RSS reports, bit for bit
"$root/scripts/sim/run.sh" --quick --family urban --seed 2 --threads 1 --out "$work/again" >/dev/null 2>&1
cmp "$work/mission/rss.csv" "$work/again/rss.csv" || { echo "not deterministic"; exit 1; }
echo "sim smoke: $scans scans, $reports reports, $samples samples, deterministic"
