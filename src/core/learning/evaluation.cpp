#include "propeml/learning/evaluation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

namespace propeml {

void EvalParams::validate() const {
  if (!(holdout_train_fraction > 0.0 && holdout_train_fraction < 1.0)) {
    throw paramError("eval.holdout_train_fraction", holdout_train_fraction, "must be in (0, 1)");
  }
  if (online_epochs < 1 || online_epochs > 1000) {  // LearningParams::epochs
    throw paramError("eval.online_epochs", online_epochs, "must be in [1, 1000]");
  }
  if (!(link_threshold_dbm >= -200.0 && link_threshold_dbm <= 50.0)) {
    throw paramError("eval.link_threshold_dbm", link_threshold_dbm, "must be in [-200, 50] dBm");
  }
  if (threads < 1 || threads > 64) throw paramError("eval.threads", threads, "must be in [1, 64]");
  if (cross_fit.folds < 0 || cross_fit.folds > 20) {
    throw paramError("eval.cross_fit.folds", cross_fit.folds, "must be in [0, 20]");
  }
  if (!(cross_fit.block_s > 0.0 && cross_fit.block_s <= 1e6)) {
    throw paramError("eval.cross_fit.block_s", cross_fit.block_s, "must be in (0, 1e6] s");
  }
  if (!(holdout_time_purge_s >= 0.0 && holdout_time_purge_s <= 600.0)) {
    throw paramError("eval.holdout_time_purge_s", holdout_time_purge_s, "must be in [0, 600] s");
  }
  mlp.validate();
  uncertainty.validate();
}

void timeBlockHoldout(const std::vector<Sample>& samples, const EvalParams& params, std::vector<Sample>& train,
                      std::vector<Sample>& test) {
  train.clear();
  test.clear();
  if (samples.empty()) return;
  double t0 = std::numeric_limits<double>::infinity(), t1 = -t0;
  for (const Sample& s : samples) {
    t0 = std::min(t0, s.t_s);
    t1 = std::max(t1, s.t_s);
  }
  const double L = params.cross_fit.block_s;
  const long n_blocks = long(std::floor((t1 - t0) / L)) + 1;
  if (n_blocks < 2) return;
  std::vector<long> order(static_cast<std::size_t>(n_blocks));
  for (long b = 0; b < n_blocks; ++b) order[std::size_t(b)] = b;
  std::mt19937_64 rng(params.seed);
  std::shuffle(order.begin(), order.end(), rng);
  const long n_test = std::clamp(long(std::lround((1.0 - params.holdout_train_fraction) * double(n_blocks))), 1L,
                                 n_blocks - 1);
  std::vector<bool> is_test(std::size_t(n_blocks), false);
  for (long i = 0; i < n_test; ++i) is_test[std::size_t(order[std::size_t(i)])] = true;
  const double purge = params.holdout_time_purge_s;
  for (const Sample& s : samples) {
    const long b = std::clamp(long(std::floor((s.t_s - t0) / L)), 0L, n_blocks - 1);
    if (is_test[std::size_t(b)]) {
      test.push_back(s);
      continue;
    }
    // the neighbouring test blocks' edges: [t0 + (b+1) L, ...) and (..., t0 + b L)
    const double into = s.t_s - (t0 + double(b) * L), left = t0 + double(b + 1) * L - s.t_s;
    const bool near_prev = b > 0 && is_test[std::size_t(b - 1)] && into < purge;
    const bool near_next = b + 1 < n_blocks && is_test[std::size_t(b + 1)] && left <= purge;
    if (!near_prev && !near_next) train.push_back(s);
  }
}

std::map<std::string, Score> scoreModels(const ModelSet& models, const std::vector<Sample>& samples,
                                         double link_threshold_dbm) {
  std::map<std::string, Score> out;
  double t0 = std::numeric_limits<double>::infinity();
  for (const Sample& s : samples) t0 = std::min(t0, s.t_s);
  for (const auto& m : models.models()) {
    ScoreAccumulator acc;
    for (const Sample& s : samples) {
      const Prediction p = m->predictDistribution(s.features);
      acc.add(p, m->uncertainty().referencePrediction(p.mean_db), s, link_threshold_dbm, s.t_s - t0 < 600.0, -1);
    }
    out[m->name()] = acc.score();
  }
  return out;
}

LearningParams onlineLearningParams(const EvalParams& eval, LearningParams learning) {
  learning.models_directory.clear();  // the starting models are the evaluator's
  learning.window_s = learning.update_period_s;
  learning.epochs = eval.online_epochs;
  learning.threads = eval.threads;
  learning.max_samples = 10000000;  // the most: every sample of a mission for the refits
  learning.mlp = eval.mlp;
  learning.uncertainty = eval.uncertainty;
  learning.uncertainty.link_threshold_dbm = eval.link_threshold_dbm;
  return learning;
}

std::map<std::string, Score> onlineScore(ModelSet& models, const std::vector<Sample>& samples,
                                         const LearningParams& learning) {
  learning.validate();
  auto created = OnlineLearner::create(learning, models);
  if (!created) throw std::runtime_error("onlineScore: " + created.error());
  OnlineLearner& learner = *created.value();
  for (const Sample& s : samples) {
    if (learner.addSample(s)) learner.updateDue();
  }
  learner.updateDue();  // (none is due: every sample was scored)
  std::map<std::string, Score> out = learner.totalScores();
  for (const auto& m : models.models()) out.emplace(m->name(), ScoreAccumulator().score());  // no sample
  models = *learner.models();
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
