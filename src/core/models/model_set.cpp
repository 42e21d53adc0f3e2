#include "propeml/models/model_set.h"

#include "propeml/common/parallel_for.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace propeml {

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

std::vector<int> timeBlockFolds(const std::vector<Sample>& samples, const CrossFitParams& cf) {
  std::vector<int> fold(samples.size(), 0);
  if (cf.folds < 2 || !(cf.block_s > 0) || samples.empty()) return fold;
  double t0 = std::numeric_limits<double>::infinity();
  for (const Sample& s : samples) t0 = std::min(t0, s.t_s);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const double b = std::floor((samples[i].t_s - t0) / cf.block_s);
    fold[i] = std::isfinite(b) ? int(std::fmod(b, double(cf.folds))) : 0;
  }
  return fold;
}

Expected<void> ModelSet::fit(const std::vector<Sample>& samples, const CrossFitParams& cf, int threads) {
  const std::vector<Example> ex = toExamples(samples);
  const std::vector<int> fold = timeBlockFolds(samples, cf);
  std::vector<Expected<void>> r(models_.size(), Expected<void>::success());
  parallelFor(models_.size(), std::max(1, threads), [&](std::size_t i) { r[i] = models_[i]->fit(ex, fold, cf.folds); });
  for (auto& x : r) {
    if (!x) return x;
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

Example toExample(const Sample& s) { return {s.features, s.path_loss_db, s.augmented, s.rss_dbm + s.path_loss_db}; }

std::vector<Example> toExamples(const std::vector<Sample>& samples) {
  std::vector<Example> ex;
  ex.reserve(samples.size());
  for (const Sample& s : samples) ex.push_back(toExample(s));
  return ex;
}

void updateModels(ModelSet& models, const std::vector<Example>& recent, const std::vector<Example>& all, int epochs,
                  int threads, std::vector<Expected<bool>>* results) {
  auto& ms = models.models();
  std::vector<Expected<bool>> r(ms.size(), Expected<bool>::failure("not updated"));
  parallelFor(ms.size(), threads, [&](std::size_t i) { r[i] = ms[i]->update(recent, all, epochs); });
  if (results) *results = std::move(r);
}

}  // namespace propeml
