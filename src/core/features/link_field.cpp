#include "propeml/features/link_field.h"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "propeml/features/radio.h"
#include "propeml/io/io.h"

namespace propeml {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;
constexpr double kCos45 = 0.70710678118654752;
/// The stored search ways (LinkField::Search): the 8 horizontal ones by
/// angle (0, 45, ..., 315 degrees), then +z, -z, as (axis, sign).
constexpr int kWayAxis[10] = {0, 2, 1, 3, 0, 2, 1, 3, 4, 4};
constexpr double kWaySign[10] = {1, 1, 1, -1, -1, -1, -1, 1, 1, -1};
constexpr std::uint16_t kFar = 32000;  // Search::d of "nothing within the search radius"

double signedDistance(const SurfacePlane& s, const Eigen::Vector3d& centre, const Eigen::Vector3d& p) {
  return s.normal.cast<double>().dot(p - centre) - double(s.offset_m);
}

/// MapReadView::obstacleEntry with a stored plane: the first t of [t0, t1]
/// at which from + t dir is inside the obstacle of a voxel (centre
/// `centre`), +inf if it stays in air.
double planeObstacleEntry(const SurfacePlane& s, const Eigen::Vector3d& centre, const Eigen::Vector3d& from,
                          const Eigen::Vector3d& dir, double t0, double t1) {
  const double s0 = signedDistance(s, centre, from + t0 * dir), s1 = signedDistance(s, centre, from + t1 * dir);
  auto crossing = [&] { return s0 == s1 ? t0 : t0 + (t1 - t0) * s0 / (s0 - s1); };
  if (s.oriented) {
    if (s0 < 0.0) return t0;
    return s1 < 0.0 ? crossing() : kInf;
  }
  return (s0 <= 0.0) != (s1 <= 0.0) || s0 == 0.0 ? crossing() : kInf;
}

/// MapReadView::airEntry with a stored plane: the first t of [t0, t1] in air, +inf none.
double planeAirEntry(const SurfacePlane& s, const Eigen::Vector3d& centre, const Eigen::Vector3d& from,
                     const Eigen::Vector3d& dir, double t0, double t1) {
  if (!s.oriented) return t0;
  const double s0 = signedDistance(s, centre, from + t0 * dir);
  if (s0 >= 0.0) return t0;
  const double s1 = signedDistance(s, centre, from + t1 * dir);
  return s1 > 0.0 ? t0 + (t1 - t0) * s0 / (s0 - s1) : kInf;
}

/// v of a Fresnel sample at t from the radio, d2 before the cell: an
/// obstacle height h >= 0 (inside), or a clearance -h searched up to
/// `factor` Fresnel radii (as the extractor's sweep).
double sampleV(double h, double t, double d2, double wavelength, double factor) {
  const double r = fresnelRadius_m(t, d2, wavelength);
  if (!(r > 0.0)) return -std::sqrt(2.0) * factor;
  if (h >= 0.0) return std::sqrt(2.0) * h / r;
  return -std::sqrt(2.0) * std::min(-h, factor * r) / r;
}

}  // namespace

namespace {

/// The search axes' unit vectors (+ way), by axis (LinkField::Search): x, y, x+y, x-y, z.
const double kS2 = std::sqrt(0.5);
const Eigen::Vector3d kSearchAxes[5] = {{1, 0, 0}, {0, 1, 0}, {kS2, kS2, 0}, {kS2, -kS2, 0}, {0, 0, 1}};

/// Extends the key box [lo, hi] over the cells and the radios; or the error
/// of the first that is not finite or not addressable.
Expected<void> extendKeyBox(const KeyCoder& keys, const std::vector<Eigen::Vector3d>& cells,
                            const std::vector<Eigen::Vector3d>& radios, int lo[3], int hi[3]) {
  auto extend = [&](const Eigen::Vector3d& p, const char* what, std::size_t i) -> Expected<void> {
    if (!p.allFinite() || !keys.addressable(p)) {
      return Expected<void>::failure(std::string("link field: ") + what + " " + std::to_string(i) + " " +
                                     formatPoint(p) +
                                     (p.allFinite() ? " is outside the addressable map" : " is not finite"));
    }
    const octomap::OcTreeKey k = *keys.keyOf(p);
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], int(k[a]));
      hi[a] = std::max(hi[a], int(k[a]));
    }
    return Expected<void>::success();
  };
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (Expected<void> ok = extend(cells[i], "cell", i); !ok) return ok;
  }
  for (std::size_t i = 0; i < radios.size(); ++i) {
    if (Expected<void> ok = extend(radios[i], "radio", i); !ok) return ok;
  }
  return Expected<void>::success();
}

}  // namespace

