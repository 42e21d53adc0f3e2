#include "propeml/link_features.h"

#include "propeml/param_table.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "propeml/radio.h"

namespace propeml {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string formatPoint(const Eigen::Vector3d& p) {
  std::ostringstream os;
  os << "(" << p.x() << ", " << p.y() << ", " << p.z() << ")";
  return os.str();
}

/// One feature column: its name and how to read it.
struct Column {
  const char* name;
  double (*get)(const LinkFeatureSet&);
};

const Column kColumns[] = {
    {"distance_m", [](const LinkFeatureSet& f) { return f.distance_m; }},
    {"log10_distance", [](const LinkFeatureSet& f) { return f.log10_distance; }},
    {"n_free", [](const LinkFeatureSet& f) { return double(f.n_free); }},
    {"n_occupied", [](const LinkFeatureSet& f) { return double(f.n_occupied); }},
    {"n_maybe", [](const LinkFeatureSet& f) { return double(f.n_maybe); }},
    {"n_unknown", [](const LinkFeatureSet& f) { return double(f.n_unknown); }},
    {"free_length_m", [](const LinkFeatureSet& f) { return f.free_length_m; }},
    {"occupied_length_m", [](const LinkFeatureSet& f) { return f.occupied_length_m; }},
    {"maybe_length_m", [](const LinkFeatureSet& f) { return f.maybe_length_m; }},
    {"unknown_length_m", [](const LinkFeatureSet& f) { return f.unknown_length_m; }},
    {"not_free_length_m", [](const LinkFeatureSet& f) { return f.not_free_length_m; }},
    {"strictly_visible", [](const LinkFeatureSet& f) { return f.strictly_visible ? 1.0 : 0.0; }},
    {"strictly_not_visible", [](const LinkFeatureSet& f) { return f.strictly_not_visible ? 1.0 : 0.0; }},
    {"tx_height_m", [](const LinkFeatureSet& f) { return f.tx_height_m; }},
    {"rx_height_m", [](const LinkFeatureSet& f) { return f.rx_height_m; }},
    {"tx_floor_found", [](const LinkFeatureSet& f) { return f.tx_floor_found ? 1.0 : 0.0; }},
    {"rx_floor_found", [](const LinkFeatureSet& f) { return f.rx_floor_found ? 1.0 : 0.0; }},
    {"reflection_loss_db", [](const LinkFeatureSet& f) { return f.reflection_loss_db; }},
    {"max_v", [](const LinkFeatureSet& f) { return f.max_v; }},
    {"max_v_distance_m", [](const LinkFeatureSet& f) { return f.max_v_distance_m; }},
    {"diffraction_loss_db", [](const LinkFeatureSet& f) { return f.diffraction_loss_db; }},
    {"fresnel_radius_m", [](const LinkFeatureSet& f) { return f.fresnel_radius_m; }},
};

}  // namespace

void FeatureParams::validate() const {
  checkRanges(*this, "features.");  // the ranges of param_table.cpp
  if (!(max_link_distance_m > min_link_distance_m)) {
    throw paramError("features.max_link_distance_m", max_link_distance_m,
                     "must exceed features.min_link_distance_m");
  }
}

double FeatureParams::wavelength_m() const { return propeml::wavelength_m(carrier_frequency_hz); }

std::vector<std::string> linkFeatureNames() {
  std::vector<std::string> names;
  for (const Column& c : kColumns) names.emplace_back(c.name);
  return names;
}

std::vector<double> linkFeatureValues(const LinkFeatureSet& f) {
  std::vector<double> values;
  for (const Column& c : kColumns) values.push_back(c.get(f));
  return values;
}

LinkFeatureExtractor::LinkFeatureExtractor(const FeatureParams& params) : params_(params) {
  params_.validate();
  wavelength_m_ = params_.wavelength_m();
}

