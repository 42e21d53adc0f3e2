#include "propeml/ros/learning_worker.h"

#include <propeml/EnvironmentEstimate.h>
#include <ros/console.h>

#include <cmath>
#include <sstream>

#include "log_util.h"

namespace propeml {

LearningWorker::LearningWorker(NodeContext& ctx, ros::NodeHandle& pnh)
    : ctx_(ctx), worker_([this] { update(); }) {
  env_pub_ = pnh.advertise<propeml::EnvironmentEstimate>("environment", 1, true);
  publishEnvironment();
  scores_srv_ = pnh.advertiseService("online_scores", &LearningWorker::onlineScores, this);
}

bool LearningWorker::onlineScores(propeml::GetOnlineScores::Request&, propeml::GetOnlineScores::Response& res) {
  const NodeCounters& c = ctx_.counters;
  // the counters first: a report counted here has been taken into the samples below or dropped
  res.rss_received = c.rss_received;
  res.rss_dropped = c.rss_unknown_radio + c.rss_unknown_position + c.rss_degenerate + c.rss_bad_stamp;
  res.samples_unscored = ctx_.learner->numUnscored();  // before the scores: 0 here, all of them below
  const auto total = ctx_.learner->totalScores();
  for (const std::string& name : modelNames()) {
    auto it = total.find(name);
    res.models.push_back(name);
    res.mae_db.push_back(it != total.end() ? it->second.mae_db : std::nan(""));
    res.mae_measured_db.push_back(it != total.end() ? it->second.mae_measured_db : std::nan(""));
  }
  res.default_model = ctx_.params.learning.default_model;
  res.samples_measured = ctx_.learner->numMeasured();
  res.samples_augmented = ctx_.learner->numAugmented();
  res.updates = std::uint32_t(ctx_.learner->numUpdates());
  res.updates_due = std::uint32_t(ctx_.learner->numDue());
  return true;
}

LearningWorker::Health LearningWorker::health() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return health_;
}

void LearningWorker::forgetTimes() {
  std::lock_guard<std::mutex> lock(mutex_);
  health_.last_update_s = 0.0;
  ctx_.learner->restartSchedule();
}

void LearningWorker::update() {
  // the samples follow the pose-graph corrections since the last update
  // (re-placed, re-featurised), then the update trains on them
  if (ctx_.learner->numDue() > 0) ctx_.refreshSamples();
  const std::uint64_t samples = ctx_.learner->numMeasured() + ctx_.learner->numAugmented();
  const UpdateReport rep = ctx_.learner->updateDue();
  if (!rep.ran) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    health_.last_update_s = ros::Time::now().toSec();
    health_.last_errors = !rep.errors.empty();
    health_.samples_before = samples;
  }
  const std::string& dm = ctx_.params.learning.default_model;
  auto ps = rep.period_scores.find(dm);
  auto pl = rep.period_scores.find("simple_path_loss");
  std::ostringstream os;
  os << "propeml: update " << ctx_.learner->numUpdates() << " at ROS time " << fmt(ros::Time::now().toSec(), 1)
     << " s (" << rep.recent << " recent / " << rep.all << " samples, " << fmt(rep.train_s, 2) << " s)";
  if (ps != rep.period_scores.end() && ps->second.n > 0) {
    os << "; online MAE of the last period: " << dm << " " << fmt(ps->second.mae_db) << " dB";
    if (pl != rep.period_scores.end() && dm != "simple_path_loss") {
      os << ", simple_path_loss " << fmt(pl->second.mae_db) << " dB";
    }
    os << " (n=" << ps->second.n << ")";
  }
  if (!rep.kept.empty()) {
    os << "; not applied (no better on the newest samples):";
    for (const std::string& m : rep.kept) os << " " << m;
  }
  ROS_INFO_STREAM(os.str());
  for (const std::string& e : rep.errors) ROS_WARN_STREAM("propeml: update kept the previous model: " << e);
  publishEnvironment();
  logScores(false);
}

