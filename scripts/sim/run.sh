#!/usr/bin/env bash
# Runs the mission simulator (scripts/sim/propeml_sim.py) in its own Python
# virtual environment (build/sim-venv) with Sionna RT pinned, installing what
# is missing first: Debian's libllvm19 (Dr.Jit's CPU backend; LLVM 15 crashes
# it) and sionna-rt from PyPI. Arguments go to propeml_sim.py (--help);
#   run.sh --truth-los-only MISSION_DIR...   runs scripts/sim/truth_los.py instead
# (adds the true line of sight `los` to an existing mission's rss.csv);
#   run.sh --truth-links-only MISSION_DIR [options]  runs scripts/sim/truth_links.py
# (route_points.csv and truth_links.csv: the ray-traced gain between every pair
# of points along the robots' routes, for propeml_relays);
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
"$root/scripts/install_deps.sh" >/dev/null
venv="$root/build/sim-venv"
if ! "$venv/bin/python" -c "import sionna.rt" >/dev/null 2>&1; then
  echo "propeml_sim: installing sionna-rt into $venv" >&2
  mkdir -p "$root/build"
  python3 -m venv "$venv" 2>/dev/null || /usr/bin/python3 -m venv "$venv"
  "$venv/bin/pip" install -q -r "$root/scripts/sim/requirements.txt"
fi
llvm=$(dpkg -L libllvm19 | grep -E '/libLLVM\.so\.19\.1$' | head -1)
export DRJIT_LIBLLVM_PATH="$llvm"
if [[ "${1:-}" == --truth-los-only ]]; then
  shift
  exec "$venv/bin/python" "$root/scripts/sim/truth_los.py" "$@"
fi
if [[ "${1:-}" == --truth-links-only ]]; then
  shift
  exec "$venv/bin/python" "$root/scripts/sim/truth_links.py" "$@"
fi
exec "$venv/bin/python" "$root/scripts/sim/propeml_sim.py" "$@"