/// build()'s reading of the map into a field whose box is set: each voxel's
/// class, surface plane and insideness, then the Fresnel search distances.
struct LinkField::Builder {
  LinkField& f;
  MapReadView& view;
  const KeyCoder& keys;
  int margin;  // a row leaving the box is walked on this many voxels
  double max_edge_search_m;
  const CancelToken* cancel = nullptr;  // polled once per row of voxels

  struct Voxel {
    VoxelClass cls;
    const SurfacePlane* plane;
  };
  struct HitAir {
    double hit, air;  // from the centre along the direction [m]
  };
  /// One search direction: its step in voxels, unit vector, centre-to-centre length.
  struct Way {
    std::array<int, 3> e;
    Eigen::Vector3d u;
    double len;
  };

  octomap::OcTreeKey keyAt(int x, int y, int z) const {
    return octomap::OcTreeKey(static_cast<octomap::key_type>(f.lo_[0] + x),
                              static_cast<octomap::key_type>(f.lo_[1] + y),
                              static_cast<octomap::key_type>(f.lo_[2] + z));
  }
  Eigen::Vector3d centreAt(int x, int y, int z) const { return keys.centre(keyAt(x, y, z)); }

  /// The class and plane of voxel (x, y, z): the field's inside the box, the view's outside.
  Voxel voxelAt(int x, int y, int z) const {
    if (x >= 0 && y >= 0 && z >= 0 && x < f.nx_ && y < f.ny_ && z < f.nz_) {
      const std::size_t i = f.index(x, y, z);
      const std::int32_t p = f.plane_of_[i];
      return {static_cast<VoxelClass>(f.cls_[i] & kClassMask), p >= 0 ? &f.planes_[std::size_t(p)] : nullptr};
    }
    const octomap::OcTreeKey k = keyAt(x, y, z);
    const VoxelClass c = view.classAt(k);
    return {c, c == VoxelClass::kOccupied ? view.surfaceOf(k) : nullptr};
  }

  /// Classes, surface planes, insideness of each voxel's centre; false:
  /// cancelled (the field is then incomplete).
  bool readVoxels() {
    const std::size_t n = std::size_t(f.nx_) * std::size_t(f.ny_) * std::size_t(f.nz_);
    f.cls_.assign(n, 0);
    f.plane_of_.assign(n, -1);
    for (int z = 0; z < f.nz_; ++z) {
      for (int y = 0; y < f.ny_; ++y) {
        if (isCancelled(cancel)) return false;
        for (int x = 0; x < f.nx_; ++x) {
          const octomap::OcTreeKey k = keyAt(x, y, z);
          const VoxelClass c = view.classAt(k);
          std::uint8_t b = static_cast<std::uint8_t>(c);
          const SurfacePlane* s = nullptr;
          if (c == VoxelClass::kOccupied || c == VoxelClass::kMaybeOccupied) s = view.surfaceOf(k);
          const std::size_t i = f.index(x, y, z);
          if (s) {
            f.plane_of_[i] = std::int32_t(f.planes_.size());
            f.planes_.push_back(*s);
            b |= kPlane;
          }
          // MapReadView::insideObstacle at the centre: no plane, or the solid side of an oriented one
          if (c == VoxelClass::kOccupied && (!s || (s->oriented && -double(s->offset_m) < 0.0))) b |= kInside;
          f.cls_[i] = b;
        }
      }
    }
    return true;
  }

