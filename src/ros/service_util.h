#pragma once
// What the node's two service files share (private to src/ros/): a handler
// whose exception becomes an error response, and a query point in the map
// frame, checked.
#include <geometry_msgs/PointStamped.h>
#include <ros/console.h>
#include <tf2_eigen/tf2_eigen.h>

#include <Eigen/Geometry>
#include <exception>
#include <string>

#include "log_util.h"
#include "propeml/common/expected.h"
#include "propeml/ros/conversions.h"
#include "propeml/ros/node_context.h"

namespace propeml {

/// Runs a service handler; an exception (a bug) becomes an error response
/// (success false, "internal error: ...") and a log line instead of a failed
/// call.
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

/// `p` in the map frame (tf2 at its stamp; an empty frame is the map frame),
/// finite and within query_margin_m of the mapped space; or why not
/// (`name`: the request field, e.g. tx, position, goals[2]).
inline Expected<Eigen::Vector3d> queryPointInMapFrame(const NodeContext& ctx, const std::string& name,
                                                      const geometry_msgs::PointStamped& p) {
  using Result = Expected<Eigen::Vector3d>;
  Eigen::Vector3d v = toEigen(p.point);
  const std::string& frame = p.header.frame_id;
  if (!frame.empty() && frame != ctx.params.map_frame) {
    try {
      v = tf2::transformToEigen(ctx.tf_buffer.lookupTransform(ctx.params.map_frame, frame, p.header.stamp)) * v;
    } catch (const tf2::TransformException& e) {
      return Result::failure(name + " is in frame '" + frame + "', which tf2 cannot transform into the map frame '" +
                             ctx.params.map_frame + "': " + e.what());
    }
  }
  if (!v.allFinite()) return Result::failure(name + " is not finite");
  const Eigen::AlignedBox3d box = ctx.map.knownBounds();
  const double margin = ctx.params.query_margin_m;
  if (!box.isEmpty() && box.exteriorDistance(v) > margin) {
    return Result::failure(name + " " + formatPointFixed(v, 2) + " is " + fmt(box.exteriorDistance(v), 1) +
                           " m outside the mapped space (query_margin_m " + fmt(margin, 1) +
                           "): wrong frame or coordinates?");
  }
  return v;
}

}  // namespace propeml