Expected<LinkFeatureSet> LinkFeatureExtractor::compute(const OccupancyMap& map, const Eigen::Vector3d& tx,
                                                     const Eigen::Vector3d& rx) const {
  MapReadView view = map.read();
  return compute(view, tx, rx);
}

Expected<LinkFeatureSet> LinkFeatureExtractor::compute(MapReadView& view, const Eigen::Vector3d& tx,
                                                     const Eigen::Vector3d& rx) const {
  using Result = Expected<LinkFeatureSet>;
  if (!tx.allFinite()) return Result::failure("tx position " + formatPoint(tx) + " is not finite");
  if (!rx.allFinite()) return Result::failure("rx position " + formatPoint(rx) + " is not finite");
  if (!view.keys().addressable(tx)) {
    return Result::failure("tx position " + formatPoint(tx) + " is outside the addressable map");
  }
  if (!view.keys().addressable(rx)) {
    return Result::failure("rx position " + formatPoint(rx) + " is outside the addressable map");
  }
  LinkFeatureSet f;
  f.distance_m = (rx - tx).norm();
  if (f.distance_m < params_.min_link_distance_m) {
    std::ostringstream os;
    os << "tx and rx are " << f.distance_m << " m apart, less than features.min_link_distance_m = "
       << params_.min_link_distance_m << " m";
    return Result::failure(os.str());
  }
  if (f.distance_m > params_.max_link_distance_m) {
    std::ostringstream os;
    os << "link is " << f.distance_m << " m long, more than features.max_link_distance_m = "
       << params_.max_link_distance_m << " m";
    return Result::failure(os.str());
  }
  f.log10_distance = std::log10(f.distance_m);
  lineOfSight(view, tx, rx, f);
  reflection(view, tx, rx, f);
  diffraction(view, tx, rx, f);
  return f;
}

void LinkFeatureExtractor::lineOfSight(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                       LinkFeatureSet& f) const {
  const ClassTally t = view.tally(tx, rx, params_.end_clearance_m);
  f.n_free = t.of(VoxelClass::kFree);
  f.n_occupied = t.of(VoxelClass::kOccupied);
  f.n_maybe = t.of(VoxelClass::kMaybeOccupied);
  f.n_unknown = t.of(VoxelClass::kUnknown);
  f.free_length_m = t.lengthOf(VoxelClass::kFree);
  f.occupied_length_m = t.lengthOf(VoxelClass::kOccupied);
  f.maybe_length_m = t.lengthOf(VoxelClass::kMaybeOccupied);
  f.unknown_length_m = t.lengthOf(VoxelClass::kUnknown);
  f.not_free_length_m = f.occupied_length_m + f.maybe_length_m + f.unknown_length_m;
  f.strictly_visible = f.n_free == f.n_voxels();
  f.strictly_not_visible = f.n_occupied > 0;
}

std::optional<double> LinkFeatureExtractor::heightAboveFloor(MapReadView& view, const Eigen::Vector3d& p) const {
  // Straight down to the first obstacle: the top face of an occupied voxel,
  // or the floor surface inside it (surface planes: a relay 0.3 m above the
  // floor in the floor's voxel is 0.3 m high, not inside the floor).
  const Eigen::Vector3d down(0.0, 0.0, -1.0);
  const Eigen::Vector3d bottom = p + params_.floor_search_m * down;
  double depth = std::numeric_limits<double>::infinity();
  view.traverse(p, bottom, [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
    if (c != VoxelClass::kOccupied) {
      // A floor whose voxels came out free or maybe-occupied (LiDAR rays
      // grazing a floor cross its voxels far more often than they end in
      // them): its hits' upward-facing plane is still the floor.
      const SurfacePlane* s = view.surfaceOf(k);
      if (!s || !s->oriented || s->normal.z() < 0.7f) return true;
      depth = view.obstacleEntry(k, p, down, t0, t1);
      return !(depth < std::numeric_limits<double>::infinity());
    }
    if (view.surfaceOf(k) == nullptr) {
      // Solid voxel: its top face (p inside it: a negative depth, clamped below).
      depth = p.z() - (view.keys().centre(k).z() + 0.5 * view.resolution());
      return false;
    }
    depth = view.obstacleEntry(k, p, down, t0, t1);  // +inf: the segment stays in air here
    return !(depth < std::numeric_limits<double>::infinity());
  });
  if (!(depth < std::numeric_limits<double>::infinity())) return std::nullopt;
  return std::max(depth, params_.min_antenna_height_m);
}

