#include "propeml/evaluation.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <unordered_set>

namespace propeml {

void EvalParams::validate() const {
  if (!(holdout_train_fraction > 0.0 && holdout_train_fraction < 1.0)) {
    throw paramError("eval.holdout_train_fraction", holdout_train_fraction, "must be in (0, 1)");
  }
  if (!(online_period_s > 0.0 && online_period_s <= 86400.0)) {
    throw paramError("eval.online_period_s", online_period_s, "must be in (0, 86400] s");
  }
  if (online_epochs < 1 || online_epochs > 100000) {
    throw paramError("eval.online_epochs", online_epochs, "must be in [1, 1e5]");
  }
  if (!(link_threshold_dbm >= -200.0 && link_threshold_dbm <= 50.0)) {
    throw paramError("eval.link_threshold_dbm", link_threshold_dbm, "must be in [-200, 50] dBm");
  }
  if (threads < 1 || threads > 64) throw paramError("eval.threads", threads, "must be in [1, 64]");
  mlp.validate();
  uncertainty.validate();
}

ModelSet::ModelSet(const ModelSet& other) {
  for (const auto& m : other.models_) models_.push_back(m->clone());
}

ModelSet& ModelSet::operator=(const ModelSet& other) {
  if (this != &other) {
    models_.clear();
    for (const auto& m : other.models_) models_.push_back(m->clone());
  }
  return *this;
}

Expected<ModelSet> ModelSet::create(const MlpParams& mlp, const UncertaintyParams& uncertainty) {
  ModelSet s;
  for (const auto& n : modelNames()) {
    auto m = makeModel(n, mlp, uncertainty);
    if (!m) return Expected<ModelSet>::failure(m.error());
    s.models_.push_back(std::move(m.value()));
  }
  return s;
}

Expected<void> ModelSet::fit(const std::vector<Sample>& samples) {
  const std::vector<Example> ex = toExamples(samples);
  for (auto& m : models_) {
    if (Expected<void> r = m->fit(ex); !r) return r;
  }
  return Expected<void>::success();
}

Expected<void> ModelSet::save(const std::string& directory) const {
  for (const auto& m : models_) {
    if (Expected<void> st = m->save(directory + "/" + m->name() + ".model"); !st) return st;
  }
  return Expected<void>::success();
}

Expected<ModelSet> ModelSet::load(const std::string& directory, const MlpParams& mlp,
                                const UncertaintyParams& uncertainty) {
  ModelSet s;
  for (const auto& n : modelNames()) {
    auto m = loadModel(directory + "/" + n + ".model", mlp, uncertainty);
    if (!m) return Expected<ModelSet>::failure(m.error());
    if (m.value()->name() != n) {
      return Expected<ModelSet>::failure(directory + "/" + n + ".model holds model " + m.value()->name());
    }
    s.models_.push_back(std::move(m.value()));
  }
  return s;
}

const PathLossModel* ModelSet::find(const std::string& name) const {
  for (const auto& m : models_) {
    if (m->name() == name) return m.get();
  }
  return nullptr;
}

std::vector<Example> toExamples(const std::vector<Sample>& samples) {
  std::vector<Example> ex;
  ex.reserve(samples.size());
  for (const Sample& s : samples) ex.push_back({s.features, s.path_loss_db, s.augmented, s.rss_dbm + s.path_loss_db});
  return ex;
}

const std::array<const char*, kRevisitBands>& revisitBandNames() {
  static const std::array<const char*, kRevisitBands> names = {"0-2m", "2-10m", "gt10m", "never"};
  return names;
}

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kLevels[3] = {0.5, 0.8, 0.9};

int reliabilityBin(double p) { return std::clamp(int(p * kReliabilityBins), 0, kReliabilityBins - 1); }

double logLoss(double p, bool y) {
  const double q = std::clamp(p, 1e-6, 1.0 - 1e-6);
  return -(y ? std::log(q) : std::log(1.0 - q));
}
}  // namespace