void LearningWorker::logScores(bool all) {
  const auto minutes = ctx_.learner->minuteScores();
  // the last minute may still be filling up: only with `all`
  const std::size_t complete = all ? minutes.size() : (minutes.empty() ? 0 : minutes.size() - 1);
  const std::string& dm = ctx_.params.learning.default_model;
  std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t i = minutes_logged_; i < complete; ++i) {
    const auto& m = minutes[i];
    auto d = m.scores.find(dm);
    auto l = m.scores.find("simple_path_loss");
    if (d == m.scores.end()) continue;
    info("propeml: online MAE minute " + std::to_string(m.minute) + ": " + dm + " " + fmt(d->second.mae_db) +
         " dB, simple_path_loss " + fmt(l != m.scores.end() ? l->second.mae_db : std::nan("")) + " dB (n=" +
         std::to_string(d->second.n) + ")");
  }
  minutes_logged_ = std::max(minutes_logged_, complete);
  if (!all) return;
  const auto total = ctx_.learner->totalScores();
  for (const char* name : {dm.c_str(), "simple_path_loss"}) {
    auto it = total.find(name);
    if (it != total.end() && it->second.n > 0) {
      info(std::string("propeml: online MAE over the whole run: ") + name + " " + fmt(it->second.mae_db) + " dB (n=" +
           std::to_string(it->second.n) + "; measured samples only " + fmt(it->second.mae_measured_db) + " dB)");
    }
  }
  // every model on one line, for comparing with propeml_eval --online
  // (scripts/node_vs_eval.sh reads it)
  std::ostringstream os;
  os << "propeml: online MAE over the whole run, every model [dB, all samples]:";
  for (const auto& [name, score] : total) {
    if (score.n > 0) os << " " << name << "=" << fmt(score.mae_db);
  }
  os << " (samples: " << ctx_.learner->numMeasured() << " measured, " << ctx_.learner->numAugmented()
     << " augmented)";
  info(os.str());
}

void LearningWorker::publishEnvironment() {
  const auto models = ctx_.learner->models();
  propeml::EnvironmentEstimate env;
  env.header.stamp = ros::Time::now();
  env.header.frame_id = ctx_.params.map_frame;
  auto param = [&models](const std::string& model, const std::string& name) {
    const PathLossModel* m = models->find(model);
    if (!m) return std::nan("");
    const auto p = m->parameters();
    auto it = p.find(name);
    return it == p.end() ? std::nan("") : it->second;
  };
  env.eta_los = param("visibility", "eta_los");
  env.eta_nlos = param("visibility", "eta_nlos");
  env.eta = param("simple_path_loss", "eta");
  env.shadowing_db_per_m = param("shadowing_heuristic", "alpha_db_per_m");
  env.samples_measured = std::uint32_t(ctx_.learner->numMeasured());
  env.samples_augmented = std::uint32_t(ctx_.learner->numAugmented());
  env.samples_total = env.samples_measured + env.samples_augmented;
  env.updates = std::uint32_t(ctx_.learner->numUpdates());
  env.default_model = ctx_.params.learning.default_model;
  const auto total = ctx_.learner->totalScores();
  auto it = total.find(ctx_.params.learning.default_model);
  env.online_mae_total_db = it != total.end() ? it->second.mae_db : std::nan("");
  const auto minutes = ctx_.learner->minuteScores();
  env.online_mae_db = std::nan("");
  if (!minutes.empty()) {
    auto d = minutes.back().scores.find(ctx_.params.learning.default_model);
    if (d != minutes.back().scores.end()) env.online_mae_db = d->second.mae_db;
  }
  for (const auto& m : models->models()) {
    for (const auto& [name, v] : m->parameters()) {
      env.parameter_names.push_back(m->name() + "." + name);
      env.parameter_values.push_back(v);
    }
  }
  env_pub_.publish(env);
}

}  // namespace propeml
