#include <algorithm>
#include <atomic>

#include "propeml/common/param_table.h"
#include <boost/math/special_functions/erf.hpp>
#include <cmath>
#include <iomanip>
#include <istream>
#include <limits>
#include <ostream>

#include "propeml/common/expected.h"
#include "propeml/models/prediction.h"
#include "propeml/features/radio.h"

namespace propeml {

namespace {
constexpr double kMissRate = 0.1;       // ACI targets the central 90 % interval
constexpr double kZ90 = 1.6448536269514722;  // its half width in std
constexpr double kPMin = 1e-12;
constexpr int kMinOffline = 10;
}  // namespace

double normalCdf(double z) {
  if (std::isnan(z)) return 0.5;
  return 0.5 * std::erfc(-z / std::sqrt(2.0));
}

double normalQuantile(double p) {
  p = std::clamp(std::isnan(p) ? 0.5 : p, kPMin, 1.0 - kPMin);
  return -std::sqrt(2.0) * boost::math::erfc_inv(2.0 * p);
}

double Prediction::quantile(double q) const { return mean_db + std_db * normalQuantile(q); }

std::array<double, 2> Prediction::interval(double coverage) const {
  const double c = std::clamp(std::isnan(coverage) ? 0.0 : coverage, 0.0, 1.0 - 2 * kPMin);
  return {quantile(0.5 - 0.5 * c), quantile(0.5 + 0.5 * c)};
}

std::array<double, 2> Prediction::rssInterval(double tx_power_dbm, double coverage) const {
  const auto pl = interval(coverage);
  return {tx_power_dbm - pl[1], tx_power_dbm - pl[0]};
}

double Prediction::linkProbability(double tx_power_dbm, double threshold_dbm) const {
  const double margin = tx_power_dbm - threshold_dbm - mean_db;  // PL below this: linked
  if (!(std_db > 0)) return margin >= 0 ? 1.0 : 0.0;
  const double z = std::clamp(margin / std_db, -1e6, 1e6);
  const double t = (std::isfinite(link_slope) ? link_slope : 1.0) * z + (std::isfinite(link_offset) ? link_offset : 0.0);
  return std::clamp(normalCdf(t), 0.0, 1.0);
}

template <>
const ParamTable<UncertaintyParams>& paramTable<UncertaintyParams>() {
  // link_threshold_dbm is no key of its own: the node sets it to
  // signal_map.connectivity_threshold_dbm, propeml_eval to --link-threshold-dbm;
  // nor is carrier_frequency_hz (features.carrier_frequency_hz; propeml_eval:
  // the training mission's).
  using P = UncertaintyParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"prior_std_db", &P::prior_std_db, R::leftOpen(0.0, 100.0), "dB",
       "Std of an untrained model or of a model file without one (propeml-model/1)", ""},
      {"min_std_db", &P::min_std_db, R::leftOpen(0.0, 50.0), "dB", "The smallest std ever predicted", ""},
      {"aci_step_global", &P::aci_step_global, R::closed(0.0, 1.0), "",
       "Online calibration of the std (adaptive conformal inference): step of the global log scale per measured "
       "sample; 0: the offline scale only",
       ""},
      {"aci_step_bin", &P::aci_step_bin, R::closed(0.0, 1.0), "",
       "... step of a bin's own log scale (line-of-sight class x distance band)", ""},
      {"shrinkage_examples", &P::shrinkage_examples, R::closed(0.0, 1e6), "",
       "Offline: a bin's std is shrunk to the global one as if it had this many more examples", ""},
      {"max_log_scale", &P::max_log_scale, R::leftOpen(0.0, 10.0), "",
       "The online log scales stay within +- this (3: 20x)", ""},
      {"link_step", &P::link_step, R::closed(0.0, 1.0), "",
       "Online recalibration of p_link at signal_map/connectivity_threshold_dbm, step per sample; 0: the Gaussian's "
       "probability",
       ""},
      {"link_step_unknown", &P::link_step_unknown, R::closed(0.0, 1.0), "",
       "... step of its own offset and slope for the links whose std is mostly unseen space or novelty (weighted by "
       "that share of the variance); 0: every link shares one",
       ""},
      {"max_waveguide_gain_db", &P::max_waveguide_gain_db, R::closed(0.0, 100.0), "dB",
       "No model predicts a path loss below free space (features.carrier_frequency_hz) minus this: the most a tunnel "
       "gives over free space (path-loss exponents down to ~1.5-1.8 at 2.4 GHz)",
       ""},
      {"unknown_std_db_per_m", &P::unknown_std_db_per_m, R::closed(0.0, 100.0), "dB/m",
       "Std added in quadrature per metre of the line of sight in unknown or maybe-occupied voxels; 0: none", ""},
      {"novelty_std_db", &P::novelty_std_db, R::closed(0.0, 100.0), "dB",
       "Std added per unit of feature-space distance (z-scored) to the nearest link learned from, beyond "
       "novelty_free; 0: none",
       ""},
      {"novelty_free", &P::novelty_free, R::closed(0.0, 100.0), "", "... the distance that adds nothing", ""},
      {"max_unknown_std_db", &P::max_unknown_std_db, R::closed(0.0, 100.0), "dB",
       "The std added for unseen space and novelty together is at most this", ""},
      {"aci_step_unknown", &P::aci_step_unknown, R::closed(0.0, 1.0), "",
       "Online: step of that part's own log scale (<= 0, weighted by its share of the variance); 0: as the map says",
       ""},
  };
  return t;
}