void CalibrationAccumulator::add(const Prediction& p, double constant_std_db, const Sample& s,
                                 double link_threshold_dbm) {
  const Prediction c{p.mean_db, constant_std_db};
  if (!s.augmented) {
    ++n_measured;
    for (int l = 0; l < 3; ++l) {
      const auto iv = p.interval(kLevels[l]);
      covered[l] += (s.path_loss_db >= iv[0] && s.path_loss_db <= iv[1]) ? 1.0 : 0.0;
    }
    const auto iv = p.interval(0.9), ivc = c.interval(0.9);
    width_90 += iv[1] - iv[0];
    covered_90_constant += (s.path_loss_db >= ivc[0] && s.path_loss_db <= ivc[1]) ? 1.0 : 0.0;
  }
  const double tx = s.rss_dbm + s.path_loss_db;
  const bool linked = !s.augmented && s.rss_dbm >= link_threshold_dbm;
  const double y = linked ? 1.0 : 0.0;
  const double pp = p.linkProbability(tx, link_threshold_dbm), pc = c.linkProbability(tx, link_threshold_dbm);
  ++n;
  brier += (pp - y) * (pp - y);
  brier_constant += (pc - y) * (pc - y);
  log_loss += logLoss(pp, linked);
  log_loss_constant += logLoss(pc, linked);
  const int b = reliabilityBin(pp), bc = reliabilityBin(pc);
  ++bin_n[std::size_t(b)];
  bin_p[std::size_t(b)] += pp;
  bin_y[std::size_t(b)] += y;
  ++bin_n_c[std::size_t(bc)];
  bin_p_c[std::size_t(bc)] += pc;
  bin_y_c[std::size_t(bc)] += y;
}

CalibrationScore CalibrationAccumulator::score() const {
  CalibrationScore c;
  const double nm = n_measured ? double(n_measured) : kNaN, na = n ? double(n) : kNaN;
  c.coverage_50 = covered[0] / nm;
  c.coverage_80 = covered[1] / nm;
  c.coverage_90 = covered[2] / nm;
  c.interval_width_90_db = width_90 / nm;
  c.coverage_90_constant_std = covered_90_constant / nm;
  c.brier = brier / na;
  c.brier_constant_std = brier_constant / na;
  c.log_loss = log_loss / na;
  c.log_loss_constant_std = log_loss_constant / na;
  double ece = 0, ece_c = 0;
  for (int b = 0; b < kReliabilityBins; ++b) {
    const std::size_t i = std::size_t(b);
    c.bin_n[i] = bin_n[i];
    c.bin_n_constant_std[i] = bin_n_c[i];
    c.bin_predicted[i] = bin_n[i] ? bin_p[i] / double(bin_n[i]) : kNaN;
    c.bin_observed[i] = bin_n[i] ? bin_y[i] / double(bin_n[i]) : kNaN;
    c.bin_predicted_constant_std[i] = bin_n_c[i] ? bin_p_c[i] / double(bin_n_c[i]) : kNaN;
    c.bin_observed_constant_std[i] = bin_n_c[i] ? bin_y_c[i] / double(bin_n_c[i]) : kNaN;
    if (bin_n[i]) ece += std::fabs(bin_p[i] - bin_y[i]);
    if (bin_n_c[i]) ece_c += std::fabs(bin_p_c[i] - bin_y_c[i]);
  }
  c.ece = ece / na;
  c.ece_constant_std = ece_c / na;
  return c;
}

