// propeml_features: builds a PropEM occupancy map from scans on disk (or from
// a generated straight + L-shaped tunnel) and prints the link features of
// given tx/rx pairs as a table and as CSV. Needs no roscore.
//
// Run `propeml_features --help` for the options.

#include <algorithm>
#include <chrono>
#include <memory>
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
#include "propeml/decisions/connectivity_map.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/features/link_field.h"
#include "propeml/models/model_set.h"
#include "propeml/models/models.h"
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
  bool field_check = false;
  std::string field_links_out;
  int threads = 2;
  propeml::MapParams map;
  propeml::FeatureParams features;
};

Options parseArgs(int argc, char** argv) {
  Options o;
  CLI::App app(kDescription, "propeml_features");
  propeml::cli::configure(app);
  app.footer(kFooter);
  app.add_option("MISSION_DIR", o.mission_dir, "a propeml mission to replay into --out")->type_name("");
  app.add_option("--out", o.samples_out, "where a mission's samples go (required with a mission, unless --field-check)")
      ->type_name("FILE.csv");
  app.add_flag("--field-check", o.field_check,
               "with a MISSION_DIR: replay it, fit nn_all on its samples, then compare the link fields (link_field.h) "
               "with the exact per-link features over the final signal map's cells and the mission's static radios "
               "(per feature, per prediction, per cell of the signal map), and time both");
  app.add_option("--field-links", o.field_links_out,
                 "with --field-check: also write every compared link (radio, cell, the default model's features and "
                 "prediction, exact then field) to FILE")
      ->type_name("FILE.csv");
  app.add_option("--threads", o.threads, "threads of --field-check's signal maps and exact batches")
      ->check(CLI::Range(1, 64));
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
  if (o.field_check && o.mission_dir.empty()) propeml::cli::usageError(app, "--field-check needs a MISSION_DIR");
  if (!o.mission_dir.empty() && o.samples_out.empty() && !o.field_check) {
    propeml::cli::usageError(app, "a mission needs --out SAMPLES.csv (or --field-check)");
  }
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


namespace {

/// Percentiles of |errors| (sorted copy).
struct Spread {
  double p50 = 0, p95 = 0, p99 = 0, max = 0, mean = 0;
};
Spread spreadOf(std::vector<double> v) {
  Spread s;
  if (v.empty()) return s;
  for (double& x : v) x = std::fabs(x);
  std::sort(v.begin(), v.end());
  auto at = [&](double q) { return v[std::min(v.size() - 1, std::size_t(q * double(v.size() - 1) + 0.5))]; };
  s.p50 = at(0.5);
  s.p95 = at(0.95);
  s.p99 = at(0.99);
  s.max = v.back();
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / double(v.size());
  return s;
}
double fractionWithin(const std::vector<double>& v, double bound) {
  if (v.empty()) return 1.0;
  std::size_t n = 0;
  for (double x : v) n += std::fabs(x) <= bound ? 1 : 0;
  return double(n) / double(v.size());
}

}  // namespace

/// What --field-check compares on: a mission's final map, nn_all fitted on
/// its samples, its static radios where they ended up, the signal-map cells.
/// Filled in place (the replay refers to the mission).
struct FieldCheckCase {
  propeml::Mission mission;
  std::unique_ptr<propeml::MissionReplay> replay;  ///< owns the map
  std::vector<propeml::Sample> samples;
  std::unique_ptr<propeml::LinkFeatureExtractor> extractor;
  std::unique_ptr<propeml::PathLossModel> model;
  std::vector<propeml::StaticRadio> radios;
  propeml::RadioGraph graph;
  propeml::SignalMapParams sp;
  std::vector<Eigen::Vector3d> cells;
};

void loadFieldCheckCase(const Options& opt, FieldCheckCase& c) {
  propeml::LoadReport report;
  auto mission = propeml::loadMission(opt.mission_dir, &report);
  if (!mission) fail(mission.error());
  c.mission = std::move(mission.value());
  propeml::FeatureParams features = opt.features;
  features.carrier_frequency_hz = c.mission.carrier_frequency_hz;
  propeml::ReplayParams rp;
  rp.augment = opt.augment;
  rp.feature_threads = opt.threads;
  c.replay = std::make_unique<propeml::MissionReplay>(c.mission, opt.map, features, rp);
  c.samples = c.replay->runAll();
  c.extractor = std::make_unique<propeml::LinkFeatureExtractor>(features);

  // the default model, fitted on the mission's samples
  propeml::UncertaintyParams up;
  up.carrier_frequency_hz = features.carrier_frequency_hz;
  auto made = propeml::makeModel("nn_all", propeml::MlpParams(), up);
  if (!made) fail(made.error());
  c.model = std::move(made.value());
  if (const auto st = c.model->fit(propeml::toExamples(c.samples)); !st) fail("nn_all: " + st.error());

  // the static radios where they ended up
  const propeml::RadioTracks tracks(c.mission, propeml::TrackParams());
  std::vector<propeml::RadioVertex> vertices;
  for (const propeml::Radio& r : c.mission.radios) {
    if (!r.isStatic()) continue;
    const propeml::RadioPosition at = tracks.at(r.id, c.mission.endTime());
    if (!at.known()) continue;
    c.radios.push_back({r.id, at.position, r.tx_power_dbm});
    vertices.push_back({r.id, r.kind == propeml::RadioKind::kBase ? propeml::RadioVertexKind::kBase
                                                                   : propeml::RadioVertexKind::kRelay,
                        at.position, r.tx_power_dbm});
  }
  if (c.radios.empty()) fail(opt.mission_dir + ": no static radio with a known position");
  auto graph = propeml::predictRadioGraph(c.replay->map(), *c.extractor, *c.model, vertices, {}, c.mission.endTime(),
                                          propeml::RadioGraphParams());
  if (!graph) fail("radio graph: " + graph.error());
  c.graph = std::move(graph.value());

  c.sp.threads = opt.threads;
  auto cells = propeml::signalMapCells(c.replay->map(), c.sp);
  if (!cells) fail(cells.error());
  c.cells = std::move(cells.value());

}

/// Per link (every cell to every static radio): the field's features and
/// nn_all's prediction against the exact extractor's.
struct LinkComparison {
  static constexpr int kFeatures = 8;
  std::vector<double> err[kFeatures], mean_err, std_err, plink_err;
  std::size_t vis_mismatch = 0, nvis_mismatch = 0, links = 0, only_one = 0;
  double build_s = 0, field_s = 0, exact_s = 0;
  std::size_t field_voxels = 0;
};

/// The --field-links CSV's header.
void writeFieldLinksHeader(std::ofstream& dump) {
  dump << "radio,x_m,y_m,z_m";
  for (const char* side : {"exact", "field"}) {
    for (const char* n : {"distance_m", "n_free", "n_occupied", "n_maybe", "n_unknown", "unknown_maybe_length_m",
                          "strictly_visible", "strictly_not_visible", "max_v", "max_v_distance_m",
                          "diffraction_loss_db", "mean_db", "std_db"}) {
      dump << "," << side << "_" << n;
    }
  }
  dump << "\n";
}

void writeFieldLinksRow(std::ofstream& dump, const std::string& radio, const Eigen::Vector3d& cell,
                        const propeml::LinkFeatureSet& e, const propeml::LinkFeatureSet& a,
                        const propeml::Prediction& pe, const propeml::Prediction& pa) {
  dump << radio << std::setprecision(6) << "," << cell.x() << "," << cell.y() << "," << cell.z();
  for (const auto* f : {&e, &a}) {
    const propeml::Prediction& pr = f == &e ? pe : pa;
    dump << "," << f->distance_m << "," << f->n_free << "," << f->n_occupied << "," << f->n_maybe << ","
         << f->n_unknown << "," << f->unknown_length_m + f->maybe_length_m << "," << f->strictly_visible << ","
         << f->strictly_not_visible << "," << f->max_v << "," << f->max_v_distance_m << ","
         << f->diffraction_loss_db << "," << pr.mean_db << "," << pr.std_db;
  }
  dump << "\n";
}

LinkComparison compareLinks(const Options& opt, const FieldCheckCase& c) {
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); };
  const propeml::OccupancyMap& map = c.replay->map();
  const propeml::LinkFeatureExtractor& extractor = *c.extractor;
  const auto& radios = c.radios;
  const auto& cells = c.cells;
  LinkComparison k;
  auto& err = k.err;
  std::vector<Eigen::Vector3d> positions;
  for (const auto& r : radios) positions.push_back(r.position);
  auto t0 = Clock::now();
  auto field = propeml::LinkField::build(map, extractor, cells, positions);
  if (!field) fail(field.error());
  k.build_s = seconds(t0);
  k.field_voxels = field.value().voxels();
  std::ofstream dump;
  if (!opt.field_links_out.empty()) {
    dump.open(opt.field_links_out);
    if (!dump) fail(opt.field_links_out + ": cannot write");
    writeFieldLinksHeader(dump);
  }
  for (std::size_t r = 0; r < radios.size(); ++r) {
    std::vector<propeml::LinkFeatureSet> approx;
    std::vector<unsigned char> ok;
    t0 = Clock::now();
    field.value().compute(map, r, approx, ok);
    k.field_s += seconds(t0);
    std::vector<propeml::LinkQuery> q;
    for (const auto& cell : cells) q.push_back({radios[r].position, cell});
    propeml::LinkBatchParams bp;
    bp.threads = opt.threads;
    t0 = Clock::now();
    const auto exact = extractor.computeBatch(map, q, bp);
    k.exact_s += seconds(t0);
    for (std::size_t i = 0; i < cells.size(); ++i) {
      if (bool(exact[i]) != bool(ok[i])) {
        ++k.only_one;
        continue;
      }
      if (!ok[i]) continue;
      const propeml::LinkFeatureSet &a = approx[i], &e = exact[i].value();
      ++k.links;
      err[0].push_back(a.n_occupied - e.n_occupied);
      err[1].push_back(a.n_maybe - e.n_maybe);
      err[2].push_back(a.n_free - e.n_free);
      err[3].push_back(a.n_unknown - e.n_unknown);
      err[4].push_back((a.unknown_length_m + a.maybe_length_m) - (e.unknown_length_m + e.maybe_length_m));
      err[5].push_back(a.max_v - e.max_v);
      err[6].push_back(a.diffraction_loss_db - e.diffraction_loss_db);
      err[7].push_back(a.reflection_loss_db - e.reflection_loss_db);
      k.vis_mismatch += a.strictly_visible != e.strictly_visible;
      k.nvis_mismatch += a.strictly_not_visible != e.strictly_not_visible;
      const propeml::Prediction pa = c.model->predictDistribution(a), pe = c.model->predictDistribution(e);
      k.mean_err.push_back(pa.mean_db - pe.mean_db);
      k.std_err.push_back(pa.std_db - pe.std_db);
      k.plink_err.push_back(pa.linkProbability(radios[r].tx_power_dbm, c.sp.connectivity_threshold_dbm) -
                            pe.linkProbability(radios[r].tx_power_dbm, c.sp.connectivity_threshold_dbm));
      if (dump.is_open()) writeFieldLinksRow(dump, radios[r].id, cells[i], e, a, pe, pa);
    }
  }
  return k;
}

