#!/usr/bin/env bash
# Builds and runs every propeml test (the README's test command; .ci/run runs it).
#  1. the core tests under AddressSanitizer + UndefinedBehaviorSanitizer
#     (build/asan, clang, built without ROS): any sanitizer report fails the run;
#  2. every libFuzzer target (test/fuzz) for PROPEML_FUZZ_SECONDS (default 20)
#     on its seed corpus, ASan + UBSan (build/fuzz, clang): any crash,
#     sanitizer report, leak or input slower than 10 s fails the run;
#  3. the concurrency tests (their own binary) under ThreadSanitizer
#     (build/tsan, clang, built without ROS);
#  4. every other test in the Release build (build-release), with ctest: the
#     node, its rostests, the tools, the simulator's smoke test. The core's
#     test binaries ran in stage 1 and are not built here
#     (-DPROPEML_CORE_TESTS=OFF, kept in build-release's cache: configure it
#     with -DPROPEML_CORE_TESTS=ON to build and run them in Release too).
# Installs missing Debian packages first. Prints each stage's time; the output
# ends with ctest's closing line for the Release build.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
jobs=$(nproc)
mkdir -p "$root/build"
# The Debian packages first (build.sh checks them again, in a second), then
# the Release stage's simulator smoke test's venv (Sionna RT from PyPI into
# build/sim-venv, scripts/sim/run.sh) in the background beside the builds:
# on a fresh clone its install is not the smoke test's any more, whose
# serial tail then runs with one core idle. Waited for (and a failure
# reported) before the Release tests.
"$root/scripts/install_deps.sh"
(venv_start=$SECONDS; "$root/scripts/sim/run.sh" --help >/dev/null
 echo "sim venv ready after $((SECONDS - venv_start)) s (beside the builds)") >"$root/build/sim-venv-install.log" 2>&1 &
venv_pid=$!

# The sanitizer builds: optimised as RelWithDebInfo but with line tables only
# (CMakeLists.txt adds -g1 / -gline-tables-only with PROPEML_SANITIZE: every
# frame of a report named, at a fraction of -g's compile time), and without
# ROS where nothing of ROS is built (the core needs none: checked here).
san_flags=("-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -DNDEBUG" "-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O2 -DNDEBUG")
# The sanitizer trees with clang, as the fuzz tree (the same sanitizers; g++
# builds the Release stage, with -Werror): under ASan + UBSan a file compiles
# in 0.47-0.74x the CPU time of g++ 12, under TSan in 0.80-0.97x, and the
# TSan tests run in ~0.6x the time.
clang=(-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++)
echo "== propeml: core tests under ASan + UBSan, clang, built without ROS (build/asan)"
stage_start=$SECONDS
# scripts/build.sh prints its progress; its whole output is in BUILD_DIR/build.log.
# The 31 test files at -O1 (PROPEML_TEST_OPTIMIZATION; the core they test at
# -O2): under ASan + UBSan a test file compiles in ~0.6x the CPU time of -O2.
PROPEML_BUILD_TARGETS="propeml_core_tests propeml_pcl_tests propeml_features propeml_eval" \
  "$root/scripts/build.sh" "$root/build/asan" -DCMAKE_BUILD_TYPE=RelWithDebInfo "${clang[@]}" "${san_flags[@]}" \
  -DPROPEML_TEST_OPTIMIZATION=-O1 \
  -DPROPEML_WITH_ROS=OFF -DPROPEML_SANITIZE=address,undefined -DPROPEML_BUILD_BENCH=OFF \
  -DPROPEML_SIM_SMOKE_TEST=OFF || { echo "ASan build failed"; exit 1; }
echo "ASan build: $((SECONDS - stage_start)) s"
tests_start=$SECONDS
export ASAN_OPTIONS=halt_on_error=1:abort_on_error=0:detect_leaks=1:strict_string_checks=1
# fontconfig (via Cairo) keeps its font cache for the life of the process: not a leak of ours.
export LSAN_OPTIONS="suppressions=$root/test/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
# --no-tests=error: a pattern that matched nothing fails; on a failure, ctest's
# output but the passed tests' lines (the failures' output stays visible).
(cd "$root/build/asan" && ctest -j"$jobs" --timeout 300 --output-on-failure --no-tests=error -R '^core\.' \
  >"$root/build/asan-tests.log" 2>&1) || {
  grep -vE '^ *[0-9]+/[0-9]+ Test +#[0-9]+: .* Passed' "$root/build/asan-tests.log"; echo "ASan stage failed"; exit 1; }
grep -E 'tests passed|Total Test time' "$root/build/asan-tests.log"
echo "ASan stage: $((SECONDS - stage_start)) s (tests $((SECONDS - tests_start)) s)"

