#include "propeml/evaluation.h"

#include <algorithm>
#include <cmath>
#include <limits>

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

std::vector<int> revisitBands(const std::vector<Sample>& samples, double period_s) {
  constexpr double kSamePlace2 = 0.5 * 0.5;
  std::vector<int> bands(samples.size(), 3);
  // per radio id: the earlier measured samples it was in (its position, the other end's)
  struct Seen {
    Eigen::Vector3d here, other;
  };
  std::map<std::string, std::vector<Seen>> seen;
  if (samples.empty() || !(period_s > 0)) return bands;
  const double t0 = samples.front().t_s;
  std::size_t learned = 0;  // samples [0, learned) are in earlier periods than the current one
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    const double period_start = t0 + std::floor((s.t_s - t0) / period_s) * period_s;
    for (; learned < i && samples[learned].t_s < period_start; ++learned) {
      const Sample& e = samples[learned];
      if (e.augmented) continue;
      seen[e.tx_id].push_back({e.tx, e.rx});
      seen[e.rx_id].push_back({e.rx, e.tx});
    }
    double best2 = std::numeric_limits<double>::infinity();
    auto look = [&](const std::string& id, const Eigen::Vector3d& at, const Eigen::Vector3d& other) {
      const auto it = seen.find(id);
      if (it == seen.end()) return;
      for (const Seen& e : it->second) {
        if ((e.here - at).squaredNorm() <= kSamePlace2) best2 = std::min(best2, (e.other - other).squaredNorm());
      }
    };
    look(s.tx_id, s.tx, s.rx);
    look(s.rx_id, s.rx, s.tx);
    if (std::isfinite(best2)) {
      const double d = std::sqrt(best2);
      bands[i] = d <= 2.0 ? 0 : (d <= 10.0 ? 1 : 2);
    }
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

std::map<std::string, Score> onlineScore(ModelSet& models, const std::vector<Sample>& samples,
                                         const EvalParams& params) {
  params.validate();
  std::map<std::string, ScoreAccumulator> acc;
  if (samples.empty()) {
    std::map<std::string, Score> out;
    for (const auto& m : models.models()) out[m->name()] = ScoreAccumulator().score();
    return out;
  }
  std::vector<Example> all;  // this mission so far (before the next update)
  OnlineSchedule schedule(params.online_period_s, params.online_period_s);  // as the node's OnlineLearner
  const std::vector<int> bands = revisitBands(samples, params.online_period_s);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    if (schedule.due(s.t_s)) {
      std::vector<Example> recent;
      for (std::size_t k = 0; k < i; ++k) {
        if (schedule.recent(samples[k].t_s)) recent.push_back(all[k]);
      }
      for (auto& m : models.models()) {
        if (!recent.empty()) (void)m->update(recent, all, params.online_epochs);  // a failed update keeps the model
      }
    }
    all.push_back({s.features, s.path_loss_db, s.augmented, s.rss_dbm + s.path_loss_db});
    for (const auto& m : models.models()) {
      acc[m->name()].add(m->predictDistribution(s.features), m->uncertainty().constantStdDb(), s,
                         params.link_threshold_dbm, bands[i]);
      m->calibrateOnline(all.back());  // after its prediction was scored
    }
  }
  std::map<std::string, Score> out;
  for (const auto& [name, a] : acc) out[name] = a.score();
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