void printSpreadRow(const char* name, const Spread& s) {
  std::printf("%-24s %9.3f %9.3f %9.3f %9.3f %9.3f\n", name, s.mean, s.p50, s.p95, s.p99, s.max);
}

void printLinkComparison(const Options& opt, const FieldCheckCase& c, const LinkComparison& k) {
  const char* names[] = {"n_occupied", "n_maybe", "n_free", "n_unknown", "unknown+maybe_length_m",
                         "max_v", "diffraction_loss_db", "reflection_loss_db"};
  const auto& err = k.err;
  const std::size_t links = k.links, only_one = k.only_one, vis_mismatch = k.vis_mismatch,
                    nvis_mismatch = k.nvis_mismatch;
  const auto &mean_err = k.mean_err, &std_err = k.std_err, &plink_err = k.plink_err;
  const double field_s = k.field_s, build_s = k.build_s, exact_s = k.exact_s;
  auto row = printSpreadRow;
  std::printf("mission %s: %zu samples, final map %zu known voxels; %zu cells x %zu static radios; field box %zu "
              "voxels\n",
              c.mission.name.c_str(), c.samples.size(), c.replay->map().numKnownVoxels(), c.cells.size(),
              c.radios.size(), k.field_voxels);
  std::printf("links compared: %zu (%zu with features on one side only)\n", links, only_one);
  std::printf("%-24s %9s %9s %9s %9s %9s\n", "|field - exact|", "mean", "p50", "p95", "p99", "max");
  for (int f = 0; f < LinkComparison::kFeatures; ++f) row(names[f], spreadOf(err[f]));
  std::printf("%-24s %8.2f %%\n", "strictly_visible differs", 100.0 * double(vis_mismatch) / double(std::max<std::size_t>(links, 1)));
  std::printf("%-24s %8.2f %%\n", "strictly_not_visible differs",
              100.0 * double(nvis_mismatch) / double(std::max<std::size_t>(links, 1)));
  row("nn_all mean [dB]", spreadOf(mean_err));
  row("nn_all std [dB]", spreadOf(std_err));
  row("p_link", spreadOf(plink_err));
  std::printf("links: nn_all mean within 1 dB: %.1f %%, p_link within 0.05: %.1f %%\n",
              100.0 * fractionWithin(mean_err, 1.0), 100.0 * fractionWithin(plink_err, 0.05));
  std::printf("features, 1 thread per radio: field %.3f s (+ build %.3f s), exact batch on %d threads %.3f s\n",
              field_s, build_s, opt.threads, exact_s);

}

