#include "propeml/io/synthetic.h"

#include <cmath>
#include <limits>
#include <random>

namespace propeml {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

bool inside(const Eigen::AlignedBox3d& b, const Eigen::Vector3d& p) {
  return (p.array() >= b.min().array()).all() && (p.array() < b.max().array()).all();
}

/// Distance along dir from p (inside b) to where the ray leaves b.
double exitDistance(const Eigen::AlignedBox3d& b, const Eigen::Vector3d& p, const Eigen::Vector3d& dir) {
  double t = kInf;
  for (int i = 0; i < 3; ++i) {
    if (dir[i] > 0.0) t = std::min(t, (b.max()[i] - p[i]) / dir[i]);
    if (dir[i] < 0.0) t = std::min(t, (b.min()[i] - p[i]) / dir[i]);
  }
  return t;
}
}  // namespace

BoxWorld::BoxWorld(std::vector<Eigen::AlignedBox3d> free_boxes) : boxes_(std::move(free_boxes)) {}

double BoxWorld::castRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range_m) const {
  constexpr double kNudge = 1e-7;
  double t = 0.0;
  // Each pass jumps to the farthest exit of the boxes holding the current
  // point; the ray hits rock where no box holds it. Boxes are convex, so a
  // pass never revisits a box: at most boxes_.size() + 1 passes.
  for (std::size_t pass = 0; pass <= boxes_.size(); ++pass) {
    const Eigen::Vector3d p = origin + (t + kNudge) * dir;
    double next = -kInf;
    for (const auto& b : boxes_) {
      if (inside(b, p)) next = std::max(next, t + kNudge + exitDistance(b, p, dir));
    }
    if (next == -kInf) return pass == 0 ? kInf : t;  // pass 0: the origin is in rock
    t = next;
    if (t > max_range_m) return kInf;
  }
  return kInf;
}

std::vector<Eigen::Vector3f> simulateScan(const BoxWorld& world, const Eigen::Vector3d& origin,
                                          const LidarModel& lidar, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, lidar.range_noise_m > 0.0 ? lidar.range_noise_m : 1.0);
  std::vector<Eigen::Vector3f> points;
  points.reserve(static_cast<std::size_t>(lidar.beams) * static_cast<std::size_t>(lidar.azimuth_steps));
  for (int b = 0; b < lidar.beams; ++b) {
    const double el_deg = lidar.beams == 1 ? 0.5 * (lidar.min_elevation_deg + lidar.max_elevation_deg)
                                           : lidar.min_elevation_deg + (lidar.max_elevation_deg - lidar.min_elevation_deg) *
                                                                           b / (lidar.beams - 1);
    const double el = el_deg * M_PI / 180.0;
    for (int a = 0; a < lidar.azimuth_steps; ++a) {
      const double az = 2.0 * M_PI * a / lidar.azimuth_steps;
      const Eigen::Vector3d dir(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      double r = world.castRay(origin, dir, lidar.max_range_m);
      if (!std::isfinite(r)) continue;
      if (lidar.range_noise_m > 0.0) r = std::max(0.0, r + noise(rng));
      points.push_back((origin + r * dir).cast<float>());
    }
  }
  return points;
}

BoxWorld straightAndLTunnel() {
  return BoxWorld({Eigen::AlignedBox3d(Eigen::Vector3d(-2, -2, 0), Eigen::Vector3d(60, 2, 3)),
                   Eigen::AlignedBox3d(Eigen::Vector3d(56, -2, 0), Eigen::Vector3d(60, 40, 3))});
}

std::vector<Eigen::Vector3d> straightAndLTunnelRoute(double spacing_m) {
  const Eigen::Vector3d corners[3] = {{0, 0, 1}, {58, 0, 1}, {58, 38, 1}};
  std::vector<Eigen::Vector3d> route;
  for (int leg = 0; leg < 2; ++leg) {
    const Eigen::Vector3d a = corners[leg];
    const Eigen::Vector3d b = corners[leg + 1];
    const double len = (b - a).norm();
    const int n = static_cast<int>(std::floor(len / spacing_m));
    for (int i = 0; i < n; ++i) route.push_back(a + (b - a) * (i * spacing_m / len));
  }
  route.push_back(corners[2]);
  return route;
}

BoxWorld straightTunnel(double length_m, double width_m, double height_m) {
  return BoxWorld({Eigen::AlignedBox3d(Eigen::Vector3d(0, -0.5 * width_m, 0),
                                       Eigen::Vector3d(length_m, 0.5 * width_m, height_m))});
}

}  // namespace propeml