void UncertaintyParams::validate(const std::string& prefix) const {
  checkRanges(*this, prefix);
  // not a key of the table (set by the node and by propeml_eval)
  if (!(link_threshold_dbm >= -200 && link_threshold_dbm <= 50)) {
    throw paramError(prefix + "link_threshold_dbm", link_threshold_dbm, "must be in [-200, 50] dBm");
  }
  // not a key either: features.carrier_frequency_hz, set by whoever builds the models
  if (!(carrier_frequency_hz > 1e6 && carrier_frequency_hz < 1e12)) {
    throw paramError(prefix + "carrier_frequency_hz", carrier_frequency_hz, "must be in (1e6, 1e12) Hz");
  }
}

double freeSpacePathLossDb(double distance_m, double frequency_hz) {
  constexpr double kPi = 3.14159265358979323846;
  return 20.0 * std::log10(4.0 * kPi * distance_m * frequency_hz / kSpeedOfLight);
}

double pathLossLowerBoundDb(const LinkFeatureSet& f, const UncertaintyParams& p) {
  const double d = f.distance_m;
  if (!(d > 0) || !std::isfinite(d)) return 0.0;
  const double b = freeSpacePathLossDb(d, p.carrier_frequency_hz) - p.max_waveguide_gain_db;
  return std::isfinite(b) ? std::max(0.0, b) : 0.0;
}

ResidualScale::ResidualScale(const UncertaintyParams& p) : params_(p) {
  params_.validate();
  novelty_within_ = squaredWithin(p.novelty_free);
  constant_std_db_ = p.prior_std_db;
  sigma_db_ = filled(p.prior_std_db);
}

void ResidualScale::setParams(const UncertaintyParams& p) {
  p.validate();
  const bool prior = !fitted_;
  params_ = p;
  novelty_within_ = squaredWithin(p.novelty_free);
  novelty_revision_ = nextNoveltyRevision();
  novelty_base_ = nextNoveltyRevision();  // (novelty_free, novelty_std_db: every memo void)
  if (prior) {
    constant_std_db_ = p.prior_std_db;
    sigma_db_ = filled(p.prior_std_db);
  }
}

int ResidualScale::bin(const LinkFeatureSet& f) {
  const int vis = f.strictly_visible ? 0 : (f.strictly_not_visible ? 1 : 2);
  const double d = f.distance_m;
  const int band = !(d >= 10.0) ? 0 : (d < 30.0 ? 1 : (d < 100.0 ? 2 : 3));
  return vis * kDistanceBands + band;
}

