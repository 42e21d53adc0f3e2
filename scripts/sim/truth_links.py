#!/usr/bin/env python3
"""truth_links: the radio truth between every pair of points along a
mission's robot routes, for evaluating relay policies (propeml_relays).

    scripts/sim/run.sh --truth-links-only MISSION_DIR [--spacing-m 2] [--batch 8]

Writes two optional files into MISSION_DIR (docs/mission_format.md):

  route_points.csv  point_id,x_m,y_m,z_m,robot_id,t_s
      a point every --spacing-m metres of path along each robot's route
      (poses.csv, the robot's antenna positions, so at antenna height), the
      first at the robot's first pose; t_s is when the robot is there first;
      plus each base station (robot_id empty, t_s its first pose row).
  truth_links.csv   a,b,path_gain_db
      the ray-traced path gain between every unordered pair of points (one
      row per pair, a < b in file order of route_points.csv), as the
      simulator computes RSS: 10 log10(sum over Sionna RT paths of |a|^2) with
      the same solver settings (line of sight, specular reflections up to
      --max-depth, first-order diffraction, --samples-per-src rays), the two
      directions combined as the mean of their linear gains. A pair whose
      gain is below --min-gain-db (the sensitivity minus the strongest
      transmit power: -92 - 20 dBm) or has no path is omitted: no link.

Every point is a transmitter and a receiver; the solver is called once per
batch of --batch transmitters (all points receive), which bounds the path
buffer's memory. Deterministic with --threads 1.
"""

import argparse
import math
import os
import sys
import time

import numpy as np

import mitsuba as mi

if mi.variant() is None:
    mi.set_variant("llvm_ad_mono_polarized")
import drjit as dr  # noqa: E402
import sionna.rt as rt  # noqa: E402
from sionna.rt.path_solvers.sb_candidate_generator import SBCandidateGenerator  # noqa: E402

import truth_los  # noqa: E402  (the mission's CSV reader)

SBCandidateGenerator.MIN_SPEC_COUNT_SIZE = 2 ** 26


def mission_yaml(mission_dir):
    out = {}
    with open(os.path.join(mission_dir, "mission.yaml")) as fh:
        for line in fh:
            line = line.split("#", 1)[0].strip()
            if ":" in line:
                k, v = line.split(":", 1)
                out[k.strip()] = v.strip().strip('"')
    return out


def route_points(mission_dir, spacing_m):
    """[(point_id, xyz, robot_id, t_s)]: bases first, then each robot's route
    sampled every spacing_m of path length."""
    h, body = truth_los.read_csv(os.path.join(mission_dir, "radios.csv"))
    kinds = {}
    for _, cells in body:
        if isinstance(cells, list):
            kinds[cells[h.index("radio_id")]] = cells[h.index("kind")]
    h, body = truth_los.read_csv(os.path.join(mission_dir, "poses.csv"))
    ci = [h.index(c) for c in ("t_s", "radio_id", "x_m", "y_m", "z_m")]
    rows = {}
    for _, cells in body:
        if not isinstance(cells, list) or cells[ci[1]] not in kinds:
            continue
        try:
            t, x, y, z = (float(cells[ci[k]]) for k in (0, 2, 3, 4))
        except ValueError:
            continue
        if all(math.isfinite(v) for v in (t, x, y, z)):
            rows.setdefault(cells[ci[1]], []).append((t, np.array([x, y, z])))
    points = []
    for rid in sorted(r for r in rows if kinds[r] == "base"):
        t, p = min(rows[rid], key=lambda e: e[0])
        points.append((rid, p, "", t))
    for rid in sorted(r for r in rows if kinds[r] == "robot"):
        track = sorted(rows[rid], key=lambda e: e[0])
        n = 0
        # walk the polyline; a point at arc length 0, spacing, 2 spacing, ...
        points.append(("%s_p%04d" % (rid, n), track[0][1], rid, track[0][0]))
        n += 1
        acc, next_s = 0.0, spacing_m  # path length at the segment's start; of the next point
        for (t0, p0), (t1, p1) in zip(track, track[1:]):
            seg = float(np.linalg.norm(p1 - p0))
            while seg > 0 and next_s <= acc + seg + 1e-9:
                w = (next_s - acc) / seg
                points.append(("%s_p%04d" % (rid, n), p0 + w * (p1 - p0), rid, t0 + w * (t1 - t0)))
                n += 1
                next_s += spacing_m
            acc += seg
    return points


