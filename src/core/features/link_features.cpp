#include "propeml/features/link_features.h"

#include "propeml/common/param_table.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <sstream>
#include <thread>

#include "propeml/features/radio.h"
#include "propeml/io/io.h"

namespace propeml {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Whether a traversal from one sweep sample p along a direction, up to a
/// distance s <= s_max, may meet an occupied voxel: false only if no voxel of
/// the key box around the segment p -> p + s dir is occupied, the box widened
/// on every axis by margin_m plus the float rounding of far coordinates
/// (1e-6 of the largest coordinate the segment reaches), so that it holds
/// every voxel the traversal (float ends, a little off the double segment)
/// visits. The sample's own part of the box is computed once for its four
/// directions. A box of more than 12 voxels, or one not addressable: true
/// (the caller traverses; a diagonal segment's box costs more than it saves).
class SampleBox {
 public:
  SampleBox(const KeyCoder& keys, const Eigen::Vector3d& p, double s_max, double margin_m)
      : p_(p), inv_(keys.inverseResolution()), m_(margin_m + 1e-6 * (p.cwiseAbs().maxCoeff() + s_max)) {
    for (int i = 0; i < 3; ++i) {
      const double lo = inv_ * (p[i] - m_), hi = inv_ * (p[i] + m_);
      ok_ = ok_ && lo >= -kKeyCentre && hi < kKeyCentre;
      lo_[i] = ok_ ? floorToInt(lo) : 0;
      hi_[i] = ok_ ? floorToInt(hi) : 0;
    }
  }

  bool mayMeetOccupied(MapReadView& view, const Eigen::Vector3d& dir, double s) const {
    if (!ok_) return true;
    int lo[3], hi[3];
    long volume = 1;
    for (int i = 0; i < 3; ++i) {
      const double e = p_[i] + s * dir[i];  // the segment's end, as p + s dir gives it
      lo[i] = lo_[i];
      hi[i] = hi_[i];
      if (e > p_[i]) {
        const double x = inv_ * (e + m_);
        if (!(x < kKeyCentre)) return true;
        hi[i] = floorToInt(x);
      } else if (e < p_[i]) {
        const double x = inv_ * (e - m_);
        if (!(x >= -kKeyCentre)) return true;
        lo[i] = floorToInt(x);
      }
      volume *= long(hi[i]) - lo[i] + 1;
    }
    if (volume > 12) return true;
    octomap::OcTreeKey k;
    for (int x = lo[0]; x <= hi[0]; ++x) {
      k[0] = static_cast<octomap::key_type>(x + kKeyCentre);
      for (int y = lo[1]; y <= hi[1]; ++y) {
        k[1] = static_cast<octomap::key_type>(y + kKeyCentre);
        for (int z = lo[2]; z <= hi[2]; ++z) {
          k[2] = static_cast<octomap::key_type>(z + kKeyCentre);
          if (view.classAt(k) == VoxelClass::kOccupied) return true;
        }
      }
    }
    return false;
  }

