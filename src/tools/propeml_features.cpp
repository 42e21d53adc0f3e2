// propeml_features: builds a PropEM occupancy map from scans on disk (or from
// a generated straight + L-shaped tunnel) and prints the link features of
// given tx/rx pairs as a table and as CSV. Needs no roscore.
//
// Run `propeml_features --help` for the options.

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "propeml/io/io.h"
#include "propeml/features/link_features.h"
#include "propeml/io/mission.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/learning/replay.h"
#include "propeml/io/synthetic.h"
#include "cli.h"

namespace {

using propeml::cli::fail;

const char* kDescription =
    "Builds a PropEM occupancy map from LiDAR scans and prints the features of radio links (table on stdout, "
    "then CSV).\n\n"
    "Scans: a generated straight + L-shaped tunnel (4 m x 3 m section) unless --scans / --scan are given.\n"
    "Links: five links of the generated tunnel unless --link / --links are given.\n"
    "With a MISSION_DIR (format propeml-mission/1, docs/mission_format.md): replays it causally (every scan\n"
    "integrated before any later RSS row is featurised) and writes one row per sample to --out: time, radios,\n"
    "positions, rss, path loss, augmented flag and every link feature.";

const char* kFooter = R"(
Exit status: 0 ok; 1 a file could not be read or a link had no features
(its error is printed); 2 bad command line.)";

struct Link {
  Eigen::Vector3d tx, rx;
};
struct ScanFile {
  std::string path;
  Eigen::Vector3d origin;
};

struct Options {
  std::string scans_csv;
  std::vector<ScanFile> scans;
  std::string write_scans_dir;
  std::vector<Link> links;
  std::string links_csv;
  std::string csv_out;
  std::string save_map;
  bool quiet = false;
  std::string mission_dir;
  std::string samples_out;
  bool augment = true;
  bool frequency_given = false;
  propeml::MapParams map;
  propeml::FeatureParams features;
};

Options parseArgs(int argc, char** argv) {
  Options o;
  CLI::App app(kDescription, "propeml_features");
  propeml::cli::configure(app);
  app.footer(kFooter);
  app.add_option("MISSION_DIR", o.mission_dir, "a propeml mission to replay into --out")->type_name("");
  app.add_option("--out", o.samples_out, "where a mission's samples go (required with a mission)")
      ->type_name("FILE.csv");
  app.add_flag_function("--no-augment", [&o](std::int64_t) { o.augment = false; },
                        "no noise-floor samples for silent links (mission)");
  app.add_option("--scans", o.scans_csv,
                 "table with columns origin_x_m, origin_y_m, origin_z_m, file (PCD path, relative to the CSV's "
                 "folder); other columns are ignored; points in the map frame (a propeml mission's scans.csv)")
      ->type_name("FILE.csv");
  std::vector<std::string> scan_args, link_args;
  app.add_option("--scan", scan_args, "one scan and its sensor origin (repeatable)")
      ->type_name("FILE.pcd@X,Y,Z")
      ->default_str("")
      ->allow_extra_args(false);
  app.add_option("--write-scans", o.write_scans_dir,
                 "also write the scans used as DIR/clouds/*.pcd and DIR/scans.csv (try it on the generated tunnel)")
      ->type_name("DIR");
  app.add_option("--link", link_args, "one link, map frame, metres (repeatable)")
      ->type_name("TX,TY,TZ,RX,RY,RZ")
      ->default_str("")
      ->allow_extra_args(false);
  app.add_option("--links", o.links_csv, "links with columns tx_x_m, tx_y_m, tx_z_m, rx_x_m, rx_y_m, rx_z_m")
      ->type_name("FILE.csv");
  app.add_option("--resolution", o.map.resolution_m, "voxel size [m] (map.resolution_m)")->type_name("M");
  app.add_option("--max-range", o.map.max_range_m, "LiDAR max range [m] (map.max_range_m)")->type_name("M");
  app.add_flag_function("--no-surface-planes", [&o](std::int64_t) { o.map.surface_planes = false; },
                        "every occupied voxel solid (no sub-voxel surface planes)");
  app.add_option("--frequency-hz", o.features.carrier_frequency_hz, "carrier frequency [Hz] (scans only)")
      ->type_name("HZ");
  app.add_option("--csv", o.csv_out, "write the CSV to FILE instead of stdout")->type_name("FILE");
  app.add_option("--save-map", o.save_map, "write the OctoMap (.bt, for octovis)")->type_name("FILE.bt");
  app.add_flag("--quiet", o.quiet, "no table, CSV only");
  propeml::cli::parseOrExit(app, argc, argv);
  o.frequency_given = app.count("--frequency-hz") > 0;
  for (const std::string& v : scan_args) {
    const auto at = v.rfind('@');
    if (at == std::string::npos) propeml::cli::usageError(app, "--scan wants FILE.pcd@X,Y,Z, got '" + v + "'");
    const auto xyz = propeml::cli::numberList(app, v.substr(at + 1), 3, "--scan origin");
    o.scans.push_back({v.substr(0, at), Eigen::Vector3d(xyz[0], xyz[1], xyz[2])});
  }
  for (const std::string& s : link_args) {
    const auto v = propeml::cli::numberList(app, s, 6, "--link");
    o.links.push_back({Eigen::Vector3d(v[0], v[1], v[2]), Eigen::Vector3d(v[3], v[4], v[5])});
  }
  if (!o.mission_dir.empty() && o.samples_out.empty()) propeml::cli::usageError(app, "a mission needs --out SAMPLES.csv");
  if (!o.mission_dir.empty() && o.frequency_given) {
    propeml::cli::usageError(
        app, "--frequency-hz goes with scans: a mission's carrier is its mission.yaml carrier_frequency_hz");
  }
  if (o.mission_dir.empty() && !o.samples_out.empty()) {
    propeml::cli::usageError(app, "--out goes with a mission directory");
  }
  for (const auto& valid : {propeml::validateParams(o.map), propeml::validateParams(o.features)}) {
    if (!valid) propeml::cli::usageError(app, valid.error());
  }
  return o;
}

