#!/usr/bin/env bash
# The paper-scale mission: generates it with
# propeml_scale_mission (80 min, 6 robots, 14 static radios, 16 x 1875-ray
# VLP-16-like scans every 4 s per robot, a cheap radio model on the true
# geometry; not bundled: ~7200 scans, ~2.5 GB), then times propeml_eval on
# it: trained on data/missions/mine_seed1, scored offline and online on the
# scale mission (one replay of it: its map, features and samples), under
# /usr/bin/time -v. Prints the wall time, the CPU time and the peak memory.
#
#   scripts/scale_mission.sh OUT_DIR [--no-eval] [--eval-args "ARGS"] [-- GENERATOR_ARGS...]
#
#   OUT_DIR          the mission directory; generated unless it holds a mission.yaml
#                    (remove it to regenerate)
#   --no-eval        generate only
#   --eval-args A    more propeml_eval arguments (e.g. "--split-s 600")
#   -- ARGS          passed to propeml_scale_mission (e.g. --duration-s 600 for a slice;
#                    see propeml_scale_mission --help)
# Environment: PROPEML_BUILD_DIR (default build-release; only
# propeml_scale_mission and propeml_eval are built, by scripts/build.sh),
# PROPEML_NO_BUILD=1 (use it as it is).
# Writes OUT_DIR.generate.log, OUT_DIR.eval.log (propeml_eval's output and
# /usr/bin/time's report) and OUT_DIR.eval.json.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
[[ $# -ge 1 && $1 != -* ]] || { sed -n '2,/^set -euo/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
out=$(realpath -m "$1")
shift
build=$(realpath -m "${PROPEML_BUILD_DIR:-$root/build-release}")
do_eval=1
eval_args=""
gen=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --no-eval) do_eval=0 ;;
    --eval-args) eval_args=$2; shift ;;
    --) shift; gen=("$@"); break ;;
    -h|--help) sed -n '2,/^set -euo/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "scale_mission.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done

PROPEML_BUILD_TARGETS="propeml_scale_mission propeml_eval" "$root/scripts/build.sh" "$build"
bin=$build/devel/lib/propeml
for f in propeml_scale_mission propeml_eval; do
  [[ -x $bin/$f ]] || { echo "scale_mission.sh: $bin/$f is missing (build first)" >&2; exit 1; }
done
commit=$(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo unknown)
dirty=$(git -C "$root" status --porcelain --untracked-files=no 2>/dev/null | wc -l)
echo "== scale_mission.sh at $commit ($dirty files changed in the tree), $(nproc) cores, build $build"

if [[ ! -f $out/mission.yaml ]]; then
  echo "== generating $out (propeml_scale_mission ${gen[*]})"
  mkdir -p "$(dirname "$out")"  # (its logs sit beside it: OUT_DIR.generate.log)
  /usr/bin/time -v "$bin/propeml_scale_mission" --out "$out" "${gen[@]}" >"$out.generate.log" 2>&1 || {
    tail -30 "$out.generate.log"; echo "scale_mission.sh: generation failed" >&2; exit 1; }
  grep '^propeml_scale_mission:' "$out.generate.log"
  awk -F': ' '/Elapsed \(wall clock\)/ {print "   generation wall time " $2} /Maximum resident/ {print "   generation peak memory " int($2 / 1024) " MB"}' "$out.generate.log"
else
  echo "== $out holds a mission: not regenerated"
fi
echo "   on disk: $(du -sh "$out" | cut -f1), $(($(wc -l <"$out/scans.csv") - 1)) scans, $(($(wc -l <"$out/rss.csv") - 1)) RSS reports"

[[ $do_eval == 1 ]] || exit 0
# shellcheck disable=SC2086
cmd=("$bin/propeml_eval" --train "$root/data/missions/mine_seed1" --eval "$out" --online --json "$out.eval.json" $eval_args)
echo "== ${cmd[*]#"$bin/"}"
status=0
/usr/bin/time -v "${cmd[@]}" >"$out.eval.log" 2>&1 || status=$?
grep -o '\[eval\] [0-9.]* s: replay.*' "$out.eval.log" || true
grep -E '^\[eval\] .* samples' "$out.eval.log" || true
awk -F': ' '/Elapsed \(wall clock\)/ {w = $2} /User time/ {u = $2} /System time/ {s = $2}
  /Maximum resident/ {m = $2} END {printf "   propeml_eval: wall %s, CPU %.0f s (user %s + system %s), peak memory %.0f MB\n", w, u + s, u, s, m / 1024}' \
  "$out.eval.log"
[[ $status == 0 ]] || { tail -20 "$out.eval.log"; echo "scale_mission.sh: propeml_eval failed ($status)" >&2; exit 1; }