def gains_db(scene, solver, positions, tx_index, args):
    """g[rx, k] [dB] for the transmitters positions[tx_index[k]] and every
    point a receiver (NaN: no path)."""
    for name in list(scene.transmitters) + list(scene.receivers):
        scene.remove(name)
    for k, i in enumerate(tx_index):
        scene.add(rt.Transmitter(name="tx-%d" % k, position=mi.Point3f([float(v) for v in positions[i]]),
                                 power_dbm=0.0))
    for j, p in enumerate(positions):
        scene.add(rt.Receiver(name="rx-%d" % j, position=mi.Point3f([float(v) for v in p])))
    paths = solver(scene=scene, max_depth=args.max_depth, samples_per_src=args.samples_per_src,
                   max_num_paths_per_src=args.max_paths_per_src, los=True, specular_reflection=True,
                   diffuse_reflection=False, refraction=False, diffraction=True, seed=args.seed)
    a_re, a_im = paths.a
    valid = np.array(paths.valid)
    # the path buffer is per source, shared by all receivers: when full,
    # paths vanish without a word, so a nearly full one is an error
    per_src = valid.sum(axis=(0, 2))
    if per_src.max() >= 0.95 * args.max_paths_per_src:
        raise SystemExit("truth_links: a transmitter found %d paths, the buffer holds %d: raise --max-paths-per-src"
                         % (per_src.max(), args.max_paths_per_src))
    gains_db.max_paths_seen = max(getattr(gains_db, "max_paths_seen", 0), int(per_src.max()))
    return truth_los.path_gain_db(a_re, a_im, valid)  # g[rx, k]


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission", help="a simulated mission directory (with scene/)")
    ap.add_argument("--spacing-m", type=float, default=2.0, help="route point spacing along the path [m]")
    ap.add_argument("--batch", type=int, default=8, help="transmitters per solver call")
    ap.add_argument("--max-depth", type=int, default=5)
    ap.add_argument("--samples-per-src", type=int, default=100000)
    ap.add_argument("--max-paths-per-src", type=int, default=400000,
                    help="path buffer per transmitter (all receivers share it; memory grows with batch x this)")
    ap.add_argument("--min-gain-db", type=float, default=-112.0,
                    help="pairs below this gain are omitted (sensitivity -92 dBm minus 20 dBm transmit power)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0, help="Dr.Jit threads (0: all cores; 1: bit-identical runs)")
    ap.add_argument("--max-points", type=int, default=0, help="only the first N points (a quick look)")
    args = ap.parse_args(argv)
    if not (0.1 <= args.spacing_m <= 100.0):
        ap.error("--spacing-m = %g: must be in [0.1, 100]" % args.spacing_m)
    if args.batch < 1:
        ap.error("--batch = %d: must be >= 1" % args.batch)
    if args.threads > 0:
        dr.set_thread_count(args.threads)
    d = args.mission
    xml = os.path.join(d, "scene", "scene.xml")
    if not os.path.exists(xml):
        raise SystemExit("%s: not found (truth links need the mission's ground-truth meshes)" % xml)
    meta = mission_yaml(d)
    points = route_points(d, args.spacing_m)
    if args.max_points > 0:
        points = points[:args.max_points]
    if len(points) < 2:
        raise SystemExit("%s: fewer than two route points (no robot poses?)" % d)
    scene = rt.load_scene(xml, merge_shapes=False)
    scene.frequency = float(meta.get("carrier_frequency_hz", "2.4e9"))
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    solver = rt.PathSolver(deterministic=True)
    pos = [p[1] for p in points]
    n = len(pos)
    g = np.full((n, n), np.nan)  # g[rx, tx]
    t0 = time.time()
    for b0 in range(0, n, args.batch):
        idx = list(range(b0, min(n, b0 + args.batch)))
        g[:, idx] = gains_db(scene, solver, pos, idx, args)
        print("truth_links: %d / %d transmitters, %.0f s" % (idx[-1] + 1, n, time.time() - t0), file=sys.stderr)
    with open(os.path.join(d, "route_points.csv.tmp"), "w") as fh:
        fh.write("point_id,x_m,y_m,z_m,robot_id,t_s\n")
        for pid, p, rid, t in points:
            fh.write("%s,%.3f,%.3f,%.3f,%s,%.3f\n" % (pid, p[0], p[1], p[2], rid, t))
    kept = 0
    asym = []
    with open(os.path.join(d, "truth_links.csv.tmp"), "w") as fh:
        fh.write("a,b,path_gain_db\n")
        for i in range(n):
            for j in range(i + 1, n):
                lin = [10.0 ** (v / 10.0) for v in (g[i, j], g[j, i]) if np.isfinite(v)]
                if not lin:
                    continue
                if len(lin) == 2:
                    asym.append(abs(g[i, j] - g[j, i]))
                gain = 10.0 * math.log10(sum(lin) / len(lin))
                if gain < args.min_gain_db:
                    continue
                fh.write("%s,%s,%.2f\n" % (points[i][0], points[j][0], gain))
                kept += 1
    os.replace(os.path.join(d, "route_points.csv.tmp"), os.path.join(d, "route_points.csv"))
    os.replace(os.path.join(d, "truth_links.csv.tmp"), os.path.join(d, "truth_links.csv"))
    pairs = n * (n - 1) // 2
    print("wrote %s/route_points.csv (%d points) and truth_links.csv (%d of %d pairs at or above %g dB; "
          "the two directions differ by %.2f dB on average, %.2f at most); %d solver calls, at most %d paths "
          "per transmitter, %.0f s"
          % (d, n, kept, pairs, args.min_gain_db, float(np.mean(asym)) if asym else float("nan"),
             float(np.max(asym)) if asym else float("nan"), (n + args.batch - 1) // args.batch, gains_db.max_paths_seen, time.time() - t0),
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