void ResidualScale::fitOffline(const std::vector<Residual>& residuals) {
  // the novelty references: the measured examples' features, z-scored,
  // every k-th of them (at most kNoveltyReferences)
  feat_mean_.fill(0.0);
  feat_std_.fill(1.0);
  refs_.clear();
  refs_seen_ = 0;
  {
    std::vector<std::array<double, kNoveltyDims>> raw;
    for (const Residual& r : residuals) {
      if (std::isfinite(r.residual_db)) raw.push_back(noveltyVector(r.features));
    }
    if (raw.size() >= std::size_t(kMinOffline)) {
      std::array<double, kNoveltyDims> sum{}, sq{};
      for (const auto& v : raw) {
        for (int d = 0; d < kNoveltyDims; ++d) {
          sum[std::size_t(d)] += v[std::size_t(d)];
          sq[std::size_t(d)] += v[std::size_t(d)] * v[std::size_t(d)];
        }
      }
      for (int d = 0; d < kNoveltyDims; ++d) {
        const std::size_t i = std::size_t(d);
        feat_mean_[i] = sum[i] / double(raw.size());
        const double var = sq[i] / double(raw.size()) - feat_mean_[i] * feat_mean_[i];
        feat_std_[i] = var > 1e-12 ? std::sqrt(var) : 1.0;
      }
      const std::size_t stride = (raw.size() + kNoveltyReferences - 1) / kNoveltyReferences;
      for (std::size_t k = 0; k < raw.size(); k += stride) {
        for (int d = 0; d < kNoveltyDims; ++d) {
          const std::size_t i = std::size_t(d);
          refs_.push_back((raw[k][i] - feat_mean_[i]) / feat_std_[i]);
        }
      }
      refs_seen_ = raw.size();
    }
  }
  restampAll();
  indexReferences();
  std::array<std::vector<double>, kBins> abs_by_bin;
  std::vector<double> all;
  double sum_sq = 0;
  for (const Residual& r : residuals) {
    if (!std::isfinite(r.residual_db)) continue;
    // |r| <= z90 sqrt(s^2 + u^2) <=> s >= sqrt(r^2 - (z90 u)^2) / z90: the
    // learned scale this residual needs beside the unknown-space part u, so
    // that the whole std (stdDb) covers 90 % of the training residuals and
    // the widening is not counted twice. With no unknown space: |r|.
    const double a = std::fabs(r.residual_db), zu = kZ90 * priorUnknownStdDb(r.features);
    const double need = std::sqrt(std::max(0.0, a * a - zu * zu));
    abs_by_bin[std::size_t(bin(r.features))].push_back(need);
    all.push_back(need);
    sum_sq += a * a;
  }
  global_log_ = 0.0;
  bin_log_ = filled(0.0);
  link_a_ = 1.0;
  link_c_ = 0.0;
  link_d_ = 0.0;
  link_e_ = 0.0;
  ref_link_a_ = 1.0;
  ref_link_c_ = 0.0;
  unknown_log_ = 0.0;
  n_observed_ = 0;
  if (all.size() < std::size_t(kMinOffline)) {
    fitted_ = false;
    constant_std_db_ = params_.prior_std_db;
    sigma_db_ = filled(params_.prior_std_db);
    return;
  }
  // the scale whose central 90 % interval (with the unknown-space part)
  // holds 90 % of the residuals (split conformal per bin, a Gaussian shape
  // between the levels)
  auto q90Scale = [](std::vector<double>& v) {
    const std::size_t k = std::min(v.size() - 1, std::size_t(std::ceil(0.9 * double(v.size()))) - 1);
    std::nth_element(v.begin(), v.begin() + long(k), v.end());
    return v[k] / kZ90;
  };
  const double floor = params_.min_std_db;
  const double s_global = std::max(floor, q90Scale(all));
  for (int b = 0; b < kBins; ++b) {
    auto& v = abs_by_bin[std::size_t(b)];
    const double n = double(v.size()), k = params_.shrinkage_examples;
    const double s_bin = v.empty() ? s_global : std::max(floor, q90Scale(v));
    sigma_db_[std::size_t(b)] = n + k > 0 ? std::sqrt((n * s_bin * s_bin + k * s_global * s_global) / (n + k)) : s_global;
  }
  constant_std_db_ = std::max(floor, std::sqrt(sum_sq / double(all.size())));
  fitted_ = true;
}

