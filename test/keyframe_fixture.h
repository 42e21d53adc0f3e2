#pragma once
// A robot's keyframes in the L tunnel (io/synthetic.h): what the scan-store
// tests and the keyed-scans rostest integrate.
#include <Eigen/Geometry>
#include <cstddef>
#include <functional>
#include <vector>

#include "propeml/io/synthetic.h"
#include "propeml/map/scan_store.h"

namespace propeml {
namespace test {

/// The keyframes' true poses and each keyframe's scan in its own frame.
struct KeyframedRoute {
  std::vector<KeyframePose> truth;
  std::vector<std::vector<Eigen::Vector3f>> local_points;
};

/// A keyframe every 2 m along straightAndLTunnelRoute, keyframe i's frame
/// yawed by yaw(i, its position) about z, its scan (simulateScan with
/// `azimuth_steps`, 2 cm of range noise, seed i) in that frame.
inline KeyframedRoute keyframedLTunnel(int azimuth_steps,
                                       const std::function<double(std::size_t, const Eigen::Vector3d&)>& yaw) {
  KeyframedRoute out;
  const BoxWorld world = straightAndLTunnel();
  LidarModel lidar;
  lidar.azimuth_steps = azimuth_steps;
  lidar.range_noise_m = 0.02;
  const std::vector<Eigen::Vector3d> route = straightAndLTunnelRoute(2.0);
  for (std::size_t i = 0; i < route.size(); ++i) {
    KeyframePose p;
    p.position = route[i];
    p.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw(i, route[i]), Eigen::Vector3d::UnitZ()));
    Eigen::Isometry3d to_map = Eigen::Isometry3d::Identity();
    to_map.linear() = p.orientation.toRotationMatrix();
    to_map.translation() = p.position;
    const Eigen::Isometry3d to_local = to_map.inverse();
    std::vector<Eigen::Vector3f> local;
    for (const Eigen::Vector3f& w : simulateScan(world, route[i], lidar, i)) {
      local.push_back((to_local * w.cast<double>()).cast<float>());
    }
    out.truth.push_back(p);
    out.local_points.push_back(std::move(local));
  }
  return out;
}

}  // namespace test
}  // namespace propeml