std::vector<ScanFile> readScansCsv(const std::string& path) {
  auto table = propeml::CsvTable::read(path);
  if (!table) fail(table.error());
  const auto& t = table.value();
  if (const propeml::Expected<void> st = t.requireColumns({"origin_x_m", "origin_y_m", "origin_z_m", "file"}); !st) {
    fail(st.error());
  }
  std::vector<ScanFile> scans;
  const std::string dir = propeml::parentDirectory(path);
  for (std::size_t r = 0; r < t.rows(); ++r) {
    Eigen::Vector3d o;
    const char* cols[3] = {"origin_x_m", "origin_y_m", "origin_z_m"};
    for (int i = 0; i < 3; ++i) {
      auto v = t.number(r, cols[i]);
      if (!v) fail(v.error());
      o[i] = v.value();
    }
    scans.push_back({propeml::joinPath(dir, t.text(r, "file")), o});
  }
  return scans;
}

std::vector<Link> readLinksCsv(const std::string& path) {
  auto table = propeml::CsvTable::read(path);
  if (!table) fail(table.error());
  const auto& t = table.value();
  const std::vector<std::string> cols = {"tx_x_m", "tx_y_m", "tx_z_m", "rx_x_m", "rx_y_m", "rx_z_m"};
  if (const propeml::Expected<void> st = t.requireColumns(cols); !st) fail(st.error());
  std::vector<Link> links;
  for (std::size_t r = 0; r < t.rows(); ++r) {
    double v[6];
    for (int i = 0; i < 6; ++i) {
      auto x = t.number(r, cols[static_cast<std::size_t>(i)]);
      if (!x) fail(x.error());
      v[i] = x.value();
    }
    links.push_back({Eigen::Vector3d(v[0], v[1], v[2]), Eigen::Vector3d(v[3], v[4], v[5])});
  }
  return links;
}

/// Integrates one scan, reporting dropped points on stderr.
void integrate(propeml::OccupancyMap& map, const Eigen::Vector3d& origin, const std::vector<Eigen::Vector3f>& pts,
               const std::string& label) {
  auto st = map.insertScan(origin, pts);
  if (!st) fail(label + ": " + st.error());
  if (st->dropped_nonfinite + st->dropped_out_of_bounds > 0) {
    std::cerr << label << ": dropped " << st->dropped_nonfinite << " NaN/Inf and " << st->dropped_out_of_bounds
              << " out-of-map points\n";
  }
}

