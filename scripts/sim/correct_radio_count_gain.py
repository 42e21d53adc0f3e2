#!/usr/bin/env python3
"""correct_radio_count_gain: removes the simulator's radio-count gain error
from a mission made before it was fixed (2026-12-16).

    python3 scripts/sim/correct_radio_count_gain.py MISSION_DIR [MISSION_DIR ...]

Until 2026-12-16, propeml_sim.py multiplied the Sionna RT `paths.valid` mask
into the path amplitudes along the wrong axes (valid is [rx, tx, path], a is
[rx, rx antenna, tx, tx antenna, path]). Every path's power came out
multiplied by the number of receivers, so every RSS report of a step was
10 log10(N) dB too high, N being the number of radios in that step's solver
call: the robots, the bases, and the relays dropped before that step (a
relay dropped at step t joins from the next step on). Re-tracing steps of
the bundled mine_seed1 with the fixed code gave mean residuals of 5.3, 5.6
and 6.9 dB for N = 3, 4, 5 (10 log10 N = 4.8, 6.0, 7.0; the rest is the
2 dB measurement noise).

The error is exact and known per step, so this script subtracts it from
every row of rss.csv and then drops the rows that fall below the
simulator's sensitivity (--sensitivity-dbm, -92: they would not have been
reported). The noise draws, scans, poses and relay positions stay as they
are; only the relay-drop rule the mission was made with changes meaning:
its relays were dropped when the best true RSS to every static radio fell
below -75 - 10 log10(N) dBm (N = 3..9), not -75. A corrected mission says
so in a comment line of mission.yaml, which also makes the script
idempotent. Other cells keep their exact text.
"""

import math
import os
import sys

import truth_los

MARK = "# rss.csv corrected by scripts/sim/correct_radio_count_gain.py"


def correct(mission_dir, sensitivity_dbm=-92.0):
    yaml_path = os.path.join(mission_dir, "mission.yaml")
    with open(yaml_path) as fh:
        yaml = fh.read()
    if MARK in yaml:
        print("%s: corrected already" % mission_dir, file=sys.stderr)
        return 0
    tracks = truth_los.load_tracks(mission_dir)
    kinds = tracks.kinds
    n_fixed = sum(1 for k in kinds.values() if k in ("robot", "base"))
    relay_t = sorted(tracks.t[r][0] for r, k in kinds.items() if k == "relay" and r in tracks.t)
    path = os.path.join(mission_dir, "rss.csv")
    header, body = truth_los.read_csv(path)
    it, irss = header.index("t_s"), header.index("rss_dbm")
    out, kept, dropped, shift = [], 0, 0, []
    for line, cells in body:
        if not isinstance(cells, list):
            out.append(line)
            continue
        t, rss = float(cells[it]), float(cells[irss])
        n = n_fixed + sum(1 for d in relay_t if d < t - 1e-9)
        err = 10.0 * math.log10(n)
        level = rss - err
        if level < sensitivity_dbm:
            dropped += 1
            continue
        cells = list(cells)
        cells[irss] = "%.2f" % level
        out.append(",".join(cells))
        kept += 1
        shift.append(err)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(out) + "\n")
    os.replace(tmp, path)
    with open(yaml_path, "w") as fh:
        fh.write(yaml.rstrip("\n") + "\n" + MARK + " (the simulator's\n"
                 "# 10 log10(radios) dB gain error, fixed 2026-12-16): %d rows lowered by %.2f-%.2f dB, %d below %g dBm dropped;\n"
                 "# its relays were dropped at a best true RSS below -75 - 10 log10(radios) dBm.\n"
                 % (kept, min(shift) if shift else 0, max(shift) if shift else 0, dropped, sensitivity_dbm))
    print("%s: %d rows lowered by %.2f to %.2f dB, %d rows below %g dBm dropped"
          % (mission_dir, kept, min(shift) if shift else 0, max(shift) if shift else 0, dropped, sensitivity_dbm),
          file=sys.stderr)
    return 0


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    for d in argv:
        correct(d)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
