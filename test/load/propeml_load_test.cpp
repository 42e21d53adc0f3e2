// propeml_load_test: a load generator and meter for propeml_node (wall time,
// no sim time). Pre-generates LiDAR scans of a synthetic tunnel for N robots,
// then for --duration-s publishes, per robot at --rate-hz: the tf
// map -> <robot>/lidar (stamp = now, the scan's origin) and the cloud (same
// stamp, in <robot>/lidar) on /<robot>/points; RSS reports between every pair
// of radios (robots + the static base) on /rss; meanwhile a thread calls
// <node>/predict_rss and records its latency. At the end it waits (on the
// node's status, with a timeout) until every published scan is accounted for
// or integration stopped progressing, and prints the figures.
//
// Run `propeml_load_test --help` for the options. scripts/load_test.sh starts a
// private roscore and the node and runs this.

#include <propeml/NodeStatus.h>
#include <propeml/PredictRss.h>
#include <propeml/RssMeasurement.h>
#include <geometry_msgs/TransformStamped.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_ros/transform_broadcaster.h>

#include <octomap/OcTree.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <dirent.h>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "propeml/io/io.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/ros/conversions.h"
#include "propeml/io/synthetic.h"
#include "../../src/tools/cli.h"  // the tools' shared CLI11 setup

