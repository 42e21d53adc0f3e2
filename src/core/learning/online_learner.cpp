#include "propeml/learning/online_learner.h"

#include "propeml/common/param_table.h"

#include "propeml/models/model_store.h"
#include "propeml/common/parallel_for.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace propeml {

template <>
const ParamTable<LearningParams>& paramTable<LearningParams>() {
  using P = LearningParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"models_directory", &P::models_directory, R::any(), "",
       "Starting models (propeml_eval --save-models DIR); \"\" = untrained (log-distance prior)", ""},
      {"default_model", &P::default_model, R::any(), "",
       "Model of predict_rss with no model name, and of the signal map: simple_path_loss, visibility, "
       "shadowing_heuristic, two_ray, knife_edge, reflection_diffraction, nn_vis, nn_vox, nn_ref, nn_diff, nn_all",
       "a model name"},
      {"update_period_s", &P::update_period_s, R::closed(1.0, 3600.0), "s",
       "Online update period (sample time from the first sample, as propeml_eval --online)", ""},
      {"epochs", &P::epochs, R::closed(1, 1000), "",
       "Most MLP epochs of an update (the held-back newest samples choose how many; none if no count predicts them "
       "better)",
       ""},
      {"window_s", &P::window_s, R::closed(1.0, 3600.0), "s", "MLPs train on the samples of the last window_s", ""},
      {"max_samples", &P::max_samples, R::closed(100, 1e7), "",
       "Samples kept for the conventional refits (oldest dropped)", ""},
      {"threads", &P::threads, R::closed(1, 64), "",
       "Threads of an update (the models train side by side) and of scoring waiting samples; the results do not "
       "depend on it",
       ""},
  };
  return t;
}

void LearningParams::validate() const {
  const auto& names = modelNames();
  if (std::find(names.begin(), names.end(), default_model) == names.end()) {
    std::string all;
    for (const auto& n : names) all += (all.empty() ? "" : ", ") + n;
    throw paramError("learning.default_model", "'" + default_model + "'", "must be one of " + all);
  }
  checkRanges(*this, "learning.");
  mlp.validate("learning.mlp.");
  uncertainty.validate("learning.uncertainty.");
}

Expected<std::unique_ptr<OnlineLearner>> OnlineLearner::create(const LearningParams& params) {
  using R = Expected<std::unique_ptr<OnlineLearner>>;
  if (const auto valid = validateParams(params); !valid) return R::failure(valid.error());
  if (!params.models_directory.empty()) {
    auto s = loadModelSet(params.models_directory, params.mlp, params.uncertainty);
    if (!s) return R::failure("learning.models_directory = " + params.models_directory + ": " + s.error());
    return create(params, std::move(s.value()));
  }
  std::unique_ptr<OnlineLearner> l(new OnlineLearner(params));
  {
    auto s = ModelSet::create(params.mlp, params.uncertainty);
    if (!s) return R::failure(s.error());
    l->models_ = std::make_shared<const ModelSet>(std::move(s.value()));
    l->takeScales();
  }
  return R(std::move(l));
}

Expected<std::unique_ptr<OnlineLearner>> OnlineLearner::create(const LearningParams& params, ModelSet models) {
  using R = Expected<std::unique_ptr<OnlineLearner>>;
  if (const auto valid = validateParams(params); !valid) return R::failure(valid.error());
  const auto& names = modelNames();
  bool same = models.models().size() == names.size();
  for (std::size_t i = 0; same && i < names.size(); ++i) same = models.models()[i]->name() == names[i];
  if (!same) return R::failure("the starting models are not the eleven models in table order");
  // the learner's settings of the std, as loading them with params.uncertainty gives (the learned scales stay)
  for (auto& m : models.models()) m->mutableUncertainty().setParams(params.uncertainty);
  std::unique_ptr<OnlineLearner> l(new OnlineLearner(params));
  l->models_ = std::make_shared<const ModelSet>(std::move(models));
  l->takeScales();
  return R(std::move(l));
}

void OnlineLearner::takeScales() {
  scales_.clear();
  names_.clear();
  for (const auto& m : models_->models()) {
    scales_.push_back(m->uncertainty());
    names_.push_back(m->name());
  }
  scales_changed_ = false;
}