  /// The Fresnel search distances: for each voxel and direction, from its
  /// centre along the direction, the first obstacle (a clear centre) or the
  /// first air (a centre inside an obstacle), as the extractor's traversal
  /// finds them but along the row of voxel centres. A recurrence along each
  /// row (the voxel ahead first); rows leaving the box are walked on for
  /// `margin` voxels through the view. False: cancelled.
  bool searchDistances() {
    Search far_search;
    std::fill(std::begin(far_search.d), std::end(far_search.d), kFar);
    f.search_.assign(f.cls_.size(), far_search);
    const std::array<std::array<int, 3>, 10> dirs = {{{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {1, 1, 0},
                                                      {-1, -1, 0}, {1, -1, 0}, {-1, 1, 0}, {0, 0, 1}, {0, 0, -1}}};
    std::vector<HitAir> plane_cur(std::size_t(f.nx_) * std::size_t(f.ny_)), plane_prev(plane_cur.size());
    for (std::size_t di = 0; di < dirs.size(); ++di) {
      const std::array<int, 3>& e = dirs[di];
      const Way w{e, Eigen::Vector3d(e[0], e[1], e[2]).normalized(),
                  f.resolution_ * Eigen::Vector3d(e[0], e[1], e[2]).norm()};
      if (!searchDirection(w, di, plane_cur, plane_prev)) return false;
    }
    return true;
  }

  /// The search distances along direction di, row by row (the voxel ahead
  /// first); plane_cur / plane_prev: the z plane being done and the one before.
  /// False: cancelled.
  bool searchDirection(const Way& w, std::size_t di, std::vector<HitAir>& plane_cur, std::vector<HitAir>& plane_prev) {
    const std::array<int, 3>& e = w.e;
    auto order = [](int count, int step, int i) { return step > 0 ? count - 1 - i : i; };  // the voxel ahead first
    for (int zi = 0; zi < f.nz_; ++zi) {
      const int z = order(f.nz_, e[2], zi);
      for (int yi = 0; yi < f.ny_; ++yi) {
        if (isCancelled(cancel)) return false;
        const int y = order(f.ny_, e[1], yi);
        for (int xi = 0; xi < f.nx_; ++xi) {
          const int x = order(f.nx_, e[0], xi);
          const std::size_t i = f.index(x, y, z);
          const std::uint8_t b = f.cls_[i];
          const HitAir r = fromVoxel(w, x, y, z, e[2] != 0 ? plane_prev : plane_cur);
          plane_cur[std::size_t(x) + std::size_t(f.nx_) * std::size_t(y)] = r;
          const double value = (b & kInside) ? std::min(r.air, max_edge_search_m) : r.hit;
          const auto units = static_cast<std::uint16_t>(std::min(double(kFar), std::round(value / f.unit_m_)));
          f.search_[i].d[di] = units;
        }
      }
      std::swap(plane_cur, plane_prev);
    }
    return true;
  }

  /// The first obstacle and air from the centre of (x, y, z) along w, from
  /// the voxel ahead's (in `ahead_plane`, of its z plane) or, if that one
  /// leaves the box, by a walk through the view.
  HitAir fromVoxel(const Way& w, int x, int y, int z, const std::vector<HitAir>& ahead_plane) const {
    const std::array<int, 3>& e = w.e;
    const std::size_t i = f.index(x, y, z);
    const std::uint8_t b = f.cls_[i];
    const int xn = x + e[0], yn = y + e[1], zn = z + e[2];
    const bool next_in = xn >= 0 && yn >= 0 && zn >= 0 && xn < f.nx_ && yn < f.ny_ && zn < f.nz_;
    if (!next_in) return walk(w, x, y, z);
    HitAir r;
    const VoxelClass c = static_cast<VoxelClass>(b & kClassMask);
    HitAir own_half{kInf, 0.0};
    if (b & kPlane) {
      own_half = secondHalf(w, {c, &f.planes_[std::size_t(f.plane_of_[i])]}, centreAt(x, y, z));
    } else if (c == VoxelClass::kOccupied) {
      own_half = {0.0, kInf};
    }
    const HitAir& ahead = ahead_plane[std::size_t(xn) + std::size_t(f.nx_) * std::size_t(yn)];
    const std::uint8_t nb = f.cls_[f.index(xn, yn, zn)];
    if (!(own_half.hit < kInf) && !(nb & kPlane) && (nb & kClassMask) != std::uint8_t(VoxelClass::kOccupied)) {
      // the common case: a free (or maybe, or unknown) voxel ahead, no plane
      r.hit = w.len + ahead.hit;
      r.air = own_half.air < kInf ? own_half.air : 0.5 * w.len;
    } else {
      const Voxel next{static_cast<VoxelClass>(nb & kClassMask),
                       (nb & kPlane) ? &f.planes_[std::size_t(f.plane_of_[f.index(xn, yn, zn)])] : nullptr};
      r = combine(w, own_half, next, centreAt(xn, yn, zn), ahead);
    }
    return r;
  }

  // the halves of voxel (x, y, z) along u: entry face -> centre, centre -> exit face
  HitAir firstHalf(const Way& w, const Voxel& v, const Eigen::Vector3d& c) const {
    if (v.cls != VoxelClass::kOccupied) return {kInf, 0.0};
    if (!v.plane) return {0.0, kInf};
    const Eigen::Vector3d from = c - 0.5 * w.len * w.u;
    return {planeObstacleEntry(*v.plane, c, from, w.u, 0.0, 0.5 * w.len),
            planeAirEntry(*v.plane, c, from, w.u, 0.0, 0.5 * w.len)};
  }
  HitAir secondHalf(const Way& w, const Voxel& v, const Eigen::Vector3d& c) const {
    if (v.cls != VoxelClass::kOccupied) return {kInf, 0.0};
    if (!v.plane) return {0.0, kInf};
    return {planeObstacleEntry(*v.plane, c, c, w.u, 0.0, 0.5 * w.len),
            planeAirEntry(*v.plane, c, c, w.u, 0.0, 0.5 * w.len)};
  }

  /// From the centre of (x, y, z) on, the voxel ahead known: own second half, else the next voxel.
  HitAir combine(const Way& w, const HitAir& own, const Voxel& next, const Eigen::Vector3d& next_c,
                 const HitAir& ahead) const {
    HitAir r = own;
    const HitAir first = firstHalf(w, next, next_c);
    if (!(r.hit < kInf)) r.hit = first.hit < kInf ? 0.5 * w.len + first.hit : w.len + ahead.hit;
    if (!(r.air < kInf)) r.air = first.air < kInf ? 0.5 * w.len + first.air : w.len + ahead.air;
    return r;
  }

  /// A row leaving the box: walk it through the view.
  HitAir walk(const Way& w, int x, int y, int z) const {
    const std::array<int, 3>& e = w.e;
    HitAir r{kInf, kInf};
    for (int j = 0; j <= margin && !(r.hit < kInf && r.air < kInf); ++j) {
      const int xj = x + j * e[0], yj = y + j * e[1], zj = z + j * e[2];
      const Voxel v = voxelAt(xj, yj, zj);
      const Eigen::Vector3d c = centreAt(xj, yj, zj);
      const double base = (double(j) - 0.5) * w.len;
      if (j > 0) {
        const HitAir first = firstHalf(w, v, c);
        if (!(r.hit < kInf) && first.hit < kInf) r.hit = base + first.hit;
        if (!(r.air < kInf) && first.air < kInf) r.air = base + first.air;
      }
      const HitAir second = secondHalf(w, v, c);
      if (!(r.hit < kInf) && second.hit < kInf) r.hit = base + 0.5 * w.len + second.hit;
      if (!(r.air < kInf) && second.air < kInf) r.air = base + 0.5 * w.len + second.air;
    }
    return r;
  }
};

Expected<LinkField> LinkField::build(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                     const std::vector<Eigen::Vector3d>& cells,
                                     const std::vector<Eigen::Vector3d>& radios, const LinkFieldParams& params,
                                     const CancelToken* cancel) {
  using Result = Expected<LinkField>;
  if (isCancelled(cancel)) return Result::failure(kCancelledError);
  if (params.max_voxels < 1) return Result::failure("link field: max_voxels must be >= 1");
  if (params.exact_radius_voxels < 0 || params.exact_radius_voxels > 64) {
    return Result::failure("link field: exact_radius_voxels must be in [0, 64], got " +
                           std::to_string(params.exact_radius_voxels));
  }
  const KeyCoder& keys = map.keys();
  int lo[3] = {INT_MAX, INT_MAX, INT_MAX}, hi[3] = {INT_MIN, INT_MIN, INT_MIN};
  if (const Expected<void> ok = extendKeyBox(keys, cells, radios, lo, hi); !ok) return Result::failure(ok.error());
  LinkField f(extractor);
  f.params_ = params;
  f.resolution_ = map.resolution();
  f.cells_ = cells;
  f.radios_ = radios;
  if (cells.empty() || radios.empty()) return Result(std::move(f));
  const double res = map.resolution();
  const double voxels = double(hi[0] - lo[0] + 1) * double(hi[1] - lo[1] + 1) * double(hi[2] - lo[2] + 1);
  if (voxels > double(params.max_voxels)) {
    std::ostringstream os;
    os << "link field: the box of the cells and radios has " << voxels << " voxels, more than max_voxels = "
       << params.max_voxels;
    return Result::failure(os.str());
  }
  for (int a = 0; a < 3; ++a) f.lo_[a] = lo[a];
  f.nx_ = hi[0] - lo[0] + 1;
  f.ny_ = hi[1] - lo[1] + 1;
  f.nz_ = hi[2] - lo[2] + 1;
  const FeatureParams& fp = extractor.params();
  const double wavelength = fp.wavelength_m();
  // the farthest a search reaches: the edge search, or the widest Fresnel zone of a link across the box
  const double diagonal = res * std::sqrt(double(f.nx_) * f.nx_ + double(f.ny_) * f.ny_ + double(f.nz_) * f.nz_);
  const double reach = std::max(fp.max_edge_search_m, fp.fresnel_search_factor * 0.5 * std::sqrt(wavelength * diagonal));
  f.unit_m_ = reach / double(kFar);
  const int margin = int(std::ceil(reach / res)) + 1;

  MapReadView view = map.read();
  Builder builder{f, view, keys, margin, fp.max_edge_search_m, cancel};
  if (!builder.readVoxels()) return Result::failure(kCancelledError);
  f.cell_floor_.resize(cells.size());
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (i % 1024 == 0 && isCancelled(cancel)) return Result::failure(kCancelledError);
    f.cell_floor_[i] = extractor.floorHeight(view, cells[i]);
  }
  f.radio_floor_.resize(radios.size());
  for (std::size_t i = 0; i < radios.size(); ++i) f.radio_floor_[i] = extractor.floorHeight(view, radios[i]);
  if (!builder.searchDistances()) return Result::failure(kCancelledError);
  return Result(std::move(f));
}