namespace {

using propeml::cli::fmt;

const char* kDescription =
    "Load generator and meter for propeml_node (needs a roscore and the node; scripts/load_test.sh starts both).";

struct Options {
  int robots = 3;
  double rate_hz = 10.0;
  double duration_s = 60.0;
  int scans_per_robot = 20;
  std::string world = "tunnel";
  int beams = 32;
  int azimuth = 1024;
  double fov_deg = 30.0;
  double range_m = 100.0;
  double noise_m = 0.02;
  double rss_hz = 5.0;
  std::string base_id = "base";
  Eigen::Vector3d base_position{1.0, 0.0, 1.5};
  double predict_hz = 50.0;
  std::string node = "/propeml";
  int node_pid = 0;
  double drain_timeout_s = 60.0;
  double baseline_s = 10.0;
  bool offline = false;
  double resolution = 0.5;
  double max_range_map = 40.0;
};

/// Parses the command line (after ros::init removed the ROS remappings).
Options parseArgs(int argc, char** argv) {
  Options o;
  CLI::App app(kDescription, "propeml_load_test");
  propeml::cli::configure(app);
  const auto& finite = propeml::cli::finite();
  app.add_option("--robots", o.robots, "robots: robot1..robotN, frames robotK/lidar, clouds on /robotK/points")
      ->type_name("N")
      ->check(CLI::Range(1, 100).description(""));
  app.add_option("--rate-hz", o.rate_hz, "scans per robot per second, (0, 100]")->type_name("HZ")->check(finite);
  app.add_option("--duration-s", o.duration_s, "publishing time [s], > 0")->type_name("S")->check(finite);
  app.add_option("--scans-per-robot", o.scans_per_robot,
                 "pre-generated scans per robot, cycled back and forth along the robot's stretch of the route")
      ->type_name("N")
      ->check(CLI::PositiveNumber.description(""));
  app.add_option("--world", o.world,
                 "tunnel: the generated straight + L tunnel (4 m x 3 m, 96 m of route; every ray returns); mine: a "
                 "200 m x 6 m x 4 m main drift with six 80 m cross-cuts (long rays, some without return)")
      ->type_name("W")
      ->check(CLI::IsMember({"tunnel", "mine"}).description(""));
  app.add_option("--beams", o.beams, "LiDAR channels")->type_name("N")->check(CLI::PositiveNumber.description(""));
  app.add_option("--azimuth", o.azimuth, "LiDAR columns")->type_name("N")->check(CLI::PositiveNumber.description(""));
  app.add_option("--fov-deg", o.fov_deg, "vertical field of view, +-A/2")->type_name("A")->check(finite);
  app.add_option("--range-m", o.range_m, "LiDAR range [m]")->type_name("M")->check(finite);
  app.add_option("--noise-m", o.noise_m, "range noise [m]")->type_name("M")->check(finite);
  app.add_option("--rss-hz", o.rss_hz, "RSS reports per radio pair per second (0: none)")
      ->type_name("HZ")
      ->check(finite);
  app.add_option("--base-id", o.base_id, "the static radio of the node's parameters")->type_name("ID");
  std::string base_position;
  app.add_option("--base-position", base_position, "its position")->type_name("X,Y,Z")->default_str("1,0,1.5");
  app.add_option("--predict-hz", o.predict_hz, "predict_rss calls per second (0: back to back)")
      ->type_name("HZ")
      ->check(finite);
  app.add_option("--node", o.node, "the node's namespace")->type_name("NS");
  app.add_option("--node-pid", o.node_pid, "the node's pid, for its CPU use (/proc/PID/stat)")->type_name("PID");
  app.add_option("--drain-timeout-s", o.drain_timeout_s, "longest wait for the last scans after publishing")
      ->type_name("S")
      ->check(finite);
  app.add_option("--baseline-s", o.baseline_s,
                 "after the drain, S seconds of predict_rss calls with no scans streaming, for comparison (0: none)")
      ->type_name("S")
      ->check(finite);
  app.add_flag("--offline-breakdown", o.offline,
               "no ROS: time cloudToPoints and OccupancyMap::insertScan on the pre-generated scans (and OctoMap's "
               "computeUpdate / updateNode phases separately) and exit");
  app.add_option("--resolution", o.resolution, "map resolution of --offline-breakdown [m]")
      ->type_name("M")
      ->check(finite);
  app.add_option("--max-range-m", o.max_range_map, "map max_range_m of --offline-breakdown")
      ->type_name("M")
      ->check(finite);
  propeml::cli::parseOrExit(app, argc, argv);
  if (!base_position.empty()) {
    const auto v = propeml::cli::numberList(app, base_position, 3, "--base-position");
    o.base_position = Eigen::Vector3d(v[0], v[1], v[2]);
  }
  if (!(o.rate_hz > 0.0 && o.rate_hz <= 100.0)) propeml::cli::usageError(app, "--rate-hz must be in (0, 100]");
  if (!(o.duration_s > 0.0)) propeml::cli::usageError(app, "--duration-s must be > 0");
  if (!(o.rss_hz >= 0.0) || !(o.predict_hz >= 0.0)) {
    propeml::cli::usageError(app, "--rss-hz and --predict-hz must be >= 0");
  }
  return o;
}

// ---------------------------------------------------------------------------
// World, route, scans

struct World {
  std::vector<Eigen::AlignedBox3d> boxes;  // free space
  std::vector<Eigen::Vector3d> route;      // polyline the robots drive
};

World makeWorld(const std::string& name) {
  World w;
  if (name == "tunnel") {  // = propeml::straightAndLTunnel()
    w.boxes = {Eigen::AlignedBox3d(Eigen::Vector3d(-2, -2, 0), Eigen::Vector3d(60, 2, 3)),
               Eigen::AlignedBox3d(Eigen::Vector3d(56, -2, 0), Eigen::Vector3d(60, 40, 3))};
    w.route = {{0, 0, 1}, {58, 0, 1}, {58, 38, 1}};
  } else {  // a mine-like layout: main drift along +x, cross-cuts along y
    w.boxes.emplace_back(Eigen::Vector3d(0, -3, 0), Eigen::Vector3d(200, 3, 4));
    for (double x : {20.0, 50.0, 80.0, 110.0, 140.0, 170.0}) {
      w.boxes.emplace_back(Eigen::Vector3d(x, -40, 0), Eigen::Vector3d(x + 5, 40, 4));
    }
    w.route = {{3, 0, 1.5}, {197, 0, 1.5}};
  }
  return w;
}

double routeLength(const std::vector<Eigen::Vector3d>& r) {
  double l = 0.0;
  for (std::size_t i = 1; i < r.size(); ++i) l += (r[i] - r[i - 1]).norm();
  return l;
}

Eigen::Vector3d routeAt(const std::vector<Eigen::Vector3d>& r, double s) {
  for (std::size_t i = 1; i < r.size(); ++i) {
    const double l = (r[i] - r[i - 1]).norm();
    if (s <= l) return r[i - 1] + (r[i] - r[i - 1]) * (s / l);
    s -= l;
  }
  return r.back();
}

struct RobotScans {
  std::string id, frame, topic;
  std::vector<Eigen::Vector3d> origins;
  std::vector<sensor_msgs::PointCloud2> clouds;  // in `frame` (origin subtracted)
  std::vector<std::vector<Eigen::Vector3f>> map_points;  // the same points in the map frame
};

/// Robot k drives the k-th of N equal stretches of the route; its scans are
/// evenly spaced along it.
std::vector<RobotScans> makeScans(const Options& o, const World& w, double& mean_points) {
  const propeml::BoxWorld world(w.boxes);
  propeml::LidarModel lidar;
  lidar.beams = o.beams;
  lidar.azimuth_steps = o.azimuth;
  lidar.min_elevation_deg = -0.5 * o.fov_deg;
  lidar.max_elevation_deg = 0.5 * o.fov_deg;
  lidar.max_range_m = o.range_m;
  lidar.range_noise_m = o.noise_m;
  const double len = routeLength(w.route);
  std::vector<RobotScans> out(std::size_t(o.robots));
  std::size_t total = 0, n = 0;
  for (int k = 0; k < o.robots; ++k) {
    RobotScans& r = out[std::size_t(k)];
    r.id = "robot" + std::to_string(k + 1);
    r.frame = r.id + "/lidar";
    r.topic = "/" + r.id + "/points";
    const double s0 = len * k / o.robots, s1 = len * (k + 1) / o.robots;
    for (int i = 0; i < o.scans_per_robot; ++i) {
      const double s = o.scans_per_robot == 1 ? 0.5 * (s0 + s1) : s0 + (s1 - s0) * i / (o.scans_per_robot - 1);
      const Eigen::Vector3d origin = routeAt(w.route, s);
      auto pts = propeml::simulateScan(world, origin, lidar, std::uint64_t(1000 * k + i + 1));
      std::vector<Eigen::Vector3f> local;
      local.reserve(pts.size());
      const Eigen::Vector3f of = origin.cast<float>();
      for (const auto& p : pts) local.push_back(p - of);
      r.origins.push_back(origin);
      r.clouds.push_back(propeml::pointsToCloud(local, r.frame));
      r.map_points.push_back(std::move(pts));
      total += local.size();
      ++n;
    }
  }
  mean_points = n ? double(total) / double(n) : 0.0;
  return out;
}

// ---------------------------------------------------------------------------
// Small helpers

double percentile(std::vector<double> v, double q) {  // nearest rank
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double rank = std::ceil(q * double(v.size()));  // 1-based
  const std::size_t idx = rank < 1.0 ? 0 : std::size_t(rank) - 1;
  return v[std::min(idx, v.size() - 1)];
}

/// utime + stime [s] of /proc/<path>/stat; < 0 if unreadable.
double cpuSeconds(const std::string& stat_path, std::string* comm = nullptr) {
  std::ifstream f(stat_path);
  std::string line;
  if (!f || !std::getline(f, line)) return -1.0;
  const auto lp = line.find('('), rp = line.rfind(')');
  if (lp == std::string::npos || rp == std::string::npos) return -1.0;
  if (comm) *comm = line.substr(lp + 1, rp - lp - 1);
  std::istringstream rest(line.substr(rp + 2));
  std::vector<std::string> fields;
  std::string x;
  while (rest >> x) fields.push_back(x);
  // fields[0] is field 3 (state): utime is field 14, stime 15
  if (fields.size() < 13) return -1.0;
  const double tick = double(sysconf(_SC_CLK_TCK));
  return (std::stod(fields[11]) + std::stod(fields[12])) / tick;
}

struct CpuSnapshot {
  double process = -1.0;
  std::map<int, double> threads;  // tid -> cpu s
  std::map<int, std::string> names;
};

CpuSnapshot cpuSnapshot(int pid) {
  CpuSnapshot s;
  if (pid <= 0) return s;
  const std::string base = "/proc/" + std::to_string(pid);
  s.process = cpuSeconds(base + "/stat");
  if (DIR* d = opendir((base + "/task").c_str())) {
    while (dirent* e = readdir(d)) {
      if (e->d_name[0] == '.') continue;
      const int tid = std::atoi(e->d_name);
      std::string comm;
      const double c = cpuSeconds(base + "/task/" + e->d_name + "/stat", &comm);
      if (c >= 0.0) {
        s.threads[tid] = c;
        s.names[tid] = comm;
      }
    }
    closedir(d);
  }
  return s;
}

std::string loadAverage() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

// ---------------------------------------------------------------------------
// --offline-breakdown

/// CPU time of the calling thread (so that other processes on the machine do not inflate the figures).
struct ThreadCpuClock {
  using duration = std::chrono::nanoseconds;
  using rep = duration::rep;
  using period = duration::period;
  using time_point = std::chrono::time_point<ThreadCpuClock>;
  static constexpr bool is_steady = true;
  static time_point now() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return time_point(duration(rep(ts.tv_sec) * 1000000000 + ts.tv_nsec));
  }
};