void OnlineLearner::publishScales() const {
  if (!scales_changed_) return;
  auto next = std::make_shared<ModelSet>(*models_);
  for (std::size_t i = 0; i < next->models().size() && i < scales_.size(); ++i) {
    next->models()[i]->mutableUncertainty() = scales_[i];
  }
  models_ = std::move(next);
  scales_changed_ = false;
}

std::shared_ptr<const ModelSet> OnlineLearner::models() const {
  std::lock_guard<std::mutex> lock(mutex_);
  publishScales();
  return models_;
}

bool OnlineLearner::addSample(const Sample& s) {
  bool due = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // the samples before this one make the update of the boundary it passed
    due = schedule_.due(s.t_s);
    if (due) {
      due_.push_back({schedule_.boundary(), added_});
      ++dues_made_;
    }
    if (!have_first_) {
      have_first_ = true;
      first_t_ = s.t_s;
    }
    samples_.push_back(s);
    while (samples_.size() > std::size_t(params_.max_samples)) samples_.pop_front();
    ++added_;
    newest_t_ = std::max(newest_t_, s.t_s);
    (s.augmented ? n_augmented_ : n_measured_)++;
    ++new_since_update_;
    unscored_.push_back({s, dues_made_, revisit_.add(s)});
  }
  scorePending();
  return due;
}

void OnlineLearner::scorePending() {
  // batches at least this large are predicted on params_.threads threads
  constexpr std::size_t kParallelBatch = 16;
  std::vector<Unscored> batch;
  while (true) {
    std::shared_ptr<const ModelSet> m;
    std::size_t generation = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (scoring_) return;  // the thread scoring now takes ours too (it looks again before it leaves)
      batch.clear();
      while (!unscored_.empty() && (unscored_.front().dues_before <= dues_done_ ||
                                    unscored_.size() > std::size_t(params_.max_samples))) {
        batch.push_back(std::move(unscored_.front()));
        unscored_.pop_front();
      }
      if (batch.empty()) return;
      scoring_ = true;
      m = models_;  // the means of the current snapshot (its scales may lag: scales_ are live)
      generation = generation_;
    }
    // the means of every model for the batch, the models side by side
    const std::size_t k = m->models().size();
    std::vector<double> mean(batch.size() * k);
    try {
      parallelFor(k, batch.size() >= kParallelBatch ? params_.threads : 1, [&](std::size_t i) {
        const PathLossModel& model = *m->models()[i];
        for (std::size_t j = 0; j < batch.size(); ++j) mean[j * k + i] = model.predict(batch[j].sample.features);
      });
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      scoring_ = false;
      throw;
    }
    // the distributions, scores and online calibration in sample order
    std::lock_guard<std::mutex> lock(mutex_);
    scoring_ = false;
    const bool calibrate = generation == generation_;  // (new means swapped in meanwhile: not their residual)
    const std::size_t n = std::min(k, scales_.size());
    const double threshold = params_.uncertainty.link_threshold_dbm;
    if (period_.size() != n) period_.assign(n, ScoreAccumulator());
    if (total_.size() != n) total_.resize(n);
    for (std::size_t j = 0; j < batch.size(); ++j) {
      const Sample& s = batch[j].sample;
      const int band = batch[j].revisit_band;
      auto& mins = minutes_[long(std::floor((s.t_s - first_t_) / 60.0))];
      if (mins.size() != n) mins.resize(n);
      const Example e = toExample(s);
      for (std::size_t i = 0; i < n; ++i) {
        ResidualScale& scale = scales_[i];
        const double mu = mean[j * k + i];
        // PathLossModel::predictDistribution of the model as it is now
        const Prediction p = scale.prediction(mu, s.features);
        const Prediction ref = scale.referencePrediction(mu);
        const bool first = s.t_s - first_t_ < 600.0;
        total_[i].add(p, ref, s, threshold, first, band);
        period_[i].add(p, ref, s, threshold, first, band);
        mins[i].add(p, ref, s, threshold, first, band);
        if (!calibrate) continue;
        // after its prediction was scored, as PathLossModel::calibrateOnline: the link event, then the std
        calibrateScale(scale, e, mu);
      }
      if (calibrate) scales_changed_ = true;
    }
  }
}

