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
  mixed   one course whose passages change kind along the way, as the DARPA
          SubT Final's did: from the base ~70-120 m of urban concrete corridors
          (2.5-3 m wide, 3 m high, a bypass loop, a cross junction with two
          dead-end stubs, one thin metal panel), opening into a limestone
          drift (marble, 12-16 m wide, 5-6 m high, 40-80 m long, 2-4 pillars),
          then through a doorway into a cave tube (very_dry_ground, as `cave`
          with a flat floor, 4-7 m across) for the last ~40 % of the course
          (routes of 260-320 m with the detours).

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


def tube_faces(n_rings, ring_n, capped):
    """Triangles of a tube of n_rings rings of ring_n vertices each (vertex
    k * ring_n + m), the rings joined in order, and a fan over each ring in
    `capped`."""
    faces = []
    for k in range(n_rings - 1):
        for m in range(ring_n):
            a, b = k * ring_n + m, k * ring_n + (m + 1) % ring_n
            c, d = a + ring_n, b + ring_n
            faces += [[a, c, b], [b, c, d]]
    for k in capped:
        for m in range(1, ring_n - 1):
            faces.append([k * ring_n, k * ring_n + m, k * ring_n + m + 1])
    return faces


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
    faces = tube_faces(len(rings), ring_n, (0, len(rings) - 1))  # both ends capped
    s.add("very_dry_ground", (verts, np.array(faces, dtype=np.int64)))
    s.base = (float(pts[1][0]), float(pts[1][1]), 1.5)
    for r in range(n_robots):
        s.routes.append([(float(q[0]), float(q[1])) for q in pts[1:-1]])
    s.description = "irregular cave tube, %d m long, 4-7 m across" % int(3 * len(pts))
    return s


def fill_complement(lo, hi, holes, z0, z1):
    """Boxes (z0..z1) filling the rectangle lo..hi except the union of the
    rectangles `holes` ((x0, y0, x1, y1), the free space), by cutting it
    into the cells of every hole edge and merging solid cells along x."""
    xs = sorted({lo[0], hi[0]} | {min(max(v, lo[0]), hi[0]) for h in holes for v in (h[0], h[2])})
    ys = sorted({lo[1], hi[1]} | {min(max(v, lo[1]), hi[1]) for h in holes for v in (h[1], h[3])})
    boxes = []
    for j in range(len(ys) - 1):
        cy = (ys[j] + ys[j + 1]) / 2
        run = None
        for i in range(len(xs) - 1):
            cx = (xs[i] + xs[i + 1]) / 2
            free = any(h[0] < cx < h[2] and h[1] < cy < h[3] for h in holes)
            if not free and run is None:
                run = xs[i]
            if (free or i == len(xs) - 2) and run is not None:
                end = xs[i] if free else xs[i + 1]
                boxes.append(box_mesh((run, ys[j], z0), (end, ys[j + 1], z1)))
                run = None
    return boxes