int offlineBreakdown(const Options& o, const std::vector<RobotScans>& robots, double mean_points) {
  std::cout << "offline breakdown: " << robots.size() * robots[0].clouds.size() << " scans of " << fmt(mean_points, 0)
            << " points, resolution " << o.resolution << " m, max_range_m " << o.max_range_map << " m\n";
  std::cout << "  (thread CPU time per scan; wall/CPU of each pass shows how contended the machine was)\n";
  using Clock = ThreadCpuClock;
  auto ms = [](Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); };
  // Two passes over all scans: pass 1 fills an empty map, pass 2 re-integrates (a map in steady state).
  for (bool one_ray : {false, true}) {
    propeml::MapParams mp;
    mp.resolution_m = o.resolution;
    mp.max_range_m = o.max_range_map;
    mp.one_ray_per_end_voxel = one_ray;
    propeml::OccupancyMap map(mp);
    octomap::OcTree tree(o.resolution), lazy_tree(o.resolution);
    for (octomap::OcTree* t : {&tree, &lazy_tree}) {
      t->setProbHit(mp.prob_hit);
      t->setProbMiss(mp.prob_miss);
      t->setClampingThresMin(mp.clamping_min);
      t->setClampingThresMax(mp.clamping_max);
    }
    for (int pass = 1; pass <= 2; ++pass) {
      double t_conv = 0, t_insert = 0, t_compute = 0, t_update = 0, t_dedup = 0, t_lazy = 0;
      std::size_t n = 0, free_keys = 0, hit_keys = 0, rays = 0, voxels = 0;
      const auto wall0 = std::chrono::steady_clock::now();
      const auto cpu0 = Clock::now();
      for (const RobotScans& r : robots) {
        for (std::size_t i = 0; i < r.clouds.size(); ++i) {
          Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
          T.translation() = r.origins[i];
          auto t0 = Clock::now();
          auto pts = propeml::cloudToPoints(r.clouds[i], T);
          auto t1 = Clock::now();
          auto st = map.insertScan(r.origins[i], pts.value());
          auto t2 = Clock::now();
          t_conv += ms(t1 - t0);
          t_insert += ms(t2 - t1);
          voxels += st->voxels_updated;
          // The same work with a raw OcTree, phase by phase.
          auto t3 = Clock::now();
          octomap::Pointcloud pc;
          pc.reserve(pts->size());
          octomap::KeySet ends;
          for (const auto& p : pts.value()) {
            if (one_ray) {
              octomap::OcTreeKey k;
              if (!tree.coordToKeyChecked(octomap::point3d(p.x(), p.y(), p.z()), k) || !ends.insert(k).second) continue;
            }
            pc.push_back(p.x(), p.y(), p.z());
          }
          rays += pc.size();
          auto t4 = Clock::now();
          octomap::KeySet fk, hk;
          const octomap::point3d origin(float(r.origins[i].x()), float(r.origins[i].y()), float(r.origins[i].z()));
          tree.computeUpdate(pc, origin, fk, hk, o.max_range_map);
          auto t5 = Clock::now();
          for (const auto& k : fk) tree.updateNode(k, false, false);
          for (const auto& k : hk) tree.updateNode(k, true, false);
          auto t6 = Clock::now();
          // updateNode with lazy_eval (inner nodes once per scan): the same leaves
          auto t7 = Clock::now();
          for (const auto& k : fk) lazy_tree.updateNode(k, false, true);
          for (const auto& k : hk) lazy_tree.updateNode(k, true, true);
          lazy_tree.updateInnerOccupancy();
          t_lazy += ms(Clock::now() - t7);
          t_dedup += ms(t4 - t3);
          t_compute += ms(t5 - t4);
          t_update += ms(t6 - t5);
          free_keys += fk.size();
          hit_keys += hk.size();
          ++n;
        }
      }
      const double dn = double(n);
      const double wall_over_cpu = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count() /
                                   std::chrono::duration<double>(Clock::now() - cpu0).count();
      std::cout << "  one_ray_per_end_voxel " << (one_ray ? "true " : "false") << " pass " << pass
                << (pass == 1 ? " (empty map)" : " (same scans again)") << ": per scan cloudToPoints "
                << fmt(t_conv / dn, 2) << " ms, insertScan " << fmt(t_insert / dn, 2) << " ms ("
                << fmt(1000.0 * dn / (t_conv + t_insert), 1) << " scans/s on one core); raw OctoMap: end-voxel dedup "
                << fmt(t_dedup / dn, 2) << " ms, computeUpdate " << fmt(t_compute / dn, 2) << " ms, updateNode "
                << fmt(t_update / dn, 2) << " ms (lazy_eval + one updateInnerOccupancy: " << fmt(t_lazy / dn, 2)
                << " ms); rays " << fmt(double(rays) / dn, 0)
                << ", free keys " << fmt(double(free_keys) / dn, 0) << ", hit keys " << fmt(double(hit_keys) / dn, 0)
                << ", voxels updated " << fmt(double(voxels) / dn, 0) << "; wall/CPU " << fmt(wall_over_cpu, 2)
                << "\n";
    }
  }
  return 0;
}

