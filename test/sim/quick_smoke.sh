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
# The link gain from Sionna RT's arrays: valid ([rx, tx, path]) must mask a
# ([rx, rx ant, tx, tx ant, path]) path by path. Three receivers, two
# transmitters, paths valid for some receivers only: each gain is the sum of
# its own valid paths' |a|^2 (the old broadcast multiplied it by the number
# of receivers a path slot was valid for).
DRJIT_LIBLLVM_PATH=$(dpkg -L libllvm19 | grep -E '/libLLVM\.so\.19\.1$' | head -1) \
  "$root/build/sim-venv/bin/python" - "$root/scripts/sim" <<'PY' || { echo "path_gain_db is wrong"; exit 1; }
import sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import truth_los
rng = np.random.default_rng(1)
valid = rng.random((3, 2, 4)) < 0.6
valid[0, 0, :] = False  # a link without any path: NaN
a_re = rng.normal(size=(3, 1, 2, 1, 4)) * valid[:, None, :, None, :]
a_im = rng.normal(size=(3, 1, 2, 1, 4)) * valid[:, None, :, None, :]
g = truth_los.path_gain_db(a_re, a_im, valid)
for r in range(3):
    for t in range(2):
        p = sum(a_re[r, 0, t, 0, k] ** 2 + a_im[r, 0, t, 0, k] ** 2 for k in range(4) if valid[r, t, k])
        want = 10 * np.log10(p) if p > 0 else np.nan
        assert np.isnan(want) == np.isnan(g[r, t]) and (np.isnan(want) or abs(want - g[r, t]) < 1e-9), (r, t, g[r, t], want)
print("path_gain_db: gains equal the sum of each link's own valid paths")
PY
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