 private:
  Eigen::Vector3d p_;
  double inv_;
  double m_;
  bool ok_ = true;
  int lo_[3], hi_[3];  ///< the sample's own box, in keys - kKeyCentre
};

/// The sweep's search from a sample p inside an obstacle: the distance to
/// the nearest air along the directions, at most max_edge_m; stops (with a
/// value below h_out) once it is below h_out. `farthest`: raised to the far
/// end (along its direction) of every voxel whose class the search used.
double edgeDistance(MapReadView& view, const Eigen::Vector3d& p, const std::array<Eigen::Vector3d, 4>& dirs,
                    double max_edge_m, double h_out, double& farthest) {
  double h = max_edge_m;
  const MapReadView::TraversalStart start = view.traversalStart(p);
  for (const Eigen::Vector3d& dir : dirs) {
    view.traverse(start, p + max_edge_m * dir, [&](const octomap::OcTreeKey& key, VoxelClass c, double t0, double t1) {
      if (t0 >= h) return false;  // air here or beyond cannot lower h
      farthest = std::max(farthest, t1);
      const double air = c == VoxelClass::kOccupied ? view.airEntry(key, p, dir, t0, t1) : t0;
      if (!(air < kInf)) return true;
      h = std::min(h, air);
      return false;
    });
    if (h < h_out) break;
  }
  return h;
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

/// The samples and search directions of the diffraction sweep (diffraction()
/// and diffractionPruned() must use the same): the link tx -> rx of length
/// d, its direction u, the perpendiculars searched from each sample
/// (horizontal u x z, u x x for a vertical link, and vertical, both ways) and
/// the number of samples n, one every `step` m at least.
struct DiffractionSweep {
  double d;
  Eigen::Vector3d u;
  std::array<Eigen::Vector3d, 4> dirs;
  int n;
};

DiffractionSweep diffractionSweep(const Eigen::Vector3d& tx, const Eigen::Vector3d& rx, double d, double step) {
  const Eigen::Vector3d u = (rx - tx) / d;
  Eigen::Vector3d side = u.cross(Eigen::Vector3d::UnitZ());
  if (side.norm() < 1e-6) side = u.cross(Eigen::Vector3d::UnitX());
  side.normalize();
  const Eigen::Vector3d up = side.cross(u).normalized();
  return {d, u, {side, -side, up, -up}, std::max(1, static_cast<int>(std::ceil(d / step)))};
}

}  // namespace

template <>
const ParamTable<FeatureParams>& paramTable<FeatureParams>() {
  using P = FeatureParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"carrier_frequency_hz", &P::carrier_frequency_hz, R::open(1e6, 1e12), "Hz",
       "Write exponents with a sign (rosparam reads 2.4e9 as a string)", ""},
      {"min_link_distance_m", &P::min_link_distance_m, R::leftOpen(0.0, 10.0), "m",
       "Shorter links (tx == rx) are refused", ""},
      {"max_link_distance_m", &P::max_link_distance_m, R::closed(1.0, 1e5), "m",
       "Longer links are refused (> min_link_distance_m)", ""},
      {"reflection_floor_db", &P::reflection_floor_db, R::rightOpen(-200.0, 0.0), "dB",
       "Two-ray: lowest reflection term", ""},
      {"floor_search_m", &P::floor_search_m, R::leftOpen(0.0, 1000.0), "m",
       "Two-ray: floor searched this far below an antenna", ""},
      {"default_antenna_height_m", &P::default_antenna_height_m, R::leftOpen(0.0, 100.0), "m",
       "Two-ray: height when no floor is found", ""},
      {"min_antenna_height_m", &P::min_antenna_height_m, R::leftOpen(0.0, 100.0), "m",
       "Two-ray: heights are at least this (antenna inside an occupied voxel)", ""},
      {"sweep_step_voxels", &P::sweep_step_voxels, R::leftOpen(0.0, 10.0), "voxels", "Fresnel-zone sweep step", ""},
      {"fresnel_search_factor", &P::fresnel_search_factor, R::leftOpen(0.0, 10.0), "",
       "Sweep radius in first-Fresnel-zone radii", ""},
      {"max_edge_search_m", &P::max_edge_search_m, R::leftOpen(0.0, 1000.0), "m",
       "Deepest knife edge searched through occupied voxels", ""},
      {"end_clearance_m", &P::end_clearance_m, R::closed(0.0, 5.0), "m",
       "Line of sight: unknown voxels this close to an antenna count as free (an antenna is in air); 0: off", ""},
  };
  return t;
}

void FeatureParams::validate() const {
  checkRanges(*this, "features.");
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
  return computeImpl(view, tx, rx, nullptr, false);
}

Expected<LinkFeatureSet> LinkFeatureExtractor::compute(MapReadView& view, const Eigen::Vector3d& tx,
                                                     const Eigen::Vector3d& rx, BatchCache& cache) const {
  return computeImpl(view, tx, rx, &cache, false);
}