// ---------------------------------------------------------------------------
// The load test

struct StatusLog {
  std::mutex m;
  std::condition_variable cv;
  std::deque<std::pair<ros::WallTime, propeml::NodeStatus>> all;  // received wall time, message
};

struct PredictStats {
  std::vector<double> ms;  // latency of every completed call
  std::vector<double> at_s;  // when it started [s since the start]
  std::uint64_t ok = 0, refused = 0, failed = 0;
  std::string last_refusal;
  double elapsed_s = 0.0;
};

/// Calls `service` with random tx/rx in the world's free space (>= 1 m apart
/// horizontally) at `hz` (0: back to back) while `run`; one persistent
/// connection (re-opened if it breaks).
PredictStats runPredictor(ros::NodeHandle& nh, const std::string& service, const World& world, double hz,
                          const std::atomic<bool>& run, std::uint64_t seed) {
  PredictStats st;
  std::mt19937_64 rng(seed);
  std::vector<double> weights;
  for (const auto& b : world.boxes) weights.push_back((b.max() - b.min()).head<2>().prod());
  std::discrete_distribution<std::size_t> pick(weights.begin(), weights.end());
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto randomPoint = [&] {
    const auto& b = world.boxes[pick(rng)];
    const Eigen::Vector3d lo = b.min() + Eigen::Vector3d(0.3, 0.3, 0.3), hi = b.max() - Eigen::Vector3d(0.3, 0.3, 0.3);
    geometry_msgs::Point p;
    p.x = lo.x() + (hi.x() - lo.x()) * u(rng);
    p.y = lo.y() + (hi.y() - lo.y()) * u(rng);
    p.z = lo.z() + (hi.z() - lo.z()) * u(rng);
    return p;
  };
  ros::ServiceClient client = nh.serviceClient<propeml::PredictRss>(service, true);
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(hz > 0.0 ? 1.0 / hz : 0.0));
  const ros::WallTime start = ros::WallTime::now();
  auto next = std::chrono::steady_clock::now();
  while (run && ros::ok()) {
    propeml::PredictRss srv;
    srv.request.tx.point = randomPoint();  // empty frame_id: the map frame
    do {
      srv.request.rx.point = randomPoint();
    } while (std::hypot(srv.request.rx.point.x - srv.request.tx.point.x,
                        srv.request.rx.point.y - srv.request.tx.point.y) < 1.0);
    srv.request.tx_power_dbm = 20.0;
    if (!client.isValid()) client = nh.serviceClient<propeml::PredictRss>(service, true);
    const ros::WallTime t0 = ros::WallTime::now();
    const bool ok = client.call(srv);
    const double dt = (ros::WallTime::now() - t0).toSec() * 1000.0;
    if (!ok) {
      ++st.failed;
    } else {
      st.ms.push_back(dt);
      st.at_s.push_back((t0 - start).toSec());
      if (srv.response.success) {
        ++st.ok;
      } else {
        ++st.refused;
        st.last_refusal = srv.response.message;
      }
    }
    if (hz > 0.0) {
      next += period;
      const auto now = std::chrono::steady_clock::now();
      if (next < now) next = now;  // no catching up after a slow call
      std::this_thread::sleep_until(next);
    }
  }
  st.elapsed_s = (ros::WallTime::now() - start).toSec();
  return st;
}