void writeScanFiles(const std::string& dir, const std::vector<ScanFile>& scans,
                    const std::vector<std::vector<Eigen::Vector3f>>& clouds) {
  ::mkdir(dir.c_str(), 0755);
  ::mkdir((dir + "/clouds").c_str(), 0755);
  std::ofstream csv(dir + "/scans.csv");
  if (!csv) fail(dir + "/scans.csv: cannot write");
  csv << "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n";
  for (std::size_t i = 0; i < scans.size(); ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "clouds/scan_%04zu.pcd", i);
    if (const propeml::Expected<void> st = propeml::savePcd(dir + "/" + name, clouds[i]); !st) fail(st.error());
    csv << std::setprecision(9) << double(i) << ",robot1," << scans[i].origin.x() << "," << scans[i].origin.y() << ","
        << scans[i].origin.z() << "," << name << "\n";
  }
  std::cerr << "wrote " << scans.size() << " scans to " << dir << "/scans.csv\n";
}

std::string formatLink(const Link& l) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(1) << "(" << l.tx.x() << "," << l.tx.y() << "," << l.tx.z() << ")->("
     << l.rx.x() << "," << l.rx.y() << "," << l.rx.z() << ")";
  return os.str();
}

}  // namespace

/// Mission mode: causal replay into a samples CSV.
int replayMission(const Options& opt) {
  propeml::LoadReport report;
  auto mission = propeml::loadMission(opt.mission_dir, &report);
  for (const auto& w : report.warnings) std::cerr << "warning: " << w << "\n";
  if (!mission) fail(mission.error());
  propeml::FeatureParams features = opt.features;
  features.carrier_frequency_hz = mission->carrier_frequency_hz;
  propeml::ReplayParams rp;
  rp.augment = opt.augment;
  propeml::MissionReplay replay(mission.value(), opt.map, features, rp);
  const std::string tmp = opt.samples_out + ".tmp";
  std::ofstream out(tmp);
  if (!out) fail(opt.samples_out + ": cannot write");
  out << propeml::sampleCsvHeader() << "\n";
  const auto t0 = std::chrono::steady_clock::now();
  const propeml::ReplayStats st = replay.run([&out](const propeml::Sample& s) { out << propeml::sampleCsvRow(s) << "\n"; });
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.close();
  if (!out || std::rename(tmp.c_str(), opt.samples_out.c_str()) != 0) fail(opt.samples_out + ": cannot write");
  for (const auto& w : st.warnings) std::cerr << "warning: " << w << "\n";
  std::fprintf(stderr,
               "mission %s: %.0f s, %zu radios, %zu scans integrated (%zu failed, %zu points), %zu rss rows\n"
               "samples: %zu measured + %zu augmented -> %s\n"
               "dropped: %zu unknown position, %zu static-radio outlier, %zu degenerate link; %zu rows skipped at load\n"
               "replay %.2f s: load %.2f s, integrate %.2f s, features %.2f s\n",
               mission->name.c_str(), mission->endTime() - mission->startTime(), mission->radios.size(),
               st.scans_integrated, st.scans_failed, st.points_integrated, st.rss_rows, st.samples_measured,
               st.samples_augmented, opt.samples_out.c_str(), st.dropped_unknown_position, st.dropped_outlier,
               st.dropped_degenerate, report.skipped_rows, total, st.load_s, st.integrate_s, st.features_s);
  return 0;
}

