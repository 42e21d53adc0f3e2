#include "propeml/learning/scoring.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace propeml {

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
  add(p, Prediction{p.mean_db, constant_std_db}, s, link_threshold_dbm, false);
}

void CalibrationAccumulator::add(const Prediction& p, const Prediction& reference, const Sample& s,
                                 double link_threshold_dbm, bool first_600s) {
  const Prediction& c = reference;
  const Prediction raw{c.mean_db, c.std_db};
  if (!s.augmented) {
    ++n_measured;
    for (int l = 0; l < 3; ++l) {
      const auto iv = p.interval(kLevels[l]);
      covered[l] += (s.path_loss_db >= iv[0] && s.path_loss_db <= iv[1]) ? 1.0 : 0.0;
    }
    const auto iv = p.interval(0.9), ivc = c.interval(0.9);
    const bool in90 = s.path_loss_db >= iv[0] && s.path_loss_db <= iv[1];
    width_90 += iv[1] - iv[0];
    covered_90_constant += (s.path_loss_db >= ivc[0] && s.path_loss_db <= ivc[1]) ? 1.0 : 0.0;
    if (first_600s) {
      ++n_measured_first;
      covered_90_first += in90 ? 1.0 : 0.0;
      width_90_first += iv[1] - iv[0];
    }
  }
  const double tx = s.rss_dbm + s.path_loss_db;
  const bool linked = !s.augmented && s.rss_dbm >= link_threshold_dbm;
  const double y = linked ? 1.0 : 0.0;
  const double pp = p.linkProbability(tx, link_threshold_dbm), pc = c.linkProbability(tx, link_threshold_dbm);
  const double pr = raw.linkProbability(tx, link_threshold_dbm);
  ++n;
  brier += (pp - y) * (pp - y);
  brier_constant += (pc - y) * (pc - y);
  brier_raw += (pr - y) * (pr - y);
  log_loss += logLoss(pp, linked);
  log_loss_constant += logLoss(pc, linked);
  if (first_600s) {
    ++n_first;
    brier_first += (pp - y) * (pp - y);
    brier_constant_first += (pc - y) * (pc - y);
  }
  if (pp >= 0.9) {
    ++n_hi;
    up_hi += y;
  }
  if (pp <= 0.1) {
    ++n_lo;
    up_lo += y;
  }
  auto bin = [](double prob, double yy, std::array<std::size_t, kReliabilityBins>& bn,
                std::array<double, kReliabilityBins>& bp, std::array<double, kReliabilityBins>& by) {
    const std::size_t b = std::size_t(reliabilityBin(prob));
    ++bn[b];
    bp[b] += prob;
    by[b] += yy;
  };
  bin(pp, y, bin_n, bin_p, bin_y);
  bin(pc, y, bin_n_c, bin_p_c, bin_y_c);
  bin(pr, y, bin_n_r, bin_p_r, bin_y_r);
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
  c.brier_constant_std_raw = brier_raw / na;
  const double nmf = n_measured_first ? double(n_measured_first) : kNaN, naf = n_first ? double(n_first) : kNaN;
  c.coverage_90_first_600s = covered_90_first / nmf;
  c.interval_width_90_first_600s_db = width_90_first / nmf;
  c.brier_first_600s = brier_first / naf;
  c.brier_constant_std_first_600s = brier_constant_first / naf;
  c.n_first_600s = n_first;
  c.n_p_link_ge_0_9 = n_hi;
  c.n_p_link_le_0_1 = n_lo;
  c.up_share_p_link_ge_0_9 = n_hi ? up_hi / double(n_hi) : kNaN;
  c.up_share_p_link_le_0_1 = n_lo ? up_lo / double(n_lo) : kNaN;
  c.log_loss = log_loss / na;
  c.log_loss_constant_std = log_loss_constant / na;
  double ece = 0, ece_c = 0, ece_r = 0;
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
    if (bin_n_r[i]) ece_r += std::fabs(bin_p_r[i] - bin_y_r[i]);
  }
  c.ece_constant_std_raw = ece_r / na;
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
bool fitsCellHash(const Eigen::Vector3d& p) { return p.allFinite() && p.cwiseAbs().maxCoeff() <= 1e9; }

