#!/usr/bin/env bash
# Runs the libFuzzer targets of test/fuzz (clang, ASan + UBSan + coverage) in
# build/fuzz (built first, after installing any missing Debian package).
#
#   scripts/fuzz.sh TARGET|all SECONDS [libFuzzer options...]
#
# TARGET: fuzz_mission fuzz_pcd fuzz_model fuzz_params_yaml fuzz_pointcloud2
# fuzz_link_query, or `all` (SECONDS each, one per core at a time). Each run
# starts from the seeds in test/fuzz/corpus/TARGET (read only) and keeps what
# it finds in build/fuzz/corpus/TARGET (reused by the next run; with
# PROPEML_FUZZ_FRESH=1 that folder is emptied first, as CI does). A crash, a
# sanitizer report, a leak, an input taking > 10 s or > 2 GB fails the run;
# the input is written to build/fuzz/artifacts/ (replay: the target binary
# with the file as its argument). The last lines give per target the
# executions, libFuzzer's coverage (cov: edges, ft: features) and corpus.
#   PROPEML_FUZZ_JOBS=N      runs at once (default: the number of cores)
#   PROPEML_NO_BUILD=1       use the binaries as built
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
all_targets=(fuzz_mission fuzz_pcd fuzz_model fuzz_params_yaml fuzz_pointcloud2 fuzz_link_query)
if [ $# -lt 2 ]; then
  echo "usage: scripts/fuzz.sh TARGET|all SECONDS [libFuzzer options...]  (targets: ${all_targets[*]})" >&2
  exit 2
fi
target=$1 seconds=$2
shift 2
if [ "$target" = all ]; then targets=("${all_targets[@]}"); else targets=("$target"); fi
for t in "${targets[@]}"; do
  [[ " ${all_targets[*]} " == *" $t "* ]] || { echo "scripts/fuzz.sh: unknown target '$t' (targets: ${all_targets[*]})" >&2; exit 2; }
done
[[ "$seconds" =~ ^[1-9][0-9]*$ ]] || { echo "scripts/fuzz.sh: SECONDS must be a positive integer, got '$seconds'" >&2; exit 2; }

build=$root/build/fuzz
PROPEML_BUILD_TARGETS="${targets[*]}" "$root/scripts/build.sh" "$build" \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -DNDEBUG" "-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O2 -DNDEBUG" \
  -DPROPEML_BUILD_FUZZ=ON -DPROPEML_BUILD_BENCH=OFF -DPROPEML_SIM_SMOKE_TEST=OFF

export ASAN_OPTIONS=halt_on_error=1:abort_on_error=0:detect_leaks=1:strict_string_checks=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
mkdir -p "$build/artifacts"
# One target: its run, then its summary line in $build/$t.summary.
fuzz_one() {
  local t=$1 corpus=$build/corpus/$1 log=$build/$1.log rc=0 done_line
  [ "${PROPEML_FUZZ_FRESH:-0}" = 1 ] && rm -rf "$corpus"
  mkdir -p "$corpus"
  # The run's own corpus first: libFuzzer writes new inputs only there.
  (cd "$build" && "$build/devel/lib/propeml/$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
     -print_final_stats=1 -artifact_prefix="$build/artifacts/$t-" "${fuzz_args[@]}" "$corpus" "$root/test/fuzz/corpus/$t") \
     >"$log" 2>&1 || rc=$?
  done_line=$(grep -E '^#[0-9]+[[:space:]]+DONE' "$log" | tail -1 || true)
  if [ $rc -ne 0 ] || [ -z "$done_line" ]; then
    { grep -E 'ERROR|SUMMARY|property violated|Test unit written|deadly|timeout' "$log" | head -20 || true
      echo "$t FAILED (exit $rc); log: $log"; } >"$build/$t.failure"
    echo "$t: FAILED (exit $rc)" >"$build/$t.summary"
    return 1
  fi
  echo "$t: $(echo "$done_line" | sed -E 's/^#([0-9]+)[[:space:]]+DONE[[:space:]]+/execs \1 /')" >"$build/$t.summary"
}

# Each libFuzzer run is one process on one core: PROPEML_FUZZ_JOBS (default:
# the number of cores) run at once, each for SECONDS.
fuzz_args=("$@")
jobs=${PROPEML_FUZZ_JOBS:-$(nproc)}
[[ "$jobs" =~ ^[1-9][0-9]*$ ]] || { echo "scripts/fuzz.sh: PROPEML_FUZZ_JOBS must be a positive integer, got '$jobs'" >&2; exit 2; }
status=0
running=0
for t in "${targets[@]}"; do
  rm -f "$build/$t.summary" "$build/$t.failure"
  echo "== $t: ${seconds} s (log: $build/$t.log)"
  fuzz_one "$t" &
  running=$((running + 1))
  if ((running >= jobs)); then
    wait -n || status=1
    running=$((running - 1))
  fi
done
while ((running > 0)); do
  wait -n || status=1
  running=$((running - 1))
done
for t in "${targets[@]}"; do
  [ -f "$build/$t.failure" ] && cat "$build/$t.failure"
done
echo "== fuzz summary (${seconds} s each, $jobs at a time)"
for t in "${targets[@]}"; do
  cat "$build/$t.summary" 2>/dev/null || echo "$t: no summary (the run did not finish)"
  [ -f "$build/$t.summary" ] || status=1
done
exit $status