std::map<std::string, Score> OnlineLearner::scoresOf(const std::vector<ScoreAccumulator>& accs) const {
  std::map<std::string, Score> out;
  for (std::size_t i = 0; i < accs.size() && i < names_.size(); ++i) out[names_[i]] = accs[i].score();
  return out;
}

bool OnlineLearner::tick(double now_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!schedule_.started()) return false;
  if (added_ != tick_added_) {  // new samples since the last tick: the newest one's time is about now
    tick_added_ = added_;
    tick_newest_t_ = newest_t_;
    tick_seen_s_ = now_s;
  }
  const double sample_now = tick_newest_t_ + (now_s - tick_seen_s_) - kLateSample_s;
  if (!(sample_now >= schedule_.next())) return false;
  schedule_.due(sample_now);
  due_.push_back({schedule_.boundary(), added_});
  ++dues_made_;
  return true;
}

void OnlineLearner::restartSchedule() {
  std::lock_guard<std::mutex> lock(mutex_);
  schedule_.restart();
  newest_t_ = -std::numeric_limits<double>::infinity();
  tick_added_ = added_;  // the next tick after a sample starts the estimate again
  tick_seen_s_ = std::numeric_limits<double>::quiet_NaN();
  revisit_.clear();  // a new stream: its first period has no earlier one
}

std::size_t OnlineLearner::numDue() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return due_.size();
}

UpdateReport OnlineLearner::updateDue() {
  std::lock_guard<std::mutex> serial(update_mutex_);
  UpdateReport rep;
  while (true) {
    std::vector<Example> all, recent;
    std::shared_ptr<const ModelSet> current;
    UpdateReport r;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (due_.empty()) break;
      const DueUpdate d = due_.front();  // erased when done (numDue counts it meanwhile)
      // samples_ holds the samples added_ - samples_.size() ... added_ - 1
      const std::size_t first = added_ - samples_.size();
      const std::size_t n = d.end > first ? d.end - first : 0;
      all.reserve(n);
      for (std::size_t i = 0; i < n; ++i) {
        const Sample& s = samples_[i];
        all.push_back(toExample(s));
        if (OnlineSchedule::inWindow(s.t_s, d.boundary_s, params_.window_s)) recent.push_back(all.back());
      }
      if (recent.empty()) {  // as onlineScore: nothing new for this boundary
        due_.erase(due_.begin());
        ++dues_done_;
        continue;  // (its waiting samples are scored after the next update, or below)
      }
      r.period_scores = scoresOf(period_);
      period_.clear();
      new_since_update_ = added_ - std::min(added_, d.end);
      current = models_;
    }
    train(recent, all, current, r);
    rep = std::move(r);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      due_.erase(due_.begin());
      ++dues_done_;
    }
    scorePending();  // the samples that came after this boundary, by the new models
  }
  scorePending();  // (after skipped boundaries)
  return rep;
}

UpdateReport OnlineLearner::update() {
  std::lock_guard<std::mutex> serial(update_mutex_);
  UpdateReport rep;
  std::vector<Example> all, recent;
  std::shared_ptr<const ModelSet> current;
  {
    // The updates made due so far are done by this one (it trains on their
    // samples and more): the samples that waited for them are scored now,
    // below, by the models as they are, which never trained on them
    // (prequential), before this update trains on them.
    std::lock_guard<std::mutex> lock(mutex_);
    const std::size_t covered = dues_made_;
    const std::size_t n = std::min(due_.size(), covered - std::min(covered, dues_done_));
    due_.erase(due_.begin(), due_.begin() + long(n));
    dues_done_ = std::max(dues_done_, covered);
  }
  scorePending();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    rep.period_scores = scoresOf(period_);
    period_.clear();
    if (new_since_update_ == 0) return rep;  // nothing new: ran = false
    new_since_update_ = 0;
    current = models_;
    const double t_last = samples_.back().t_s;
    all.reserve(samples_.size());
    for (const Sample& s : samples_) {
      all.push_back(toExample(s));
      if (s.t_s > t_last - params_.window_s) recent.push_back(all.back());
    }
  }
  train(recent, all, current, rep);
  return rep;
}

