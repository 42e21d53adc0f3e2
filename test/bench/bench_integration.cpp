// propeml_bench_integration: replays a mission's scans into propeml's map and
// into a plain octomap::OcTree (insertPointCloud per scan, the way an
// OctoMap user integrates scans), side by side in one run, and prints the
// speed of each, their ratio and the confusion table of the four voxel
// classes of the two maps.
//
//   propeml_bench_integration --mission DIR [--resolution 0.5 --resolution 0.2]
//                             [--max-range-m 60] [--max-scans N] [--one-ray-per-end-voxel]
//                             [--no-surface-planes] [--integration-threads N] [--propeml-only]
//                             [--no-octomap-lazy]
//
// OctoMap is timed twice: insertPointCloud per scan as it comes (eager: the
// inner nodes updated and pruned after every scan), and its fastest
// equivalent path, insertPointCloud(..., lazy_eval = true) per scan and one
// updateInnerOccupancy() at the end; the two trees' leaves are checked equal.
//
// Not part of the test run (scripts/bench.sh runs it): speed is measured
// here, not asserted in tests.

#include <CLI/CLI.hpp>
#include <octomap/OcTree.h>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "../../src/tools/cli.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/map/occupancy_map.h"
#include "octree_leaves.h"

namespace {

using Clock = std::chrono::steady_clock;

struct Scan {
  Eigen::Vector3d origin;
  std::vector<Eigen::Vector3f> points;
  octomap::Pointcloud cloud;
};

double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

propeml::VoxelClass classOf(const propeml::OccupancyMap& map, const octomap::OcTreeNode* n) {
  return n ? map.classify(n->getLogOdds()) : propeml::VoxelClass::kUnknown;
}


}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"propeml's scan integration vs OcTree::insertPointCloud on a mission's scans"};
  propeml::cli::configure(app);
  std::string mission_dir;
  std::vector<double> resolutions;
  double max_range_m = 60.0;
  std::size_t max_scans = 0;
  int threads = propeml::MapParams().integration_threads;
  bool one_ray = false, no_planes = false, propeml_only = false, no_lazy = false;
  app.add_option("--mission", mission_dir, "mission directory (propeml-mission/1)")->required();
  app.add_option("--resolution", resolutions, "voxel size [m] (repeatable; default 0.5 and 0.2)");
  app.add_option("--max-range-m", max_range_m, "rays longer than this clear free space only [m]");
  app.add_option("--max-scans", max_scans, "replay only the first N scans (0: all)");
  app.add_option("--integration-threads", threads, "propeml: map.integration_threads");
  app.add_flag("--one-ray-per-end-voxel", one_ray, "propeml: map.one_ray_per_end_voxel");
  app.add_flag("--no-surface-planes", no_planes, "propeml: map.surface_planes false");
  app.add_flag("--no-octomap-lazy", no_lazy, "skip OctoMap's lazy_eval run (insertPointCloud eager only)");
  app.add_flag("--propeml-only", propeml_only, "time propeml alone (for a profiler): no OcTree, no table");
  propeml::cli::parseOrExit(app, argc, argv);
  if (resolutions.empty()) resolutions = {0.5, 0.2};

  auto mission = propeml::loadMission(mission_dir);
  if (!mission) {
    std::cerr << "propeml_bench_integration: " << mission.error() << "\n";
    return 1;
  }
  std::vector<Scan> scans;
  std::size_t points = 0;
  for (const propeml::ScanRecord& r : mission->scans) {
    if (max_scans && scans.size() >= max_scans) break;
    auto pts = propeml::loadPcd(r.path);
    if (!pts) {
      std::cerr << "propeml_bench_integration: " << pts.error() << "\n";
      return 1;
    }
    Scan s;
    s.origin = r.origin;
    s.points = std::move(*pts);
    for (const auto& p : s.points) s.cloud.push_back(p.x(), p.y(), p.z());
    points += s.points.size();
    scans.push_back(std::move(s));
  }
  std::printf("mission %s: %zu scans, %zu points (%.0f per scan), rays up to %.0f m\n", mission->name.c_str(),
              scans.size(), points, scans.empty() ? 0.0 : double(points) / double(scans.size()), max_range_m);

  for (const double res : resolutions) {
    propeml::MapParams p;
    p.resolution_m = res;
    p.max_range_m = max_range_m;
    p.one_ray_per_end_voxel = one_ray;
    p.surface_planes = !no_planes;
    p.integration_threads = threads;
    std::unique_ptr<propeml::OccupancyMap> map;
    try {
      map = std::make_unique<propeml::OccupancyMap>(p);
    } catch (const std::exception& e) {
      std::cerr << "propeml_bench_integration: " << e.what() << "\n";
      return 1;
    }
    const auto t0 = Clock::now();
    for (const Scan& s : scans) (void)map->insertScan(s.origin, s.points);
    const auto t1 = Clock::now();
    if (propeml_only) {
      std::printf("\n== %.2f m voxels: propeml %.2f s, %.0f points/s\n", res, seconds(t0, t1),
                  double(points) / seconds(t0, t1));
      continue;
    }
    octomap::OcTree tree(res);
    tree.setProbHit(p.prob_hit);
    tree.setProbMiss(p.prob_miss);
    tree.setClampingThresMin(p.clamping_min);
    tree.setClampingThresMax(p.clamping_max);
    const auto t2 = Clock::now();
    for (const Scan& s : scans) {
      tree.insertPointCloud(s.cloud, octomap::point3d(float(s.origin.x()), float(s.origin.y()), float(s.origin.z())),
                            max_range_m);
    }
    const auto t3 = Clock::now();
    // OctoMap's fastest equivalent path: lazy_eval per scan (no inner-node
    // update, no pruning), one updateInnerOccupancy() at the end; the same leaves.
    octomap::OcTree lazy(res);
    lazy.setProbHit(p.prob_hit);
    lazy.setProbMiss(p.prob_miss);
    lazy.setClampingThresMin(p.clamping_min);
    lazy.setClampingThresMax(p.clamping_max);
    Clock::time_point t4 = t3, t5 = t3;
    if (!no_lazy) {
      t4 = Clock::now();
      for (const Scan& s : scans) {
        lazy.insertPointCloud(s.cloud, octomap::point3d(float(s.origin.x()), float(s.origin.y()), float(s.origin.z())),
                              max_range_m, /*lazy_eval=*/true);
      }
      lazy.updateInnerOccupancy();
      t5 = Clock::now();
    }
    const double tp = seconds(t0, t1), to = seconds(t2, t3), tl = seconds(t4, t5);
    std::printf("\n== %.2f m voxels (surface planes %s, one ray per end voxel %s, %d integration thread%s)\n", res,
                no_planes ? "off" : "on", one_ray ? "on" : "off", threads, threads > 1 ? "s" : "");
    std::printf("  propeml   %8.2f s  %10.0f points/s\n", tp, double(points) / tp);
    std::printf("  OctoMap   %8.2f s  %10.0f points/s  (OcTree::insertPointCloud)\n", to, double(points) / to);
    if (!no_lazy) {
      std::printf("  OctoMap   %8.2f s  %10.0f points/s  (insertPointCloud lazy_eval, one updateInnerOccupancy)\n", tl,
                  double(points) / tl);
    }
    std::printf("  ratio     %8.2fx", to / tp);
    if (!no_lazy) std::printf(" (eager), %.2fx (lazy)", tl / tp);
    std::printf("\n");
    if (!no_lazy) {
      const std::size_t differ = propeml::bench::leafDifferences(lazy, tree);
      std::printf("  lazy vs eager OcTree: %zu leaves differ\n", differ);
      if (differ != 0) {
        std::cerr << "propeml_bench_integration: the lazy OcTree's leaves differ from the eager one's\n";
        return 1;
      }
    }

    // Confusion table over every voxel either map knows.
    std::size_t table[4][4] = {};
    const std::unique_ptr<octomap::OcTree> ours = map->toOcTree();
    const int depth = int(tree.getTreeDepth());
    auto expand = [&](const octomap::OcTree& t, auto&& f) {
      for (auto it = t.begin_leafs(), end = t.end_leafs(); it != end; ++it) {
        const int span = 1 << (depth - int(it.getDepth()));
        const octomap::OcTreeKey base = it.getIndexKey();
        for (int dx = 0; dx < span; ++dx)
          for (int dy = 0; dy < span; ++dy)
            for (int dz = 0; dz < span; ++dz) f(octomap::OcTreeKey(base[0] + dx, base[1] + dy, base[2] + dz), *it);
      }
    };
    expand(tree, [&](const octomap::OcTreeKey& k, const octomap::OcTreeNode& n) {
      table[int(map->classify(n.getLogOdds()))][int(classOf(*map, ours->search(k)))]++;
    });
    expand(*ours, [&](const octomap::OcTreeKey& k, const octomap::OcTreeNode& n) {
      if (!tree.search(k)) table[0][int(map->classify(n.getLogOdds()))]++;
    });
    static const char* names[4] = {"unknown", "free", "maybe", "occupied"};
    std::printf("  classes: rows OctoMap, columns propeml (voxels)\n  %-10s", "");
    for (const char* n : names) std::printf("%12s", n);
    std::printf("\n");
    std::size_t both = 0, agree = 0;
    for (int a = 0; a < 4; ++a) {
      std::printf("  %-10s", names[a]);
      for (int b = 0; b < 4; ++b) {
        std::printf("%12zu", table[a][b]);
        if (a && b) {
          both += table[a][b];
          if (a == b) agree += table[a][b];
        }
      }
      std::printf("\n");
    }
    std::printf("  same class on %.4f %% of the %zu voxels both know\n", both ? 100.0 * double(agree) / double(both) : 0.0,
                both);
  }
  return 0;
}