/// compute()'s features of one link from the field: one traversal from the
/// radio to the cell, with the line-of-sight tally (MapReadView::tally's
/// rules, the same voxels and lengths) and a Fresnel sample per voxel.
struct LinkField::LinkWalk {
  const LinkField& lf;
  MapReadView& view;
  const KeyCoder& keys;
  const FeatureParams& fp;
  const Eigen::Vector3d& R;  // the radio
  const Eigen::Vector3d& P;  // the cell
  const double d, res, wavelength, factor;
  const Eigen::Vector3d u;  // the unit vector from R to P
  // the Fresnel search's interpolation between the stored horizontal ways
  int sector = 0;
  double cos_a = 0.0, sin_a = 0.0;
  // the extractor's samples: t_j = (j + 1/2) d / n, j < n
  int n_samples = 0;
  double spacing = 0.0, inv_d = 0.0, f2 = 0.0;
  // the worst sample so far (the largest key: h^2 / r^2 inside, -h^2 / r^2 clear)
  double best_key = -kInf, best_t = 0.0, best_h = 0.0;
  // the extractor's search directions from a sample (diffraction()'s)
  Eigen::Vector3d side_dir, up_dir;
  // the line-of-sight tally, a run of voxels of one class at a time
  ClassTallyRuns tally;

