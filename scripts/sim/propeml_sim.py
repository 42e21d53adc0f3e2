#!/usr/bin/env python3
"""propeml_sim: simulates subterranean robot missions in the propeml-mission/1
format (docs/mission_format.md), with radio ground truth from Sionna RT.

    scripts/sim/run.sh --family mine --seed 1 --duration 480 --out data/missions/mine_a
    scripts/sim/run.sh --quick --out /tmp/quick          # a tiny mission, ~1 min

Scene families (parametric, randomised by --seed):
  mine    wide room-and-pillar limestone mine: drifts 12-18 m wide, 5-7 m high,
          pillars 8-14 m; ITU "marble" (limestone is CaCO3).
  urban   narrow concrete corridors (2-3 m wide, 3 m high) on a grid, some
          branches walled off, thin metal panels half across some corridors
          (ITU "concrete" + "metal").
  cave    an irregular tube (jittered cross-sections, 3-7 m across) along a
          random walk; ITU "very_dry_ground".

Robots drive routes through the scene at ~1 m/s from the base station and
drop a relay when their best RSS to every static radio falls below
--relay-threshold-dbm (as the SubT teams did). LiDAR scans come from ray
casting the same meshes (Mitsuba's ray_intersect) with Gaussian range noise.
RSS between every pair of radios, every --report-period seconds, is
tx_power + 10 log10(sum of |a|^2 over Sionna RT PathSolver paths: line of
sight, specular reflections up to --max-depth, first-order diffraction) plus
Gaussian measurement noise; reports below --sensitivity-dbm are omitted.
Each RSS row also gets its true geometric line of sight (`los`, 1/0: a ray
test of the tx-rx segment on the same meshes, scripts/sim/truth_los.py).
Everything is deterministic for a given --seed (PathSolver(deterministic=True),
numpy's seeded generator).
"""

import argparse
import math
import os
import struct
import sys
import time

import numpy as np

import mitsuba as mi

mi.set_variant("llvm_ad_mono_polarized")
import drjit as dr  # noqa: E402
import sionna.rt as rt  # noqa: E402
from sionna.rt.path_solvers.sb_candidate_generator import SBCandidateGenerator  # noqa: E402

import truth_los  # noqa: E402  (scripts/sim/truth_los.py: the true line of sight of the RSS rows)

# The specular-chain dedup table silently drops paths when too small; 2^26
# loses nothing measurable (1e6 by default).
SBCandidateGenerator.MIN_SPEC_COUNT_SIZE = 2 ** 26


# ----------------------------------------------------------------------------
# Geometry: solids as boxes or triangle meshes, written as PLY files

