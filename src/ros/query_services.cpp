#include "propeml/ros/query_services.h"

#include <ros/console.h>

#include "log_util.h"
#include "propeml/ros/conversions.h"
#include "service_util.h"

namespace propeml {

Expected<QueryServices::Ends> QueryServices::queryEnds(const geometry_msgs::PointStamped& tx_msg,
                                                      const geometry_msgs::PointStamped& rx_msg) const {
  auto tx = queryPointInMapFrame(ctx_, "tx", tx_msg);
  if (!tx) return Expected<Ends>::failure(tx.error());
  auto rx = queryPointInMapFrame(ctx_, "rx", rx_msg);
  if (!rx) return Expected<Ends>::failure(rx.error());
  return Ends{tx.value(), rx.value()};
}

QueryServices::QueryServices(NodeContext& ctx, ros::NodeHandle& pnh, std::function<void()> on_models_loaded)
    : ctx_(ctx), on_models_loaded_(std::move(on_models_loaded)) {
  services_.push_back(pnh.advertiseService("get_link_features", &QueryServices::getLinkFeatures, this));
  services_.push_back(pnh.advertiseService("predict_rss", &QueryServices::predictRss, this));
  services_.push_back(pnh.advertiseService("save_models", &QueryServices::saveModels, this));
  services_.push_back(pnh.advertiseService("load_models", &QueryServices::loadModels, this));
  services_.push_back(pnh.advertiseService("save_signal_map", &QueryServices::saveSignalMap, this));
  services_.push_back(pnh.advertiseService("save_map", &QueryServices::saveMap, this));
}

bool QueryServices::getLinkFeatures(propeml::GetLinkFeatures::Request& req,
                                    propeml::GetLinkFeatures::Response& res) {
  return guarded("get_link_features", res, [&] {
    const auto ends = queryEnds(req.tx, req.rx);
    if (!ends) {
      res.success = false;
      res.message = ends.error();
      return true;
    }
    auto f = ctx_.extractor.compute(ctx_.map, ends->tx, ends->rx);
    res.success = f.ok();
    res.message = f.error();
    if (f) res.features = toMsg(f.value());
    return true;
  });
}

bool QueryServices::predictRss(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res) {
  return guarded("predict_rss", res, [&] {
    res.success = false;
    const auto ends = queryEnds(req.tx, req.rx);
    std::string why = ends.error();
    if (why.empty() && !(req.tx_power_dbm >= -100.0 && req.tx_power_dbm <= 100.0)) {
      why = "tx_power_dbm " + std::to_string(req.tx_power_dbm) + " is not in [-100, 100] dBm";
    }
    const double threshold =
        req.link_threshold_dbm == 0.0 ? ctx_.params.signal_map.connectivity_threshold_dbm : req.link_threshold_dbm;
    if (why.empty() && !(threshold >= -200.0 && threshold <= 50.0)) {
      why = "link_threshold_dbm " + std::to_string(req.link_threshold_dbm) + " is not in [-200, 50] dBm (0: the default)";
    }
    const auto models = ctx_.learner->models();
    const std::string name = req.model.empty() ? ctx_.params.learning.default_model : req.model;
    const PathLossModel* model = models->find(name);
    if (why.empty() && !model) {
      why = "unknown model '" + name + "'; models:";
      for (const auto& n : modelNames()) why += " " + n;
    }
    if (!why.empty()) {
      res.message = why;
      return true;
    }
    auto f = ctx_.extractor.compute(ctx_.map, ends->tx, ends->rx);
    if (!f) {
      res.message = f.error();
      return true;
    }
    res.success = true;
    res.model = name;
    res.features = toMsg(f.value());
    const Prediction d = model->predictDistribution(f.value());
    res.path_loss_db = d.mean_db;
    res.rss_dbm = req.tx_power_dbm - d.mean_db;
    res.rss_std_db = d.std_db;
    const auto interval = d.rssInterval(req.tx_power_dbm, 0.8);
    res.rss_lower_80_dbm = interval[0];
    res.rss_upper_80_dbm = interval[1];
    res.link_threshold_dbm = threshold;
    res.p_link = d.linkProbability(req.tx_power_dbm, threshold);
    for (const auto& m : models->models()) {
      const Prediction md = m->predictDistribution(f.value());
      propeml::ModelPrediction p;
      p.model = m->name();
      p.fitted = m->fitted();
      p.path_loss_db = md.mean_db;
      p.rss_dbm = req.tx_power_dbm - md.mean_db;
      p.std_db = md.std_db;
      p.p_link = md.linkProbability(req.tx_power_dbm, threshold);
      res.predictions.push_back(p);
    }
    return true;
  });
}

bool QueryServices::saveModels(propeml::SaveModels::Request& req, propeml::SaveModels::Response& res) {
  return guarded("save_models", res, [&] {
    const Expected<void> saved = ctx_.learner->save(req.directory);
    res.success = saved.ok();
    res.message = saved.error();
    if (res.success) ROS_INFO("propeml: models saved to %s", req.directory.c_str());
    return true;
  });
}

bool QueryServices::loadModels(propeml::LoadModels::Request& req, propeml::LoadModels::Response& res) {
  return guarded("load_models", res, [&] {
    const Expected<void> loaded = ctx_.learner->load(req.directory);
    res.success = loaded.ok();
    res.message = loaded.error();
    if (res.success) {
      ROS_INFO("propeml: models loaded from %s", req.directory.c_str());
      if (on_models_loaded_) on_models_loaded_();
    }
    return true;
  });
}

bool QueryServices::saveSignalMap(propeml::SaveSignalMap::Request& req, propeml::SaveSignalMap::Response& res) {
  return guarded("save_signal_map", res, [&] {
    const std::shared_ptr<const SignalMap> m = ctx_.signalMap();
    res.success = false;
    if (!m) {
      res.message = "no signal map yet (it needs a static radio and a map; refresh every " +
                    fmt(ctx_.params.signal_map.refresh_period_s, 1) + " s)";
      return true;
    }
    Expected<void> written;
    if (!req.png_path.empty()) written = writeTopViewPng(req.png_path, ctx_.map, *m, ctx_.params.top_view);
    if (written && !req.csv_path.empty()) written = writeSignalMapCsv(req.csv_path, *m);
    res.success = written.ok();
    res.message = written ? std::to_string(m->cells.size()) + " cells, " + std::to_string(m->radios.size()) +
                                " radios, computed in " + fmt(m->compute_s, 3) + " s"
                          : written.error();
    return true;
  });
}

bool QueryServices::saveMap(propeml::SaveMap::Request& req, propeml::SaveMap::Response& res) {
  return guarded("save_map", res, [&] {
    res.success = false;
    if (req.path.empty()) {
      res.message = "empty path";
      return true;
    }
    res.known_voxels = ctx_.map.numKnownVoxels();
    const Expected<void> written = ctx_.map.writeBinary(req.path);
    res.success = written.ok();
    res.message = written ? std::to_string(res.known_voxels) + " known voxels written to " + req.path : written.error();
    return true;
  });
}

}  // namespace propeml