/// The least squared distance from q to the points (NaN distances never
/// count: std::min(best, NaN) is best), +inf if none.
double minSquaredDistance(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& q) {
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
/// 2 m and 10 m cells (none within kRevisitMerge_m of another), so that a query looks
/// only at the positions that could be within 2 m or 10 m of it.
class RevisitGroup {
 public:
  explicit RevisitGroup(const Eigen::Vector3d& here) : here_(here) {}
  const Eigen::Vector3d& here() const { return here_; }

  /// Keeps `other` unless a kept position is within kRevisitMerge_m of it
  /// (revisitMergeable); the value: whether it was kept.
  bool add(const Eigen::Vector3d& other) {
    if (!hashed_) {
      if (fitsCellHash(other) && revisitMergeable(minSquaredDistance(list_, other))) return false;
      list_.push_back(other);
      if (list_.size() >= kHashFrom) {
        hashed_ = true;
        std::vector<Eigen::Vector3d> l;
        l.swap(list_);
        for (const auto& o : l) insertHashed(o);
      }
      return true;
    }
    return insertHashed(other);
  }

  /// min(floor, bandOf(least squared distance of `other` to this group's
  /// positions)), `floor` a band already found elsewhere. (A NaN distance
  /// never counts, as in std::min(best, NaN).)
  int band(const Eigen::Vector3d& other, int floor) const {
    if (floor == 0) return 0;
    if (!hashed_) return std::min(floor, bandOf(minSquaredDistance(list_, other)));
    // the positions that are not hashed (none in a map's coordinates)
    if (!unhashed_.empty()) floor = std::min(floor, bandOf(minSquaredDistance(unhashed_, other)));
    if (floor == 0 || distinct_list_.empty()) return floor;
    if (!fitsCellHash(other)) return std::min(floor, bandOf(minSquaredDistance(distinct_list_, other)));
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

  bool insertHashed(const Eigen::Vector3d& o) {
    if (!fitsCellHash(o)) {
      unhashed_.push_back(o);
      return true;
    }
    if (within(near_, kNearCell_m, kRevisitMerge_m, o)) return false;  // one kept as near: (almost) the same distances
    distinct_list_.push_back(o);
    near_[cellOf(o, kNearCell_m)].push_back(o);
    far_[cellOf(o, kFarCell_m)].push_back(o);
    return true;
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
  std::vector<Eigen::Vector3d> unhashed_;  ///< hashed: the positions that are not fitsCellHash()
  std::vector<Eigen::Vector3d> distinct_list_;  ///< the hashed positions, for a query that is not fitsCellHash()
  Grid near_, far_;
};

/// One radio id's earlier measured samples: groups by position (a sample
/// within kRevisitMerge_m of a group's position joins it), the groups
/// hashed by position in 1 m cells.
struct RevisitRadio {
  static constexpr double kHereCell_m = 1.0;
  std::vector<RevisitGroup> groups;
  std::unordered_map<PointKey, std::size_t, PointKeyHash> by_point;  ///< the groups' exact positions
  std::unordered_map<Cell, std::vector<std::size_t>, CellHash> by_cell;
  std::vector<std::size_t> unhashed;  ///< groups whose position is not fitsCellHash()

  /// Whether `other` was kept (not within kRevisitMerge_m of one kept in its group).
  bool add(const Eigen::Vector3d& here, const Eigen::Vector3d& other) {
    std::size_t g = nearGroup(here);
    if (g == groups.size()) {
      by_point.emplace(keyOf(here), g);
      groups.emplace_back(here);
      if (fitsCellHash(here)) {
        by_cell[cellOf(here, kHereCell_m)].push_back(g);
      } else {
        unhashed.push_back(g);
      }
    }
    return groups[g].add(other);
  }

  /// The group at `here` exactly, else the nearest one within
  /// kRevisitMerge_m of it (revisitMergeable; of equally near ones the
  /// first made), else groups.size(). A group at a position that is not
  /// fitsCellHash() is joined only at that exact position.
  std::size_t nearGroup(const Eigen::Vector3d& here) const {
    if (const auto it = by_point.find(keyOf(here)); it != by_point.end()) return it->second;
    std::size_t found = groups.size();
    if (!fitsCellHash(here)) return found;
    double best2 = std::numeric_limits<double>::infinity();
    Cell lo, hi;
    cellRange(here, kRevisitMerge_m, kHereCell_m, lo, hi);
    forCells(lo, hi, [&](const Cell& c) {
      const auto it = by_cell.find(c);
      if (it == by_cell.end()) return false;
      for (std::size_t g : it->second) {
        const double d2 = (groups[g].here() - here).squaredNorm();
        if (revisitMergeable(d2) && (d2 < best2 || (d2 == best2 && g < found))) {
          best2 = d2;
          found = g;
        }
      }
      return false;
    });
    return found;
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
    if (!fitsCellHash(at)) {  // the brute force (none in a map's coordinates)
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

/// Per radio id: the earlier measured samples it was in.
struct RevisitTracker::Radios {
  std::unordered_map<std::string, RevisitRadio> by_id;
};

RevisitTracker::RevisitTracker(double period_s) : period_s_(period_s), seen_(std::make_unique<Radios>()) {}
RevisitTracker::~RevisitTracker() = default;
RevisitTracker::RevisitTracker(RevisitTracker&&) noexcept = default;
RevisitTracker& RevisitTracker::operator=(RevisitTracker&&) noexcept = default;

void RevisitTracker::clear() {
  started_ = false;
  kept_ = 0;
  pending_.clear();
  seen_ = std::make_unique<Radios>();
}

int RevisitTracker::add(const Sample& s) {
  if (!(period_s_ > 0)) return 3;
  if (!started_) {
    started_ = true;
    t0_ = s.t_s;
  }
  auto& seen = seen_->by_id;
  // the samples of the periods before this one's are earlier (in stream
  // order: the first of this period or later stops)
  const double period_start = t0_ + std::floor((s.t_s - t0_) / period_s_) * period_s_;
  for (; !pending_.empty() && pending_.front().t_s < period_start; pending_.pop_front()) {
    const Pending& e = pending_.front();
    if (e.augmented) continue;
    kept_ += seen[e.tx_id].add(e.tx, e.rx) ? 1 : 0;
    kept_ += seen[e.rx_id].add(e.rx, e.tx) ? 1 : 0;
  }
  int best = 3;
  if (const auto it = seen.find(s.tx_id); it != seen.end()) best = it->second.band(s.tx, s.rx, best);
  if (best > 0) {
    if (const auto it = seen.find(s.rx_id); it != seen.end()) best = it->second.band(s.rx, s.tx, best);
  }
  pending_.push_back({s.t_s, s.augmented, s.augmented ? std::string() : s.tx_id,
                      s.augmented ? std::string() : s.rx_id, s.tx, s.rx});
  return best;
}

std::vector<int> revisitBands(const std::vector<Sample>& samples, double period_s) {
  RevisitTracker tracker(period_s);
  std::vector<int> bands;
  bands.reserve(samples.size());
  for (const Sample& s : samples) bands.push_back(tracker.add(s));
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
  add(p, Prediction{p.mean_db, constant_std_db}, s, link_threshold_dbm, false, revisit_band);
}

void ScoreAccumulator::add(const Prediction& p, const Prediction& reference, const Sample& s,
                           double link_threshold_dbm, bool first_600s, int revisit_band) {
  const double e = std::fabs(p.mean_db - s.path_loss_db);
  add(e, s.augmented);
  calibration.add(p, reference, s, link_threshold_dbm, first_600s);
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

}  // namespace propeml