  LinkWalk(const LinkField& field, MapReadView& v, const KeyCoder& k, const Eigen::Vector3d& radio,
           const Eigen::Vector3d& cell, double distance)
      : lf(field), view(v), keys(k), fp(field.extractor_.params()), R(radio), P(cell), d(distance),
        res(field.resolution_), wavelength(fp.wavelength_m()), factor(fp.fresnel_search_factor),
        u((cell - radio) / distance) {
    // The Fresnel search of this link: along its horizontal perpendicular
    // (-u.y, u.x) both ways, from the two stored horizontal ways around
    // each (45 degrees apart): 1 / distance is a*cos + b*sin of the angle
    // for a plane, so that interpolation is exact for a planar wall; and
    // along +-z (the vertical perpendicular of a level link).
    double theta = std::atan2(u.x(), -u.y());  // of the perpendicular's + way
    if (theta < 0.0) theta += 2.0 * kPi;
    sector = std::min(7, int(theta / (0.25 * kPi)));
    const double alpha = theta - sector * 0.25 * kPi;
    cos_a = std::cos(alpha);
    sin_a = std::sin(alpha);
    n_samples = std::max(1, int(std::ceil(d / (fp.sweep_step_voxels * res))));
    spacing = d / n_samples;
    inv_d = 1.0 / d;
    f2 = factor * factor;
    best_t = 0.5 * d;
    Eigen::Vector3d sd = u.cross(Eigen::Vector3d::UnitZ());
    if (sd.norm() < 1e-6) sd = u.cross(Eigen::Vector3d::UnitX());
    side_dir = Eigen::Vector3d(sd.normalized());
    up_dir = side_dir.cross(u).normalized();
  }