Expected<LinkFeatureSet> LinkFeatureExtractor::computeReference(MapReadView& view, const Eigen::Vector3d& tx,
                                                              const Eigen::Vector3d& rx) const {
  return computeImpl(view, tx, rx, nullptr, true);
}

void LinkBatchParams::validate() const {
  if (threads < 1 || threads > 64) throw paramError("link_batch.threads", threads, "must be in [1, 64]");
}

std::vector<Expected<LinkFeatureSet>> LinkFeatureExtractor::computeBatch(MapReadView& view,
                                                                       const std::vector<LinkQuery>& links) const {
  std::vector<Expected<LinkFeatureSet>> out;
  out.reserve(links.size());
  BatchCache cache;
  for (const LinkQuery& l : links) out.push_back(computeImpl(view, l.tx, l.rx, &cache, false));
  return out;
}

std::vector<Expected<LinkFeatureSet>> LinkFeatureExtractor::computeBatch(const OccupancyMap& map,
                                                                       const std::vector<LinkQuery>& links,
                                                                       const LinkBatchParams& params) const {
  params.validate();
  constexpr std::size_t kChunk = 16;  // links a thread takes at a time
  MapReadView view = map.read();
  const std::size_t n_threads =
      std::max<std::size_t>(1, std::min<std::size_t>(std::size_t(params.threads), links.size() / kChunk));
  if (n_threads == 1) return computeBatch(view, links);
  std::vector<Expected<LinkFeatureSet>> out(links.size(), Expected<LinkFeatureSet>::failure("not computed"));
  std::atomic<std::size_t> next{0};
  std::mutex error_mutex;
  std::exception_ptr error;
  auto work = [&](MapReadView& v) {
    try {
      BatchCache cache;
      for (std::size_t b = next.fetch_add(kChunk); b < links.size(); b = next.fetch_add(kChunk)) {
        const std::size_t e = std::min(links.size(), b + kChunk);
        for (std::size_t i = b; i < e; ++i) out[i] = computeImpl(v, links[i].tx, links[i].rx, &cache, false);
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
      next = links.size();
    }
  };
  {
    std::vector<MapReadView> shares;
    shares.reserve(n_threads - 1);
    for (std::size_t t = 1; t < n_threads; ++t) shares.push_back(view.share());
    std::vector<std::thread> pool;
    pool.reserve(n_threads - 1);
    for (std::size_t t = 1; t < n_threads; ++t) pool.emplace_back(work, std::ref(shares[t - 1]));
    work(view);
    for (std::thread& th : pool) th.join();
  }  // the shares go before the view
  if (error) std::rethrow_exception(error);
  return out;
}

Expected<LinkFeatureSet> LinkFeatureExtractor::computeImpl(MapReadView& view, const Eigen::Vector3d& tx,
                                                         const Eigen::Vector3d& rx, BatchCache* cache,
                                                         bool reference) const {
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
  reflection(view, tx, rx, f, cache);
  if (reference) {
    diffraction(view, tx, rx, f);
  } else if (cache) {
    diffractionPruned(view, tx, rx, f, cache->inside_);
  } else {
    std::vector<unsigned char> inside;
    diffractionPruned(view, tx, rx, f, inside);
  }
  return f;
}

void LinkFeatureExtractor::lineOfSight(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                       LinkFeatureSet& f) const {
  setLineOfSight(view.tally(tx, rx, params_.end_clearance_m), f);
}

void LinkFeatureExtractor::setLineOfSight(const ClassTally& t, LinkFeatureSet& f) {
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

std::optional<double> LinkFeatureExtractor::cachedHeight(MapReadView& view, const Eigen::Vector3d& p,
                                                        BatchCache* cache) const {
  if (!cache) return heightAboveFloor(view, p);
  BatchCache::PointKey k;
  std::memcpy(&k.x, &p.x(), sizeof k.x);
  std::memcpy(&k.y, &p.y(), sizeof k.y);
  std::memcpy(&k.z, &p.z(), sizeof k.z);
  const auto it = cache->floors_.find(k);
  if (it != cache->floors_.end()) return it->second;
  const std::optional<double> h = heightAboveFloor(view, p);
  cache->floors_.emplace(k, h);
  return h;
}

void LinkFeatureExtractor::reflection(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                      LinkFeatureSet& f, BatchCache* cache) const {
  const std::optional<double> tx_height = cachedHeight(view, tx, cache), rx_height = cachedHeight(view, rx, cache);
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
  const DiffractionSweep sw = diffractionSweep(tx, rx, f.distance_m, params_.sweep_step_voxels * view.resolution());
  f.fresnel_radius_m = fresnelRadius_m(0.5 * sw.d, 0.5 * sw.d, wavelength_m_);
  double best_v = -kInf;
  double best_t = 0.5 * sw.d;
  for (int i = 0; i < sw.n; ++i) {
    const double t = (i + 0.5) * sw.d / sw.n;
    const double d1 = t;
    const double d2 = sw.d - t;
    const Eigen::Vector3d p = tx + t * sw.u;
    double h;  // obstacle height relative to the line of sight
    if (view.insideObstacle(p)) {
      // The line of sight runs through an obstacle: h = distance to its nearest free edge.
      h = params_.max_edge_search_m;
      for (const Eigen::Vector3d& dir : sw.dirs) {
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
      for (const Eigen::Vector3d& dir : sw.dirs) {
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
  f.read_reach_m = params_.max_edge_search_m;
}

void LinkFeatureExtractor::diffractionPruned(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                             LinkFeatureSet& f, std::vector<unsigned char>& inside) const {
  // The same samples, directions and traversals as diffraction(); only the
  // order of the samples and how far each search goes differ:
  // - v of a sample is h K (K = fresnelV(1, d1, d2) > 0). Clear: h = -c with
  //   c in [0, radius]: v <= 0. Inside an obstacle: h >= 0, v >= 0.
  // - the result is the largest v, the first sample (lowest index) on a tie:
  //   any order of the samples gives it with that tie rule.
  // - a search along one direction stops once its voxels start beyond what
  //   could still change the sample's h (its h so far) or the result: a clear
  //   sample beats (or ties) best_v only with c <= c* = -best_v / K, so it is
  //   searched up to r' = c* (1 + 1e-9) (the margin is far above rounding):
  //   a traversal cut there is a prefix of the full one (same ends, same
  //   arithmetic), so whatever it finds below r' is what the full one finds.
  // - a clear sample's direction is not traversed at all when no voxel of
  //   the key box around the part that matters is occupied (SampleBox;
  //   the margin covers the traversal's float ends, ~1e-5 m at 100 m).
  constexpr double kBoxMargin_m = 1e-3;
  const DiffractionSweep sweep =
      diffractionSweep(tx, rx, f.distance_m, params_.sweep_step_voxels * view.resolution());
  const double d = sweep.d;
  const Eigen::Vector3d u = sweep.u;
  const std::array<Eigen::Vector3d, 4> dirs = sweep.dirs;
  const int n = sweep.n;
  f.fresnel_radius_m = fresnelRadius_m(0.5 * d, 0.5 * d, wavelength_m_);
  double best_v = -kInf;
  double best_t = 0.5 * d;
  int best_i = -1;
  auto consider = [&](int i, double v, double t) {
    if (v > best_v || (v == best_v && i < best_i)) {
      best_v = v;
      best_t = t;
      best_i = i;
    }
  };
  auto sampleT = [&](int i) { return (i + 0.5) * d / n; };

  inside.assign(std::size_t(n), 0);
  bool any_inside = false;
  for (int i = 0; i < n; ++i) {
    const double t = sampleT(i);
    const Eigen::Vector3d p = tx + t * u;
    if (view.insideObstacle(p)) {
      inside[std::size_t(i)] = 1;
      any_inside = true;
    }
  }

  // Samples inside an obstacle: h = distance to the nearest free edge (min over the directions).
  if (any_inside) {
    for (int i = 0; i < n; ++i) {
      if (!inside[std::size_t(i)]) continue;
      const double t = sampleT(i);
      const double d1 = t, d2 = d - t;
      const Eigen::Vector3d p = tx + t * u;
      // h below h_out cannot reach best_v: stop searching this sample.
      const double k = fresnelV(1.0, d1, d2, wavelength_m_);
      const double h_out = best_v > 0.0 ? best_v / k * (1.0 - 1e-9) : -kInf;
      const double h = edgeDistance(view, p, dirs, params_.max_edge_search_m, h_out, f.read_reach_m);
      if (h < h_out) continue;
      consider(i, fresnelV(h, d1, d2, wavelength_m_), t);
    }
  }

  // Clear samples: h = -(distance to the nearest obstacle in the Fresnel zone), v <= 0.
  // Every 8th first: a good best_v early shortens the other searches.
  if (!(best_v > 0.0)) {
    // Every sample's search radius and K first, in a loop of independent
    // iterations (their square roots and divisions overlap instead of
    // delaying each sample's search); the same values as computed in place.
    // fresnelV(h, d1, d2) is h * fresnelV(1, d1, d2) exactly (h sqrt(x)).
    thread_local std::vector<double> radii, ks;
    radii.resize(std::size_t(n));
    ks.resize(std::size_t(n));
    for (int i = 0; i < n; ++i) {
      const double t = sampleT(i);
      const double d1 = t, d2 = d - t;
      radii[std::size_t(i)] = params_.fresnel_search_factor * fresnelRadius_m(d1, d2, wavelength_m_);
      ks[std::size_t(i)] = fresnelV(1.0, d1, d2, wavelength_m_);
    }
    auto clearSample = [&](int i) {
      if (inside[std::size_t(i)]) return;
      const double t = sampleT(i);
      const Eigen::Vector3d p = tx + t * u;
      const double radius = radii[std::size_t(i)];
      const double k = ks[std::size_t(i)];
      double limit = kInf;  // c beyond this cannot reach best_v
      if (best_v > -kInf) limit = -best_v / k * (1.0 + 1e-9) + 1e-12;
      double clearance = radius;
      std::optional<MapReadView::TraversalStart> start;  // computed for the first traversal
      const SampleBox box(view.keys(), p, radius, kBoxMargin_m);
      for (const Eigen::Vector3d& dir : dirs) {
        const double stop = std::min(limit, clearance);
        // No occupied voxel in the box of the part that matters: nothing to find (exact).
        if (!box.mayMeetOccupied(view, dir, std::min(stop, radius))) continue;
        if (!start) start = view.traversalStart(p);
        view.traverse(*start, p + radius * dir, [&](const octomap::OcTreeKey& key, VoxelClass c, double t0, double t1) {
          if (t0 >= stop) return false;  // an obstacle here or beyond changes nothing
          if (c != VoxelClass::kOccupied) return true;
          const double hit = view.obstacleEntry(key, p, dir, t0, t1);
          if (!(hit < kInf)) return true;
          clearance = std::min(clearance, hit);
          return false;
        });
      }
      if (!(clearance < limit)) return;
      consider(i, -clearance * k, t);
    };
    constexpr int kStride = 8;
    for (int i = kStride / 2; i < n; i += kStride) clearSample(i);
    for (int i = 0; i < n; ++i) {
      if (i % kStride != kStride / 2) clearSample(i);
    }
  }
  f.max_v = best_v;
  f.max_v_distance_m = best_t;
  f.diffraction_loss_db = knifeEdgeLoss_db(best_v);
}

}  // namespace propeml
