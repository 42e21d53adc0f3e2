#pragma once
/// @file propeml/features/sample.h
/// A measured (or augmented) link with its features: what the replay and the
/// node's link sampler produce and what the models learn from.

#include <cstdint>
#include <string>

#include <Eigen/Core>

#include "propeml/features/link_features.h"

namespace propeml {

/// One training sample.
struct Sample {
  double t_s = 0.0;
  std::string tx_id;
  std::string rx_id;
  Eigen::Vector3d tx = Eigen::Vector3d::Zero();
  Eigen::Vector3d rx = Eigen::Vector3d::Zero();
  LinkFeatureSet features;
  /// tx_power_dbm(tx) - rss_dbm; for augmented samples rss = the noise floor.
  double path_loss_db = 0.0;
  /// The rss the path loss came from [dBm].
  double rss_dbm = 0.0;
  bool augmented = false;
  /// The true line of sight of a measured sample (RssRecord::true_los): 1
  /// visible, 0 blocked, -1 unknown (always for augmented samples).
  std::int8_t true_los = -1;
};

}  // namespace propeml
