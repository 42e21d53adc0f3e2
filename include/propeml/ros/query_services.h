#pragma once
/// @file query_services.h
/// The services of propeml_node (README "Services"): link features and RSS
/// predictions on the current map, saving / loading the models, writing the
/// signal map and the occupancy map. Each runs on a spinner thread; none
/// waits on integration.

#include <geometry_msgs/PointStamped.h>
#include <ros/node_handle.h>
#include <ros/service_server.h>

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "propeml/GetLinkFeatures.h"
#include "propeml/LoadModels.h"
#include "propeml/PredictRss.h"
#include "propeml/SaveModels.h"
#include "propeml/SaveMap.h"
#include "propeml/SaveSignalMap.h"
#include "propeml/common/expected.h"
#include "propeml/ros/node_context.h"

namespace propeml {

class QueryServices {
 public:
  /// Advertises the services on `pnh`; `on_models_loaded` runs after a
  /// successful load_models (the node republishes ~environment).
  QueryServices(NodeContext& ctx, ros::NodeHandle& pnh, std::function<void()> on_models_loaded);

  bool getLinkFeatures(propeml::GetLinkFeatures::Request& req, propeml::GetLinkFeatures::Response& res);
  bool predictRss(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res);
  bool saveModels(propeml::SaveModels::Request& req, propeml::SaveModels::Response& res);
  bool loadModels(propeml::LoadModels::Request& req, propeml::LoadModels::Response& res);
  bool saveSignalMap(propeml::SaveSignalMap::Request& req, propeml::SaveSignalMap::Response& res);
  bool saveMap(propeml::SaveMap::Request& req, propeml::SaveMap::Response& res);

 private:
  struct Ends {
    Eigen::Vector3d tx, rx;
  };
  /// Both ends in the map frame (tf2 at their stamps; an empty frame is the
  /// map frame), finite and near the mapped space; or why not.
  Expected<Ends> queryEnds(const geometry_msgs::PointStamped& tx_msg, const geometry_msgs::PointStamped& rx_msg) const;

  NodeContext& ctx_;
  std::function<void()> on_models_loaded_;
  std::vector<ros::ServiceServer> services_;
};

}  // namespace propeml
