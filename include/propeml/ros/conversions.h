#pragma once
/// @file conversions.h
/// Conversions between ROS messages and the core types (no node state).

#include <geometry_msgs/Point.h>
#include <geometry_msgs/Pose.h>
#include <geometry_msgs/Quaternion.h>
#include <ros/time.h>
#include <sensor_msgs/PointCloud2.h>

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "propeml/KeyedScan.h"
#include "propeml/LinkFeatures.h"
#include "propeml/PoseGraphUpdate.h"
#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/map/scan_store.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/draw/top_view.h"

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

inline geometry_msgs::Point toPointMsg(const Eigen::Vector3d& v) {
  geometry_msgs::Point p;
  p.x = v.x();
  p.y = v.y();
  p.z = v.z();
  return p;
}

/// A pose message of a position and an orientation (copied as they are, not normalised).
inline geometry_msgs::Pose toPoseMsg(const Eigen::Vector3d& position, const Eigen::Quaterniond& q) {
  geometry_msgs::Pose m;
  m.position = toPointMsg(position);
  m.orientation.x = q.x();
  m.orientation.y = q.y();
  m.orientation.z = q.z();
  m.orientation.w = q.w();
  return m;
}

inline geometry_msgs::Pose toPoseMsg(const Eigen::Isometry3d& T) {
  return toPoseMsg(T.translation(), Eigen::Quaterniond(T.linear()));
}

/// tf2's tolerance on |q|^2 - 1: tf2::BufferCore refuses a transform whose
/// rotation is off by this much or more; so does the node for every pose.
constexpr double kQuaternionTolerance = 0.01;
/// How far ahead of ROS time a message's stamp may be [s] (clock skew, a
/// /clock published at a coarse rate). A stamp farther ahead is refused: one
/// transform far in the future makes tf2 drop every older one of its frame
/// and refuse the good ones that follow (TF_OLD_DATA).
constexpr double kMaxStampAhead_s = 2.0;

/// Success if a pose or transform can be used, else why not: a non-finite
/// translation or rotation component, or a rotation with |q|^2 off 1 by
/// kQuaternionTolerance or more (a zero quaternion too). A rotation within
/// the tolerance is usable (normalise it).
Expected<void> checkPose(const Eigen::Vector3d& translation, const geometry_msgs::Quaternion& q);

/// True if `stamp` is more than kMaxStampAhead_s ahead of `now`; never while
/// `now` is zero (a simulated clock not received yet: nothing to judge by).
bool stampAhead(const ros::Time& stamp, const ros::Time& now);

/// A propeml/KeyedScan message of the robot `robot` (the robot of its topic)
/// as the core's keyframe scan: its cloud's points in the keyframe frame, its
/// pose (normalised). Errors: a robot_id naming another robot, a header frame
/// other than `map_frame` (empty: the map frame), a pose checkPose refuses,
/// a malformed cloud.
Expected<KeyframeScan> keyframeScanOf(const propeml::KeyedScan& msg, const std::string& robot,
                                      const std::string& map_frame);
/// A propeml/PoseGraphUpdate message of `robot` as its corrected poses
/// (normalised). Errors as keyframeScanOf, and as many keys as poses.
Expected<std::vector<KeyPoseUpdate>> poseUpdatesOf(const propeml::PoseGraphUpdate& msg, const std::string& robot,
                                                   const std::string& map_frame);

/// The signal map as a cloud of x, y, z, rss_dbm (FLOAT32) and rgb (FLOAT32-packed, rviz's convention).
sensor_msgs::PointCloud2 signalMapToCloud(const SignalMap& m, const TopViewParams& colours,
                                          const std::string& frame_id);

}  // namespace propeml