/// The signal map computed both ways, cell by cell.
void compareSignalMaps(const Options& opt, const FieldCheckCase& c) {
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); };
  const propeml::OccupancyMap& map = c.replay->map();
  const propeml::LinkFeatureExtractor& extractor = *c.extractor;
  const propeml::PathLossModel* model = c.model.get();
  const auto& radios = c.radios;
  const auto& sp = c.sp;
  const auto* graph = &c.graph;
  auto row = printSpreadRow;
  auto t0 = Clock::now();
  auto exact_map = propeml::computeSignalMap(map, extractor, *model, radios, sp, graph);
  const double exact_map_s = seconds(t0);
  if (!exact_map) fail(exact_map.error());
  propeml::SignalMapParams fsp = sp;
  fsp.link_field = true;
  t0 = Clock::now();
  auto field_map = propeml::computeSignalMap(map, extractor, *model, radios, fsp, graph);
  const double field_map_s = seconds(t0);
  if (!field_map) fail(field_map.error());
  std::vector<double> rss_err, pc_err;
  std::size_t i = 0, j = 0, unmatched = 0;
  const auto &ec = exact_map->cells, &fc = field_map->cells;
  while (i < ec.size() && j < fc.size()) {  // both in the order of the cells; a cell may be missing on one side
    if (ec[i].position == fc[j].position) {
      rss_err.push_back(fc[j].rss_dbm - ec[i].rss_dbm);
      pc_err.push_back(fc[j].p_connected - ec[i].p_connected);
      ++i;
      ++j;
    } else if (std::lexicographical_compare(ec[i].position.data(), ec[i].position.data() + 3, fc[j].position.data(),
                                            fc[j].position.data() + 3)) {
      ++i;
      ++unmatched;
    } else {
      ++j;
      ++unmatched;
    }
  }
  unmatched += (ec.size() - i) + (fc.size() - j);
  std::printf("signal map: %zu cells compared (%zu on one side only); exact %.3f s, field %.3f s (%.1fx), %d threads\n",
              rss_err.size(), unmatched, exact_map_s, field_map_s, exact_map_s / field_map_s, opt.threads);
  row("cell rss [dB]", spreadOf(rss_err));
  row("cell p_connected", spreadOf(pc_err));
  std::printf("cells: rss within 1 dB: %.1f %%, p_connected within 0.05: %.1f %%\n", 100.0 * fractionWithin(rss_err, 1.0),
              100.0 * fractionWithin(pc_err, 0.05));
}

/// --field-check: the link fields against the exact per-link features on a mission's final map.
int fieldCheck(const Options& opt) {
  FieldCheckCase c;
  loadFieldCheckCase(opt, c);
  const LinkComparison k = compareLinks(opt, c);
  printLinkComparison(opt, c, k);
  compareSignalMaps(opt, c);
  return 0;
}

int main(int argc, char** argv) {
  Options opt = parseArgs(argc, argv);
  if (opt.field_check) return fieldCheck(opt);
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
