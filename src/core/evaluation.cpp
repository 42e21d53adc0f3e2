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
  mlp.validate();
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

Expected<ModelSet> ModelSet::create(const MlpParams& mlp) {
  ModelSet s;
  for (const auto& n : modelNames()) {
    auto m = makeModel(n, mlp);
    if (!m) return Expected<ModelSet>::failure(m.error());
    s.models_.push_back(std::move(m.value()));
  }
  return s;
}

Expected<bool> ModelSet::fit(const std::vector<Sample>& samples) {
  const std::vector<Example> ex = toExamples(samples);
  for (auto& m : models_) {
    auto r = m->fit(ex);
    if (!r) return r;
  }
  return true;
}

std::string ModelSet::save(const std::string& directory) const {
  for (const auto& m : models_) {
    const std::string err = m->save(directory + "/" + m->name() + ".model");
    if (!err.empty()) return err;
  }
  return "";
}

Expected<ModelSet> ModelSet::load(const std::string& directory, const MlpParams& mlp) {
  ModelSet s;
  for (const auto& n : modelNames()) {
    auto m = loadModel(directory + "/" + n + ".model", mlp);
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
  for (const Sample& s : samples) ex.push_back({s.features, s.path_loss_db});
  return ex;
}

void ScoreAccumulator::add(double abs_error_db, bool augmented) {
  sum += abs_error_db;
  ++n;
  if (!augmented) {
    sum_measured += abs_error_db;
    ++n_measured;
  }
}

Score ScoreAccumulator::score() const {
  Score s;
  s.n = n;
  s.n_measured = n_measured;
  s.mae_db = n ? sum / double(n) : std::numeric_limits<double>::quiet_NaN();
  s.mae_measured_db = n_measured ? sum_measured / double(n_measured) : std::numeric_limits<double>::quiet_NaN();
  return s;
}

std::map<std::string, Score> scoreModels(const ModelSet& models, const std::vector<Sample>& samples) {
  std::map<std::string, Score> out;
  for (const auto& m : models.models()) {
    ScoreAccumulator acc;
    for (const Sample& s : samples) acc.add(std::fabs(m->predict(s.features) - s.path_loss_db), s.augmented);
    out[m->name()] = acc.score();
  }
  return out;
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
  std::size_t recent_begin = 0;
  double next_update = samples.front().t_s + params.online_period_s;
  for (const Sample& s : samples) {
    while (s.t_s >= next_update) {
      const std::vector<Example> recent(all.begin() + long(recent_begin), all.end());
      for (auto& m : models.models()) {
        if (!recent.empty()) (void)m->update(recent, all, params.online_epochs);  // a failed update keeps the model
      }
      recent_begin = all.size();
      next_update += params.online_period_s;
    }
    for (const auto& m : models.models()) {
      acc[m->name()].add(std::fabs(m->predict(s.features) - s.path_loss_db), s.augmented);
    }
    all.push_back({s.features, s.path_loss_db});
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
