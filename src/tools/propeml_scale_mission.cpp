// propeml_scale_mission: generates a paper-scale mission (80 min, 6 robots, 14 static radios)
// in the propeml-mission/1 format: a large room-and-pillar mine, robots
// exploring it for 80 min, relays dropped as the links weaken, VLP-16-like
// LiDAR scans (~30k points) and RSS reports from a cheap radio model on the
// true geometry. Its purpose is speed and memory (replay, propeml_eval, the
// node at 1x), not radio accuracy: no ray tracing.
//
//   propeml_scale_mission --out DIR [--duration-s 4800] [--robots 6]
//                         [--static-radios 14] [--scan-period-s 4] [--seed 1]
//                         [--truth-links [--truth-spacing-m 2]] ...
//
// scripts/scale_mission.sh generates it and times propeml_eval on it.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "propeml/common/parallel_for.h"
#include "propeml/io/io.h"
#include "propeml/io/synthetic.h"
#include "cli.h"

namespace {

using propeml::cli::fail;
using propeml::cli::fmt;

const char* kDescription =
    "Generates a paper-scale mission (80 min, 6 robots, 14 static radios, ~30k-point scans) in a box-world "
    "room-and-pillar mine with a cheap radio model (log-distance + a loss per metre of rock on the straight line).";

const char* kFooter = R"(
World: free space = drifts --drift-m wide and --height-m high on a grid of
--pillars-x x --pillars-y pillars (--pillar-m square, pitch drift + pillar),
floor at z = 0; a pillar is mined out (a larger room) with probability 0.12.
Robots start at the first junction (the base is there, 1.5 m high) 2 s apart
and drive at --speed-mps from junction to junction: to an adjacent drift no
robot has driven yet if there is one, else a random one (no immediate
backtracking), so the map stops growing once the mine is explored.
Antennas 0.9 m above the floor, LiDAR 0.7 m, relays 0.3 m.
Scans: each robot every --scan-period-s (robot k's first at 0.5 k s), a
spinning LiDAR of --beams x --azimuth rays over +-fov/2 (propeml's
simulateScan on the box world, range noise --noise-m), in the map frame.
Poses every --pose-period-s. RSS every --report-period-s for each direction
of every pair of known radios >= 0.5 m apart:
  rss = tx_power - (FSPL(1 m) + 10 n log10(d)) - rock_m * --rock-loss-db-per-m
        + N(0, --rss-noise-db),
rock_m being the length of the straight tx-rx segment outside the free
space; a report is written if rss >= --sensitivity-dbm; los = (rock_m == 0).
--truth-links also writes route_points.csv and truth_links.csv
(docs/mission_format.md, "Truth links"): a route point at the first pose of
each robot, then at each pose >= --truth-spacing-m of path (summed over the
poses) after the last point, and the base; a row for every pair of points
whose noise-free gain (the same function as the RSS, without the noise; d
taken as >= 0.5 m) is >= --sensitivity-dbm - max(--tx-power-dbm,
--relay-power-dbm), the weakest gain any transmitter of the mission is heard at.
A robot drops a relay (--relay-power-dbm) when its best RSS from every static
radio is below --relay-threshold-dbm and it is >= --relay-spacing-m from
every static radio, until there are --static-radios static radios (base
included); the relays are spread over the robots (ceil(relays / robots) each).)";

constexpr double kPi = 3.14159265358979323846;

struct Options {
  std::string out;
  double duration_s = 4800.0;
  int robots = 6;
  int static_radios = 14;
  double scan_period_s = 4.0;
  double pose_period_s = 0.5;
  double report_period_s = 2.0;
  double speed_mps = 1.0;
  int pillars_x = 12;
  int pillars_y = 8;
  double drift_m = 15.0;
  double pillar_m = 13.0;
  double height_m = 5.5;
  int beams = 16;
  int azimuth = 1875;
  double fov_deg = 30.0;
  double range_m = 100.0;
  double noise_m = 0.03;
  double frequency_hz = 2.4e9;
  double exponent = 2.0;
  double rock_loss_db_per_m = 3.0;
  double rss_noise_db = 2.0;
  double sensitivity_dbm = -92.0;
  double tx_power_dbm = 20.0;
  double relay_power_dbm = 17.0;
  double relay_threshold_dbm = -75.0;
  double relay_spacing_m = 40.0;
  double noise_floor_dbm = -94.0;
  unsigned seed = 1;
  int threads = 2;
  bool truth_links = false;
  double truth_spacing_m = 2.0;
};

Options parse(int argc, char** argv) {
  Options o;
  CLI::App app(kDescription, "propeml_scale_mission");
  propeml::cli::configure(app);
  app.footer(kFooter);
  const auto& finite = propeml::cli::finite();
  app.add_option("--out", o.out, "mission directory to write (created; must not hold a mission)")
      ->required()
      ->type_name("DIR");
  app.add_option("--duration-s", o.duration_s, "mission length [s]")->type_name("S")->check(finite);
  app.add_option("--robots", o.robots, "robots")->type_name("N")->check(CLI::Range(1, 100).description(""));
  app.add_option("--static-radios", o.static_radios, "static radios, the base included (the rest: relays)")
      ->type_name("N")
      ->check(CLI::Range(1, 1000).description(""));
  app.add_option("--scan-period-s", o.scan_period_s, "a scan per robot every S (the keyframe rate)")
      ->type_name("S")
      ->check(finite);
  app.add_option("--pose-period-s", o.pose_period_s, "a pose per robot every S")->type_name("S")->check(finite);
  app.add_option("--report-period-s", o.report_period_s, "RSS reports every S")->type_name("S")->check(finite);
  app.add_option("--speed-mps", o.speed_mps, "robot speed [m/s]")->type_name("V")->check(finite);
  app.add_option("--pillars-x", o.pillars_x, "pillars along x")->type_name("N")->check(CLI::Range(1, 200).description(""));
  app.add_option("--pillars-y", o.pillars_y, "pillars along y")->type_name("N")->check(CLI::Range(1, 200).description(""));
  app.add_option("--drift-m", o.drift_m, "drift width [m]")->type_name("M")->check(finite);
  app.add_option("--pillar-m", o.pillar_m, "pillar side [m]")->type_name("M")->check(finite);
  app.add_option("--height-m", o.height_m, "drift height [m]")->type_name("M")->check(finite);
  app.add_option("--beams", o.beams, "LiDAR channels")->type_name("N")->check(CLI::Range(1, 1024).description(""));
  app.add_option("--azimuth", o.azimuth, "LiDAR columns")->type_name("N")->check(CLI::Range(1, 100000).description(""));
  app.add_option("--fov-deg", o.fov_deg, "vertical field of view, +-A/2")->type_name("A")->check(finite);
  app.add_option("--range-m", o.range_m, "LiDAR range [m]")->type_name("M")->check(finite);
  app.add_option("--noise-m", o.noise_m, "LiDAR range noise sigma [m]")->type_name("M")->check(finite);
  app.add_option("--frequency-hz", o.frequency_hz, "carrier [Hz]")->type_name("HZ")->check(finite);
  app.add_option("--exponent", o.exponent, "log-distance exponent")->type_name("N")->check(finite);
  app.add_option("--rock-loss-db-per-m", o.rock_loss_db_per_m, "loss per metre of rock on the straight line [dB/m]")
      ->type_name("DB")
      ->check(finite);
  app.add_option("--rss-noise-db", o.rss_noise_db, "RSS noise sigma [dB]")->type_name("DB")->check(finite);
  app.add_option("--sensitivity-dbm", o.sensitivity_dbm, "weakest report [dBm]")->type_name("DBM")->check(finite);
  app.add_option("--tx-power-dbm", o.tx_power_dbm, "base and robots [dBm]")->type_name("DBM")->check(finite);
  app.add_option("--relay-power-dbm", o.relay_power_dbm, "relays [dBm]")->type_name("DBM")->check(finite);
  app.add_option("--relay-threshold-dbm", o.relay_threshold_dbm, "drop a relay below this best static RSS [dBm]")
      ->type_name("DBM")
      ->check(finite);
  app.add_option("--relay-spacing-m", o.relay_spacing_m, "... only this far from every static radio [m]")
      ->type_name("M")
      ->check(finite);
  app.add_option("--noise-floor-dbm", o.noise_floor_dbm, "mission.yaml noise_floor_dbm")->type_name("DBM")->check(finite);
  app.add_option("--seed", o.seed, "world, routes, noise")->type_name("N");
  app.add_option("--threads", o.threads, "threads simulating the scans")
      ->type_name("N")
      ->check(CLI::Range(1, 64).description(""));
  app.add_flag("--truth-links", o.truth_links,
               "also write route_points.csv and truth_links.csv (the noise-free radio model between route points)");
  app.add_option("--truth-spacing-m", o.truth_spacing_m,
                 "--truth-links: a route point every M of each robot's path (the table grows with its square)")
      ->type_name("M")
      ->check(finite);
  propeml::cli::parseOrExit(app, argc, argv);
  auto positive = [&](double v, const char* name) {
    if (!(v > 0.0)) propeml::cli::usageError(app, std::string(name) + " must be > 0");
  };
  positive(o.duration_s, "--duration-s");
  positive(o.scan_period_s, "--scan-period-s");
  positive(o.pose_period_s, "--pose-period-s");
  positive(o.report_period_s, "--report-period-s");
  positive(o.speed_mps, "--speed-mps");
  positive(o.drift_m, "--drift-m");
  positive(o.pillar_m, "--pillar-m");
  positive(o.height_m, "--height-m");
  positive(o.range_m, "--range-m");
  positive(o.frequency_hz, "--frequency-hz");
  positive(o.exponent, "--exponent");
  positive(o.truth_spacing_m, "--truth-spacing-m");
  if (!(o.fov_deg > 0.0 && o.fov_deg < 180.0)) propeml::cli::usageError(app, "--fov-deg must be in (0, 180)");
  if (o.noise_m < 0.0 || o.rss_noise_db < 0.0 || o.rock_loss_db_per_m < 0.0 || o.relay_spacing_m < 0.0) {
    propeml::cli::usageError(app, "--noise-m, --rss-noise-db, --rock-loss-db-per-m and --relay-spacing-m must be >= 0");
  }
  if (o.height_m <= 1.0) propeml::cli::usageError(app, "--height-m must be > 1 (the antennas are at 0.9 m)");
  return o;
}

// ---------------------------------------------------------------------------
// World

struct Mine {
  std::vector<Eigen::AlignedBox3d> free;  // drifts, cross-cuts, mined-out pillars
  double pitch = 0, length = 0, width = 0;
  int nodes_x = 0, nodes_y = 0;
  Eigen::Vector2d node(int i, int j, double drift) const { return {0.5 * drift + i * pitch, 0.5 * drift + j * pitch}; }
};

Mine makeMine(const Options& o, std::mt19937_64& rng) {
  Mine m;
  m.pitch = o.drift_m + o.pillar_m;
  m.length = o.drift_m + o.pillars_x * m.pitch;
  m.width = o.drift_m + o.pillars_y * m.pitch;
  m.nodes_x = o.pillars_x + 1;
  m.nodes_y = o.pillars_y + 1;
  for (int j = 0; j < m.nodes_y; ++j) {  // drifts along x
    m.free.emplace_back(Eigen::Vector3d(0, j * m.pitch, 0), Eigen::Vector3d(m.length, j * m.pitch + o.drift_m, o.height_m));
  }
  for (int i = 0; i < m.nodes_x; ++i) {  // cross-cuts along y
    m.free.emplace_back(Eigen::Vector3d(i * m.pitch, 0, 0), Eigen::Vector3d(i * m.pitch + o.drift_m, m.width, o.height_m));
  }
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < o.pillars_x; ++i) {
    for (int j = 0; j < o.pillars_y; ++j) {
      if (u(rng) >= 0.12) continue;
      const double x0 = i * m.pitch + o.drift_m, y0 = j * m.pitch + o.drift_m;
      m.free.emplace_back(Eigen::Vector3d(x0, y0, 0), Eigen::Vector3d(x0 + o.pillar_m, y0 + o.pillar_m, o.height_m));
    }
  }
  return m;
}