def box_mesh(lo, hi):
    """12 triangles of an axis-aligned box, normals outwards."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float64)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], dtype=np.int64)
    return v, f


def merge(meshes):
    verts, faces, off = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def write_ply(path, verts, faces):
    with open(path, "wb") as fh:
        fh.write(("ply\nformat binary_little_endian 1.0\nelement vertex %d\n"
                  "property float x\nproperty float y\nproperty float z\n"
                  "element face %d\nproperty list uchar int vertex_indices\nend_header\n"
                  % (len(verts), len(faces))).encode())
        fh.write(verts.astype("<f4").tobytes())
        rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
        rec["n"] = 3
        rec["i"] = faces
        fh.write(rec.tobytes())


class SceneSpec:
    """Solids grouped by ITU material, robot routes, the base position."""

    def __init__(self, family):
        self.family = family
        self.solids = {}  # material -> list of (verts, faces)
        self.routes = []  # per robot: list of waypoints (x, y) at floor level
        self.floor_z = 0.0
        self.base = None  # (x, y, z) of the base antenna
        self.description = ""

    def add(self, material, mesh):
        self.solids.setdefault(material, []).append(mesh)

    def write(self, directory):
        os.makedirs(os.path.join(directory, "meshes"), exist_ok=True)
        xml = ['<scene version="2.1.0">']
        for mat in sorted(self.solids):
            xml.append('  <bsdf type="itu-radio-material" id="mat-%s">'
                       '<string name="type" value="%s"/><float name="thickness" value="0.5"/></bsdf>'
                       % (mat, mat))
        for mat in sorted(self.solids):
            v, f = merge(self.solids[mat])
            write_ply(os.path.join(directory, "meshes", mat + ".ply"), v, f)
            xml.append('  <shape type="ply" id="mesh-solid-%s"><string name="filename" value="meshes/%s.ply"/>'
                       '<boolean name="face_normals" value="true"/><ref id="mat-%s" name="bsdf"/></shape>'
                       % (mat, mat, mat))
        xml.append("</scene>")
        path = os.path.join(directory, "scene.xml")
        with open(path, "w") as fh:
            fh.write("\n".join(xml) + "\n")
        return path


def grid_walk(rng, nx, ny, start, steps, blocked=frozenset()):
    """Random walk on grid nodes without immediate backtracking, avoiding
    blocked edges (frozensets of two nodes)."""
    path = [start]
    prev = None
    for _ in range(steps):
        x, y = path[-1]
        options = [(x + dx, y + dy) for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= x + dx < nx and 0 <= y + dy < ny]
        options = [o for o in options if frozenset((o, (x, y))) not in blocked]
        fwd = [o for o in options if o != prev]
        if fwd:
            options = fwd
        if not options:
            break
        prev = (x, y)
        path.append(options[rng.integers(len(options))])
    return path


def mine_scene(rng, n_robots):
    s = SceneSpec("mine")
    drift = rng.uniform(12.0, 18.0)
    pillar = rng.uniform(8.0, 14.0)
    height = rng.uniform(5.0, 7.0)
    nx, ny = 5, 3  # pillars
    pitch = drift + pillar
    length = drift + nx * pitch
    width = drift + ny * pitch
    for i in range(nx):
        for j in range(ny):
            if rng.random() < 0.12:
                continue  # a pillar mined out: a larger room
            cx = drift + pillar / 2 + i * pitch + rng.uniform(-1, 1)
            cy = drift + pillar / 2 + j * pitch + rng.uniform(-1, 1)
            hx = pillar / 2 + rng.uniform(-1, 1)
            hy = pillar / 2 + rng.uniform(-1, 1)
            s.add("marble", box_mesh((cx - hx, cy - hy, -1.0), (cx + hx, cy + hy, height + 1.0)))
    t = 3.0
    s.add("marble", box_mesh((-t, -t, -t), (length + t, width + t, 0.0)))  # floor
    s.add("marble", box_mesh((-t, -t, height), (length + t, width + t, height + t)))  # roof
    s.add("marble", box_mesh((-t, -t, 0), (0, width + t, height)))
    s.add("marble", box_mesh((length, -t, 0), (length + t, width + t, height)))
    s.add("marble", box_mesh((0, -t, 0), (length, 0, height)))
    s.add("marble", box_mesh((0, width, 0), (length, width + t, height)))
    node = lambda n: (drift / 2 + n[0] * pitch, drift / 2 + n[1] * pitch)  # noqa: E731
    s.base = (drift / 2, drift / 2, 1.5)
    for r in range(n_robots):
        walk = grid_walk(rng, nx + 1, ny + 1, (0, 0), 40)
        s.routes.append([node(n) for n in walk])
    s.description = ("room-and-pillar limestone mine %.0f x %.0f m, drifts %.1f m wide, %.1f m high, "
                     "pillars %.1f m" % (length, width, drift, height, pillar))
    return s


def urban_scene(rng, n_robots):
    s = SceneSpec("urban")
    width = rng.uniform(2.0, 3.0)
    height = 3.0
    pitch = rng.uniform(9.0, 13.0)
    nx, ny = 6, 4  # corridor grid nodes
    ext_x = (nx - 1) * pitch
    ext_y = (ny - 1) * pitch
    w2 = width / 2
    t = 2.0
    s.add("concrete", box_mesh((-w2 - t, -w2 - t, -t), (ext_x + w2 + t, ext_y + w2 + t, 0.0)))
    s.add("concrete", box_mesh((-w2 - t, -w2 - t, height), (ext_x + w2 + t, ext_y + w2 + t, height + t)))
    # solid blocks between corridors, and the outer walls
    for i in range(nx - 1):
        for j in range(ny - 1):
            s.add("concrete", box_mesh((i * pitch + w2, j * pitch + w2, 0.0),
                                       ((i + 1) * pitch - w2, (j + 1) * pitch - w2, height)))
    s.add("concrete", box_mesh((-w2 - t, -w2 - t, 0.0), (-w2, ext_y + w2 + t, height)))
    s.add("concrete", box_mesh((ext_x + w2, -w2 - t, 0.0), (ext_x + w2 + t, ext_y + w2 + t, height)))
    s.add("concrete", box_mesh((-w2, -w2 - t, 0.0), (ext_x + w2, -w2, height)))
    s.add("concrete", box_mesh((-w2, ext_y + w2, 0.0), (ext_x + w2, ext_y + w2 + t, height)))
    # walled-off branches (concrete plugs) and thin metal panels half across corridors
    blocked = set()
    edges = [((i, j), (i + 1, j)) for i in range(nx - 1) for j in range(ny)] + \
            [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    for a, b in edges:
        ax, ay = a[0] * pitch, a[1] * pitch
        bx, by = b[0] * pitch, b[1] * pitch
        mx, my = (ax + bx) / 2, (ay + by) / 2
        horizontal = a[1] == b[1]
        u = rng.random()
        if u < 0.12 and a != (0, 0):
            blocked.add(frozenset((a, b)))
            if horizontal:
                s.add("concrete", box_mesh((mx - 0.5, my - w2, 0), (mx + 0.5, my + w2, height)))
            else:
                s.add("concrete", box_mesh((mx - w2, my - 0.5, 0), (mx + w2, my + 0.5, height)))
        elif u < 0.35:
            side = 1.0 if rng.random() < 0.5 else -1.0  # from one wall to 0.2 w short of the axis
            if horizontal:
                y0, y1 = sorted((my + side * w2, my + side * 0.2 * width))
                s.add("metal", box_mesh((mx - 0.025, y0, 0), (mx + 0.025, y1, height)))
            else:
                x0, x1 = sorted((mx + side * w2, mx + side * 0.2 * width))
                s.add("metal", box_mesh((x0, my - 0.025, 0), (x1, my + 0.025, height)))
    s.base = (0.0, 0.0, 1.5)
    for r in range(n_robots):
        walk = grid_walk(rng, nx, ny, (0, 0), 40, frozenset(blocked))
        s.routes.append([(n[0] * pitch, n[1] * pitch) for n in walk])
    s.description = ("urban corridors %.1f m wide, %.0f m grid, %d x %d junctions, %d walled-off branches"
                     % (width, pitch, nx, ny, len(blocked)))
    return s


def cave_scene(rng, n_robots):
    s = SceneSpec("cave")
    # centre line: a random walk of 3 m steps with smoothly varying heading
    pts, heading, p = [], 0.0, np.array([0.0, 0.0])
    for _ in range(45):
        pts.append(p.copy())
        heading += rng.normal(0, 0.35)
        p = p + 3.0 * np.array([math.cos(heading), math.sin(heading)])
    pts = np.array(pts)
    ring_n = 14
    rings = []
    radius = rng.uniform(2.0, 3.5, size=len(pts))
    radius = np.convolve(radius, np.ones(5) / 5, mode="same")
    for k, c in enumerate(pts):
        d = pts[min(k + 1, len(pts) - 1)] - pts[max(k - 1, 0)]
        d = d / (np.linalg.norm(d) + 1e-9)
        n = np.array([-d[1], d[0]])
        ring = []
        for m in range(ring_n):
            a = 2 * math.pi * m / ring_n
            r = radius[k] * (1.0 + rng.uniform(-0.15, 0.15))
            # floor flattened at z = 0, roof an arch
            z = max(0.0, radius[k] * 0.9 + r * math.sin(a) * 0.9)
            off = r * math.cos(a)
            ring.append([c[0] + n[0] * off, c[1] + n[1] * off, z])
        rings.append(ring)
    verts = np.array(rings, dtype=np.float64).reshape(-1, 3)
    faces = []
    for k in range(len(rings) - 1):
        for m in range(ring_n):
            a, b = k * ring_n + m, k * ring_n + (m + 1) % ring_n
            c, d = a + ring_n, b + ring_n
            faces += [[a, c, b], [b, c, d]]
    for k in (0, len(rings) - 1):  # caps
        for m in range(1, ring_n - 1):
            faces.append([k * ring_n, k * ring_n + m, k * ring_n + m + 1])
    s.add("very_dry_ground", (verts, np.array(faces, dtype=np.int64)))
    s.base = (float(pts[1][0]), float(pts[1][1]), 1.5)
    for r in range(n_robots):
        s.routes.append([(float(q[0]), float(q[1])) for q in pts[1:-1]])
    s.description = "irregular cave tube, %d m long, 4-7 m across" % int(3 * len(pts))
    return s


FAMILIES = {"mine": mine_scene, "urban": urban_scene, "cave": cave_scene}


# ----------------------------------------------------------------------------
# Robots, LiDAR, radio

class Route:
    def __init__(self, waypoints, speed, start_s):
        self.wp = np.array(waypoints, dtype=np.float64)
        seg = np.linalg.norm(np.diff(self.wp, axis=0), axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.speed = speed
        self.start_s = start_s

    def at(self, t):
        s = min(max(0.0, (t - self.start_s) * self.speed), self.cum[-1])
        i = min(int(np.searchsorted(self.cum, s, side="right")) - 1, len(self.wp) - 2)
        if i < 0:
            return self.wp[0].copy()
        w = (s - self.cum[i]) / max(self.cum[i + 1] - self.cum[i], 1e-9)
        return (1 - w) * self.wp[i] + w * self.wp[i + 1]


def lidar_directions(beams, azimuths):
    el = np.radians(np.linspace(-15.0, 15.0, beams))
    az = np.linspace(0, 2 * math.pi, azimuths, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)


def lidar_scan(mi_scene, origin, dirs, max_range, noise_m, rng):
    n = len(dirs)
    o = mi.Point3f(np.full(n, origin[0], np.float32), np.full(n, origin[1], np.float32),
                   np.full(n, origin[2], np.float32))
    d = mi.Vector3f(dirs[:, 0].astype(np.float32), dirs[:, 1].astype(np.float32), dirs[:, 2].astype(np.float32))
    si = mi_scene.ray_intersect(mi.Ray3f(o, d))
    t = np.array(si.t, dtype=np.float64)
    ok = np.isfinite(t) & (t < max_range) & (t > 0.3)
    r = t[ok] + rng.normal(0, noise_m, size=int(ok.sum()))
    return (np.asarray(origin)[None, :] + dirs[ok] * r[:, None]).astype(np.float32)


def write_pcd(path, pts):
    with open(path, "wb") as fh:
        fh.write(("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n"
                  "TYPE F F F\nCOUNT 1 1 1\nWIDTH %d\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\n"
                  "DATA binary\n" % (len(pts), len(pts))).encode())
        fh.write(np.ascontiguousarray(pts, dtype="<f4").tobytes())


class Radio:
    def __init__(self, rid, kind, power_dbm, position):
        self.id, self.kind, self.power_dbm = rid, kind, power_dbm
        self.position = np.asarray(position, dtype=np.float64)


def path_gains_db(scene, solver, radios, args):
    """Gain [dB] between every pair of radios (one PathSolver call: every
    radio a transmitter and a receiver). NaN where no path was found."""
    for name in list(scene.transmitters) + list(scene.receivers):
        scene.remove(name)
    for r in radios:
        p = [float(v) for v in r.position]
        scene.add(rt.Transmitter(name="tx-" + r.id, position=mi.Point3f(p), power_dbm=r.power_dbm))
        scene.add(rt.Receiver(name="rx-" + r.id, position=mi.Point3f(p)))
    paths = solver(scene=scene, max_depth=args.max_depth, samples_per_src=args.samples_per_src,
                   max_num_paths_per_src=args.max_paths_per_src, los=True, specular_reflection=True,
                   diffuse_reflection=False, refraction=False, diffraction=True, seed=args.seed)
    a_re, a_im = paths.a
    return truth_los.path_gain_db(a_re, a_im, paths.valid)  # g[rx, tx]


# ----------------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="mission directory to write")
    ap.add_argument("--family", choices=sorted(FAMILIES), default="mine")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--name", default=None)
    ap.add_argument("--quick", action="store_true",
                    help="a tiny mission: 40 s, one robot, coarse LiDAR and ray tracing (~1 min)")
    ap.add_argument("--duration", type=float, default=480.0, help="mission length [s]")
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--speed", type=float, default=1.0, help="robot speed [m/s]")
    ap.add_argument("--report-period", type=float, default=1.0, help="RSS reports every ... [s]")
    ap.add_argument("--scan-period", type=float, default=4.0, help="a LiDAR scan per robot every ... [s]")
    ap.add_argument("--pose-period", type=float, default=0.5, help="a pose row per robot every ... [s]")
    ap.add_argument("--lidar-beams", type=int, default=16)
    ap.add_argument("--lidar-azimuths", type=int, default=256)
    ap.add_argument("--lidar-range", type=float, default=60.0)
    ap.add_argument("--lidar-noise", type=float, default=0.03, help="range noise sigma [m]")
    ap.add_argument("--frequency", type=float, default=2.4e9)
    ap.add_argument("--tx-power-dbm", type=float, default=20.0)
    ap.add_argument("--relay-power-dbm", type=float, default=17.0)
    ap.add_argument("--noise-floor-dbm", type=float, default=-94.0)
    ap.add_argument("--sensitivity-dbm", type=float, default=-92.0)
    ap.add_argument("--rss-noise-db", type=float, default=2.0, help="measurement noise sigma [dB]")
    ap.add_argument("--relay-threshold-dbm", type=float, default=-75.0)
    ap.add_argument("--relays-per-robot", type=int, default=3)
    ap.add_argument("--max-depth", type=int, default=5)
    ap.add_argument("--samples-per-src", type=int, default=100000)
    ap.add_argument("--max-paths-per-src", type=int, default=2000000)
    ap.add_argument("--threads", type=int, default=0,
                    help="Dr.Jit worker threads (0: all cores). Results are bit-identical between runs "
                         "only with 1: multi-threaded reductions add in a varying order (~0.1 dB)")
    args = ap.parse_args(argv)
    if args.threads > 0:
        dr.set_thread_count(args.threads)
    if args.quick:
        args.duration = min(args.duration, 40.0)
        args.robots = 1
        args.lidar_azimuths = 128
        args.scan_period = 4.0
        args.samples_per_src = 20000
        args.max_depth = 3
    name = args.name or "%s_seed%d%s" % (args.family, args.seed, "_quick" if args.quick else "")

    rng = np.random.default_rng(args.seed)
    spec = FAMILIES[args.family](rng, args.robots)
    out = args.out
    os.makedirs(os.path.join(out, "clouds"), exist_ok=True)
    scene_dir = os.path.join(out, "scene")
    xml = spec.write(scene_dir)
    scene = rt.load_scene(xml, merge_shapes=False)
    scene.frequency = args.frequency
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    solver = rt.PathSolver(deterministic=True)

    antenna_h, lidar_h, relay_h = 0.9, 0.7, 0.3
    routes = [Route(r, args.speed, 2.0 * k) for k, r in enumerate(spec.routes)]
    robot_ids = ["robot%d" % (k + 1) for k in range(len(routes))]
    statics = [Radio("base", "base", args.tx_power_dbm, spec.base)]
    robots = [Radio(rid, "robot", args.tx_power_dbm, (0, 0, 0)) for rid in robot_ids]
    relays_dropped = {rid: 0 for rid in robot_ids}
    dirs = lidar_directions(args.lidar_beams, args.lidar_azimuths)

    poses, scans, rss = [], [], []
    poses.append((0.0, "base") + tuple(spec.base))
    n_steps = int(round(args.duration / args.report_period)) + 1
    next_scan = {rid: 0.5 * k for k, rid in enumerate(robot_ids)}
    next_pose = 0.0
    t0 = time.time()
    ray_time = 0.0
    for step in range(n_steps):
        t = step * args.report_period
        for rad, route in zip(robots, routes):
            xy = route.at(t)
            rad.position = np.array([xy[0], xy[1], spec.floor_z + antenna_h])
        # poses at their own rate (between report steps too)
        while next_pose <= t + 1e-9:
            for rad, route in zip(robots, routes):
                xy = route.at(next_pose)
                poses.append((next_pose, rad.id, xy[0], xy[1], spec.floor_z + antenna_h))
            next_pose += args.pose_period
        # LiDAR
        for rad, route in zip(robots, routes):
            if t + 1e-9 >= next_scan[rad.id]:
                xy = route.at(t)
                origin = np.array([xy[0], xy[1], spec.floor_z + lidar_h])
                pts = lidar_scan(scene.mi_scene, origin, dirs, args.lidar_range, args.lidar_noise, rng)
                fname = "clouds/%s_%06d.pcd" % (rad.id, int(round(t * 10)))
                write_pcd(os.path.join(out, fname), pts)
                scans.append((t, rad.id, origin[0], origin[1], origin[2], fname))
                next_scan[rad.id] += args.scan_period
        # radio: every pair, both directions, one ray-tracing call
        radios = statics + robots
        r0 = time.time()
        g = path_gains_db(scene, solver, radios, args)
        ray_time += time.time() - r0
        best = {rid: -np.inf for rid in robot_ids}
        for i, tx in enumerate(radios):
            for j, rx in enumerate(radios):
                if i == j or np.linalg.norm(tx.position - rx.position) < 0.5 or np.isnan(g[j, i]):
                    continue
                level = tx.power_dbm + g[j, i] + rng.normal(0, args.rss_noise_db)
                if rx.kind == "robot" and tx.kind != "robot":
                    best[rx.id] = max(best[rx.id], level)
                if level >= args.sensitivity_dbm:
                    rss.append((t, tx.id, rx.id, level))
        # relay drops: every static radio is out of reach
        for rad in robots:
            if best[rad.id] < args.relay_threshold_dbm and relays_dropped[rad.id] < args.relays_per_robot:
                relays_dropped[rad.id] += 1
                rid = "relay_%s_%d" % (rad.id, relays_dropped[rad.id])
                p = (rad.position[0], rad.position[1], spec.floor_z + relay_h)
                statics.append(Radio(rid, "relay", args.relay_power_dbm, p))
                poses.append((t, rid) + tuple(p))
        if step % 20 == 0 or step == n_steps - 1:
            print("t = %5.0f s  radios %d  reports %d  scans %d  (%.0f s elapsed, ray tracing %.0f s)"
                  % (t, len(radios), len(rss), len(scans), time.time() - t0, ray_time), file=sys.stderr)

    # --- write the mission
    all_radios = statics + robots
    with open(os.path.join(out, "mission.yaml"), "w") as fh:
        fh.write("format: propeml-mission/1\nname: %s\nframe_id: map\ncarrier_frequency_hz: %.6g\n"
                 "noise_floor_dbm: %g\ndescription: \"%s\"\nscene: %s\nseed: %d\ngenerator: \"%s\"\n"
                 % (name, args.frequency, args.noise_floor_dbm, spec.description, spec.family, args.seed,
                    "scripts/sim/run.sh " + " ".join(argv if argv is not None else sys.argv[1:])))
    with open(os.path.join(out, "radios.csv"), "w") as fh:
        fh.write("radio_id,kind,tx_power_dbm\n")
        for r in all_radios:
            fh.write("%s,%s,%g\n" % (r.id, r.kind, r.power_dbm))
    with open(os.path.join(out, "poses.csv"), "w") as fh:
        fh.write("t_s,radio_id,x_m,y_m,z_m\n")
        for p in sorted(poses, key=lambda p: p[0]):
            fh.write("%.3f,%s,%.3f,%.3f,%.3f\n" % p)
    with open(os.path.join(out, "scans.csv"), "w") as fh:
        fh.write("t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n")
        for s in scans:
            fh.write("%.3f,%s,%.3f,%.3f,%.3f,%s\n" % s)
    with open(os.path.join(out, "rss.csv"), "w") as fh:
        fh.write("t_s,tx_id,rx_id,rss_dbm\n")
        for r in rss:
            fh.write("%.3f,%s,%s,%.2f\n" % r)
    # the `los` column: the same code as scripts/sim/run.sh --truth-los-only, on
    # the rows and positions as written (the replay's positions)
    truth_los.print_shares(name, truth_los.add_los_column(out, scene.mi_scene))
    print("wrote %s: %d radios (%d relays dropped), %d scans, %d RSS reports, %.0f s (ray tracing %.0f s)"
          % (out, len(all_radios), sum(relays_dropped.values()), len(scans), len(rss), time.time() - t0,
             ray_time), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