void ResidualScale::observe(const LinkFeatureSet& f, double residual_db) {
  if (!std::isfinite(residual_db)) return;
  const std::size_t b = std::size_t(bin(f));
  // stdDb's parts, each once (the unknown part's novelty is the costly one)
  const StdParts parts = stdParts(f);
  const double u = parts.unknown_db, std_db = parts.stdDb();
  const bool miss = std::fabs(residual_db) > kZ90 * std_db;
  const double step = (miss ? 1.0 : 0.0) - kMissRate;
  const double m = params_.max_log_scale;
  global_log_ = std::clamp(global_log_ + params_.aci_step_global * step, -m, m);
  bin_log_[b] = std::clamp(bin_log_[b] + params_.aci_step_bin * step, -m, m);
  // the unknown-space part, by its share of the variance it was judged with
  const double w = std_db > 0 ? (u * u) / (std_db * std_db) : 0.0;
  if (w > 0) unknown_log_ = std::clamp(unknown_log_ + params_.aci_step_unknown * w * step, -m, 0.0);
  ++n_observed_;
  offerReference(f);  // after its own prediction: the next links are judged against it too
}

std::array<double, ResidualScale::kNoveltyDims> ResidualScale::noveltyVector(const LinkFeatureSet& f) {
  const double d = std::isfinite(f.distance_m) && f.distance_m > 0 ? f.distance_m : 1.0;
  auto finite = [](double x) { return std::isfinite(x) ? x : 0.0; };
  return {std::log10(std::max(d, 0.01)),         double(f.n_occupied), double(f.n_maybe), double(f.n_free),
          double(f.n_unknown),                   f.strictly_visible ? 1.0 : 0.0,
          f.strictly_not_visible ? 1.0 : 0.0,   finite(f.diffraction_loss_db)};
}

std::array<double, ResidualScale::kNoveltyDims> ResidualScale::zScored(const LinkFeatureSet& f) const {
  const auto v = noveltyVector(f);
  std::array<double, kNoveltyDims> z{};
  for (std::size_t d = 0; d < std::size_t(kNoveltyDims); ++d) z[d] = (v[d] - feat_mean_[d]) / feat_std_[d];
  return z;
}

void ResidualScale::offerReference(const LinkFeatureSet& f) {
  if (refs_seen_ == 0) return;  // no offline references: no scale to z-score by
  const auto z = zScored(f);
  ++refs_seen_;
  std::size_t slot = noveltyReferences();
  const bool append = slot < kNoveltyReferences;
  if (!append) {
    // reservoir sampling: keep it with probability k / seen, in a slot by a hash of the count
    std::uint64_t x = refs_seen_ * 0x9E3779B97F4A7C15ull;
    x ^= x >> 31;
    x *= 0xBF58476D1CE4E5B9ull;
    x ^= x >> 29;
    const std::uint64_t j = x % refs_seen_;
    if (j >= kNoveltyReferences) return;
    slot = std::size_t(j);
  } else {
    refs_.resize(refs_.size() + kNoveltyDims);
    ref_stamps_.resize(slot + 1);
  }
  std::copy(z.begin(), z.end(), refs_.begin() + long(slot * kNoveltyDims));
  ref_stamps_[slot] = nextNoveltyRevision();
  indexReferences();
}

std::uint64_t ResidualScale::nextNoveltyRevision() {
  static std::atomic<std::uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}