/// Length of the segment a-b outside every free box (in rock).
double rockLength(const std::vector<Eigen::AlignedBox3d>& free, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d d = b - a;
  const double len = d.norm();
  if (len <= 0.0) return 0.0;
  thread_local std::vector<std::pair<double, double>> in;  // parameter intervals inside a box
  in.clear();
  for (const auto& box : free) {
    double t0 = 0.0, t1 = 1.0;
    bool hit = true;
    for (int i = 0; i < 3 && hit; ++i) {
      if (std::abs(d[i]) < 1e-12) {
        if (a[i] < box.min()[i] || a[i] > box.max()[i]) hit = false;
      } else {
        double ta = (box.min()[i] - a[i]) / d[i], tb = (box.max()[i] - a[i]) / d[i];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        if (t0 > t1) hit = false;
      }
    }
    if (hit) in.emplace_back(t0, t1);
  }
  std::sort(in.begin(), in.end());
  double covered = 0.0, end = 0.0;
  for (const auto& [s, e] : in) {
    const double s2 = std::max(s, end);
    if (e > s2) {
      covered += e - s2;
      end = e;
    }
  }
  return std::max(0.0, (1.0 - covered) * len);
}

/// Radios closer than this are not reported (rss.csv); the truth table takes
/// such a pair's distance as this.
constexpr double kMinLinkDistance_m = 0.5;

