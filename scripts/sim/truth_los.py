#!/usr/bin/env python3
"""truth_los: the true geometric line of sight of every RSS row of a mission.

    scripts/sim/run.sh --truth-los-only MISSION_DIR [MISSION_DIR ...]

For each row of MISSION_DIR/rss.csv, the segment from the tx antenna to the
rx antenna is ray-tested (Mitsuba's `ray_test`, batched) against the meshes
of MISSION_DIR/scene/scene.xml (the ground-truth world the mission was
ray-traced in): `los` is 1 if no mesh triangle meets the segment strictly
between its ends, 0 if one does, empty if a position is unknown at the row's
time. The positions are those the replay uses (docs/mission_format.md):
robots interpolated linearly between their poses.csv rows (the nearest row
held at the ends, unknown if none within 1 s), static radios at their latest
row at or before the row's time (unknown before their first row).

rss.csv is rewritten in place with the `los` column added (or replaced if it
is there already); every other cell keeps its exact text. The simulator
(propeml_sim.py) writes the same column with the same code. Prints the
share of truly visible rows per pair kind.
"""

import bisect
import os
import sys

import numpy as np

import mitsuba as mi

if mi.variant() is None:
    mi.set_variant("llvm_ad_mono_polarized")
import drjit as dr  # noqa: E402,F401  (Dr.Jit arrays behind mi.Point3f)

# A robot's position is unknown if no pose row lies within this [s]
# (TrackParams::max_pose_gap_s).
MAX_POSE_GAP_S = 1.0
# The segment's ends are pulled in by this [m]: "strictly between the ends".
END_EPS_M = 1e-4

PAIR_KINDS = ("base-robot", "base-relay", "relay-robot", "relay-relay", "robot-robot", "base-base")


def line_of_sight(mi_scene, a, b):
    """Geometric line of sight between points a[i] and b[i] ((N, 3) arrays,
    metres) in a Mitsuba scene: True where no shape meets the open segment
    (its ends pulled in by END_EPS_M), in one batched ray_test."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    n = len(a)
    if n == 0:
        return np.zeros(0, dtype=bool)
    d = b - a
    dist = np.linalg.norm(d, axis=1)
    short = dist <= 2 * END_EPS_M  # coincident antennas: nothing in between
    u = d / np.where(short, 1.0, dist)[:, None]
    o = a + u * END_EPS_M
    maxt = np.where(short, 0.0, dist - 2 * END_EPS_M)
    f32 = lambda x: np.ascontiguousarray(x, dtype=np.float32)  # noqa: E731
    ray = mi.Ray3f(mi.Point3f(f32(o[:, 0]), f32(o[:, 1]), f32(o[:, 2])),
                   mi.Vector3f(f32(u[:, 0]), f32(u[:, 1]), f32(u[:, 2])))
    ray.maxt = mi.Float(f32(maxt))
    hit = np.array(mi_scene.ray_test(ray), dtype=bool).reshape(n)
    return ~hit | short


class PoseTracks:
    """Radio positions at a time, by the replay's rules (RadioTracks)."""

    def __init__(self, kinds, pose_rows):
        """kinds: radio_id -> base | relay | robot; pose_rows: (t, id, x, y, z)."""
        self.kinds = dict(kinds)
        self.t, self.p = {}, {}
        rows = {}
        for t, rid, x, y, z in pose_rows:
            rows.setdefault(rid, []).append((t, (x, y, z)))
        for rid, r in rows.items():
            r.sort(key=lambda e: e[0])  # stable: equal times keep file order
            self.t[rid] = [e[0] for e in r]
            self.p[rid] = np.array([e[1] for e in r], dtype=np.float64)

    def at(self, rid, t):
        """Position (3,) or None if unknown."""
        ts = self.t.get(rid)
        if not ts:
            return None
        nxt = bisect.bisect_right(ts, t)  # first row later than t
        if self.kinds.get(rid) != "robot":
            return None if nxt == 0 else self.p[rid][nxt - 1]
        gap_prev = t - ts[nxt - 1] if nxt > 0 else float("inf")
        gap_next = ts[nxt] - t if nxt < len(ts) else float("inf")
        if min(gap_prev, gap_next) > MAX_POSE_GAP_S:
            return None
        if nxt > 0 and nxt < len(ts):
            span = ts[nxt] - ts[nxt - 1]
            w = (t - ts[nxt - 1]) / span if span > 0 else 0.0
            return (1 - w) * self.p[rid][nxt - 1] + w * self.p[rid][nxt]
        return self.p[rid][nxt - 1] if nxt > 0 else self.p[rid][nxt]


def los_of_rows(mi_scene, tracks, rows):
    """rows: (t, tx_id, rx_id). Returns a list of 1, 0 or None (unknown)."""
    out = [None] * len(rows)
    idx, a, b = [], [], []
    for i, (t, tx, rx) in enumerate(rows):
        pa, pb = tracks.at(tx, t), tracks.at(rx, t)
        if pa is None or pb is None:
            continue
        idx.append(i)
        a.append(pa)
        b.append(pb)
    if idx:
        vis = line_of_sight(mi_scene, np.array(a), np.array(b))
        for i, v in zip(idx, vis):
            out[i] = 1 if v else 0
    return out