void ResidualScale::restampAll() {
  novelty_base_ = nextNoveltyRevision();
  ref_stamps_.resize(noveltyReferences());
  for (std::uint64_t& s : ref_stamps_) s = nextNoveltyRevision();
}

void ResidualScale::indexReferences() {
  novelty_revision_ = nextNoveltyRevision();
  const std::size_t k = noveltyReferences();
  std::vector<std::size_t> order(k);
  for (std::size_t i = 0; i < k; ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return refs_[a * kNoveltyDims] < refs_[b * kNoveltyDims]; });
  sorted_refs_.resize(refs_.size());
  sorted_ref_stamps_.resize(k);
  for (std::size_t i = 0; i < k; ++i) {
    std::copy_n(refs_.begin() + long(order[i] * kNoveltyDims), kNoveltyDims,
                sorted_refs_.begin() + long(i * kNoveltyDims));
    sorted_ref_stamps_[i] = ref_stamps_[order[i]];
  }
  stamps_ascending_ = ref_stamps_;
  std::sort(stamps_ascending_.begin(), stamps_ascending_.end());
}

double ResidualScale::squaredDistance(const std::array<double, kNoveltyDims>& z, const double* r, double bound) {
  double s = 0;
  for (std::size_t d = 0; d < std::size_t(kNoveltyDims) && s < bound; ++d) {
    const double e = z[d] - r[d];
    s += e * e;
  }
  return s;
}