/// The cheap radio model without its noise: log-distance + a loss per metre
/// of rock on the straight segment a-b. What rss.csv's reports and
/// truth_links.csv's rows both come from.
struct LinkGain {
  double path_gain_db;
  bool line_of_sight;
};

LinkGain pathGain(const Options& o, const Mine& mine, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double lambda = 299792458.0 / o.frequency_hz;
  const double fspl1 = 20.0 * std::log10(4.0 * kPi / lambda);
  const double d = std::max((a - b).norm(), kMinLinkDistance_m);
  const double rock = rockLength(mine.free, a, b);
  return {-(fspl1 + 10.0 * o.exponent * std::log10(d)) - o.rock_loss_db_per_m * rock, rock <= 1e-6};
}

// ---------------------------------------------------------------------------
// Routes: junction to junction, unexplored drifts first

struct Route {
  std::vector<Eigen::Vector2d> wp;
  std::vector<double> cum;
  double start_s = 0, speed = 1;
  Eigen::Vector2d at(double t) const {
    const double s = std::clamp((t - start_s) * speed, 0.0, cum.back());
    auto it = std::upper_bound(cum.begin(), cum.end(), s);
    std::size_t i = std::size_t(std::max<std::ptrdiff_t>(0, (it - cum.begin()) - 1));
    if (i + 1 >= wp.size()) return wp.back();
    const double w = (s - cum[i]) / std::max(cum[i + 1] - cum[i], 1e-9);
    return (1 - w) * wp[i] + w * wp[i + 1];
  }
};

