#!/usr/bin/env bash
# The propeml_eval figures of docs/reference.md, measured again from the bundled
# missions with the Release build (PROPEML_BUILD_DIR, default build-release,
# built by scripts/build.sh unless PROPEML_NO_BUILD=1): the online MAE of the MLPs, the guarded update
# against the unguarded one of before, on the same mission (offline on the
# first part, online on the rest) and in a new environment (mine -> urban);
# then the default model's closing figures (MAE against
# log-distance, 90 % coverage, Brier score against the constant-std
# reference, ECE). Prints markdown tables. ~2 min on the 2-core machine.
#   scripts/eval_tables.sh [OUT_DIR]     (default build/eval_tables)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:-$root/build/eval_tables}
build=${PROPEML_BUILD_DIR:-$root/build-release}
mkdir -p "$out"
"$root/scripts/build.sh" "$build"
eval_bin="$build/devel/lib/propeml/propeml_eval"
mine="$root/data/missions/mine_seed1"
urban="$root/data/missions/urban_seed1"
before=(--online-holdout 0 --online-rehearsal 0 --epochs 10)
run() {  # NAME ARGS...: one propeml_eval run, its JSON in $out/NAME.json
  local name=$1
  shift
  echo "eval_tables: $name (propeml_eval $*)" >&2
  "$eval_bin" "$@" --json "$out/$name.json" >"$out/$name.txt" 2>&1 || { cat "$out/$name.txt"; exit 1; }
}
run mine_guarded --train "$mine" --eval "$mine" --online --split-s 240
run mine_before --train "$mine" --eval "$mine" --online --split-s 240 "${before[@]}"
run urban_guarded --train "$urban" --eval "$urban" --online --split-s 150
run urban_before --train "$urban" --eval "$urban" --online --split-s 150 "${before[@]}"
run new_guarded --train "$mine" --eval "$urban" --online
run new_before --train "$mine" --eval "$urban" --online "${before[@]}"
/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
def load(name):
    j = json.load(open("%s/%s.json" % (out, name)))
    return {(r["mission"], r["mode"]): r["models"] for r in j["results"]}
runs = {n: load(n) for n in ("mine_guarded", "mine_before", "urban_guarded", "urban_before", "new_guarded", "new_before")}
def mae(run, mission, mode, model):
    return runs[run][(mission, mode)][model]["mae_db"]
print("Online MAE of the MLPs [dB, all samples]: offline / before (unguarded) / guarded")
print()
print("| model | mine: offline / before / guarded | urban: offline / before / guarded | mine -> urban online: before / guarded |")
print("|---|---|---|---|")
for m in ("nn_vis", "nn_vox", "nn_ref", "nn_diff", "nn_all"):
    cells = []
    for place, mission in (("mine", "mine_seed1"), ("urban", "urban_seed1")):
        cells.append("%.2f / %.2f / %.2f" % (mae(place + "_guarded", mission, "offline", m),
                                             mae(place + "_before", mission, "online", m),
                                             mae(place + "_guarded", mission, "online", m)))
    cells.append("%.2f / %.2f" % (mae("new_before", "urban_seed1", "online", m), mae("new_guarded", "urban_seed1", "online", m)))
    print("| %s | %s |" % (m, " | ".join(cells)))
print()
print("The default model (nn_all) against log-distance (simple_path_loss), mine -> urban:")
print()
print("| figure | nn_all | simple_path_loss | ratio |")
print("|---|---|---|---|")
r = runs["new_guarded"]
for mission, mode in (("mine_seed1", "holdout"), ("urban_seed1", "offline"), ("urban_seed1", "online")):
    a, b = r[(mission, mode)]["nn_all"]["mae_db"], r[(mission, mode)]["simple_path_loss"]["mae_db"]
    print("| MAE %s/%s [dB] | %.2f | %.2f | %.2fx |" % (mission, mode, a, b, a / b))
for mission, mode in (("mine_seed1", "holdout"), ("urban_seed1", "online")):
    d = r[(mission, mode)]["nn_all"]
    print("| %s/%s: 90 %% coverage | %.3f | %.3f | |" % (mission, mode, d["coverage_90"],
                                                       r[(mission, mode)]["simple_path_loss"]["coverage_90"]))
    print("| %s/%s: Brier (constant-std reference) | %.4f (%.4f) | | %.2fx |" % (
        mission, mode, d["brier"], d["brier_constant_std"], d["brier"] / d["brier_constant_std"]))
    print("| %s/%s: ECE (constant std) | %.3f (%.3f) | | |" % (mission, mode, d["ece"], d["ece_constant_std"]))
PY
