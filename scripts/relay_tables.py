#!/usr/bin/env python3
"""The README's relay-policy table from propeml_relays --json files.

    scripts/relay_tables.py RESULT.json...

Each file is one run (`propeml_relays MISSION --policy all --json F`); runs are
grouped by mission. Per mission and policy: the mean connected fraction over
the runs (noise seeds), the relays used (min-max), the share of the oracle's
connected fraction, the ECE of the predicted p_connected over robot-steps,
and the drops made at a predicted p >= 0.9 that were connected in truth.
The last lines sum the confident drops over every file and give the largest
robot-step ECE. Standard library only.
"""
import json
import sys
from collections import defaultdict


def main(paths):
    runs = defaultdict(list)
    for p in paths:
        with open(p) as fh:
            j = json.load(fh)
        runs[j["mission"]].append(j)
    conf_all = defaultdict(lambda: [0, 0])
    worst_ece = defaultdict(float)
    for mission, js in sorted(runs.items()):
        print("%s (%d noise seeds: %s)" % (mission, len(js), ", ".join(str(j["seed"]) for j in js)))
        print("  %-10s %9s %7s %9s %7s %12s" % ("policy", "connected", "relays", "of oracle", "ECE", "conf. drops"))
        names = list(js[0]["policies"].keys())
        for name in names:
            pol = [j["policies"][name] for j in js if name in j["policies"]]
            cf = sum(p["connected_fraction"] for p in pol) / len(pol)
            relays = [p["relays_used"] for p in pol]
            share = [p["share_of_oracle"] for p in pol if p.get("share_of_oracle") is not None]
            ece = [p["ece_p_connected"] for p in pol if p.get("ece_p_connected") is not None]
            conf = conn = 0
            for p in pol:
                for d in p["drops"]:
                    dp = d.get("decided_p_connected")
                    if dp is None:
                        dp = d.get("predicted_p_connected")
                    if dp is not None and dp >= 0.9:
                        conf += 1
                        conn += 1 if d["truth_connected"] else 0
            conf_all[name][0] += conn
            conf_all[name][1] += conf
            if ece:
                worst_ece[name] = max(worst_ece[name], max(ece))
            print("  %-10s %8.1f%% %7s %9s %7s %12s" % (
                name, 100 * cf, "%d-%d" % (min(relays), max(relays)),
                "%.3f" % (sum(share) / len(share)) if share else "-",
                "%.3f" % (sum(ece) / len(ece)) if ece else "-",
                "%d of %d" % (conn, conf)))
    print("confident drops (p >= 0.9) connected in truth, all files; largest robot-step ECE of a run:")
    for name, (conn, conf) in conf_all.items():
        print("  %-10s %d of %d%s; ECE max %s" % (name, conn, conf, " (%.0f %%)" % (100.0 * conn / conf) if conf else "",
                                              "%.3f" % worst_ece[name] if name in worst_ece else "-"))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