std::vector<Route> makeRoutes(const Options& o, const Mine& m, std::mt19937_64& rng) {
  using Node = std::pair<int, int>;
  auto edgeKey = [](Node a, Node b) { return a < b ? std::make_pair(a, b) : std::make_pair(b, a); };
  std::set<std::pair<Node, Node>> driven;
  const int steps = int(std::ceil(o.duration_s * o.speed_mps / m.pitch)) + 2;
  std::vector<std::vector<Node>> walks(std::size_t(o.robots), std::vector<Node>{{0, 0}});
  std::vector<Node> prev(std::size_t(o.robots), {-1, -1});
  // Round robin: every robot's k-th drift is driven at about the same time.
  for (int k = 0; k < steps; ++k) {
    for (std::size_t r = 0; r < walks.size(); ++r) {
      const Node cur = walks[r].back();
      std::vector<Node> options, fresh;
      for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const Node n{cur.first + dx, cur.second + dy};
        if (n.first < 0 || n.second < 0 || n.first >= m.nodes_x || n.second >= m.nodes_y) continue;
        if (n != prev[r]) options.push_back(n);
        if (!driven.count(edgeKey(cur, n))) fresh.push_back(n);
      }
      if (options.empty()) options.push_back(prev[r]);
      const auto& pick = fresh.empty() ? options : fresh;
      const Node next = pick[std::uniform_int_distribution<std::size_t>(0, pick.size() - 1)(rng)];
      driven.insert(edgeKey(cur, next));
      prev[r] = cur;
      walks[r].push_back(next);
    }
  }
  std::vector<Route> routes;
  for (std::size_t r = 0; r < walks.size(); ++r) {
    Route route;
    route.start_s = 2.0 * double(r);
    route.speed = o.speed_mps;
    double c = 0.0;
    for (const auto& n : walks[r]) {
      const Eigen::Vector2d p = m.node(n.first, n.second, o.drift_m);
      if (!route.wp.empty()) c += (p - route.wp.back()).norm();
      route.wp.push_back(p);
      route.cum.push_back(c);
    }
    routes.push_back(std::move(route));
  }
  return routes;
}

// ---------------------------------------------------------------------------
// Output helpers

std::ofstream openOut(const std::string& path) {
  std::ofstream f(path);
  if (!f) fail(path + ": cannot write");
  return f;
}

struct Radio {
  std::string id, kind;
  double power_dbm;
  Eigen::Vector3d pos;
  int robot = -1;  ///< index into the routes (robots only)
};

/// Antenna, LiDAR and relay heights above the floor [m].
constexpr double kAntennaHeight_m = 0.9, kLidarHeight_m = 0.7, kRelayHeight_m = 0.3;