std::size_t OnlineLearner::refreshSamples(const std::function<bool(Sample&)>& refresh) {
  std::lock_guard<std::mutex> serial(update_mutex_);
  constexpr std::size_t kChunk = 4096;
  std::size_t replaced = 0;
  std::size_t next = 0;  // the next sample to look at, as an added_ count
  std::vector<Sample> chunk;
  std::vector<std::size_t> changed;
  while (true) {
    std::size_t first = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      // samples_ holds the samples added_ - samples_.size() ... added_ - 1
      const std::size_t oldest = added_ - samples_.size();
      first = std::max(next, oldest);
      if (first >= added_) break;
      const std::size_t n = std::min(kChunk, added_ - first);
      chunk.assign(samples_.begin() + long(first - oldest), samples_.begin() + long(first - oldest + n));
    }
    changed.clear();
    for (std::size_t i = 0; i < chunk.size(); ++i) {
      if (refresh(chunk[i])) changed.push_back(i);
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const std::size_t oldest = added_ - samples_.size();
      for (const std::size_t i : changed) {
        if (first + i < oldest) continue;  // dropped meanwhile (max_samples)
        samples_[first + i - oldest] = std::move(chunk[i]);
        ++replaced;
      }
    }
    next = first + chunk.size();
  }
  return replaced;
}

void OnlineLearner::train(const std::vector<Example>& recent, const std::vector<Example>& all,
                          const std::shared_ptr<const ModelSet>& current, UpdateReport& rep) {
  const auto t0 = std::chrono::steady_clock::now();
  ModelSet next(*current);  // train a copy; predictions keep using `current`
  // the models side by side (independent: as if one after another)
  std::vector<Expected<bool>> results;
  updateModels(next, recent, all, params_.epochs, params_.threads, &results);
  for (std::size_t i = 0; i < results.size(); ++i) {
    if (!results[i]) {
      rep.errors.push_back(results[i].error());
    } else if (!results[i].value()) {
      rep.kept.push_back(next.models()[i]->name());
    }
  }
  rep.train_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep.ran = true;
  rep.recent = recent.size();
  rep.all = all.size();
  std::lock_guard<std::mutex> lock(mutex_);
  // the live scales carry on (they kept learning while this trained); an
  // MLP fitted from scratch here (it was untrained) has a fresh offline scale
  for (std::size_t i = 0; i < next.models().size() && i < scales_.size(); ++i) {
    if (!current->models()[i]->uncertainty().fitted() && next.models()[i]->uncertainty().fitted()) {
      scales_[i] = next.models()[i]->uncertainty();
    } else {
      next.models()[i]->mutableUncertainty() = scales_[i];
    }
  }
  scales_changed_ = false;
  models_ = std::make_shared<const ModelSet>(std::move(next));
  ++generation_;
  ++n_updates_;
}

Expected<void> OnlineLearner::save(const std::string& directory) const {
  return saveModelSet(*models(), directory);  // all or nothing (model_store.h)
}

Expected<void> OnlineLearner::load(const std::string& directory) {
  if (directory.empty()) return Expected<void>::failure("empty directory");
  auto s = loadModelSet(directory, params_.mlp, params_.uncertainty);
  if (!s) return Expected<void>::failure(s.error());
  std::lock_guard<std::mutex> lock(mutex_);
  models_ = std::make_shared<const ModelSet>(std::move(s.value()));
  takeScales();
  ++generation_;
  return Expected<void>::success();
}

std::size_t OnlineLearner::numSamples() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return n_measured_ + n_augmented_;
}
std::size_t OnlineLearner::numMeasured() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return n_measured_;
}
std::size_t OnlineLearner::numAugmented() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return n_augmented_;
}
std::size_t OnlineLearner::numUnscored() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return unscored_.size();
}
std::size_t OnlineLearner::numUpdates() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return n_updates_;
}

std::vector<MinuteScore> OnlineLearner::minuteScores() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<MinuteScore> out;
  for (const auto& [minute, accs] : minutes_) {
    MinuteScore m;
    m.minute = minute;
    m.scores = scoresOf(accs);
    out.push_back(std::move(m));
  }
  return out;
}

std::map<std::string, Score> OnlineLearner::totalScores() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return scoresOf(total_);
}

}  // namespace propeml
