#include "propeml/ros/conversions.h"

#include <cmath>
#include <cstring>
#include <initializer_list>

namespace propeml {

namespace {
const sensor_msgs::PointField* field(const sensor_msgs::PointCloud2& c, const std::string& name) {
  for (const auto& f : c.fields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}
/// An unorganised, dense cloud of n points whose fields are consecutive FLOAT32s.
sensor_msgs::PointCloud2 float32Cloud(const std::string& frame_id, std::size_t n,
                                      std::initializer_list<const char*> names) {
  sensor_msgs::PointCloud2 c;
  c.header.frame_id = frame_id;
  c.height = 1;
  c.width = std::uint32_t(n);
  for (const char* name : names) {
    sensor_msgs::PointField f;
    f.name = name;
    f.offset = std::uint32_t(4 * c.fields.size());
    f.datatype = sensor_msgs::PointField::FLOAT32;
    f.count = 1;
    c.fields.push_back(f);
  }
  c.point_step = std::uint32_t(4 * c.fields.size());
  c.row_step = c.point_step * c.width;
  c.is_dense = true;
  c.data.resize(c.row_step);
  return c;
}
}  // namespace

Expected<std::vector<Eigen::Vector3f>> cloudToPoints(const sensor_msgs::PointCloud2& c, const Eigen::Isometry3d& T) {
  using R = Expected<std::vector<Eigen::Vector3f>>;
  const sensor_msgs::PointField* f[3] = {field(c, "x"), field(c, "y"), field(c, "z")};
  for (int i = 0; i < 3; ++i) {
    if (!f[i]) return R::failure("cloud has no x, y, z fields");
    if (f[i]->datatype != sensor_msgs::PointField::FLOAT32 && f[i]->datatype != sensor_msgs::PointField::FLOAT64) {
      return R::failure("cloud field " + f[i]->name + " is not FLOAT32/FLOAT64");
    }
    const std::size_t size = f[i]->datatype == sensor_msgs::PointField::FLOAT32 ? 4 : 8;
    if (std::size_t(f[i]->offset) + size > c.point_step) return R::failure("cloud field " + f[i]->name + " exceeds point_step");
  }
  if (c.is_bigendian) return R::failure("big-endian clouds are not supported");
  const std::size_t n = std::size_t(c.width) * std::size_t(c.height);
  // No point (width or height 0): nothing to read. Returned here, as a cloud of
  // 0 x 4e9 points would otherwise walk 4e9 empty rows (found by fuzzing).
  if (n == 0) return std::vector<Eigen::Vector3f>();
  if (c.point_step == 0) return R::failure("cloud point_step is 0");
  if (std::size_t(c.row_step) < std::size_t(c.width) * c.point_step ||
      c.data.size() < std::size_t(c.row_step) * c.height) {
    return R::failure("cloud data size " + std::to_string(c.data.size()) + " does not match width " +
                      std::to_string(c.width) + " x height " + std::to_string(c.height));
  }
  std::vector<Eigen::Vector3f> out;
  out.reserve(n);
  const Eigen::Matrix3d Rm = T.linear();
  const Eigen::Vector3d t = T.translation();
  for (std::size_t row = 0; row < c.height; ++row) {
    const std::uint8_t* base = c.data.data() + row * c.row_step;
    for (std::size_t col = 0; col < c.width; ++col) {
      const std::uint8_t* p = base + col * c.point_step;
      Eigen::Vector3d v;
      for (int i = 0; i < 3; ++i) {
        if (f[i]->datatype == sensor_msgs::PointField::FLOAT32) {
          float x;
          std::memcpy(&x, p + f[i]->offset, 4);
          v[i] = x;
        } else {
          double x;
          std::memcpy(&x, p + f[i]->offset, 8);
          v[i] = x;
        }
      }
      out.push_back((Rm * v + t).cast<float>());
    }
  }
  return out;
}

namespace {
/// A keyed message of `robot` accepted by its header, or why it is refused: another robot's id, another frame.
Expected<void> checkKeyedHeader(const std::string& what, const std::string& robot_id, const std::string& frame_id,
                                const std::string& robot, const std::string& map_frame) {
  if (!robot_id.empty() && robot_id != robot) {
    return Expected<void>::failure(what + " of robot '" + robot_id + "' on the topic of robot '" + robot + "'");
  }
  if (!frame_id.empty() && frame_id != map_frame) {
    return Expected<void>::failure(what + " in frame '" + frame_id + "', not the map frame '" + map_frame + "'");
  }
  return Expected<void>::success();
}

/// The pose as the core's keyframe pose, or why it is refused (checkPose).
Expected<KeyframePose> keyframePoseOf(const geometry_msgs::Pose& p) {
  const Eigen::Vector3d t(p.position.x, p.position.y, p.position.z);
  if (const Expected<void> ok = checkPose(t, p.orientation); !ok) return Expected<KeyframePose>::failure(ok.error());
  KeyframePose out;
  out.position = t;
  out.orientation = Eigen::Quaterniond(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z).normalized();
  return out;
}
}  // namespace

Expected<KeyframeScan> keyframeScanOf(const propeml::KeyedScan& msg, const std::string& robot,
                                      const std::string& map_frame) {
  using R = Expected<KeyframeScan>;
  const std::string what = "keyed scan " + std::to_string(msg.key);
  if (const Expected<void> ok = checkKeyedHeader(what, msg.robot_id, msg.header.frame_id, robot, map_frame); !ok) {
    return R::failure(ok.error());
  }
  const Expected<KeyframePose> pose = keyframePoseOf(msg.pose);
  if (!pose) return R::failure(what + ": pose " + pose.error());
  Expected<std::vector<Eigen::Vector3f>> points = cloudToPoints(msg.cloud, Eigen::Isometry3d::Identity());
  if (!points) return R::failure(what + ": " + points.error());
  KeyframeScan s;
  s.robot = robot;
  s.key = msg.key;
  s.pose = pose.value();
  s.points = std::move(points.value());
  return s;
}

Expected<std::vector<KeyPoseUpdate>> poseUpdatesOf(const propeml::PoseGraphUpdate& msg, const std::string& robot,
                                                   const std::string& map_frame) {
  using R = Expected<std::vector<KeyPoseUpdate>>;
  if (const Expected<void> ok =
          checkKeyedHeader("pose-graph update", msg.robot_id, msg.header.frame_id, robot, map_frame);
      !ok) {
    return R::failure(ok.error());
  }
  if (msg.keys.size() != msg.poses.size()) {
    return R::failure("pose-graph update with " + std::to_string(msg.keys.size()) + " keys and " +
                      std::to_string(msg.poses.size()) + " poses");
  }
  std::vector<KeyPoseUpdate> out;
  out.reserve(msg.keys.size());
  for (std::size_t i = 0; i < msg.keys.size(); ++i) {
    const Expected<KeyframePose> pose = keyframePoseOf(msg.poses[i]);
    if (!pose) return R::failure("pose-graph update: key " + std::to_string(msg.keys[i]) + ": pose " + pose.error());
    out.push_back({msg.keys[i], pose.value()});
  }
  return out;
}

Expected<void> checkPose(const Eigen::Vector3d& translation, const geometry_msgs::Quaternion& q) {
  if (!translation.allFinite()) return Expected<void>::failure("non-finite translation");
  if (!(std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z) && std::isfinite(q.w))) {
    return Expected<void>::failure("non-finite rotation");
  }
  const double n2 = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
  if (!(std::abs(n2 - 1.0) < kQuaternionTolerance)) {
    return Expected<void>::failure("rotation quaternion of norm " + std::to_string(std::sqrt(n2)) +
                                   " (not a unit quaternion)");
  }
  return Expected<void>::success();
}

bool stampAhead(const ros::Time& stamp, const ros::Time& now) {
  return !now.isZero() && stamp.toSec() > now.toSec() + kMaxStampAhead_s;
}

sensor_msgs::PointCloud2 pointsToCloud(const std::vector<Eigen::Vector3f>& points, const std::string& frame_id) {
  sensor_msgs::PointCloud2 c = float32Cloud(frame_id, points.size(), {"x", "y", "z"});
  for (std::size_t i = 0; i < points.size(); ++i) {
    std::memcpy(c.data.data() + 12 * i, points[i].data(), 12);
    if (!points[i].allFinite()) c.is_dense = false;
  }
  return c;
}

propeml::LinkFeatures toMsg(const LinkFeatureSet& f) {
  propeml::LinkFeatures m;
  m.distance_m = f.distance_m;
  m.log10_distance = f.log10_distance;
  m.n_free = f.n_free;
  m.n_occupied = f.n_occupied;
  m.n_maybe = f.n_maybe;
  m.n_unknown = f.n_unknown;
  m.free_length_m = f.free_length_m;
  m.occupied_length_m = f.occupied_length_m;
  m.maybe_length_m = f.maybe_length_m;
  m.unknown_length_m = f.unknown_length_m;
  m.not_free_length_m = f.not_free_length_m;
  m.strictly_visible = f.strictly_visible;
  m.strictly_not_visible = f.strictly_not_visible;
  m.tx_height_m = f.tx_height_m;
  m.rx_height_m = f.rx_height_m;
  m.tx_floor_found = f.tx_floor_found;
  m.rx_floor_found = f.rx_floor_found;
  m.reflection_loss_db = f.reflection_loss_db;
  m.max_v = f.max_v;
  m.max_v_distance_m = f.max_v_distance_m;
  m.diffraction_loss_db = f.diffraction_loss_db;
  m.fresnel_radius_m = f.fresnel_radius_m;
  return m;
}

sensor_msgs::PointCloud2 signalMapToCloud(const SignalMap& m, const TopViewParams& colours,
                                          const std::string& frame_id) {
  sensor_msgs::PointCloud2 c =
      float32Cloud(frame_id, m.cells.size(), {"x", "y", "z", "rss_dbm", "rgb", "rss_std_db", "p_link"});
  for (std::size_t i = 0; i < m.cells.size(); ++i) {
    const SignalCell& cell = m.cells[i];
    const float v[4] = {float(cell.position.x()), float(cell.position.y()), float(cell.position.z()),
                        float(cell.rss_dbm)};
    const float w[2] = {float(cell.rss_std_db), float(cell.p_link)};
    const Rgb col = rssColor(cell.rss_dbm, colours.rss_min_dbm, colours.rss_max_dbm);
    const std::uint32_t packed = (std::uint32_t(col.r) << 16) | (std::uint32_t(col.g) << 8) | std::uint32_t(col.b);
    std::uint8_t* p = c.data.data() + c.point_step * i;
    std::memcpy(p, v, 16);
    std::memcpy(p + 16, &packed, 4);
    std::memcpy(p + 20, w, 8);
  }
  return c;
}

}  // namespace propeml
