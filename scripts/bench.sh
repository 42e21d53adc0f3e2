#!/usr/bin/env bash
# Builds propeml (Release) and runs the benchmarks (not part of the test run):
#  1. propeml_bench (Google Benchmark): every propeml operation next to the
#     plain OctoMap calls it replaces, and the MLP's Adam step next to the
#     same net in PyTorch (Debian's python3-torch, installed if missing; CPU,
#     one thread);
#  2. propeml_bench_integration: a long-range room-and-pillar mine mission's
#     scans replayed into propeml's map and into OcTree::insertPointCloud at
#     0.5 m and 0.2 m (eager, and lazy_eval with one updateInnerOccupancy(),
#     whose leaves are checked equal), with the ratios and the confusion
#     table of the voxel classes. The mission is made once by the simulator (scripts/sim/run.sh,
#     ~5 min, cached in build/bench/mine_lr; 3 robots, 16 x 512 beams, 60 m).
# Arguments go to propeml_bench (Google Benchmark), e.g.
#   scripts/bench.sh --benchmark_filter=LosCounts
# PROPEML_BENCH_ONLY=gbench|integration runs one part; PROPEML_BUILD_DIR (default
# build-release), PROPEML_NO_BUILD=1 (use it as it is).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${PROPEML_BUILD_DIR:-$root/build-release}
"$root/scripts/build.sh" "$build"
bin="$build/devel/lib/propeml"
only=${PROPEML_BENCH_ONLY:-}
if [ "$only" != integration ]; then
  "$bin/propeml_bench" "$@"
  if ! dpkg-query -W -f='${Status}' python3-torch 2>/dev/null | grep -q "install ok installed"; then
    echo "bench: installing python3-torch for the PyTorch reference" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends python3-torch >/dev/null
  fi
  echo "== the same Adam step in PyTorch"
  /usr/bin/python3 "$root/test/bench/torch_adam_step.py"
fi
if [ "$only" != gbench ]; then
  mission="$root/build/bench/mine_lr"
  if [ ! -f "$mission/mission.yaml" ]; then
    echo "bench: simulating the long-range mine mission into $mission (once)" >&2
    "$root/scripts/sim/run.sh" --family mine --seed 11 --robots 3 --duration 180 --scan-period 2 \
      --lidar-beams 16 --lidar-azimuths 512 --lidar-range 60 --samples-per-src 2000 --max-depth 1 \
      --report-period 2 --threads 1 --out "$mission" >"$root/build/bench/mine_lr.log" 2>&1
  fi
  echo "== scan integration: propeml vs OcTree::insertPointCloud"
  "$bin/propeml_bench_integration" --mission "$mission" --max-range-m 60
fi