/// The robots: their routes and ids.
struct Robots {
  std::vector<Route> routes;
  std::vector<std::string> ids;
  std::size_t size() const { return routes.size(); }
  /// Robot r's position at t, `h` above the floor.
  Eigen::Vector3d at(std::size_t r, double t, double h) const {
    const Eigen::Vector2d xy = routes[r].at(t);
    return Eigen::Vector3d(xy.x(), xy.y(), h);
  }
};

struct Scan {
  double t;
  std::size_t robot;
  Eigen::Vector3d origin;
  std::string file;
};

/// The output directory with its clouds/ folder (refused if it holds a mission).
void prepareOutDir(const Options& o) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(fs::path(o.out) / "mission.yaml")) fail(o.out + ": already holds a mission (remove it first)");
  fs::create_directories(fs::path(o.out) / "clouds", ec);
  if (ec) fail(o.out + "/clouds: cannot create: " + ec.message());
}

/// Every robot's scans (robot k's first at 0.5 k s, then every
/// --scan-period-s), in time order.
std::vector<Scan> listScans(const Options& o, const Robots& robots) {
  std::vector<Scan> scans;
  for (std::size_t r = 0; r < robots.size(); ++r) {
    for (double t = 0.5 * double(r); t <= o.duration_s + 1e-9; t += o.scan_period_s) {
      char name[64];
      std::snprintf(name, sizeof name, "clouds/%s_%07lld.pcd", robots.ids[r].c_str(), (long long)std::llround(t * 10));
      scans.push_back({t, r, robots.at(r, t, kLidarHeight_m), name});
    }
  }
  std::sort(scans.begin(), scans.end(), [](const Scan& a, const Scan& b) { return a.t < b.t || (a.t == b.t && a.robot < b.robot); });
  return scans;
}

/// Simulates and writes every scan's PCD on --threads threads; returns the
/// number of points written.
std::size_t simulateScans(const Options& o, const Mine& mine, const std::vector<Scan>& scans) {
  namespace fs = std::filesystem;
  const propeml::BoxWorld world(mine.free);
  propeml::LidarModel lidar;
  lidar.beams = o.beams;
  lidar.azimuth_steps = o.azimuth;
  lidar.min_elevation_deg = -0.5 * o.fov_deg;
  lidar.max_elevation_deg = 0.5 * o.fov_deg;
  lidar.max_range_m = o.range_m;
  lidar.range_noise_m = o.noise_m;
  std::atomic<std::size_t> next{0}, points{0}, done{0};
  std::atomic<bool> failed{false};
  std::string failure;
  auto worker = [&] {
    for (std::size_t i = next++; i < scans.size() && !failed; i = next++) {
      const auto pts = propeml::simulateScan(world, scans[i].origin, lidar, std::uint64_t(o.seed) * 1000003u + i + 1);
      auto saved = propeml::savePcd((fs::path(o.out) / scans[i].file).string(), pts);
      if (!saved) {
        if (!failed.exchange(true)) failure = saved.error();
        return;
      }
      points += pts.size();
      const std::size_t d = ++done;
      if (d % 500 == 0) std::fprintf(stderr, "[scale] %zu / %zu scans\n", d, scans.size());
    }
  };
  std::vector<std::thread> pool;
  for (int k = 0; k < o.threads; ++k) pool.emplace_back(worker);
  for (auto& th : pool) th.join();
  if (failed) fail(failure);
  return points;
}

/// The radio side of the mission: the static radios (the base, then the
/// relays in drop order), poses.csv and rss.csv.
struct RadioLog {
  std::vector<Radio> statics;
  /// Each robot's poses (t, antenna position), as written to poses.csv.
  std::vector<std::vector<std::pair<double, Eigen::Vector3d>>> robot_poses;
  std::ostringstream poses, rss;
  std::size_t reports = 0, los_reports = 0;
};