  /// Walks the link and fills f (all but the distance) from the tally, the
  /// antennas' floors (radio `radio`, cell `cell`) and the worst sample.
  void run(std::size_t radio, std::size_t cell, LinkFeatureSet& f) {
    view.traverse(R, P, [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
      return visit(k, c, t0, t1);
    });
    LinkFeatureExtractor::setLineOfSight(tally.finish(), f);
    // two-ray: exact (the antennas' floor heights were searched in build())
    const std::optional<double>& tx_h = lf.radio_floor_[radio];
    const std::optional<double>& rx_h = lf.cell_floor_[cell];
    f.tx_height_m = tx_h.value_or(fp.default_antenna_height_m);
    f.rx_height_m = rx_h.value_or(fp.default_antenna_height_m);
    f.tx_floor_found = tx_h.has_value();
    f.rx_floor_found = rx_h.has_value();
    f.reflection_loss_db = twoRayReflection_db((P - R).head<2>().norm(), f.tx_height_m, f.rx_height_m, wavelength,
                                               fp.reflection_floor_db);
    // knife edge: the worst sample
    f.max_v = best_key > -kInf ? sampleV(best_h, best_t, d - best_t, wavelength, factor) : -std::sqrt(2.0) * factor;
    f.max_v_distance_m = best_t;
    f.diffraction_loss_db = knifeEdgeLoss_db(f.max_v);
    f.fresnel_radius_m = fresnelRadius_m(0.5 * d, 0.5 * d, wavelength);
  }

  /// One voxel of the traversal ([t0, t1] of the line): into the tally, and
  /// the extractor's samples in it.
  bool visit(const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
    const bool surface = !lf.planes_.empty() && (c == VoxelClass::kOccupied || c == VoxelClass::kMaybeOccupied);
    if (surface && view.obstacleEntry(k, R, u, t0, t1) == kInf) {
      c = VoxelClass::kFree;
    } else if (c == VoxelClass::kUnknown && (t1 <= fp.end_clearance_m || t0 >= d - fp.end_clearance_m)) {
      c = VoxelClass::kFree;
    }
    tally.add(c, t0, t1);
    // the extractor's samples in this voxel's part of the line
    const int j0 = std::max(0, int(std::ceil(t0 / spacing - 0.5)));
    if (j0 >= n_samples || (double(j0) + 0.5) * spacing > t1) return true;
    const int x = int(k[0]) - lf.lo_[0], y = int(k[1]) - lf.lo_[1], z = int(k[2]) - lf.lo_[2];
    if (x < 0 || y < 0 || z < 0 || x >= lf.nx_ || y >= lf.ny_ || z >= lf.nz_) return true;  // cannot happen: the box holds the line
    const std::size_t vi = lf.index(x, y, z);
    const Eigen::Vector3d centre = keys.centre(k);
    for (int j = j0; j < n_samples && (double(j) + 0.5) * spacing <= t1; ++j) sample(j, vi, centre);
    return true;
  }

