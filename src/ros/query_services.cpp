#include "propeml/ros/query_services.h"

#include <ros/console.h>
#include <tf2_eigen/tf2_eigen.h>

#include "log_util.h"
#include "propeml/ros/conversions.h"

namespace propeml {

namespace {

/// Runs a service handler; an exception (a bug) becomes an error response
/// and a log line instead of a failed call.
template <typename Res, typename F>
bool guarded(const char* service, Res& res, F&& handler) {
  try {
    return handler();
  } catch (const std::exception& e) {
    ROS_ERROR("propeml: %s failed: %s", service, e.what());
    res.success = false;
    res.message = std::string("internal error: ") + e.what();
    return true;
  }
}

/// "" if p is usable as a query end, else why not.
std::string checkEnd(const char* name, const Eigen::Vector3d& v, const OccupancyMap& map, double margin_m) {
  if (!v.allFinite()) return std::string(name) + " is not finite";
  const Eigen::AlignedBox3d box = map.knownBounds();
  if (!box.isEmpty() && box.exteriorDistance(v) > margin_m) {
    return std::string(name) + " (" + fmt(v.x()) + ", " + fmt(v.y()) + ", " + fmt(v.z()) + ") is " +
           fmt(box.exteriorDistance(v), 1) + " m outside the mapped space (query_margin_m " + fmt(margin_m, 1) +
           "): wrong frame or coordinates?";
  }
  return "";
}

}  // namespace

std::string QueryServices::toMapFrame(const char* name, const geometry_msgs::PointStamped& p,
                                      Eigen::Vector3d& out) const {
  out = toEigen(p.point);
  const std::string& frame = p.header.frame_id;
  if (frame.empty() || frame == ctx_.params.map_frame) return "";
  try {
    out = tf2::transformToEigen(ctx_.tf_buffer.lookupTransform(ctx_.params.map_frame, frame, p.header.stamp)) * out;
    return "";
  } catch (const tf2::TransformException& e) {
    return std::string(name) + " is in frame '" + frame + "', which tf2 cannot transform into the map frame '" +
           ctx_.params.map_frame + "': " + e.what();
  }
}

std::string QueryServices::queryEnds(const geometry_msgs::PointStamped& tx_msg,
                                     const geometry_msgs::PointStamped& rx_msg, Eigen::Vector3d& tx,
                                     Eigen::Vector3d& rx) const {
  std::string why = toMapFrame("tx", tx_msg, tx);
  if (why.empty()) why = toMapFrame("rx", rx_msg, rx);
  if (why.empty()) why = checkEnd("tx", tx, ctx_.map, ctx_.params.query_margin_m);
  if (why.empty()) why = checkEnd("rx", rx, ctx_.map, ctx_.params.query_margin_m);
  return why;
}

QueryServices::QueryServices(NodeContext& ctx, ros::NodeHandle& pnh, std::function<void()> on_models_loaded)
    : ctx_(ctx), on_models_loaded_(std::move(on_models_loaded)) {
  services_.push_back(pnh.advertiseService("get_link_features", &QueryServices::getLinkFeatures, this));
  services_.push_back(pnh.advertiseService("predict_rss", &QueryServices::predictRss, this));
  services_.push_back(pnh.advertiseService("save_models", &QueryServices::saveModels, this));
  services_.push_back(pnh.advertiseService("load_models", &QueryServices::loadModels, this));
  services_.push_back(pnh.advertiseService("save_signal_map", &QueryServices::saveSignalMap, this));
}

bool QueryServices::getLinkFeatures(propeml::GetLinkFeatures::Request& req,
                                    propeml::GetLinkFeatures::Response& res) {
  return guarded("get_link_features", res, [&] {
    Eigen::Vector3d tx, rx;
    const std::string why = queryEnds(req.tx, req.rx, tx, rx);
    if (!why.empty()) {
      res.success = false;
      res.message = why;
      return true;
    }
    auto f = ctx_.extractor.compute(ctx_.map, tx, rx);
    res.success = f.ok();
    res.message = f.error();
    if (f) res.features = toMsg(f.value());
    return true;
  });
}

bool QueryServices::predictRss(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res) {
  return guarded("predict_rss", res, [&] {
    res.success = false;
    Eigen::Vector3d tx, rx;
    std::string why = queryEnds(req.tx, req.rx, tx, rx);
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
    auto f = ctx_.extractor.compute(ctx_.map, tx, rx);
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

}  // namespace propeml
