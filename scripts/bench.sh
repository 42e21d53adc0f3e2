#!/usr/bin/env bash
# Builds propeml (Release) and runs propeml_bench: every propeml operation
# next to the plain OctoMap calls it replaces, and the MLP's Adam step next to
# the same net in PyTorch (Debian's python3-torch, installed if missing; CPU,
# one thread). Arguments go to Google Benchmark, e.g.
#   scripts/bench.sh --benchmark_filter=LosCounts
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/build.sh" "$root/build-release" >/dev/null
"$root/build-release/devel/lib/propeml/propeml_bench" "$@"
if ! dpkg-query -W -f='${Status}' python3-torch 2>/dev/null | grep -q "install ok installed"; then
  echo "bench: installing python3-torch for the PyTorch reference" >&2
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends python3-torch >/dev/null
fi
echo "== the same Adam step in PyTorch"
/usr/bin/python3 "$root/test/bench/torch_adam_step.py"