/// The RSS reports at time t of every pair of radios >= 0.5 m apart, each
/// direction (`noise` draws the RSS noise from `rng`: one distribution for
/// the whole mission); returns each robot's strongest level from a static
/// radio.
std::vector<double> reportLinks(const Options& o, const Mine& mine, const std::vector<Radio>& radios,
                                std::size_t n_robots, const std::string& ts, std::mt19937_64& rng,
                                std::normal_distribution<double>& noise, RadioLog& radio_log) {
  std::vector<double> best(n_robots, -std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < radios.size(); ++i) {
    for (std::size_t j = i + 1; j < radios.size(); ++j) {
      if ((radios[i].pos - radios[j].pos).norm() < kMinLinkDistance_m) continue;
      const LinkGain link = pathGain(o, mine, radios[i].pos, radios[j].pos);
      const double gain = link.path_gain_db;
      const int los = link.line_of_sight ? 1 : 0;
      for (int dir = 0; dir < 2; ++dir) {
        const Radio& tx = dir == 0 ? radios[i] : radios[j];
        const Radio& rx = dir == 0 ? radios[j] : radios[i];
        const double level = tx.power_dbm + gain + o.rss_noise_db * noise(rng);
        if (rx.robot >= 0 && tx.robot < 0) best[std::size_t(rx.robot)] = std::max(best[std::size_t(rx.robot)], level);
        if (level >= o.sensitivity_dbm) {
          radio_log.rss << ts << "," << tx.id << "," << rx.id << "," << fmt(level, 2) << "," << los << "\n";
          ++radio_log.reports;
          radio_log.los_reports += std::size_t(los);
        }
      }
    }
  }
  return best;
}

/// A relay dropped by each robot whose best link from a static radio is
/// below --relay-threshold-dbm, while it has relays left and is
/// --relay-spacing-m from every static radio.
void dropRelays(const Options& o, const Robots& robots, double t, const std::string& ts,
                const std::vector<double>& best, std::vector<int>& relays_dropped, RadioLog& radio_log) {
  const int relays_total = o.static_radios - 1;
  const int relays_per_robot = o.robots > 0 ? (relays_total + o.robots - 1) / o.robots : 0;
  for (std::size_t r = 0; r < robots.size(); ++r) {
    if (int(radio_log.statics.size()) >= o.static_radios || relays_dropped[r] >= relays_per_robot) continue;
    if (t < robots.routes[r].start_s || best[r] >= o.relay_threshold_dbm) continue;
    const Eigen::Vector3d p = robots.at(r, t, kRelayHeight_m);
    bool spaced = true;
    for (const auto& s : radio_log.statics) spaced = spaced && (s.pos - p).head<2>().norm() >= o.relay_spacing_m;
    if (!spaced) continue;
    ++relays_dropped[r];
    Radio relay{"relay_" + robots.ids[r] + "_" + std::to_string(relays_dropped[r]), "relay", o.relay_power_dbm, p};
    radio_log.statics.push_back(relay);
    radio_log.poses << ts << "," << relay.id << "," << fmt(p.x(), 3) << "," << fmt(p.y(), 3) << "," << fmt(p.z(), 3)
                    << "\n";
  }
}

/// Poses, radio reports and relay drops, in time order.
void simulateRadios(const Options& o, const Mine& mine, const Robots& robots, std::mt19937_64& rng,
                    RadioLog& radio_log) {
  radio_log.statics = {{"base", "base", o.tx_power_dbm, {0.5 * o.drift_m, 0.5 * o.drift_m, 1.5}}};
  std::vector<int> relays_dropped(robots.size(), 0);
  radio_log.robot_poses.assign(robots.size(), {});
  radio_log.poses << "t_s,radio_id,x_m,y_m,z_m\n";
  radio_log.rss << "t_s,tx_id,rx_id,rss_dbm,los\n";
  const Eigen::Vector3d& base = radio_log.statics[0].pos;
  radio_log.poses << "0.000,base," << fmt(base.x(), 3) << "," << fmt(base.y(), 3) << "," << fmt(base.z(), 3) << "\n";
  std::normal_distribution<double> noise(0.0, 1.0);
  const long n_steps = long(std::floor(o.duration_s / o.report_period_s + 1e-9)) + 1;
  double next_pose = 0.0;
  for (long step = 0; step < n_steps; ++step) {
    const double t = double(step) * o.report_period_s;
    for (; next_pose <= t + 1e-9; next_pose += o.pose_period_s) {
      for (std::size_t r = 0; r < robots.size(); ++r) {
        const Eigen::Vector3d p = robots.at(r, next_pose, kAntennaHeight_m);
        radio_log.robot_poses[r].emplace_back(next_pose, p);
        radio_log.poses << fmt(next_pose, 3) << "," << robots.ids[r] << "," << fmt(p.x(), 3) << "," << fmt(p.y(), 3)
                        << "," << fmt(p.z(), 3) << "\n";
      }
    }
    std::vector<Radio> radios = radio_log.statics;
    for (std::size_t r = 0; r < robots.size(); ++r) {
      radios.push_back({robots.ids[r], "robot", o.tx_power_dbm, robots.at(r, t, kAntennaHeight_m), int(r)});
    }
    const std::string ts = fmt(t, 3);
    const std::vector<double> best = reportLinks(o, mine, radios, robots.size(), ts, rng, noise, radio_log);
    dropRelays(o, robots, t, ts, best, relays_dropped, radio_log);
  }
}