int main(int argc, char** argv) {
  Options opt = parseArgs(argc, argv);
  if (!opt.mission_dir.empty()) return replayMission(opt);
  propeml::OccupancyMap map(opt.map);
  propeml::LinkFeatureExtractor extractor(opt.features);

  // --- scans
  std::vector<ScanFile> scans = opt.scans;
  if (!opt.scans_csv.empty()) {
    auto more = readScansCsv(opt.scans_csv);
    scans.insert(scans.end(), more.begin(), more.end());
  }
  const bool generated = scans.empty();
  std::vector<std::vector<Eigen::Vector3f>> clouds;
  if (generated) {
    const propeml::BoxWorld world = propeml::straightAndLTunnel();
    propeml::LidarModel lidar;
    lidar.range_noise_m = 0.02;
    std::uint64_t seed = 1;
    for (const Eigen::Vector3d& o : propeml::straightAndLTunnelRoute(2.0)) {
      scans.push_back({"generated", o});
      clouds.push_back(propeml::simulateScan(world, o, lidar, seed++));
    }
    std::cerr << "generated tunnel: straight drift x in [-2, 60] m + branch y up to 40 m, 4 m x 3 m, "
              << scans.size() << " scans of " << lidar.beams << "x" << lidar.azimuth_steps << " rays\n";
  } else {
    for (const ScanFile& s : scans) {
      auto pts = propeml::loadPcd(s.path);
      if (!pts) fail(pts.error());
      clouds.push_back(std::move(pts.value()));
    }
  }
  std::size_t n_points = 0;
  for (std::size_t i = 0; i < scans.size(); ++i) {
    integrate(map, scans[i].origin, clouds[i], generated ? "scan " + std::to_string(i) : scans[i].path);
    n_points += clouds[i].size();
  }
  std::cerr << "map: " << n_points << " points integrated, " << map.numKnownVoxels() << " known voxels at "
            << opt.map.resolution_m << " m\n";
  if (!opt.write_scans_dir.empty()) writeScanFiles(opt.write_scans_dir, scans, clouds);
  if (!opt.save_map.empty()) {
    if (const propeml::Expected<void> st = map.writeBinary(opt.save_map); !st) fail(st.error());
  }

  // --- links
  std::vector<Link> links = opt.links;
  if (!opt.links_csv.empty()) {
    auto more = readLinksCsv(opt.links_csv);
    links.insert(links.end(), more.begin(), more.end());
  }
  if (links.empty()) {
    links = {
        {{2, 0, 1}, {20, 0, 1}},    // line of sight, short
        {{2, 0, 1}, {55, 0, 1}},    // line of sight, along the whole drift
        {{2, 0, 1}, {58, 20, 1}},   // around the corner
        {{20, 0, 1}, {58, 35, 1}},  // deep in the branch: through rock
        {{2, 0, 1}, {2, 30, 1}},    // into never-seen rock: unknown space
    };
  }

  int failures = 0;
  std::vector<std::string> names = propeml::linkFeatureNames();
  std::ostringstream csv;
  csv << "link,tx_x_m,tx_y_m,tx_z_m,rx_x_m,rx_y_m,rx_z_m";
  for (const auto& n : names) csv << "," << n;
  csv << "\n";
  if (!opt.quiet) {
    std::printf("%-4s %-32s %7s %5s %5s %5s %5s %7s %3s %4s %5s %5s %7s %6s %6s %6s\n", "link", "tx -> rx [m]", "dist_m",
                "free", "occ", "maybe", "unkn", "nfree_m", "vis", "nvis", "h_tx", "h_rx", "RL_db", "max_v", "DL_db",
                "r_F_m");
  }
  for (std::size_t i = 0; i < links.size(); ++i) {
    const Link& l = links[i];
    auto res = extractor.compute(map, l.tx, l.rx);
    if (!res) {
      ++failures;
      std::cerr << "link " << i << " " << formatLink(l) << ": " << res.error() << "\n";
      if (!opt.quiet) std::printf("%-4zu %-32s error: %s\n", i, formatLink(l).c_str(), res.error().c_str());
      continue;
    }
    const propeml::LinkFeatureSet& f = res.value();
    if (!opt.quiet) {
      std::printf("%-4zu %-32s %7.2f %5d %5d %5d %5d %7.2f %3d %4d %5.2f %5.2f %7.2f %6.2f %6.2f %6.2f\n", i,
                  formatLink(l).c_str(), f.distance_m, f.n_free, f.n_occupied, f.n_maybe, f.n_unknown,
                  f.not_free_length_m, f.strictly_visible ? 1 : 0, f.strictly_not_visible ? 1 : 0, f.tx_height_m,
                  f.rx_height_m, f.reflection_loss_db, f.max_v, f.diffraction_loss_db, f.fresnel_radius_m);
    }
    csv << i << std::setprecision(9) << "," << l.tx.x() << "," << l.tx.y() << "," << l.tx.z() << "," << l.rx.x() << ","
        << l.rx.y() << "," << l.rx.z();
    for (double v : propeml::linkFeatureValues(f)) csv << "," << v;
    csv << "\n";
  }

  if (opt.csv_out.empty()) {
    if (!opt.quiet) std::cout << "\nCSV:\n";
    std::cout << csv.str();
  } else {
    std::ofstream out(opt.csv_out);
    if (!(out << csv.str())) fail(opt.csv_out + ": cannot write");
    std::cerr << "wrote " << opt.csv_out << "\n";
  }
  return failures > 0 ? 1 : 0;
}
