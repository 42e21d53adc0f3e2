#pragma once
/// @file conversions.h
/// Conversions between ROS messages and the core types (no node state).

#include <geometry_msgs/Point.h>
#include <sensor_msgs/PointCloud2.h>

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "propeml/LinkFeatures.h"
#include "propeml/expected.h"
#include "propeml/link_features.h"
#include "propeml/signal_map.h"
#include "propeml/top_view.h"

namespace propeml {

/// Points of a cloud with FLOAT32 (or FLOAT64) x, y, z fields, transformed by
/// `T` (cloud frame -> map frame). Non-finite points are kept (the map drops
/// and counts them). Errors: no x/y/z field, another field type, sizes that
/// do not match the data (a truncated message).
Expected<std::vector<Eigen::Vector3f>> cloudToPoints(const sensor_msgs::PointCloud2& cloud,
                                                     const Eigen::Isometry3d& T);

/// A cloud of x, y, z FLOAT32 points (e.g. for tests and mission_to_bag).
sensor_msgs::PointCloud2 pointsToCloud(const std::vector<Eigen::Vector3f>& points, const std::string& frame_id);

propeml::LinkFeatures toMsg(const LinkFeatureSet& f);

inline Eigen::Vector3d toEigen(const geometry_msgs::Point& p) { return {p.x, p.y, p.z}; }

/// The signal map as a cloud of x, y, z, rss_dbm (FLOAT32) and rgb (FLOAT32-packed, rviz's convention).
sensor_msgs::PointCloud2 signalMapToCloud(const SignalMap& m, const TopViewParams& colours,
                                          const std::string& frame_id);

}  // namespace propeml