struct RoutePoint {
  std::string id, robot_id;
  Eigen::Vector3d pos;
  double t_s;
};

/// The base, then each robot's route points: its first pose, then each pose
/// >= --truth-spacing-m of path (summed over the poses) after the last one.
std::vector<RoutePoint> routePoints(const Options& o, const Robots& robots, const RadioLog& radio_log) {
  std::vector<RoutePoint> points{{"base", "", radio_log.statics[0].pos, 0.0}};
  for (std::size_t r = 0; r < robots.size(); ++r) {
    const auto& poses = radio_log.robot_poses[r];
    double path = 0.0;
    std::size_t n = 0;
    for (std::size_t k = 0; k < poses.size(); ++k) {
      if (k > 0) path += (poses[k].second - poses[k - 1].second).norm();
      if (k > 0 && path < o.truth_spacing_m - 1e-9) continue;
      char id[64];
      std::snprintf(id, sizeof id, "%s_p%04zu", robots.ids[r].c_str(), n++);
      points.push_back({id, robots.ids[r], poses[k].second, poses[k].first});
      path = 0.0;
    }
  }
  return points;
}

struct TruthStats {
  std::size_t points = 0, rows = 0, bytes = 0;
  double min_gain_db = 0.0, seconds = 0.0;
};

/// route_points.csv and truth_links.csv: every pair of route points whose
/// noise-free gain (pathGain) is >= the sensitivity at the strongest
/// transmitter power, computed on --threads threads, block by block.
TruthStats writeTruthLinks(const Options& o, const Mine& mine, const Robots& robots, const RadioLog& radio_log) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<RoutePoint> points = routePoints(o, robots, radio_log);
  TruthStats st;
  st.points = points.size();
  st.min_gain_db = o.sensitivity_dbm - std::max(o.tx_power_dbm, o.relay_power_dbm);
  {
    auto f = openOut(o.out + "/route_points.csv");
    f << "point_id,x_m,y_m,z_m,robot_id,t_s\n";
    for (const auto& p : points) {
      f << p.id << "," << fmt(p.pos.x(), 3) << "," << fmt(p.pos.y(), 3) << "," << fmt(p.pos.z(), 3) << ","
        << p.robot_id << "," << fmt(p.t_s, 3) << "\n";
    }
  }
  const std::string path = o.out + "/truth_links.csv";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) fail(path + ": cannot write");
  const char* header = "a,b,path_gain_db\n";
  std::fputs(header, f);
  st.bytes = std::strlen(header);
  constexpr std::size_t kBlock = 128;
  std::vector<std::string> out(kBlock);
  std::vector<std::size_t> rows(kBlock);
  for (std::size_t start = 0; start < points.size(); start += kBlock) {
    const std::size_t end = std::min(points.size(), start + kBlock);
    propeml::parallelFor(end - start, o.threads, [&](std::size_t k) {
      const std::size_t i = start + k;
      std::string& s = out[k];
      s.clear();
      std::size_t n = 0;
      char buf[32];
      for (std::size_t j = i + 1; j < points.size(); ++j) {
        const double g = pathGain(o, mine, points[i].pos, points[j].pos).path_gain_db;
        if (!(g >= st.min_gain_db)) continue;
        std::snprintf(buf, sizeof buf, ",%.3f\n", g);
        s += points[i].id;
        s += ',';
        s += points[j].id;
        s += buf;
        ++n;
      }
      rows[k] = n;
    });
    for (std::size_t i = start; i < end; ++i) {
      if (std::fwrite(out[i - start].data(), 1, out[i - start].size(), f) != out[i - start].size()) {
        std::fclose(f);
        fail(path + ": write failed");
      }
      st.bytes += out[i - start].size();
      st.rows += rows[i - start];
    }
    if (start / kBlock % 20 == 19) {
      std::fprintf(stderr, "[scale] truth links: %zu / %zu points, %zu rows\n", end, points.size(), st.rows);
    }
  }
  if (std::fclose(f) != 0) fail(path + ": write failed");
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return st;
}