def path_gain_db(a_re, a_im, valid):
    """Gain [dB] of every link, g[rx, tx] = 10 log10(sum over its valid
    paths of |a|^2), from Sionna RT's Paths arrays: a (real, imaginary) is
    [rx, rx antenna, tx, tx antenna, path], valid is [rx, tx, path]. NaN
    where no path was found. (Broadcasting valid against a as it comes
    lines up the wrong axes: with as many transmitters as receivers it
    multiplied every link's power by the number of receivers that path slot
    is valid for, up to 10 log10(radios) dB too high.)"""
    a_re, a_im, valid = np.asarray(a_re), np.asarray(a_im), np.asarray(valid, dtype=bool)
    if a_re.ndim != 5 or valid.shape != (a_re.shape[0], a_re.shape[2], a_re.shape[4]):
        raise ValueError("path_gain_db: a %s and valid %s do not match" % (a_re.shape, valid.shape))
    power = ((a_re ** 2 + a_im ** 2) * valid[:, None, :, None, :]).sum(axis=(1, 3, 4))
    with np.errstate(divide="ignore"):
        g = 10.0 * np.log10(power)
    g[~np.isfinite(g)] = np.nan
    return g


def pair_kind(k1, k2):
    order = {"base": 0, "relay": 1, "robot": 2}
    a, b = sorted((k1, k2), key=lambda k: order.get(k, 3))
    return a + "-" + b


def read_csv(path):
    """(header cells, [(line text, cells) or (line text, None) for comments/blanks])."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    header, body = None, []
    for line in lines:
        s = line.strip()
        if not s or s.startswith("#"):
            body.append((line, None))  # kept as they are
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header = cells
            body.append((line, "header"))
        elif len(cells) != len(header):
            raise SystemExit("%s: a row with %d cells, the header has %d: %s" % (path, len(cells), len(header), line))
        else:
            body.append((line, cells))
    if header is None:
        raise SystemExit("%s: no header row" % path)
    return header, body


def load_tracks(mission_dir):
    """PoseTracks from radios.csv and poses.csv (rows the loader would skip,
    i.e. unknown radios or bad numbers, are skipped here too)."""
    h, body = read_csv(os.path.join(mission_dir, "radios.csv"))
    kinds = {}
    for _, cells in body:
        if isinstance(cells, list):
            kinds[cells[h.index("radio_id")]] = cells[h.index("kind")]
    h, body = read_csv(os.path.join(mission_dir, "poses.csv"))
    ci = [h.index(c) for c in ("t_s", "radio_id", "x_m", "y_m", "z_m")]
    rows = []
    for _, cells in body:
        if not isinstance(cells, list) or cells[ci[1]] not in kinds:
            continue
        try:
            vals = [float(cells[ci[k]]) for k in (0, 2, 3, 4)]
        except ValueError:
            continue
        if not all(np.isfinite(vals)):
            continue
        rows.append((vals[0], cells[ci[1]], vals[1], vals[2], vals[3]))
    return PoseTracks(kinds, rows)


def add_los_column(mission_dir, mi_scene):
    """Rewrites mission_dir/rss.csv with the `los` column; returns the
    per-pair-kind counts {kind: [n_rows, n_known, n_visible]}."""
    tracks = load_tracks(mission_dir)
    path = os.path.join(mission_dir, "rss.csv")
    header, body = read_csv(path)
    it, itx, irx = header.index("t_s"), header.index("tx_id"), header.index("rx_id")
    has_los = "los" in header
    ilos = header.index("los") if has_los else None
    data = [cells for _, cells in body if isinstance(cells, list)]
    rows = []
    for cells in data:
        try:
            t = float(cells[it])
        except ValueError:
            t = float("nan")
        rows.append((t, cells[itx], cells[irx]))
    ok = [i for i, r in enumerate(rows) if np.isfinite(r[0])]
    los = [None] * len(rows)
    for i, v in zip(ok, los_of_rows(mi_scene, tracks, [rows[i] for i in ok])):
        los[i] = v
    out, k = [], 0
    for line, cells in body:
        if cells is None:
            out.append(line)
        elif cells == "header":
            out.append(line if has_los else line.rstrip() + ",los")
        else:
            cell = "" if los[k] is None else str(los[k])
            if has_los:
                cells = list(cells)
                cells[ilos] = cell
                out.append(",".join(cells))
            else:
                out.append(line.rstrip() + "," + cell)
            k += 1
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(out) + "\n")
    os.replace(tmp, path)
    return share_by_pair_kind(tracks.kinds, rows, los)


def share_by_pair_kind(kinds, rows, los):
    stats = {}
    for (t, tx, rx), v in zip(rows, los):
        k = pair_kind(kinds.get(tx, "?"), kinds.get(rx, "?"))
        s = stats.setdefault(k, [0, 0, 0])
        s[0] += 1
        if v is not None:
            s[1] += 1
            s[2] += v
    return stats


def print_shares(name, stats, file=sys.stderr):
    print("%s: truly visible RSS rows per pair kind" % name, file=file)
    print("  %-12s %6s %6s %8s %7s" % ("pair kind", "rows", "known", "visible", "share"), file=file)
    for k in sorted(stats, key=lambda k: PAIR_KINDS.index(k) if k in PAIR_KINDS else 99):
        n, known, vis = stats[k]
        print("  %-12s %6d %6d %8d %6.1f%%" % (k, n, known, vis, 100.0 * vis / known if known else float("nan")),
              file=file)


def load_scene(mission_dir):
    import sionna.rt as rt  # registers the itu-radio-material BSDF of scene.xml
    xml = os.path.join(mission_dir, "scene", "scene.xml")
    if not os.path.exists(xml):
        raise SystemExit("%s: not found (the mission's ground-truth meshes)" % xml)
    return rt.load_scene(xml, merge_shapes=False).mi_scene


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    for d in argv:
        stats = add_los_column(d, load_scene(d))
        print_shares(os.path.basename(os.path.normpath(d)), stats)
        print("wrote %s" % os.path.join(d, "rss.csv"), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
