// libFuzzer target: the PointCloud2 conversion (cloudToPoints of
// src/ros/conversions.cpp) on clouds with random fields, sizes and strides,
// as a driver or a bag may send them (the sizes need not match the data).
// A cloud that converts must give width x height points, and they go into
// an occupancy map as the node's integration does.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_util.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/ros/conversions.h"

namespace {

const char* const kNames[] = {"x", "y", "z", "intensity", "rgb", "ring", "", "X"};
const std::uint8_t kTypes[] = {sensor_msgs::PointField::FLOAT32, sensor_msgs::PointField::FLOAT64,
                               sensor_msgs::PointField::INT8,    sensor_msgs::PointField::UINT8,
                               sensor_msgs::PointField::INT16,   sensor_msgs::PointField::UINT16,
                               sensor_msgs::PointField::INT32,   sensor_msgs::PointField::UINT32};

/// Mostly small values (coherent clouds), sometimes anything.
std::uint32_t size(FuzzedDataProvider& in, std::uint32_t small) {
  return in.ConsumeBool() ? in.ConsumeIntegralInRange<std::uint32_t>(0, small) : in.ConsumeIntegral<std::uint32_t>();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t n) {
  FuzzedDataProvider in(data, n);
  sensor_msgs::PointCloud2 c;
  c.header.frame_id = "lidar";
  c.height = size(in, 4);
  c.width = size(in, 64);
  c.point_step = size(in, 48);
  c.row_step = in.ConsumeBool() ? c.point_step * c.width : size(in, 4096);
  c.is_bigendian = in.ConsumeIntegralInRange<int>(0, 7) == 0;
  c.is_dense = in.ConsumeBool();
  const int n_fields = in.ConsumeIntegralInRange<int>(0, 6);
  for (int i = 0; i < n_fields; ++i) {
    sensor_msgs::PointField f;
    f.name = kNames[in.ConsumeIntegralInRange<int>(0, 7)];
    f.offset = in.ConsumeBool() ? std::uint32_t(4 * i) : size(in, 64);
    f.datatype = in.ConsumeBool() ? sensor_msgs::PointField::FLOAT32
                                  : (in.ConsumeBool() ? kTypes[in.ConsumeIntegralInRange<int>(0, 7)]
                                                      : in.ConsumeIntegral<std::uint8_t>());
    f.count = in.ConsumeBool() ? 1 : size(in, 4);
    c.fields.push_back(f);
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (in.ConsumeBool()) {  // any rotation (a quaternion from the input, normalised) and translation
    Eigen::Quaterniond q(in.ConsumeFloatingPointInRange(-1.0, 1.0), in.ConsumeFloatingPointInRange(-1.0, 1.0),
                         in.ConsumeFloatingPointInRange(-1.0, 1.0), in.ConsumeFloatingPointInRange(-1.0, 1.0));
    if (q.norm() > 1e-6) T.linear() = q.normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(in.ConsumeFloatingPoint<double>(), in.ConsumeFloatingPoint<double>(),
                                      in.ConsumeFloatingPoint<double>());
  }
  const std::string bytes = in.ConsumeRemainingBytesAsString();
  c.data.assign(bytes.begin(), bytes.end());
  auto pts = propeml::cloudToPoints(c, T);
  if (pts && pts->size() != std::size_t(c.width) * c.height) {
    propeml_fuzz::fail("cloudToPoints gave " + std::to_string(pts->size()) + " points for " +
                       std::to_string(c.width) + " x " + std::to_string(c.height));
  }
  // What the node does next: the points into the map (any value: NaN, Inf,
  // far away), seen from the transform's origin.
  if (pts && pts->size() <= 512) {
    propeml::OccupancyMap map;
    if (std::getenv("PROPEML_FUZZ_DEBUG")) {
      std::fprintf(stderr, "origin %.17g %.17g %.17g\n", T.translation().x(), T.translation().y(), T.translation().z());
      for (const auto& q : pts.value()) std::fprintf(stderr, "point %.9g %.9g %.9g\n", q.x(), q.y(), q.z());
    }
    auto stats = map.insertScan(T.translation(), pts.value());
    if (!stats && T.translation().allFinite() && T.translation().cwiseAbs().maxCoeff() < 1e3) {
      propeml_fuzz::fail("insertScan refused a scan from a finite origin: " + stats.error());
    }
  }
  return 0;
}