/// radios.csv, poses.csv, rss.csv, scans.csv and mission.yaml (its
/// generator: the command line).
void writeMissionFiles(const Options& o, const Mine& mine, const Robots& robots, const RadioLog& radio_log,
                       const std::vector<Scan>& scans, int argc, char** argv) {
  namespace fs = std::filesystem;
  const std::string dir = o.out + "/";
  {
    auto f = openOut(dir + "radios.csv");
    f << "radio_id,kind,tx_power_dbm\n";
    for (const auto& s : radio_log.statics) f << s.id << "," << s.kind << "," << fmt(s.power_dbm, 1) << "\n";
    for (const auto& id : robots.ids) f << id << ",robot," << fmt(o.tx_power_dbm, 1) << "\n";
  }
  openOut(dir + "poses.csv") << radio_log.poses.str();
  openOut(dir + "rss.csv") << radio_log.rss.str();
  {
    auto f = openOut(dir + "scans.csv");
    f << "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n";
    for (const auto& s : scans) {
      f << fmt(s.t, 3) << "," << robots.ids[s.robot] << "," << fmt(s.origin.x(), 3) << "," << fmt(s.origin.y(), 3)
        << "," << fmt(s.origin.z(), 3) << "," << s.file << "\n";
    }
  }
  std::ostringstream cmd;
  for (int i = 0; i < argc; ++i) cmd << (i ? " " : "") << argv[i];
  auto f = openOut(dir + "mission.yaml");
  f << "format: propeml-mission/1\n"
    << "name: " << fs::path(o.out).filename().string() << "\n"
    << "frame_id: map\n"
    << "carrier_frequency_hz: " << o.frequency_hz << "\n"
    << "noise_floor_dbm: " << o.noise_floor_dbm << "\n"
    << "description: \"scale mission: box-world room-and-pillar mine " << fmt(mine.length, 0) << " x "
    << fmt(mine.width, 0) << " m, drifts " << fmt(o.drift_m, 1) << " m wide, " << fmt(o.height_m, 1)
    << " m high; log-distance (n " << o.exponent << ") + " << o.rock_loss_db_per_m
    << " dB per m of rock, not ray traced\"\n"
    << "scene: scale_mine\n"
    << "seed: " << o.seed << "\n"
    << "duration_s: " << o.duration_s << "\n"
    << "generator: \"" << cmd.str() << "\"\n";
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse(argc, argv);
  prepareOutDir(o);
  const auto t_start = std::chrono::steady_clock::now();

  std::mt19937_64 rng(o.seed);
  const Mine mine = makeMine(o, rng);
  Robots robots{makeRoutes(o, mine, rng), {}};
  for (int k = 0; k < o.robots; ++k) robots.ids.push_back("robot" + std::to_string(k + 1));

  const std::vector<Scan> scans = listScans(o, robots);
  const std::size_t points = simulateScans(o, mine, scans);
  RadioLog radio_log;
  simulateRadios(o, mine, robots, rng, radio_log);
  writeMissionFiles(o, mine, robots, radio_log, scans, argc, argv);
  TruthStats truth;
  if (o.truth_links) truth = writeTruthLinks(o, mine, robots, radio_log);

  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::printf(
      "propeml_scale_mission: wrote %s: mine %.0f x %.0f m, %zu robots, %zu static radios (%zu relays), %zu scans "
      "(%.0f points each on average, %zu in all), %zu RSS reports (%.0f %% line of sight), %.0f s\n",
      o.out.c_str(), mine.length, mine.width, robots.size(), radio_log.statics.size(), radio_log.statics.size() - 1,
      scans.size(),
      scans.empty() ? 0.0 : double(points) / double(scans.size()), points, radio_log.reports,
      radio_log.reports ? 100.0 * double(radio_log.los_reports) / double(radio_log.reports) : 0.0, wall);
  if (o.truth_links) {
    std::printf(
        "propeml_scale_mission: truth links: %zu route points (every %.1f m of path, the base), %zu rows with a path "
        "gain >= %.1f dB (%.1f %% of the pairs), truth_links.csv %.1f MB, %.0f s\n",
        truth.points, o.truth_spacing_m, truth.rows, truth.min_gain_db,
        truth.points > 1 ? 200.0 * double(truth.rows) / (double(truth.points) * double(truth.points - 1)) : 0.0,
        double(truth.bytes) / 1e6, truth.seconds);
  }
  if (int(radio_log.statics.size()) < o.static_radios) {
    std::fprintf(stderr, "propeml_scale_mission: warning: only %zu of %d static radios were dropped\n",
                 radio_log.statics.size(), o.static_radios);
  }
  return 0;
}