  /// Sample j, in voxel vi (centre `centre`): its obstruction h, kept if it is the worst so far.
  void sample(int j, std::size_t vi, const Eigen::Vector3d& centre) {
    const std::uint8_t byte = lf.cls_[vi];
    const Search& se = lf.search_[vi];
    const double t = (double(j) + 0.5) * spacing;
    const Eigen::Vector3d p = R + t * u;
    const Eigen::Vector3d off = p - centre;  // the sample's offset from the voxel centre
    bool inside = (byte & kInside) != 0;
    if (byte & kPlane) {
      const SurfacePlane& s = lf.planes_[std::size_t(lf.plane_of_[vi])];
      inside = (byte & kClassMask) == std::uint8_t(VoxelClass::kOccupied) && s.oriented &&
               signedDistance(s, Eigen::Vector3d::Zero(), off) < 0.0;
    }
    const double r2 = wavelength * t * (d - t) * inv_d;
    double h;
    if (!inside && !(byte & kInside)) {
      // a clear sample: v <= 0, none once an inside one is the worst;
      // nor if even its nearest stored distance (less the offset and
      // the interpolation's 1 / cos 22.5 at most) is too far to be
      if (best_key >= 0.0) return;
      std::uint16_t nearest = std::min(se.d[8], se.d[9]);
      for (int w = 0; w < 8; ++w) nearest = std::min(nearest, se.d[w]);
      const double lower = std::max(0.0, (double(nearest) * lf.unit_m_ - off.norm()) * 0.92);
      if (!(-std::min(lower * lower / r2, f2) > best_key)) return;
      h = std::min(along(se, off, 0), along(se, off, 4));
      h = std::min(h, inside ? fp.max_edge_search_m : 1e3);
    } else if (inside) {
      // inside an obstacle, unless even the deepest obstruction here
      // could not be the worst: a solid voxel (no plane) from the stored
      // distances; a surface voxel (a LiDAR shell, whose edge often lies
      // between the stored ways) by the extractor's own search
      const double cap = fp.max_edge_search_m;
      if (!(cap * cap / r2 > best_key)) return;
      const double h_out = best_key > 0.0 ? std::sqrt(best_key * r2) * (1.0 - 1e-9) : 0.0;
      if (!(byte & kPlane) && (byte & kInside)) {
        h = std::min(std::min(along(se, off, 0), along(se, off, 4)), cap);
      } else {
        h = exactSearch(p, true, 0.0, h_out);
      }
      if (h < h_out) return;
    } else {
      // a surface voxel whose centre is inside but the sample is not: the extractor's own search
      h = exactSearch(p, false, std::sqrt(r2) * factor, 0.0);
    }
    const double key = inside ? h * h / r2 : -std::min(h * h / r2, f2);
    if (key > best_key) {
      best_key = key;
      best_t = t;
      best_h = inside ? h : -h;
    }
  }

  /// The distance from a sample (offset `off` from its voxel's centre) along
  /// stored way w: the centre's, less the offset along it.
  double way(const Search& se, const Eigen::Vector3d& off, int w) const {
    const int axis = kWayAxis[w];
    const double sign = kWaySign[w];
    const std::uint16_t e = se.d[2 * axis + (sign < 0.0 ? 1 : 0)];
    if (e >= kFar) return kInf;
    return std::max(0.0, double(e) * lf.unit_m_ - sign * kSearchAxes[axis].dot(off));
  }