void printPredict(const char* label, const PredictStats& p) {
  std::cout << label << "p50 " << fmt(percentile(p.ms, 0.5), 2) << ", p90 " << fmt(percentile(p.ms, 0.9), 2)
            << ", p99 " << fmt(percentile(p.ms, 0.99), 2) << ", max " << fmt(percentile(p.ms, 1.0), 2) << "; count "
            << p.ms.size()
            << " (" << fmt(double(p.ms.size()) / std::max(1e-9, p.elapsed_s), 1) << "/s; success " << p.ok
            << ", refused " << p.refused << ", call failed " << p.failed << ")\n";
  if (!p.last_refusal.empty()) std::cout << "  last refusal: " << p.last_refusal << "\n";
  std::vector<std::size_t> idx(p.ms.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::sort(idx.begin(), idx.end(), [&p](std::size_t a, std::size_t b) { return p.ms[a] > p.ms[b]; });
  std::cout << "  slowest calls [ms @ s since start]:";
  for (std::size_t i = 0; i < idx.size() && i < 8; ++i) std::cout << " " << fmt(p.ms[idx[i]], 1) << "@" << fmt(p.at_s[idx[i]], 1);
  std::cout << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "propeml_load_test", ros::init_options::NoSigintHandler);
  const Options o = parseArgs(argc, argv);  // ROS remappings removed by ros::init
  const World world = makeWorld(o.world);

  std::cout << "propeml_load_test: generating " << o.robots << " x " << o.scans_per_robot << " scans (" << o.world
            << ", LiDAR " << o.beams << " x " << o.azimuth << ", +-" << 0.5 * o.fov_deg << " deg, range " << o.range_m
            << " m) ..." << std::flush;
  const auto gen0 = std::chrono::steady_clock::now();
  double mean_points = 0.0;
  std::vector<RobotScans> robots = makeScans(o, world, mean_points);
  std::cout << " " << fmt(std::chrono::duration<double>(std::chrono::steady_clock::now() - gen0).count(), 1)
            << " s; mean points per scan " << fmt(mean_points, 0) << " (" << fmt(mean_points * 12.0 / 1024.0, 0)
            << " KiB)\n";
  if (o.offline) return offlineBreakdown(o, robots, mean_points);

  ros::NodeHandle nh;
  const std::string status_topic = o.node + "/status";
  const std::string service = o.node + "/predict_rss";
  StatusLog status;
  ros::Subscriber status_sub = nh.subscribe<propeml::NodeStatus>(
      status_topic, 100, [&status](const propeml::NodeStatus::ConstPtr& msg) {
        std::lock_guard<std::mutex> lock(status.m);
        status.all.emplace_back(ros::WallTime::now(), *msg);
        status.cv.notify_all();
      });
  std::vector<ros::Publisher> cloud_pubs;
  for (const RobotScans& r : robots) cloud_pubs.push_back(nh.advertise<sensor_msgs::PointCloud2>(r.topic, 10));
  ros::Publisher rss_pub = nh.advertise<propeml::RssMeasurement>("/rss", 1000);
  tf2_ros::TransformBroadcaster tf_pub;
  ros::AsyncSpinner spinner(1);
  spinner.start();

  // Wait (with timeouts) for the node: its service, its subscriptions, a status.
  if (!ros::service::waitForService(service, ros::Duration(30.0))) {
    std::cerr << "propeml_load_test: service " << service << " did not appear within 30 s\n";
    return 1;
  }
  auto waitFor = [](const std::function<bool()>& cond, double timeout_s) {
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
    while (!cond()) {
      if (ros::WallTime::now() > end || !ros::ok()) return false;
      ros::WallDuration(0.01).sleep();  // polling a condition, with a timeout
    }
    return true;
  };
  const bool connected = waitFor(
      [&] {
        for (auto& p : cloud_pubs)
          if (p.getNumSubscribers() == 0) return false;
        return rss_pub.getNumSubscribers() > 0;
      },
      30.0);
  if (!connected) {
    std::cerr << "propeml_load_test: the node did not subscribe to the cloud topics and /rss within 30 s\n";
    return 1;
  }
  propeml::NodeStatus initial;
  {
    std::unique_lock<std::mutex> lock(status.m);
    if (!status.cv.wait_for(lock, std::chrono::seconds(10), [&] { return !status.all.empty(); })) {
      std::cerr << "propeml_load_test: no status on " << status_topic << " within 10 s\n";
      return 1;
    }
    initial = status.all.back().second;
  }

  // Shared robot positions (for the RSS values).
  std::mutex pos_mutex;
  std::vector<Eigen::Vector3d> positions;
  for (const RobotScans& r : robots) positions.push_back(r.origins.front());

  std::atomic<bool> publishing{true};
  std::atomic<std::uint64_t> scans_published{0}, rss_published{0};
  std::vector<double> publish_ms;  // time spent in tf + cloud publish, per scan
  double max_late_ms = 0.0;

  // predict_rss client thread
  std::atomic<bool> predicting{true};
  PredictStats predict;
  std::thread predictor([&] { predict = runPredictor(nh, service, world, o.predict_hz, predicting, 7); });

  // RSS thread: every pair of radios (robots + base) at rss_hz, both directions alternating.
  std::thread rss_thread([&] {
    if (o.rss_hz <= 0.0) return;
    std::mt19937_64 rng(11);
    std::normal_distribution<double> noise(0.0, 4.0);
    std::vector<std::string> ids;
    for (const auto& r : robots) ids.push_back(r.id);
    ids.push_back(o.base_id);
    const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(1.0 / o.rss_hz));
    auto next = std::chrono::steady_clock::now();
    std::uint64_t tick = 0;
    while (publishing && ros::ok()) {
      std::vector<Eigen::Vector3d> pos;
      {
        std::lock_guard<std::mutex> lock(pos_mutex);
        pos = positions;
      }
      pos.push_back(o.base_position);
      for (std::size_t a = 0; a < ids.size(); ++a) {
        for (std::size_t b = a + 1; b < ids.size(); ++b) {
          propeml::RssMeasurement m;
          m.header.stamp = ros::Time::now();
          const bool flip = (tick + a + b) % 2 == 1;
          m.tx_id = flip ? ids[b] : ids[a];
          m.rx_id = flip ? ids[a] : ids[b];
          const double d = std::max(1.0, (pos[a] - pos[b]).norm());
          m.rss_dbm = float(std::clamp(20.0 - 40.0 - 25.0 * std::log10(d) + noise(rng), -99.0, -20.0));
          m.noise_dbm = std::nanf("");
          rss_pub.publish(m);
          ++rss_published;
        }
      }
      ++tick;
      next += period;
      std::this_thread::sleep_until(next);
    }
  });

  // Scan publishing (this thread): robot k at t0 + (i + k / N) / rate_hz.
  const CpuSnapshot cpu0 = cpuSnapshot(o.node_pid);
  const CpuSnapshot self0 = cpuSnapshot(int(getpid()));
  const std::string load0 = loadAverage();
  const ros::WallTime wall0 = ros::WallTime::now();
  const auto t0 = std::chrono::steady_clock::now();
  const auto tick_period = std::chrono::duration<double>(1.0 / (o.rate_hz * o.robots));
  const std::size_t ticks = std::size_t(std::llround(o.duration_s * o.rate_hz * o.robots));
  std::vector<std::size_t> cycle_pos(robots.size(), 0);
  std::cout << "propeml_load_test: publishing " << robots.size() << " robots x " << o.rate_hz << " Hz for "
            << o.duration_s << " s (" << fmt(mean_points * o.rate_hz * o.robots / 1e6, 2)
            << " M points/s), predict_rss at " << (o.predict_hz > 0 ? fmt(o.predict_hz, 0) + " Hz" : "max rate")
            << ", load average " << load0 << std::endl;
  for (std::size_t tick = 0; tick < ticks && ros::ok(); ++tick) {
    const auto due = t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(tick_period * double(tick));
    std::this_thread::sleep_until(due);
    const double late = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - due).count();
    max_late_ms = std::max(max_late_ms, late);
    const std::size_t k = tick % robots.size();
    RobotScans& r = robots[k];
    // back and forth along the robot's stretch: 0, 1, ..., n-1, n-2, ..., 1, 0, 1, ...
    const std::size_t n = r.clouds.size();
    const std::size_t c = cycle_pos[k]++;
    const std::size_t idx = n == 1 ? 0 : (c % (2 * n - 2) < n ? c % (2 * n - 2) : 2 * n - 2 - c % (2 * n - 2));
    const auto p0 = std::chrono::steady_clock::now();
    const ros::Time stamp = ros::Time::now();
    geometry_msgs::TransformStamped ts;
    ts.header.stamp = stamp;
    ts.header.frame_id = "map";
    ts.child_frame_id = r.frame;
    ts.transform.translation.x = r.origins[idx].x();
    ts.transform.translation.y = r.origins[idx].y();
    ts.transform.translation.z = r.origins[idx].z();
    ts.transform.rotation.w = 1.0;
    tf_pub.sendTransform(ts);
    r.clouds[idx].header.stamp = stamp;
    cloud_pubs[k].publish(r.clouds[idx]);
    publish_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - p0).count());
    ++scans_published;
    {
      std::lock_guard<std::mutex> lock(pos_mutex);
      positions[k] = r.origins[idx];
    }
  }
  const ros::WallTime wall1 = ros::WallTime::now();
  const CpuSnapshot cpu1 = cpuSnapshot(o.node_pid);
  const CpuSnapshot self1 = cpuSnapshot(int(getpid()));
  const std::string load1 = loadAverage();
  publishing = false;
  predicting = false;
  predictor.join();
  rss_thread.join();
  const double window_s = (wall1 - wall0).toSec();

  // Drain: wait for a status showing every published scan accounted for, or
  // for scans_integrated not to change over 3 status messages after the
  // publishing stopped; at most drain_timeout_s.
  const std::uint64_t published = scans_published;
  propeml::NodeStatus end_of_window, last;
  bool accounted = false;
  double drain_s = 0.0;
  {
    std::unique_lock<std::mutex> lock(status.m);
    // the last status received before the end of the publishing window
    for (const auto& [t, s] : status.all)
      if (t <= wall1) end_of_window = s;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.drain_timeout_s);
    std::size_t seen = status.all.size();
    int unchanged = 0;
    std::uint64_t prev_integrated = status.all.back().second.scans_integrated;
    while (true) {
      const auto& s = status.all.back().second;
      const std::uint64_t dropped = s.scans_dropped_no_transform + s.scans_dropped_queue_full + s.scans_dropped_bad;
      const std::uint64_t base_dropped = initial.scans_dropped_no_transform + initial.scans_dropped_queue_full +
                                         initial.scans_dropped_bad;
      if (status.all.back().first > wall1 &&
          s.scans_received - initial.scans_received == published &&
          (s.scans_integrated - initial.scans_integrated) + (dropped - base_dropped) == published) {
        accounted = true;
        break;
      }
      if (unchanged >= 3) break;
      if (!status.cv.wait_until(lock, deadline, [&] { return status.all.size() > seen; })) break;
      seen = status.all.size();
      if (status.all.back().first > wall1) {
        if (status.all.back().second.scans_integrated == prev_integrated) {
          ++unchanged;
        } else {
          unchanged = 0;
        }
      }
      prev_integrated = status.all.back().second.scans_integrated;
    }
    last = status.all.back().second;
    drain_s = (status.all.back().first - wall1).toSec();
  }

  // predict_rss on the same map with no scans streaming (the reference for the figures above)
  PredictStats baseline;
  if (o.baseline_s > 0.0) {
    std::atomic<bool> run{true};
    std::thread t([&] { baseline = runPredictor(nh, service, world, o.predict_hz, run, 8); });
    std::this_thread::sleep_for(std::chrono::duration<double>(o.baseline_s));  // the measurement's length
    run = false;
    t.join();
  }

  // ---- report
  const auto d = [&](std::uint64_t a, std::uint64_t b) { return static_cast<unsigned long long>(a - b); };
  const std::uint64_t received = last.scans_received - initial.scans_received;
  const std::uint64_t integrated = last.scans_integrated - initial.scans_integrated;
  std::cout << "\n== propeml load test: " << robots.size() << " robots x " << o.rate_hz << " Hz, " << o.world
            << ", mean " << fmt(mean_points, 0) << " points/scan, " << fmt(window_s, 1) << " s ==\n";
  std::cout << "load average            start " << load0 << " | end " << load1 << "\n";
  std::cout << "scans published         " << published << " (" << fmt(double(published) / window_s, 1)
            << "/s; publisher max lateness " << fmt(max_late_ms, 1) << " ms, publish p50 "
            << fmt(percentile(publish_ms, 0.5), 2) << " ms / max " << fmt(percentile(publish_ms, 1.0), 2) << " ms)\n";
  std::cout << "scans received          " << received << " (not received: " << (published >= received ? published - received : 0)
            << ")\n";
  std::cout << "scans integrated        " << integrated << " (" << fmt(100.0 * double(integrated) / double(published), 1)
            << " % of published; by the end of the window "
            << d(end_of_window.scans_integrated, initial.scans_integrated) << ")\n";
  std::cout << "scans dropped           queue full " << d(last.scans_dropped_queue_full, initial.scans_dropped_queue_full)
            << ", no transform " << d(last.scans_dropped_no_transform, initial.scans_dropped_no_transform) << ", bad "
            << d(last.scans_dropped_bad, initial.scans_dropped_bad) << "\n";
  std::cout << "accounted for           " << (accounted ? "all" : "NOT all") << " (status " << fmt(drain_s, 1)
            << " s after the window)\n";
  // points/s: status-to-status over the publishing window
  double pts_rate = std::nan(""), scan_rate = std::nan("");
  {
    std::lock_guard<std::mutex> lock(status.m);
    const std::pair<ros::WallTime, propeml::NodeStatus>* first = nullptr;
    const std::pair<ros::WallTime, propeml::NodeStatus>* lastw = nullptr;
    for (const auto& e : status.all) {
      if (e.first >= wall0 && !first) first = &e;
      if (e.first <= wall1) lastw = &e;
    }
    if (first && lastw && lastw->first > first->first) {
      const double dt = (lastw->first - first->first).toSec();
      pts_rate = double(lastw->second.points_integrated - first->second.points_integrated) / dt;
      scan_rate = double(lastw->second.scans_integrated - first->second.scans_integrated) / dt;
    }
  }
  std::cout << "integrated rate         " << fmt(pts_rate / 1e6, 3) << " M points/s, " << fmt(scan_rate, 1)
            << " scans/s during the window (offered " << fmt(mean_points * double(published) / window_s / 1e6, 3)
            << " M points/s, " << fmt(double(published) / window_s, 1) << " scans/s); total points integrated "
            << d(last.points_integrated, initial.points_integrated) << "\n";
  std::cout << "integration lag         last " << fmt(last.integration_lag_s, 3) << " s, max "
            << fmt(last.integration_lag_max_s, 3) << " s\n";
  printPredict("predict_rss [ms]        ", predict);
  if (o.baseline_s > 0.0) printPredict("  ... no scans [ms]     ", baseline);
  std::cout << "rss                     published " << rss_published << ", node received "
            << d(last.rss_received, initial.rss_received) << ", samples measured "
            << d(last.samples_measured, initial.samples_measured) << ", dropped unknown position "
            << d(last.rss_dropped_unknown_position, initial.rss_dropped_unknown_position) << ", degenerate "
            << d(last.rss_dropped_degenerate, initial.rss_dropped_degenerate) << "\n";
  std::cout << "node                    map_known_voxels " << last.map_known_voxels << ", learning updates "
            << last.updates << ", signal map refreshes " << last.signal_map_refreshes << " (last: " << last.signal_map_cells
            << " cells, " << fmt(last.signal_map_compute_s, 3) << " s)\n";
  if (cpu0.process >= 0.0 && cpu1.process >= 0.0) {
    std::cout << "node CPU                " << fmt(100.0 * (cpu1.process - cpu0.process) / window_s, 0)
              << " % of one core over the window (pid " << o.node_pid
              << "); per thread (the integration thread is the 8th by tid in the current node: main, 4 roscpp, "
                 "tf listener, timers, then integration, learning, signal map, 4 spinner threads):\n";
    std::vector<std::pair<double, int>> per;
    for (const auto& [tid, c] : cpu1.threads) {
      auto it = cpu0.threads.find(tid);
      per.emplace_back(c - (it == cpu0.threads.end() ? 0.0 : it->second), tid);
    }
    std::sort(per.rbegin(), per.rend());
    for (std::size_t i = 0; i < per.size() && i < 8; ++i) {
      if (per[i].first <= 0.0) break;
      const auto pos = std::distance(cpu1.threads.begin(), cpu1.threads.find(per[i].second));
      std::cout << "    tid " << per[i].second << " (" << cpu1.names.at(per[i].second) << ", thread #" << pos + 1
                << " by tid): "
                << fmt(100.0 * per[i].first / window_s, 0) << " %";
      const std::uint64_t in_window = d(end_of_window.scans_integrated, initial.scans_integrated);
      if (i == 0 && in_window > 0) std::cout << " (" << fmt(1000.0 * per[i].first / double(in_window), 1) << " ms per scan integrated)";
      std::cout << "\n";
    }
  } else if (o.node_pid > 0) {
    std::cout << "node CPU                (pid " << o.node_pid << " not readable)\n";
  }
  if (self0.process >= 0.0 && self1.process >= 0.0) {
    std::cout << "load test CPU           " << fmt(100.0 * (self1.process - self0.process) / window_s, 0)
              << " % of one core (publishing, predict_rss client, RSS)\n";
  }
  std::cout << "status timeline (node time of each status; deltas since the previous one):\n";
  {
    std::lock_guard<std::mutex> lock(status.m);
    const propeml::NodeStatus* prev = &initial;
    int k = 0;
    for (const auto& [t, s] : status.all) {
      if (t < wall0) {
        prev = &s;
        continue;
      }
      if (k++ % 5 == 0 || &s == &status.all.back().second) {
        std::cout << "  t+" << std::setw(5) << fmt((t - wall0).toSec(), 1) << " s  received " << std::setw(5)
                  << d(s.scans_received, initial.scans_received) << "  integrated " << std::setw(5)
                  << d(s.scans_integrated, initial.scans_integrated) << " (+" << d(s.scans_integrated, prev->scans_integrated)
                  << ")  dropped queue " << d(s.scans_dropped_queue_full, initial.scans_dropped_queue_full) << " tf "
                  << d(s.scans_dropped_no_transform, initial.scans_dropped_no_transform) << "  lag "
                  << fmt(s.integration_lag_s, 3) << " s  voxels " << s.map_known_voxels << "\n";
        prev = &s;
      }
    }
  }
  spinner.stop();
  return accounted ? 0 : 3;
}
