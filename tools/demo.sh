#!/usr/bin/env bash
# The README's main job: builds propeml (installing missing Debian packages),
# then
#  1. runs propeml_features on the generated straight + L-shaped tunnel and
#     prints the features of a few links;
#  2. replays the bundled mine mission causally and writes its training
#     samples (build/demo/mine_seed1_samples.csv);
#  3. trains the 11 models on the mine, scores them there, on the bundled
#     urban mission and while adapting to it online (propeml_eval), and saves
#     the models (build/demo/models) and the results (build/demo/eval.json).
# Arguments, if any, go to the first propeml_features run instead.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
mkdir -p "$root/build/demo"
"$root/tools/build.sh" "$root/build-release" >"$root/build/demo-build.log" 2>&1 || {
  tail -50 "$root/build/demo-build.log"; echo "build failed (log: build/demo-build.log)"; exit 1; }
exe="$root/build-release/devel/lib/propeml/propeml_features"
echo "== link features in a generated tunnel"
"$exe" "$@"
echo
echo "== causal replay of the bundled mission data/missions/mine_seed1"
"$exe" "$root/data/missions/mine_seed1" --out "$root/build/demo/mine_seed1_samples.csv"
echo
echo "== learning: train on the mine, adapt to the urban corridors"
mkdir -p "$root/build/demo/models"
"$root/build-release/devel/lib/propeml/propeml_eval" --train "$root/data/missions/mine_seed1" \
  --eval "$root/data/missions/urban_seed1" --online \
  --json "$root/build/demo/eval.json" --save-models "$root/build/demo/models"