  /// The horizontal perpendicular's way nearest after stored way w.
  double between(const Search& se, const Eigen::Vector3d& off, int w) const {
    const double d1 = way(se, off, w), d2 = way(se, off, (w + 1) % 8);
    if (!(d1 > 1e-9) || !(d2 > 1e-9)) return 0.0;
    const double i1 = d1 < kInf ? 1.0 / d1 : 0.0, i2 = d2 < kInf ? 1.0 / d2 : 0.0;
    const double b_coef = (i2 - i1 * kCos45) / kCos45;
    const double inv = i1 * cos_a + b_coef * sin_a;
    return inv > 1e-9 ? 1.0 / inv : kInf;
  }

  /// which = 0: along the horizontal perpendicular, 4: the vertical (both ways).
  double along(const Search& se, const Eigen::Vector3d& off, int which) const {
    if (which == 4) return std::min(way(se, off, 8), way(se, off, 9));
    return std::min(between(se, off, sector), between(se, off, (sector + 4) % 8));
  }

  /// The extractor's search from sample p: the nearest free edge (`in`:
  /// inside an obstacle) or obstacle (clear, within `radius`); an inside
  /// sample's search stops once its h is below h_out (it cannot be the worst then).
  double exactSearch(const Eigen::Vector3d& p, bool in, double radius, double h_out) {
    double h = in ? fp.max_edge_search_m : radius;
    for (const Eigen::Vector3d& dir : {side_dir, Eigen::Vector3d(-side_dir), up_dir, Eigen::Vector3d(-up_dir)}) {
      if (in && h < h_out) break;
      view.traverse(p, p + h * dir, [&](const octomap::OcTreeKey& key, VoxelClass c, double a0, double a1) {
        if (a0 >= h) return false;
        if (in) {
          const double air = c == VoxelClass::kOccupied ? view.airEntry(key, p, dir, a0, a1) : a0;
          if (!(air < kInf)) return true;
          h = std::min(h, air);
          return false;
        }
        if (c != VoxelClass::kOccupied) return true;
        const double hit = view.obstacleEntry(key, p, dir, a0, a1);
        if (!(hit < kInf)) return true;
        h = std::min(h, hit);
        return false;
      });
    }
    return h;
  }

};

bool LinkField::compute(const OccupancyMap& map, std::size_t radio, std::vector<LinkFeatureSet>& out,
                        std::vector<unsigned char>& ok, const CancelToken* cancel) const {
  if (radio >= radios_.size()) throw std::out_of_range("LinkField::compute: no radio " + std::to_string(radio));
  out.assign(cells_.size(), LinkFeatureSet());
  ok.assign(cells_.size(), 0);
  if (cells_.empty()) return !isCancelled(cancel);
  const FeatureParams& fp = extractor_.params();
  const Eigen::Vector3d& R = radios_[radio];
  const KeyCoder keys(resolution_);
  const octomap::OcTreeKey rk = *keys.keyOf(R);

  // Chunks of cells, each under a fresh read view, so that a scan
  // integration waits for one chunk (a few ms) at most.
  constexpr std::size_t kChunk = 512;
  for (std::size_t begin = 0; begin < cells_.size(); begin += kChunk) {
    const std::size_t end = std::min(cells_.size(), begin + kChunk);
    if (isCancelled(cancel)) return false;
    MapReadView view = map.read();
    LinkFeatureExtractor::BatchCache cache;
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d& P = cells_[i];
      const double d = (P - R).norm();
      if (d < fp.min_link_distance_m || d > fp.max_link_distance_m) continue;  // the extractor refuses these
      const octomap::OcTreeKey ck = *keys.keyOf(P);
      int cheb = 0;
      for (int j = 0; j < 3; ++j) cheb = std::max(cheb, std::abs(int(ck[j]) - int(rk[j])));
      if (cheb <= params_.exact_radius_voxels) {
        Expected<LinkFeatureSet> e = extractor_.compute(view, R, P, cache);
        ok[i] = e ? 1 : 0;
        if (e) out[i] = std::move(e.value());
        continue;
      }
      LinkFeatureSet& f = out[i];
      f.distance_m = d;
      f.log10_distance = std::log10(d);
      LinkWalk(*this, view, keys, R, P, d).run(radio, i, f);
      ok[i] = 1;
    }
  }
  return true;
}

}  // namespace propeml
