#!/usr/bin/env bash
# Builds propeml (Release) and runs propeml_bench: every propeml operation
# next to the plain OctoMap calls it replaces. Arguments go to Google
# Benchmark, e.g. tools/bench.sh --benchmark_filter=LosCounts
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/tools/build.sh" "$root/build-release" >/dev/null
exec "$root/build-release/devel/lib/propeml/propeml_bench" "$@"