void LinkFeatureExtractor::reflection(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                      LinkFeatureSet& f) const {
  const std::optional<double> tx_height = heightAboveFloor(view, tx), rx_height = heightAboveFloor(view, rx);
  f.tx_height_m = tx_height.value_or(params_.default_antenna_height_m);
  f.rx_height_m = rx_height.value_or(params_.default_antenna_height_m);
  f.tx_floor_found = tx_height.has_value();
  f.rx_floor_found = rx_height.has_value();
  const double horizontal = (rx - tx).head<2>().norm();
  f.reflection_loss_db =
      twoRayReflection_db(horizontal, f.tx_height_m, f.rx_height_m, wavelength_m_, params_.reflection_floor_db);
}

void LinkFeatureExtractor::diffraction(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                       LinkFeatureSet& f) const {
  const double d = f.distance_m;
  const Eigen::Vector3d u = (rx - tx) / d;
  // Perpendiculars: horizontal (u x z; x for a vertical link) and vertical.
  Eigen::Vector3d side = u.cross(Eigen::Vector3d::UnitZ());
  if (side.norm() < 1e-6) side = u.cross(Eigen::Vector3d::UnitX());
  side.normalize();
  const Eigen::Vector3d up = side.cross(u).normalized();
  const Eigen::Vector3d dirs[4] = {side, -side, up, -up};

  f.fresnel_radius_m = fresnelRadius_m(0.5 * d, 0.5 * d, wavelength_m_);
  const double step = params_.sweep_step_voxels * view.resolution();
  const int n = std::max(1, static_cast<int>(std::ceil(d / step)));
  double best_v = -kInf;
  double best_t = 0.5 * d;
  for (int i = 0; i < n; ++i) {
    const double t = (i + 0.5) * d / n;
    const double d1 = t;
    const double d2 = d - t;
    const Eigen::Vector3d p = tx + t * u;
    double h;  // obstacle height relative to the line of sight
    if (view.insideObstacle(p)) {
      // The line of sight runs through an obstacle: h = distance to its nearest free edge.
      h = params_.max_edge_search_m;
      for (const Eigen::Vector3d& dir : dirs) {
        view.traverse(p, p + params_.max_edge_search_m * dir,
                      [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
                        const double air = c == VoxelClass::kOccupied ? view.airEntry(k, p, dir, t0, t1) : t0;
                        if (!(air < kInf)) return true;
                        h = std::min(h, air);
                        return false;
                      });
      }
    } else {
      // Clear here: h = -(distance to the nearest obstacle in the Fresnel zone).
      const double radius = params_.fresnel_search_factor * fresnelRadius_m(d1, d2, wavelength_m_);
      double clearance = radius;
      for (const Eigen::Vector3d& dir : dirs) {
        view.traverse(p, p + radius * dir, [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
          if (c != VoxelClass::kOccupied) return true;
          const double hit = view.obstacleEntry(k, p, dir, t0, t1);
          if (!(hit < kInf)) return true;
          clearance = std::min(clearance, hit);
          return false;
        });
      }
      h = -clearance;
    }
    const double v = fresnelV(h, d1, d2, wavelength_m_);
    if (v > best_v) {
      best_v = v;
      best_t = t;
    }
  }
  f.max_v = best_v;
  f.max_v_distance_m = best_t;
  f.diffraction_loss_db = knifeEdgeLoss_db(best_v);
}

}  // namespace propeml