def _inside(poly, p):
    """Point in polygon (even-odd), 2-D."""
    x, y = p
    inside = False
    for k in range(len(poly)):
        (x0, y0), (x1, y1) = poly[k], poly[k - 1]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def mixed_scene(rng, n_robots):
    """One course whose passages change kind along the way (as the DARPA SubT
    Final's did): from the base an urban section (concrete corridors, a
    bypass loop, a cross junction with two dead-end stubs, one thin metal
    panel), opening into a limestone mine drift with pillars, narrowing
    through a doorway into a natural cave tube for the last ~40 % of the
    route. Everything runs along +x; the sections share walls with openings."""
    s = SceneSpec("mixed")
    t = 2.0
    total = rng.uniform(255.0, 290.0)  # route length along the main course [m]
    # --- mine section (laid out first: its length decides the urban one's)
    mw = rng.uniform(12.0, 16.0)
    mh = rng.uniform(5.0, 6.0)
    n_p = int(rng.integers(2, 5))
    gaps = rng.uniform(7.0, 10.0, size=n_p + 1)
    plen = rng.uniform(6.0, 10.0, size=n_p)
    pwid = rng.uniform(0.3, 0.45, size=n_p) * mw
    mine_len = float(gaps.sum() + plen.sum())
    mine_route_est = mine_len + 4.0 * n_p  # the detours round the pillars
    # --- urban section: main corridor along y = 0 from the base (x = 0)
    uw = rng.uniform(2.5, 3.0)
    uh = 3.0
    w2 = uw / 2
    j1 = rng.uniform(12.0, 18.0)  # bypass loop from j1 to j2, at y = side * loop_d
    j2 = j1 + rng.uniform(18.0, 26.0)
    j3 = j2 + rng.uniform(10.0, 16.0)  # cross junction with two dead-end stubs
    loop_d = rng.uniform(10.0, 13.0)
    side = 1.0 if rng.random() < 0.5 else -1.0
    stubs = rng.uniform(8.0, 14.0, size=2)
    urban_len = float(np.clip(0.6 * total - mine_route_est, j3 + 12.0, 120.0))
    x_m0 = urban_len
    x_m1 = x_m0 + mine_len
    holes = [(-w2, -w2, x_m0, w2),  # main corridor (open into the mine)
             (j1 - w2, min(0.0, side * loop_d) - w2, j1 + w2, max(0.0, side * loop_d) + w2),
             (j2 - w2, min(0.0, side * loop_d) - w2, j2 + w2, max(0.0, side * loop_d) + w2),
             (j1 - w2, side * loop_d - w2, j2 + w2, side * loop_d + w2),
             (j3 - w2, -stubs[0] - w2, j3 + w2, stubs[1] + w2)]
    y_lo = min(-loop_d if side < 0 else 0.0, -stubs[0]) - w2 - t
    y_hi = max(loop_d if side > 0 else 0.0, stubs[1]) + w2 + t
    u_lo, u_hi = (-w2 - t, y_lo), (x_m0, y_hi)
    for b in fill_complement(u_lo, u_hi, holes, 0.0, uh):
        s.add("concrete", b)
    s.add("concrete", box_mesh((u_lo[0], u_lo[1], -t), (u_hi[0], u_hi[1], 0.0)))
    s.add("concrete", box_mesh((u_lo[0], u_lo[1], uh), (u_hi[0], u_hi[1], uh + t)))
    panel = rng.uniform(j1 + 4.0, j2 - 4.0)  # on the main corridor, beside the loop
    ps = 1.0 if rng.random() < 0.5 else -1.0  # from one wall to 0.2 w short of the axis
    y0, y1 = sorted((ps * w2, ps * 0.2 * uw))
    s.add("metal", box_mesh((panel - 0.025, y0, 0.0), (panel + 0.025, y1, uh)))
    # --- mine drift x_m0..x_m1, |y| < mw / 2, pillars on its axis
    m2 = mw / 2
    s.add("marble", box_mesh((x_m0 - t, -m2 - t, -t), (x_m1 + t, m2 + t, 0.0)))  # floor
    s.add("marble", box_mesh((x_m0 - t, -m2 - t, mh), (x_m1 + t, m2 + t, mh + t)))  # roof
    s.add("marble", box_mesh((x_m0 - t, -m2 - t, 0.0), (x_m1 + t, -m2, mh)))
    s.add("marble", box_mesh((x_m0 - t, m2, 0.0), (x_m1 + t, m2 + t, mh)))
    # the wall towards the urban part, with the corridor's opening
    s.add("marble", box_mesh((x_m0 - t, -m2, 0.0), (x_m0, -w2, mh)))
    s.add("marble", box_mesh((x_m0 - t, w2, 0.0), (x_m0, m2, mh)))
    s.add("marble", box_mesh((x_m0 - t, -w2, uh), (x_m0, w2, mh)))
    pillars, x = [], x_m0 + gaps[0]
    for k in range(n_p):
        cy = rng.uniform(-0.5, 0.5)
        pillars.append((x, x + plen[k], cy, pwid[k] / 2))
        s.add("marble", box_mesh((x, cy - pwid[k] / 2, -1.0), (x + plen[k], cy + pwid[k] / 2, mh + 1.0)))
        x += plen[k] + gaps[k + 1]
    # --- cave tube from the far wall of the drift (x_m1..x_m1 + t, a doorway
    # cut into it), along a random walk of 3 m steps; ring 0 sits inside the
    # wall, so the tube's open end is sealed by it
    cave_len = 0.4 * total
    n_rings = int(math.ceil(cave_len / 3.0)) + 2
    pts, heading, p = [], 0.0, np.array([x_m1 + t / 2, 0.0])
    for k in range(n_rings):
        pts.append(p.copy())
        if k >= 2:  # straight through the doorway, then wandering, never back towards the mine
            heading = float(np.clip(heading + rng.normal(0, 0.35), -1.0, 1.0))
        p = p + 3.0 * np.array([math.cos(heading), math.sin(heading)])
    pts = np.array(pts)
    ring_n = 14
    radius = rng.uniform(2.0, 3.5, size=len(pts))
    radius = np.convolve(np.pad(radius, 2, mode="edge"), np.ones(5) / 5, mode="valid")
    rings = []
    for k, c in enumerate(pts):
        d = pts[min(k + 1, len(pts) - 1)] - pts[max(k - 1, 0)]
        d = d / (np.linalg.norm(d) + 1e-9)
        n = np.array([-d[1], d[0]])
        ring = []
        for m in range(ring_n):
            a = 2 * math.pi * m / ring_n
            r = radius[k] * (1.0 + rng.uniform(-0.15, 0.15))
            # as cave_scene's, lowered by 0.3 radius so the floor is flat (z = 0) across ~1.2 radius
            z = max(0.0, radius[k] * 0.9 + r * math.sin(a) * 0.9 - 0.3 * radius[k])
            off = r * math.cos(a)
            ring.append([c[0] + n[0] * off, c[1] + n[1] * off, z])
        rings.append(ring)
    verts = np.array(rings, dtype=np.float64).reshape(-1, 3)
    faces = tube_faces(len(rings), ring_n, (len(rings) - 1,))  # the far end capped; the near end is the doorway
    s.add("very_dry_ground", (verts, np.array(faces, dtype=np.int64)))
    # the doorway: the largest rectangle |y| < dw, 0 < z < dh (of a few
    # proportions) inside ring 0's cross-section (y, z), with a 10 cm margin
    ring0 = [(v[1], v[2]) for v in rings[0]]
    best = (0.0, 0.0, 0.0)
    for dw in np.arange(0.6, 3.0, 0.1):
        for dh in np.arange(1.8, 6.0, 0.1):
            edge = [(sy * dw, z) for sy in (-1, 1) for z in np.linspace(0.05, dh, 12)] + \
                   [(y, dh) for y in np.linspace(-dw, dw, 12)]
            if all(_inside(ring0, (y + 0.1 * np.sign(y), z + 0.1 * (z >= dh - 1e-9))) for y, z in edge):
                if dw * dh > best[0]:
                    best = (dw * dh, dw, dh)
    _, dw, dh = best
    assert dw > 0, "no doorway fits the cave's first ring"
    wall_top = max(mh, float(verts[:, 2].max())) + t
    s.add("marble", box_mesh((x_m1, -m2 - t, -t), (x_m1 + t, -dw, wall_top)))
    s.add("marble", box_mesh((x_m1, dw, -t), (x_m1 + t, m2 + t, wall_top)))
    s.add("marble", box_mesh((x_m1, -dw, dh), (x_m1 + t, dw, wall_top)))
    s.add("marble", box_mesh((x_m1, -dw, -t), (x_m1 + t, dw, 0.0)))
    # --- routes: the base's dead end, the urban main corridor or the loop
    # (robots alternate, the first one's chosen at random), round each pillar
    # on a random side, the drift's far end, the cave's centre line
    s.base = (0.0, 0.0, 1.5)
    first_loop = rng.random() < 0.5
    for r in range(n_robots):
        wp = [(0.0, 0.0), (j1, 0.0)]
        if (r % 2 == 0) == first_loop:
            wp += [(j1, side * loop_d), (j2, side * loop_d)]
        wp += [(j2, 0.0), (x_m0, 0.0)]
        for (p0, p1, cy, hw), g0, g1 in zip(pillars, gaps[:-1], gaps[1:]):
            sgn = 1.0 if rng.random() < 0.5 else -1.0
            ys = (cy + sgn * (hw + m2)) / 2  # the middle of the passage beside the pillar
            wp += [(p0 - g0 / 2, 0.0), (p0, ys), (p1, ys), (p1 + g1 / 2, 0.0)]
        wp += [(float(q[0]), float(q[1])) for q in pts[:-1]]
        dedup = [wp[0]]
        for q in wp[1:]:
            if math.hypot(q[0] - dedup[-1][0], q[1] - dedup[-1][1]) > 1e-6:
                dedup.append(q)
        s.routes.append(dedup)
    s.description = ("mixed course: urban concrete corridors %.1f m wide, 3 m high, %.0f m (a bypass loop "
                     "%.0f m off the main corridor, a cross junction, one metal panel), a limestone drift "
                     "%.0f m long, %.1f m wide, %.1f m high with %d pillars, a cave tube %.0f m long, "
                     "4-7 m across, entered by a %.1f x %.1f m doorway"
                     % (uw, urban_len, loop_d, mine_len, mw, mh, n_p, 3.0 * (n_rings - 1), 2 * dw, dh))
    return s


FAMILIES = {"mine": mine_scene, "urban": urban_scene, "cave": cave_scene, "mixed": mixed_scene}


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
    ap.add_argument("--family", choices=sorted(FAMILIES), default="mine",
                    help="scene family: mine (room and pillar), urban (corridor grid), cave (tube), "
                         "mixed (urban corridors, then a mine drift, then a cave tube along one course)")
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