namespace {

/// An integer cell of a cubic grid of `size` m cells.
struct Cell {
  std::int64_t x, y, z;
  bool operator==(const Cell& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellHash {
  std::size_t operator()(const Cell& c) const {
    return std::size_t((std::uint64_t(c.x) * 0x9E3779B97F4A7C15ull) ^ (std::uint64_t(c.y) * 0xC2B2AE3D27D4EB4Full) ^
                       (std::uint64_t(c.z) * 0x165667B19E3779F9ull));
  }
};
Cell cellOf(const Eigen::Vector3d& p, double size) {
  return {std::int64_t(std::floor(p.x() / size)), std::int64_t(std::floor(p.y() / size)),
          std::int64_t(std::floor(p.z() / size))};
}
/// The cells that hold every point within `radius` of p (a margin of 1e-6 m
/// over the radius: a point whose squared distance rounds to <= radius^2 is
/// inside the range).
void cellRange(const Eigen::Vector3d& p, double radius, double size, Cell& lo, Cell& hi) {
  const double r = radius + 1e-6;
  lo = cellOf(p - Eigen::Vector3d::Constant(r), size);
  hi = cellOf(p + Eigen::Vector3d::Constant(r), size);
}
template <class F>
void forCells(const Cell& lo, const Cell& hi, F&& f) {
  for (std::int64_t x = lo.x; x <= hi.x; ++x) {
    for (std::int64_t y = lo.y; y <= hi.y; ++y) {
      for (std::int64_t z = lo.z; z <= hi.z; ++z) {
        if (f(Cell{x, y, z})) return;
      }
    }
  }
}
struct PointKey {
  std::uint64_t x, y, z;
  bool operator==(const PointKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct PointKeyHash {
  std::size_t operator()(const PointKey& k) const {
    return std::size_t((k.x * 0x9E3779B97F4A7C15ull) ^ (k.y * 0xC2B2AE3D27D4EB4Full) ^ (k.z * 0x165667B19E3779F9ull));
  }
};
PointKey keyOf(const Eigen::Vector3d& p) {
  PointKey k{};
  std::memcpy(&k.x, &p.x(), sizeof(double));
  std::memcpy(&k.y, &p.y(), sizeof(double));
  std::memcpy(&k.z, &p.z(), sizeof(double));
  return k;
}

/// Finite and within 1e9 m of the origin: its cells fit in 64 bits (all map
/// coordinates are).
bool hashable(const Eigen::Vector3d& p) { return p.allFinite() && p.cwiseAbs().maxCoeff() <= 1e9; }

/// The least squared distance from q to the points (NaN distances never
/// count: std::min(best, NaN) is best), +inf if none.
double least2(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& q) {
  double best2 = std::numeric_limits<double>::infinity();
  for (const auto& o : points) best2 = std::min(best2, (o - q).squaredNorm());
  return best2;
}

/// The revisit band of the least squared distance to an earlier position:
/// 0 (<= 2 m), 1 (<= 10 m), 2 (farther), 3 (none: +inf).
int bandOf(double best2) {
  if (!std::isfinite(best2)) return 3;
  const double d = std::sqrt(best2);
  return d <= 2.0 ? 0 : (d <= 10.0 ? 1 : 2);
}

/// The `other` positions of one radio's earlier measured samples at one
/// exact position `here`. Few: a list; many (a static radio): hashed into
/// 2 m and 10 m cells (each distinct position once), so that a query looks
/// only at the positions that could be within 2 m or 10 m of it.
class RevisitGroup {
 public:
  explicit RevisitGroup(const Eigen::Vector3d& here) : here_(here) {}
  const Eigen::Vector3d& here() const { return here_; }

  void add(const Eigen::Vector3d& other) {
    if (!hashed_) {
      list_.push_back(other);
      if (list_.size() >= kHashFrom) {
        hashed_ = true;
        std::vector<Eigen::Vector3d> l;
        l.swap(list_);
        for (const auto& o : l) insertHashed(o);
      }
      return;
    }
    insertHashed(other);
  }

  /// min(floor, bandOf(least squared distance of `other` to this group's
  /// positions)), `floor` a band already found elsewhere. (A NaN distance
  /// never counts, as in std::min(best, NaN).)
  int band(const Eigen::Vector3d& other, int floor) const {
    if (floor == 0) return 0;
    if (!hashed_) return std::min(floor, bandOf(least2(list_, other)));
    // the positions that are not hashed (none in a map's coordinates)
    if (!unhashed_.empty()) floor = std::min(floor, bandOf(least2(unhashed_, other)));
    if (floor == 0 || distinct_.empty()) return floor;
    if (!hashable(other)) return std::min(floor, bandOf(least2(distinct_list_, other)));
    // `other` and the hashed positions are finite and below 1e9 m: so is
    // every distance between them
    if (within(near_, kNearCell_m, 2.0, other)) return 0;
    if (floor == 1) return 1;
    if (within(far_, kFarCell_m, 10.0, other)) return 1;
    return std::min(floor, 2);
  }

 private:
  static constexpr std::size_t kHashFrom = 48;
  static constexpr double kNearCell_m = 2.0, kFarCell_m = 10.0;
  using Grid = std::unordered_map<Cell, std::vector<Eigen::Vector3d>, CellHash>;

  void insertHashed(const Eigen::Vector3d& o) {
    if (!hashable(o)) {
      unhashed_.push_back(o);
      return;
    }
    if (!distinct_.insert(keyOf(o)).second) return;  // the same position again: the same distances
    distinct_list_.push_back(o);
    near_[cellOf(o, kNearCell_m)].push_back(o);
    far_[cellOf(o, kFarCell_m)].push_back(o);
  }

  /// Whether some position p of `grid` has sqrt((p - q).squaredNorm()) <= limit.
  static bool within(const Grid& grid, double cell_m, double limit, const Eigen::Vector3d& q) {
    Cell lo, hi;
    cellRange(q, limit, cell_m, lo, hi);
    bool found = false;
    forCells(lo, hi, [&](const Cell& c) {
      const auto it = grid.find(c);
      if (it == grid.end()) return false;
      for (const auto& p : it->second) {
        if (std::sqrt((p - q).squaredNorm()) <= limit) {
          found = true;
          return true;
        }
      }
      return false;
    });
    return found;
  }

  Eigen::Vector3d here_;
  bool hashed_ = false;
  std::vector<Eigen::Vector3d> list_;      ///< before hashing: every position
  std::vector<Eigen::Vector3d> unhashed_;  ///< hashed: the positions that are not hashable()
  std::unordered_set<PointKey, PointKeyHash> distinct_;
  std::vector<Eigen::Vector3d> distinct_list_;  ///< the hashed positions, for a query that is not hashable()
  Grid near_, far_;
};

/// One radio id's earlier measured samples: groups by exact position, the
/// groups hashed by position in 1 m cells.
struct RevisitRadio {
  static constexpr double kHereCell_m = 1.0;
  std::vector<RevisitGroup> groups;
  std::unordered_map<PointKey, std::size_t, PointKeyHash> by_point;
  std::unordered_map<Cell, std::vector<std::size_t>, CellHash> by_cell;
  std::vector<std::size_t> unhashed;  ///< groups whose position is not hashable()

  void add(const Eigen::Vector3d& here, const Eigen::Vector3d& other) {
    const auto [it, inserted] = by_point.emplace(keyOf(here), groups.size());
    if (inserted) {
      groups.emplace_back(here);
      if (hashable(here)) {
        by_cell[cellOf(here, kHereCell_m)].push_back(it->second);
      } else {
        unhashed.push_back(it->second);
      }
    }
    groups[it->second].add(other);
  }

  /// min(floor, the band of (at, other) against the groups within 0.5 m of `at`).
  int band(const Eigen::Vector3d& at, const Eigen::Vector3d& other, int floor) const {
    constexpr double kSamePlace2 = 0.5 * 0.5;
    int best = floor;
    auto visit = [&](std::size_t g) {
      const RevisitGroup& group = groups[g];
      if ((group.here() - at).squaredNorm() <= kSamePlace2) best = group.band(other, best);
      return best == 0;
    };
    for (std::size_t g : unhashed) {
      if (visit(g)) return 0;
    }
    if (!hashable(at)) {  // the brute force (none in a map's coordinates)
      for (std::size_t g = 0; g < groups.size(); ++g) {
        if (visit(g)) return 0;
      }
      return best;
    }
    Cell lo, hi;
    cellRange(at, 0.5, kHereCell_m, lo, hi);
    forCells(lo, hi, [&](const Cell& c) {
      const auto it = by_cell.find(c);
      if (it == by_cell.end()) return false;
      for (std::size_t g : it->second) {
        if (visit(g)) return true;
      }
      return false;
    });
    return best;
  }
};

}  // namespace

std::vector<int> revisitBands(const std::vector<Sample>& samples, double period_s) {
  std::vector<int> bands(samples.size(), 3);
  // per radio id: the earlier measured samples it was in (its position, the other end's)
  std::unordered_map<std::string, RevisitRadio> seen;
  if (samples.empty() || !(period_s > 0)) return bands;
  const double t0 = samples.front().t_s;
  std::size_t learned = 0;  // samples [0, learned) are in earlier periods than the current one
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    const double period_start = t0 + std::floor((s.t_s - t0) / period_s) * period_s;
    for (; learned < i && samples[learned].t_s < period_start; ++learned) {
      const Sample& e = samples[learned];
      if (e.augmented) continue;
      seen[e.tx_id].add(e.tx, e.rx);
      seen[e.rx_id].add(e.rx, e.tx);
    }
    int best = 3;
    if (const auto it = seen.find(s.tx_id); it != seen.end()) best = it->second.band(s.tx, s.rx, best);
    if (best > 0) {
      if (const auto it = seen.find(s.rx_id); it != seen.end()) best = it->second.band(s.rx, s.tx, best);
    }
    bands[i] = best;
  }
  return bands;
}

void ScoreAccumulator::add(double abs_error_db, bool augmented) {
  sum += abs_error_db;
  ++n;
  if (!augmented) {
    sum_measured += abs_error_db;
    ++n_measured;
  }
}

void ScoreAccumulator::add(const Prediction& p, double constant_std_db, const Sample& s, double link_threshold_dbm,
                           int revisit_band) {
  const double e = std::fabs(p.mean_db - s.path_loss_db);
  add(e, s.augmented);
  calibration.add(p, constant_std_db, s, link_threshold_dbm);
  if (revisit_band >= 0 && revisit_band < kRevisitBands) {
    sum_by_revisit[std::size_t(revisit_band)] += e;
    ++n_by_revisit[std::size_t(revisit_band)];
  }
}

Score ScoreAccumulator::score() const {
  Score s;
  s.calibration = calibration.score();
  for (std::size_t b = 0; b < std::size_t(kRevisitBands); ++b) {
    s.n_by_revisit[b] = n_by_revisit[b];
    s.mae_by_revisit_db[b] = n_by_revisit[b] ? sum_by_revisit[b] / double(n_by_revisit[b]) : kNaN;
  }
  s.n = n;
  s.n_measured = n_measured;
  s.mae_db = n ? sum / double(n) : std::numeric_limits<double>::quiet_NaN();
  s.mae_measured_db = n_measured ? sum_measured / double(n_measured) : std::numeric_limits<double>::quiet_NaN();
  return s;
}

std::map<std::string, Score> scoreModels(const ModelSet& models, const std::vector<Sample>& samples,
                                         double link_threshold_dbm) {
  std::map<std::string, Score> out;
  for (const auto& m : models.models()) {
    ScoreAccumulator acc;
    const double c = m->uncertainty().constantStdDb();
    for (const Sample& s : samples) acc.add(m->predictDistribution(s.features), c, s, link_threshold_dbm);
    out[m->name()] = acc.score();
  }
  return out;
}

bool OnlineSchedule::due(double t_s) {
  if (!started_) {
    started_ = true;
    next_ = t_s + period_s_;
    return false;
  }
  if (!(t_s >= next_)) return false;
  boundary_ = next_;
  // the first boundary after t_s (added up, as the boundaries before it were)
  const double skip = std::floor((t_s - next_) / period_s_);
  if (skip > 1e6) next_ += skip * period_s_;  // a jump far ahead: no loop over it
  while (next_ <= t_s) next_ += period_s_;
  return true;
}

namespace {

/// Runs job(i) for i in [0, n) on up to `threads` threads (the calling
/// thread one of them), each taking the next i in order; rethrows the first
/// exception a job threw (the others still finish the job they hold).
template <class Job>
void parallelFor(std::size_t n, int threads, Job&& job) {
  const std::size_t t = std::max<std::size_t>(1, std::min<std::size_t>(std::size_t(std::max(threads, 1)), n));
  if (t == 1) {
    for (std::size_t i = 0; i < n; ++i) job(i);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::mutex error_mutex;
  std::exception_ptr error;
  auto work = [&] {
    try {
      for (std::size_t i = next.fetch_add(1); i < n; i = next.fetch_add(1)) job(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
      next = n;
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(t - 1);
  for (std::size_t k = 1; k < t; ++k) pool.emplace_back(work);
  work();
  for (std::thread& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace

void updateModels(ModelSet& models, const std::vector<Example>& recent, const std::vector<Example>& all, int epochs,
                  int threads, std::vector<Expected<bool>>* results) {
  auto& ms = models.models();
  std::vector<Expected<bool>> r(ms.size(), Expected<bool>::failure("not updated"));
  parallelFor(ms.size(), threads, [&](std::size_t i) { r[i] = ms[i]->update(recent, all, epochs); });
  if (results) *results = std::move(r);
}

std::map<std::string, Score> onlineScore(ModelSet& models, const std::vector<Sample>& samples,
                                         const EvalParams& params) {
  params.validate();
  std::map<std::string, Score> out;
  if (samples.empty()) {
    for (const auto& m : models.models()) out[m->name()] = ScoreAccumulator().score();
    return out;
  }
  const std::vector<Example> examples = toExamples(samples);
  const std::vector<int> bands = revisitBands(samples, params.online_period_s);
  // The updates, the same for every model: before sample `before`, on the
  // samples of `recent` (indices; every sample before `before` is `all`).
  struct Update {
    std::size_t before;
    std::vector<std::size_t> recent;
  };
  std::vector<Update> updates;
  {
    OnlineSchedule schedule(params.online_period_s, params.online_period_s);  // as the node's OnlineLearner
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (!schedule.due(samples[i].t_s)) continue;
      Update u{i, {}};
      for (std::size_t k = 0; k < i; ++k) {
        if (schedule.recent(samples[k].t_s)) u.recent.push_back(k);
      }
      if (!u.recent.empty()) updates.push_back(std::move(u));  // none: no update
    }
  }
  // The models do not share anything: each runs the whole mission on its
  // own (its updates, predictions and online calibration in sample order,
  // as if they took turns at every sample), params.threads of them at a time.
  auto& ms = models.models();
  std::vector<ScoreAccumulator> acc(ms.size());
  parallelFor(ms.size(), params.threads, [&](std::size_t job) {
    // the last models first: the MLPs (modelNames() order), the longest jobs
    // at the bundled and at paper scale, so that the threads end together
    const std::size_t j = ms.size() - 1 - job;
    PathLossModel& m = *ms[j];
    ScoreAccumulator& a = acc[j];
    std::vector<Example> all, recent;  // this mission so far (before the next update)
    all.reserve(examples.size());
    std::size_t next_update = 0;
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (next_update < updates.size() && updates[next_update].before == i) {
        recent.clear();
        for (std::size_t k : updates[next_update].recent) recent.push_back(examples[k]);
        (void)m.update(recent, all, params.online_epochs);  // a failed update keeps the model
        ++next_update;
      }
      const Sample& s = samples[i];
      all.push_back(examples[i]);
      a.add(m.predictDistribution(s.features), m.uncertainty().constantStdDb(), s, params.link_threshold_dbm,
            bands[i]);
      m.calibrateOnline(all.back());  // after its prediction was scored
    }
  });
  for (std::size_t j = 0; j < ms.size(); ++j) out[ms[j]->name()] = acc[j].score();
  return out;
}

const std::vector<std::string>& correlationFeatures() {
  static const std::vector<std::string> names = {"log10_distance", "strictly_visible", "n_not_free",
                                                 "reflection_loss_db", "diffraction_loss_db"};
  return names;
}

std::map<std::string, double> featureCorrelations(const std::vector<Sample>& samples) {
  std::map<std::string, double> out;
  auto value = [](const std::string& name, const LinkFeatureSet& f) {
    if (name == "log10_distance") return f.log10_distance;
    if (name == "strictly_visible") return f.strictly_visible ? 1.0 : 0.0;
    if (name == "n_not_free") return double(f.n_not_free());
    if (name == "reflection_loss_db") return f.reflection_loss_db;
    return f.diffraction_loss_db;
  };
  for (const auto& name : correlationFeatures()) {
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    std::size_t n = 0;
    for (const Sample& s : samples) {
      if (s.augmented) continue;
      const double x = value(name, s.features), y = s.rss_dbm;
      sx += x;
      sy += y;
      sxx += x * x;
      syy += y * y;
      sxy += x * y;
      ++n;
    }
    const double cov = sxy - sx * sy / double(n);
    const double vx = sxx - sx * sx / double(n), vy = syy - sy * sy / double(n);
    out[name] = (n > 1 && vx > 1e-12 && vy > 1e-12) ? cov / std::sqrt(vx * vy)
                                                    : std::numeric_limits<double>::quiet_NaN();
  }
  return out;
}

double VisibilityAgreement::visibleAsStrictlyVisible() const {
  return n_true_visible ? double(n_visible_strictly_visible) / double(n_true_visible)
                        : std::numeric_limits<double>::quiet_NaN();
}

double VisibilityAgreement::blockedAsStrictlyNotVisible() const {
  return n_true_blocked ? double(n_blocked_strictly_not_visible) / double(n_true_blocked)
                        : std::numeric_limits<double>::quiet_NaN();
}

std::string pairKind(RadioKind a, RadioKind b) {
  auto name = [](RadioKind k) {
    switch (k) {
      case RadioKind::kBase:
        return "base";
      case RadioKind::kRelay:
        return "relay";
      case RadioKind::kRobot:
        break;
    }
    return "robot";
  };
  if (int(a) > int(b)) std::swap(a, b);  // enum order: base, relay, robot
  return std::string(name(a)) + "-" + name(b);
}

const std::vector<std::string>& pairKinds() {
  static const std::vector<std::string> kinds = {"base-robot",  "base-relay",  "relay-robot",
                                                 "relay-relay", "robot-robot", "base-base"};
  return kinds;
}

std::map<std::string, VisibilityAgreement> visibilityAgreement(const std::vector<Sample>& samples,
                                                               const Mission& mission) {
  std::map<std::string, VisibilityAgreement> out;
  for (const Sample& s : samples) {
    if (s.augmented || (s.true_los != 0 && s.true_los != 1)) continue;
    const Radio* tx = mission.radio(s.tx_id);
    const Radio* rx = mission.radio(s.rx_id);
    if (!tx || !rx) continue;
    VisibilityAgreement& a = out[pairKind(tx->kind, rx->kind)];
    if (s.true_los == 1) {
      ++a.n_true_visible;
      if (s.features.strictly_visible) ++a.n_visible_strictly_visible;
    } else {
      ++a.n_true_blocked;
      if (s.features.strictly_not_visible) ++a.n_blocked_strictly_not_visible;
    }
  }
  return out;
}

}  // namespace propeml
