#include "propeml/learning/replay.h"

#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include "propeml/io/io.h"
#include "propeml/learning/link_sampler.h"
#include "propeml/common/param_table.h"

namespace propeml {

template <>
const ParamTable<ReplayParams>& paramTable<ReplayParams>() {
  using P = ReplayParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"augment", &P::augment, R::any(), "", "Noise-floor samples for links that went silent", ""},
      {"augment_silence_s", &P::augment_silence_s, R::leftOpen(0.0, 3600.0), "s",
       "... silent (no report either way) for this long", ""},
      {"augment_period_s", &P::augment_period_s, R::leftOpen(0.0, 60.0), "s", "... one per pair per this period",
       ""},
  };
  return t;
}

void ReplayParams::validate(const std::string& prefix) const {
  tracks.validate(prefix);
  checkRanges(*this, prefix);
  // not in the table (not a node parameter)
  if (feature_threads < 1 || feature_threads > 64) {
    throw paramError(prefix + "feature_threads", feature_threads, "must be in [1, 64]");
  }
}

namespace {
const ReplayParams& validated(const ReplayParams& p) {
  p.validate();
  return p;
}

double seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}
}  // namespace

MissionReplay::MissionReplay(const Mission& mission, const MapParams& map_params,
                             const FeatureParams& feature_params, const ReplayParams& replay_params)
    : mission_(mission),
      map_(map_params),
      extractor_(feature_params),
      params_(validated(replay_params)) {}

ReplayStats MissionReplay::run(const std::function<void(const Sample&)>& on_sample) {
  using Clock = std::chrono::steady_clock;
  ReplayStats st;
  LinkSampler sampler(params_, mission_);

  // The samples made between two scans are featurised as one batch (one
  // read view, the floor heights of each antenna found once) just before
  // the next scan is integrated: the same map state as one at a time.
  std::vector<Sample> pending;
  std::vector<LinkQuery> links;
  LinkBatchParams batch;
  batch.threads = params_.feature_threads;
  auto emit = [&](Sample& s) { pending.push_back(std::move(s)); };
  auto flush = [&] {
    if (pending.empty()) return;
    const auto t0 = Clock::now();
    links.clear();
    for (const Sample& s : pending) links.push_back({s.tx, s.rx});
    std::vector<Expected<LinkFeatureSet>> features = extractor_.computeBatch(map_, links, batch);
    st.features_s += seconds(t0, Clock::now());
    for (std::size_t i = 0; i < pending.size(); ++i) {
      Sample& s = pending[i];
      if (!features[i]) {
        ++st.dropped_degenerate;
        continue;
      }
      s.features = features[i].value();
      (s.augmented ? st.samples_augmented : st.samples_measured)++;
      on_sample(s);
    }
    pending.clear();
  };

  std::size_t next_scan = 0;
  auto integrateUpTo = [&](double t) {
    while (next_scan < mission_.scans.size() && mission_.scans[next_scan].t_s <= t) {
      flush();  // the samples so far see the map as it was when they were made
      const ScanRecord& scan = mission_.scans[next_scan++];
      const auto t0 = Clock::now();
      auto pts = loadPcd(scan.path);
      const auto t1 = Clock::now();
      st.load_s += seconds(t0, t1);
      if (!pts) {
        ++st.scans_failed;
        st.warnings.push_back(pts.error() + " (scans.csv:" + std::to_string(scan.line) + ", scan skipped)");
        continue;
      }
      auto res = map_.insertScan(scan.origin, pts.value());
      st.integrate_s += seconds(t1, Clock::now());
      if (!res) {
        ++st.scans_failed;
        st.warnings.push_back("scans.csv:" + std::to_string(scan.line) + ": " + res.error() + " (scan skipped)");
        continue;
      }
      ++st.scans_integrated;
      st.points_integrated += res->points_used;
    }
  };

  const double start = mission_.startTime();
  const double end = mission_.endTime();
  const double period = params_.augment_period_s;
  long next_tick = 0;  // augmentation tick k is at start + k * period
  std::size_t next_rss = 0;
  const std::size_t n_ticks = params_.augment ? std::size_t(std::floor((end - start) / period)) + 1 : 0;

  // Merge RSS rows and augmentation ticks in time order; scans go first.
  while (next_rss < mission_.rss.size() || std::size_t(next_tick) < n_ticks) {
    const double t_rss = next_rss < mission_.rss.size() ? mission_.rss[next_rss].t_s
                                                        : std::numeric_limits<double>::infinity();
    const double t_tick = std::size_t(next_tick) < n_ticks ? start + double(next_tick) * period
                                                           : std::numeric_limits<double>::infinity();
    if (t_rss <= t_tick) {
      const RssRecord& row = mission_.rss[next_rss++];
      ++st.rss_rows;
      integrateUpTo(row.t_s);
      Sample s;
      switch (sampler.onReport(row, s)) {
        case LinkSampler::Outcome::kSample:
          emit(s);
          break;
        case LinkSampler::Outcome::kOutlier:
          ++st.dropped_outlier;
          break;
        case LinkSampler::Outcome::kUnknownPosition:
          ++st.dropped_unknown_position;
          break;
        case LinkSampler::Outcome::kUnknownRadio:  // loadMission skips these rows
        case LinkSampler::Outcome::kSameRadio:
          ++st.dropped_degenerate;
          break;
      }
    } else {
      integrateUpTo(t_tick);
      for (Sample& s : sampler.tick(t_tick)) emit(s);
      ++next_tick;
    }
  }
  flush();
  integrateUpTo(std::numeric_limits<double>::infinity());  // the map ends complete
  return st;
}

std::vector<Sample> MissionReplay::runAll(ReplayStats* stats) {
  std::vector<Sample> out;
  ReplayStats st = run([&out](const Sample& s) { out.push_back(s); });
  if (stats) *stats = st;
  return out;
}

std::string sampleCsvHeader() {
  std::string h = "t_s,tx_id,rx_id,tx_x_m,tx_y_m,tx_z_m,rx_x_m,rx_y_m,rx_z_m,rss_dbm,path_loss_db,augmented,true_los";
  for (const auto& n : linkFeatureNames()) h += "," + n;
  return h;
}

std::string sampleCsvRow(const Sample& s) {
  std::ostringstream os;
  os << std::setprecision(10) << s.t_s << "," << s.tx_id << "," << s.rx_id << "," << s.tx.x() << "," << s.tx.y() << ","
     << s.tx.z() << "," << s.rx.x() << "," << s.rx.y() << "," << s.rx.z() << "," << s.rss_dbm << "," << s.path_loss_db
     << "," << (s.augmented ? 1 : 0) << "," << int(s.true_los);
  for (double v : linkFeatureValues(s.features)) os << "," << v;
  return os.str();
}

}  // namespace propeml