double ResidualScale::nearestSquared(const LinkFeatureSet& f, double stop_at, std::uint64_t* nearest) const {
  const auto z = zScored(f);
  double best = std::numeric_limits<double>::infinity();
  if (nearest) *nearest = 0;
  const std::size_t k = sorted_refs_.size() / kNoveltyDims;
  if (k == 0) return best;
  const double* refs = sorted_refs_.data();
  // the squared distance to reference i, or any value >= best once a partial sum reaches it
  auto distance = [&](std::size_t i) { return squaredDistance(z, refs + i * kNoveltyDims, best); };
  // outward from z's place among the first z-scores: the first term alone
  // bounds a side's remaining references (sorted: they only grow)
  std::size_t lo = 0, hi = k;  // the first reference whose first z-score is >= z[0]
  while (lo < hi) {
    const std::size_t mid = (lo + hi) / 2;
    if (refs[mid * kNoveltyDims] < z[0]) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  std::size_t up = lo, down = lo;  // the next upward is `up`, the next downward `down - 1`
  bool up_open = up < k, down_open = down > 0;
  while (up_open || down_open) {
    // the side whose next reference is nearer in the first z-score
    double e_up = 0, e_down = 0;
    if (up_open) e_up = z[0] - refs[up * kNoveltyDims];
    if (down_open) e_down = z[0] - refs[(down - 1) * kNoveltyDims];
    const bool go_up = up_open && (!down_open || e_up * e_up <= e_down * e_down);
    const double e = go_up ? e_up : e_down;
    if (!(e * e < best)) {  // that side's rest is no nearer (and the other's first term is larger still)
      if (go_up) {
        up_open = false;
      } else {
        down_open = false;
      }
      continue;
    }
    const std::size_t i = go_up ? up++ : --down;
    if (go_up) {
      up_open = up < k;
    } else {
      down_open = down > 0;
    }
    const double d = distance(i);
    if (d < best) {
      best = d;
      if (nearest) *nearest = sorted_ref_stamps_[i];
    }
    if (best <= stop_at) return best;
  }
  return best;
}

double ResidualScale::novelty(const LinkFeatureSet& f) const {
  if (noveltyReferences() == 0) return 0.0;
  const double best = nearestSquared(f, -1.0);  // (a squared distance is never below -1: the whole search)
  return std::isfinite(best) ? std::sqrt(best) : 0.0;
}

double ResidualScale::squaredWithin(double free) {
  // sqrt is monotone and correctly rounded: one or two steps from free^2
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double within = free >= 0.0 ? free * free : -1.0;
  while (within > 0.0 && std::sqrt(within) > free) within = std::nextafter(within, 0.0);
  while (within >= 0.0 && within < kInf && std::sqrt(std::nextafter(within, kInf)) <= free) {
    within = std::nextafter(within, kInf);
  }
  return within;
}

double ResidualScale::noveltyPast(const LinkFeatureSet& f, double free) const {
  if (noveltyReferences() == 0) return 0.0;
  // the largest squared distance whose root is within `free` (the std's: computed with the params)
  const double within = free == params_.novelty_free ? novelty_within_ : squaredWithin(free);
  return pastFrom(nearestSquared(f, within), within, free);
}

double ResidualScale::pastFrom(double best2, double within, double free) {
  if (best2 <= within) return 0.0;  // the nearest is no farther: the answer is 0
  return std::isfinite(best2) ? std::max(0.0, std::sqrt(best2) - free) : std::max(0.0, -free);
}

double ResidualScale::noveltyPart(const LinkFeatureSet& f, NoveltyMemo& memo) const {
  memo = NoveltyMemo();
  if (!(params_.novelty_std_db > 0) || noveltyReferences() == 0) return 0.0;
  memo.best2 = nearestSquared(f, novelty_within_, &memo.ref);
  return pastOf(memo.best2);
}

double ResidualScale::noveltyPartOf(const NoveltyMemo& memo) const {
  return memo.ref == 0 ? 0.0 : pastOf(memo.best2);
}

std::optional<std::vector<std::size_t>> ResidualScale::referencesSince(const NoveltyState& then) const {
  if (then.base != novelty_base_) return std::nullopt;
  std::vector<std::size_t> added;
  for (std::size_t slot = 0; slot < ref_stamps_.size(); ++slot) {
    if (!std::binary_search(then.stamps.begin(), then.stamps.end(), ref_stamps_[slot])) added.push_back(slot);
  }
  return added;
}

double ResidualScale::noveltyPartUpdated(const LinkFeatureSet& f, NoveltyMemo& memo,
                                         const std::vector<std::size_t>& added, bool* searched_all) const {
  const bool held = memo.ref != 0 && std::binary_search(stamps_ascending_.begin(), stamps_ascending_.end(), memo.ref);
  if (searched_all) *searched_all = !held;
  if (!held) return noveltyPart(f, memo);  // (no search then, or its nearest was dropped since)
  // the nearest of the references held then that are still held is the
  // memo's (or, had the search stopped early, one within novelty_free is
  // still held): only the added ones can be nearer. Each distance summed in
  // the order of the dimensions, as the search sums it: the same doubles.
  if (memo.best2 <= novelty_within_) return 0.0;
  const auto z = zScored(f);
  for (const std::size_t slot : added) {
    if (slot >= ref_stamps_.size()) return noveltyPart(f, memo);  // (not this scale's: cannot be, unless misused)
    const double s = squaredDistance(z, refs_.data() + slot * kNoveltyDims, memo.best2);
    if (s < memo.best2) {
      memo.best2 = s;
      memo.ref = ref_stamps_[slot];
    }
  }
  return pastOf(memo.best2);
}

namespace {
/// The recalibration's slope a + e w and offset c + d w at an ignorance
/// share w (see the file comment of prediction.h).
double linkSlopeAt(double a, double e, double w) { return std::clamp(a + e * w, 0.1, 10.0); }
double linkOffsetAt(double c, double d, double w) { return c + d * w; }
double clampedShare(double w) { return std::isfinite(w) ? std::clamp(w, 0.0, 1.0) : 0.0; }

/// One stochastic step of the link recalibration Phi((a + e w) z + c + d w).
void stepLink(double z, double w, bool linked, double step, double step_unknown, double& a, double& c, double& d,
              double& e) {
  if (!std::isfinite(z) || !std::isfinite(w) || !(step > 0)) return;  // step 0: the Gaussian's, all of it
  z = std::clamp(z, -10.0, 10.0);
  w = std::clamp(w, 0.0, 1.0);
  const double g = normalCdf(linkSlopeAt(a, e, w) * z + linkOffsetAt(c, d, w)) - (linked ? 1.0 : 0.0);
  a = std::clamp(a - step * g * z, 0.1, 10.0);
  c = std::clamp(c - step * g, -10.0, 10.0);
  if (step_unknown > 0 && w > 0) {
    d = std::clamp(d - step_unknown * g * w, -10.0, 10.0);
    e = std::clamp(e - step_unknown * g * w * z, -10.0, 10.0);
  }
}
}  // namespace

void ResidualScale::observeLink(double z, double unknown_share, bool linked) {
  stepLink(z, unknown_share, linked, params_.link_step, params_.link_step_unknown, link_a_, link_c_, link_d_, link_e_);
}

void ResidualScale::observeReferenceLink(double z, bool linked) {
  // the same step; a constant std has no ignorance share, so its d and e never move
  double d = 0.0, e = 0.0;
  stepLink(z, 0.0, linked, params_.link_step, params_.link_step_unknown, ref_link_a_, ref_link_c_, d, e);
}

double ResidualScale::linkSlope(double unknown_share) const {
  return linkSlopeAt(link_a_, link_e_, clampedShare(unknown_share));
}

double ResidualScale::linkOffset(double unknown_share) const {
  return linkOffsetAt(link_c_, link_d_, clampedShare(unknown_share));
}

double ResidualScale::StdParts::unknownShare() const {
  const double v = scaled_db * scaled_db + unknown_db * unknown_db;
  const double w = v > 0 ? unknown_db * unknown_db / v : 0.0;
  return std::isfinite(w) ? std::clamp(w, 0.0, 1.0) : 0.0;
}

Prediction ResidualScale::prediction(double mean_db, const LinkFeatureSet& f, double novelty_past) const {
  const StdParts parts = stdParts(f, novelty_past);
  const double w = parts.unknownShare();
  return {mean_db, parts.stdDb(), linkSlope(w), linkOffset(w)};
}

double ResidualScale::scaledStdDb(const LinkFeatureSet& f) const {
  const std::size_t b = std::size_t(bin(f));
  const double s = sigma_db_[b] * std::exp(global_log_ + bin_log_[b]);
  return std::isfinite(s) ? std::max(params_.min_std_db, s) : params_.prior_std_db;
}

double ResidualScale::priorUnknownStdDb(const LinkFeatureSet& f, double novelty_past) const {
  const double k = params_.unknown_std_db_per_m, cap = params_.max_unknown_std_db;
  if (!(cap > 0)) return 0.0;
  double m = 0.0;
  if (k > 0) {
    const double len = f.unknown_length_m + f.maybe_length_m;
    if (!std::isfinite(len)) return cap;  // no finite length: as unknown as it gets
    m = k * len;
  }
  const double v = params_.novelty_std_db * novelty_past;
  const double u = std::sqrt(m * m + v * v);
  return std::isfinite(u) ? std::clamp(u, 0.0, cap) : cap;
}

double ResidualScale::stdDb(const LinkFeatureSet& f) const {
  // In quadrature with the learned part and outside its online factor: the
  // ignorance of unseen space is not the model's residual scale, so a drift
  // of that scale (the ACI's g, b) neither shrinks nor multiplies it; only
  // its own factor exp(h) does. The ACI sees the whole std (observe), so it
  // calibrates the sum.
  return stdParts(f).stdDb();
}

void ResidualScale::write(std::ostream& out) const {
  out << std::setprecision(17) << "uncertainty 5 " << (fitted_ ? 1 : 0) << " " << constant_std_db_ << " "
      << global_log_ << " " << n_observed_;
  for (double s : sigma_db_) out << " " << s;
  for (double l : bin_log_) out << " " << l;
  out << " " << link_a_ << " " << link_c_ << " " << unknown_log_;
  for (double m : feat_mean_) out << " " << m;
  for (double d : feat_std_) out << " " << d;
  out << " " << refs_seen_ << " " << noveltyReferences();
  for (double r : refs_) out << " " << r;
  out << " " << link_d_ << " " << link_e_ << "\n";
}

Expected<void> ResidualScale::read(std::istream& in) {
  std::string key;
  int version = 0, fitted = 0;
  ResidualScale r(*this);
  if (!(in >> key) || key != "uncertainty") return Expected<void>::failure("no uncertainty line");
  if (!(in >> version) || version < 1 || version > 5) {
    return Expected<void>::failure("unsupported uncertainty version (this build reads 1 to 5)");
  }
  if (!(in >> fitted >> r.constant_std_db_ >> r.global_log_ >> r.n_observed_)) return Expected<void>::failure("corrupt uncertainty line");
  for (double& s : r.sigma_db_) {
    if (!(in >> s)) return Expected<void>::failure("corrupt uncertainty line");
  }
  for (double& l : r.bin_log_) {
    if (!(in >> l)) return Expected<void>::failure("corrupt uncertainty line");
  }
  r.link_a_ = 1.0;
  r.link_c_ = 0.0;
  if (version >= 2 && !(in >> r.link_a_ >> r.link_c_)) return Expected<void>::failure("corrupt uncertainty line");
  if (!std::isfinite(r.link_a_) || !std::isfinite(r.link_c_)) return Expected<void>::failure("corrupt uncertainty values");
  r.unknown_log_ = 0.0;
  if (version >= 3 && !(in >> r.unknown_log_)) return Expected<void>::failure("corrupt uncertainty line");
  if (!std::isfinite(r.unknown_log_) || r.unknown_log_ > 0) return Expected<void>::failure("corrupt uncertainty values");
  r.ref_link_a_ = 1.0;
  r.ref_link_c_ = 0.0;
  r.feat_mean_.fill(0.0);
  r.feat_std_.fill(1.0);
  r.refs_.clear();
  r.refs_seen_ = 0;
  if (version >= 4) {
    std::size_t k = 0;
    for (double& m : r.feat_mean_) {
      if (!(in >> m) || !std::isfinite(m)) return Expected<void>::failure("corrupt uncertainty novelty");
    }
    for (double& d : r.feat_std_) {
      if (!(in >> d) || !(d > 0) || !std::isfinite(d)) return Expected<void>::failure("corrupt uncertainty novelty");
    }
    if (!(in >> r.refs_seen_ >> k) || k > kNoveltyReferences || k > r.refs_seen_) {
      return Expected<void>::failure("corrupt uncertainty novelty");
    }
    r.refs_.resize(k * kNoveltyDims);
    for (double& x : r.refs_) {
      if (!(in >> x) || !std::isfinite(x)) return Expected<void>::failure("corrupt uncertainty novelty");
    }
  }
  r.link_d_ = 0.0;
  r.link_e_ = 0.0;
  if (version >= 5 && !(in >> r.link_d_ >> r.link_e_)) return Expected<void>::failure("corrupt uncertainty line");
  if (!std::isfinite(r.link_d_) || !std::isfinite(r.link_e_)) return Expected<void>::failure("corrupt uncertainty values");
  if (!(r.constant_std_db_ > 0) || !std::isfinite(r.constant_std_db_) || !std::isfinite(r.global_log_)) {
    return Expected<void>::failure("corrupt uncertainty values");
  }
  for (int b = 0; b < kBins; ++b) {
    if (!(r.sigma_db_[std::size_t(b)] > 0) || !std::isfinite(r.sigma_db_[std::size_t(b)]) ||
        !std::isfinite(r.bin_log_[std::size_t(b)])) {
      return Expected<void>::failure("corrupt uncertainty values");
    }
  }
  r.fitted_ = fitted != 0;
  r.restampAll();
  r.indexReferences();
  *this = r;
  return Expected<void>::success();
}

}  // namespace propeml
