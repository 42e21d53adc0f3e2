#!/usr/bin/env bash
# The README's main job: builds propeml (installing missing Debian packages)
# and runs propeml_features on the generated straight + L-shaped tunnel,
# printing the features of a few links. Extra arguments go to
# propeml_features (see `propeml_features --help`).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
mkdir -p "$root/build"
"$root/tools/build.sh" "$root/build-release" >"$root/build/demo-build.log" 2>&1 || {
  tail -50 "$root/build/demo-build.log"; echo "build failed (log: build/demo-build.log)"; exit 1; }
exec "$root/build-release/devel/lib/propeml/propeml_features" "$@"