echo "== propeml: fuzz targets, ${PROPEML_FUZZ_SECONDS:-20} s each on their seed corpus (build/fuzz)"
stage_start=$SECONDS
PROPEML_FUZZ_FRESH=1 "$root/scripts/fuzz.sh" all "${PROPEML_FUZZ_SECONDS:-20}" >"$root/build/fuzz-run.log" 2>&1 || {
  tail -60 "$root/build/fuzz-run.log"; echo "fuzz stage failed (inputs in build/fuzz/artifacts/)"; exit 1; }
tail -7 "$root/build/fuzz-run.log"
echo "fuzz stage: $((SECONDS - stage_start)) s"

echo "== propeml: concurrency tests under ThreadSanitizer, clang, built without ROS (build/tsan)"
stage_start=$SECONDS
PROPEML_BUILD_TARGETS="propeml_concurrency_tests" "$root/scripts/build.sh" "$root/build/tsan" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo "${clang[@]}" "${san_flags[@]}" -DPROPEML_TEST_OPTIMIZATION= -DPROPEML_WITH_ROS=OFF \
  -DPROPEML_SANITIZE=thread -DPROPEML_BUILD_BENCH=OFF -DPROPEML_SIM_SMOKE_TEST=OFF || { echo "TSan build failed"; exit 1; }
# halt_on_error: the first data race or lock-order inversion fails the stage.
tsan_suites=(WriterPreferringMutex OccupancyMap OnlineLearner ComputeSignalMap LinkField ScanStore CancelSignalMap SignalMapBudget
             PeriodicWorkerCancel)
tsan_filter=$(printf '%s.*:' "${tsan_suites[@]}")
# gtest's shards, one process per core (each test runs in exactly one shard);
# a shard still running after 600 s (all of them take < 90 s) is a hang: it is
# killed and its log names the test it was in.
shard_pids=()
rm -f "$root/build/tsan-tests".[0-9]*.log
for ((i = 0; i < jobs; i++)); do
  GTEST_TOTAL_SHARDS=$jobs GTEST_SHARD_INDEX=$i TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 \
    timeout -k 10 600 "$root/build/tsan/devel/lib/propeml/propeml_concurrency_tests" --gtest_filter="${tsan_filter%:}" \
    >"$root/build/tsan-tests.$i.log" 2>&1 &
  shard_pids+=($!)
done
tsan_failed=0
for i in "${!shard_pids[@]}"; do
  rc=0; wait "${shard_pids[$i]}" || rc=$?
  ((rc == 0)) || { tail -80 "$root/build/tsan-tests.$i.log"; tsan_failed=1; }
  ((rc != 124 && rc != 137)) || echo "TSan shard $i hung: killed after 600 s in the test above"
done
cat "$root/build/tsan-tests".[0-9]*.log >"$root/build/tsan-tests.log"
((tsan_failed == 0)) || { echo "TSan stage failed"; exit 1; }
# every suite of the filter ran tests (a renamed suite would match nothing and pass)
for s in "${tsan_suites[@]}"; do
  grep -qE "^\[       OK \] $s\." "$root/build/tsan-tests.log" || {
    echo "TSan stage failed: no test of $s ran (--gtest_filter matched none)"; exit 1; }
done
echo "TSan: $(grep -hE '^\[  PASSED  \]' "$root/build/tsan-tests".[0-9]*.log | awk '{n += $4} END {print n}') tests passed in $jobs shards"
echo "TSan stage: $((SECONDS - stage_start)) s"

echo "== propeml: every other test (build-release; the core's ran in the ASan stage)"
stage_start=$SECONDS
# The test files at -O1 (the node, the wrapper and the tools they test at -O3)
# and the wrapper and its unit tests as unity builds: PROPEML_TEST_OPTIMIZATION
# and PROPEML_UNITY_BUILD in CMakeLists.txt.
"$root/scripts/build.sh" "$root/build-release" -DPROPEML_WERROR=ON -DPROPEML_CORE_TESTS=OFF \
  -DPROPEML_TEST_OPTIMIZATION=-O1 -DPROPEML_UNITY_BUILD=ON || { echo "Release build failed"; exit 1; }
echo "Release build: $((SECONDS - stage_start)) s; the tests follow (ctest's closing line last; $SECONDS s so far)"
wait "$venv_pid" || { tail -20 "$root/build/sim-venv-install.log"; echo "the simulator's venv failed to install"; exit 1; }
tail -1 "$root/build/sim-venv-install.log"
cd "$root/build-release"
# --timeout: a test without its own TIMEOUT property that runs past 300 s has hung
ctest -j"$jobs" --timeout 300 --output-on-failure
