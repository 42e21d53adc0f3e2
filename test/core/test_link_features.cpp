#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "propeml/features/link_features.h"
#include "propeml/features/radio.h"
#include "propeml/io/synthetic.h"

namespace propeml {
namespace {

constexpr double kRes = 0.5;

/// Sets every voxel whose centre lies in [lo, hi) to class c.
void fill(OccupancyMap& map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, VoxelClass c) {
  const double r = map.resolution();
  for (double x = std::floor(lo.x() / r) * r + 0.5 * r; x < hi.x(); x += r) {
    for (double y = std::floor(lo.y() / r) * r + 0.5 * r; y < hi.y(); y += r) {
      for (double z = std::floor(lo.z() / r) * r + 0.5 * r; z < hi.z(); z += r) {
        ASSERT_TRUE(map.setVoxel({x, y, z}, c));
      }
    }
  }
}

// A corridor of free voxels x in [0, 21), y in [-2, 2), z in [0.5, 3).
void freeCorridor(OccupancyMap& map) { fill(map, {0, -2, 0.5}, {21, 2, 3}, VoxelClass::kFree); }

const Eigen::Vector3d kTx(1.1, 0.3, 1.3);
const Eigen::Vector3d kRx(20.1, 0.3, 1.3);  // 19 m along +x: voxels x = 2 .. 40, 39 of them

LinkFeatureSet features(const OccupancyMap& map, const Eigen::Vector3d& tx = kTx, const Eigen::Vector3d& rx = kRx,
                      const FeatureParams& p = FeatureParams()) {
  auto f = LinkFeatureExtractor(p).compute(map, tx, rx);
  EXPECT_TRUE(f) << f.error();
  return f ? f.value() : LinkFeatureSet();
}

TEST(FeatureParams, DefaultsAreValidAndBadValuesNameTheirKey) {
  EXPECT_NO_THROW(FeatureParams().validate());
  auto expectError = [](FeatureParams p, const std::string& key) {
    try {
      p.validate();
      ADD_FAILURE() << key;
    } catch (const ParamError& e) {
      EXPECT_NE(std::string(e.what()).find(key + " = "), std::string::npos) << e.what();
    }
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  FeatureParams p;
  p.carrier_frequency_hz = 0;
  expectError(p, "features.carrier_frequency_hz");
  p = FeatureParams();
  p.carrier_frequency_hz = nan;
  expectError(p, "features.carrier_frequency_hz");
  p = FeatureParams();
  p.min_link_distance_m = 0;
  expectError(p, "features.min_link_distance_m");
  p = FeatureParams();
  p.max_link_distance_m = 0.5;
  expectError(p, "features.max_link_distance_m");
  p = FeatureParams();
  p.reflection_floor_db = 3;
  expectError(p, "features.reflection_floor_db");
  p = FeatureParams();
  p.floor_search_m = -1;
  expectError(p, "features.floor_search_m");
  p = FeatureParams();
  p.default_antenna_height_m = 0;
  expectError(p, "features.default_antenna_height_m");
  p = FeatureParams();
  p.min_antenna_height_m = nan;
  expectError(p, "features.min_antenna_height_m");
  p = FeatureParams();
  p.sweep_step_voxels = 0;
  expectError(p, "features.sweep_step_voxels");
  p = FeatureParams();
  p.fresnel_search_factor = 11;
  expectError(p, "features.fresnel_search_factor");
  p = FeatureParams();
  p.max_edge_search_m = 0;
  expectError(p, "features.max_edge_search_m");
  p = FeatureParams();
  p.carrier_frequency_hz = -1;
  EXPECT_THROW(LinkFeatureExtractor ex(p), ParamError);
}

TEST(LinkFeatureSet, FreeSpace) {
  OccupancyMap map;
  freeCorridor(map);
  const LinkFeatureSet f = features(map);
  EXPECT_DOUBLE_EQ(f.distance_m, 19.0);
  EXPECT_NEAR(f.log10_distance, std::log10(19.0), 1e-12);
  EXPECT_EQ(f.n_free, 39);
  EXPECT_EQ(f.n_occupied + f.n_maybe + f.n_unknown, 0);
  EXPECT_NEAR(f.free_length_m, 19.0, 1e-5);
  EXPECT_NEAR(f.not_free_length_m, 0.0, 1e-9);
  EXPECT_TRUE(f.strictly_visible);
  EXPECT_FALSE(f.strictly_not_visible);
  // No obstacle within the first Fresnel zone: max_v = -sqrt(2), no loss.
  EXPECT_NEAR(f.max_v, -std::sqrt(2.0), 1e-9);
  EXPECT_EQ(f.diffraction_loss_db, 0.0);
  EXPECT_NEAR(f.fresnel_radius_m, std::sqrt(wavelength_m(2.4e9) * 19.0 / 4.0), 1e-9);
}

TEST(LinkFeatureSet, UnknownSpace) {
  OccupancyMap map;  // nothing observed
  // By default the antennas' own voxels (within end_clearance_m, 0.5 m) are
  // air: 2 free voxels of 0.4 m and 0.1 m, the 37 between them unknown.
  const LinkFeatureSet d = features(map);
  EXPECT_EQ(d.n_unknown, 37);
  EXPECT_EQ(d.n_free, 2);
  EXPECT_NEAR(d.free_length_m, 0.5, 1e-5);
  EXPECT_FALSE(d.strictly_visible);
  FeatureParams no_clearance;
  no_clearance.end_clearance_m = 0.0;
  const LinkFeatureSet f = features(map, kTx, kRx, no_clearance);
  EXPECT_EQ(f.n_unknown, 39);
  EXPECT_EQ(f.n_free + f.n_occupied + f.n_maybe, 0);
  EXPECT_NEAR(f.unknown_length_m, 19.0, 1e-5);
  EXPECT_NEAR(f.not_free_length_m, 19.0, 1e-5);
  EXPECT_FALSE(f.strictly_visible);
  EXPECT_FALSE(f.strictly_not_visible);
  // No floor below the antennas: the default height.
  EXPECT_FALSE(f.tx_floor_found);
  EXPECT_FALSE(f.rx_floor_found);
  EXPECT_DOUBLE_EQ(f.tx_height_m, FeatureParams().default_antenna_height_m);
  EXPECT_NEAR(f.reflection_loss_db, twoRayReflection_db(19.0, 0.5, 0.5, wavelength_m(2.4e9), -40.0), 1e-12);
  EXPECT_EQ(f.diffraction_loss_db, 0.0);
}

TEST(LinkFeatureSet, WallOfKnownThickness) {
  for (int thickness_voxels : {1, 2, 5}) {
    OccupancyMap map;
    freeCorridor(map);
    const double t = thickness_voxels * kRes;
    fill(map, {10, -2, 0.5}, {10 + t, 2, 3}, VoxelClass::kOccupied);
    const LinkFeatureSet f = features(map);
    EXPECT_EQ(f.n_occupied, thickness_voxels);
    EXPECT_EQ(f.n_free, 39 - thickness_voxels);
    EXPECT_NEAR(f.occupied_length_m, t, 1e-5);
    EXPECT_NEAR(f.free_length_m, 19.0 - t, 1e-5);
    EXPECT_NEAR(f.not_free_length_m, t, 1e-5);
    EXPECT_FALSE(f.strictly_visible);
    EXPECT_TRUE(f.strictly_not_visible);
    // The line of sight runs through the wall: positive h, real loss.
    EXPECT_GT(f.max_v, 0.0);
    EXPECT_GT(f.diffraction_loss_db, 6.0);
  }
}

TEST(LinkFeatureSet, MaybeOccupiedWallIsNeitherVisibleNorBlocked) {
  OccupancyMap map;
  fill(map, {0, -2, 0.5}, {15, 2, 3}, VoxelClass::kFree);  // a never-seen slab at x in [15, 15.5)
  fill(map, {15.5, -2, 0.5}, {21, 2, 3}, VoxelClass::kFree);
  fill(map, {10, -2, 0.5}, {11, 2, 3}, VoxelClass::kMaybeOccupied);
  const LinkFeatureSet f = features(map);
  EXPECT_EQ(f.n_maybe, 2);
  EXPECT_EQ(f.n_unknown, 1);
  EXPECT_EQ(f.n_occupied, 0);
  EXPECT_EQ(f.n_not_free(), 3);
  EXPECT_NEAR(f.maybe_length_m, 1.0, 1e-5);
  EXPECT_NEAR(f.unknown_length_m, 0.5, 1e-5);
  EXPECT_NEAR(f.not_free_length_m, 1.5, 1e-5);
  EXPECT_FALSE(f.strictly_visible);
  EXPECT_FALSE(f.strictly_not_visible);
}

TEST(LinkFeatureSet, DiagonalLinkLengthsAddUp) {
  OccupancyMap map;
  freeCorridor(map);
  fill(map, {8, -2, 0.5}, {9, 2, 3}, VoxelClass::kOccupied);
  const Eigen::Vector3d tx(1.3, -1.7, 0.9), rx(19.6, 1.8, 2.7);
  const LinkFeatureSet f = features(map, tx, rx);
  EXPECT_NEAR(f.free_length_m + f.not_free_length_m, (rx - tx).norm(), 1e-4);
  EXPECT_GE(f.n_occupied, 2);
  // The slanted ray crosses the 1 m thick wall over 1 m * |d| / dx.
  EXPECT_NEAR(f.occupied_length_m, 1.0 * (rx - tx).norm() / (rx - tx).x(), 1e-4);
}

TEST(LinkFeatureSet, TwoRayUsesTheFloorBelowEachAntenna) {
  OccupancyMap map;
  freeCorridor(map);
  fill(map, {0, -2, 0}, {21, 2, 0.5}, VoxelClass::kOccupied);  // floor: top at z = 0.5
  const LinkFeatureSet f = features(map);
  EXPECT_TRUE(f.tx_floor_found);
  EXPECT_TRUE(f.rx_floor_found);
  EXPECT_NEAR(f.tx_height_m, 0.8, 1e-9);
  EXPECT_NEAR(f.rx_height_m, 0.8, 1e-9);
  // Hand computation (test_radio): d = 19 m, 0.8 m and 0.8 m -> +5.957 dB.
  EXPECT_NEAR(f.reflection_loss_db, 5.957, 1e-3);

  // rx over a pit: floor 2 m lower there.
  fill(map, {19, -2, -1.5}, {21, 2, 0.5}, VoxelClass::kFree);
  fill(map, {19, -2, -2}, {21, 2, -1.5}, VoxelClass::kOccupied);
  const LinkFeatureSet g = features(map);
  EXPECT_NEAR(g.rx_height_m, 2.8, 1e-9);
  EXPECT_NEAR(g.reflection_loss_db, twoRayReflection_db(19.0, 0.8, 2.8, wavelength_m(2.4e9), -40.0), 1e-9);
}

TEST(LinkFeatureSet, FloorBelowSearchDepthIsUnknown) {
  OccupancyMap map;
  fill(map, {0, -2, -20}, {21, 2, -19.5}, VoxelClass::kOccupied);  // 20 m down
  FeatureParams p;
  p.default_antenna_height_m = 0.7;
  const LinkFeatureSet f = features(map, kTx, kRx, p);
  EXPECT_FALSE(f.tx_floor_found);
  EXPECT_DOUBLE_EQ(f.tx_height_m, 0.7);
  p.floor_search_m = 30.0;
  const LinkFeatureSet g = features(map, kTx, kRx, p);
  EXPECT_TRUE(g.tx_floor_found);
  EXPECT_NEAR(g.tx_height_m, 1.3 + 19.5, 1e-9);
}

double analyticV(double h, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx, double wall_x) {
  const double d1 = wall_x - tx.x();
  const double d2 = rx.x() - wall_x;
  return fresnelV(h, d1, d2, wavelength_m(2.4e9));
}

TEST(LinkFeatureSet, WallEdgeBelowTheLineOfSightGivesAnalyticV) {
  // A wall across the corridor at x in [10, 10.5) whose top edge is at z = 1.0;
  // the line of sight passes 0.3 m above the edge.
  OccupancyMap map;
  freeCorridor(map);
  fill(map, {10, -2, 0.5}, {10.5, 2, 1.0}, VoxelClass::kOccupied);
  const LinkFeatureSet f = features(map);
  EXPECT_TRUE(f.strictly_visible);
  const double v = analyticV(-0.3, kTx, kRx, 10.25);
  const double one_voxel = std::fabs(analyticV(kRes, kTx, kRx, 10.25));
  EXPECT_NEAR(f.max_v, v, one_voxel);
  EXPECT_NEAR(f.max_v_distance_m, 10.25 - kTx.x(), kRes);
  EXPECT_NEAR(f.diffraction_loss_db, knifeEdgeLoss_db(f.max_v), 1e-12);
  EXPECT_GT(f.diffraction_loss_db, 0.0);  // the edge is inside the Fresnel zone: v > -0.78
}

TEST(LinkFeatureSet, WallEdgeAboveTheLineOfSightGivesPositiveV) {
  // The same wall, now 0.2 m above the line of sight: the ray crosses it.
  OccupancyMap map;
  freeCorridor(map);
  fill(map, {10, -2, 0.5}, {10.5, 2, 1.5}, VoxelClass::kOccupied);
  const LinkFeatureSet f = features(map);
  EXPECT_TRUE(f.strictly_not_visible);
  EXPECT_EQ(f.n_occupied, 1);
  const double v = analyticV(0.2, kTx, kRx, 10.25);
  const double one_voxel = std::fabs(analyticV(kRes, kTx, kRx, 10.25));
  EXPECT_NEAR(f.max_v, v, one_voxel);
  EXPECT_GT(f.max_v, 0.0);
  EXPECT_NEAR(f.diffraction_loss_db, knifeEdgeLoss_db(f.max_v), 1e-12);
}

TEST(LinkFeatureSet, SideWallInsideTheFresnelZoneIsFoundHorizontally) {
  // A pillar beside the line of sight, its face 0.7 m to the left (+y).
  OccupancyMap map;
  freeCorridor(map);
  fill(map, {10, 1.0, 0.5}, {10.5, 2, 3}, VoxelClass::kOccupied);
  const LinkFeatureSet f = features(map);
  EXPECT_TRUE(f.strictly_visible);
  EXPECT_NEAR(f.max_v, analyticV(-0.7, kTx, kRx, 10.25), std::fabs(analyticV(kRes, kTx, kRx, 10.25)));
  EXPECT_GT(f.max_v, -std::sqrt(2.0) + 0.05);  // found: not the clear-zone value
}

TEST(LinkFeatureSet, DegenerateInputIsAClearError) {
  OccupancyMap map;
  freeCorridor(map);
  const LinkFeatureExtractor ex;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  auto same = ex.compute(map, kTx, kTx);
  ASSERT_FALSE(same);
  EXPECT_NE(same.error().find("min_link_distance_m"), std::string::npos) << same.error();
  auto close = ex.compute(map, kTx, kTx + Eigen::Vector3d(0.01, 0, 0));
  EXPECT_FALSE(close);
  auto n = ex.compute(map, {nan, 0, 0}, kRx);
  ASSERT_FALSE(n);
  EXPECT_NE(n.error().find("tx position"), std::string::npos);
  auto i = ex.compute(map, kTx, {0, inf, 0});
  ASSERT_FALSE(i);
  EXPECT_NE(i.error().find("rx position"), std::string::npos);
  auto far = ex.compute(map, kTx, {1e7, 0, 0});
  ASSERT_FALSE(far);
  EXPECT_NE(far.error().find("addressable"), std::string::npos);
  auto longlink = ex.compute(map, {-1500, 0, 0}, {1500, 0, 0});
  ASSERT_FALSE(longlink);
  EXPECT_NE(longlink.error().find("max_link_distance_m"), std::string::npos);
  EXPECT_THROW(same.value(), std::logic_error);
}

TEST(LinkFeatureSet, OutsideTheMappedAreaIsUnknownNotAnError) {
  OccupancyMap map;
  freeCorridor(map);
  const LinkFeatureSet f = features(map, {5, 0, 1}, {300, 200, 50});
  EXPECT_GT(f.n_unknown, 0);
  EXPECT_GT(f.n_free, 0);
}

TEST(LinkFeatureSet, NeverNaNOnRandomLinksThroughATunnel) {
  OccupancyMap map;
  const BoxWorld world = straightAndLTunnel();
  LidarModel lidar;
  lidar.azimuth_steps = 256;
  std::uint64_t seed = 11;
  for (const auto& o : straightAndLTunnelRoute(4.0)) ASSERT_TRUE(map.insertScan(o, simulateScan(world, o, lidar, seed++)));
  const LinkFeatureExtractor ex;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(-3, 62), y(-3, 42), z(-1, 4);
  int computed = 0;
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3d a(x(rng), y(rng), z(rng)), b(x(rng), y(rng), z(rng));
    auto f = ex.compute(map, a, b);
    ASSERT_TRUE(f) << f.error();
    for (double v : linkFeatureValues(*f)) ASSERT_TRUE(std::isfinite(v));
    EXPECT_GE(f->max_v, -std::sqrt(2.0) - 1e-9);
    EXPECT_GE(f->diffraction_loss_db, 0.0);
    EXPECT_GE(f->reflection_loss_db, -40.0);
    EXPECT_LE(f->reflection_loss_db, 6.03);
    ++computed;
  }
  EXPECT_EQ(computed, 400);
  // In the scanned tunnel: a straight-drift link is visible, around the corner is not.
  EXPECT_TRUE(ex.compute(map, {2, 0, 1}, {20, 0, 1})->strictly_visible);
  const auto corner = ex.compute(map, {2, 0, 1}, {58, 30, 1});
  EXPECT_TRUE(corner->strictly_not_visible);
  EXPECT_GT(corner->diffraction_loss_db, 10.0);
}

TEST(LinkFeatureSet, NamesAndValuesLineUp) {
  const auto names = linkFeatureNames();
  LinkFeatureSet f;
  f.distance_m = 3.0;
  f.n_maybe = 7;
  f.strictly_visible = true;
  const auto values = linkFeatureValues(f);
  ASSERT_EQ(names.size(), values.size());
  auto at = [&](const std::string& n) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == n) return values[i];
    }
    ADD_FAILURE() << n;
    return -1.0;
  };
  EXPECT_EQ(at("distance_m"), 3.0);
  EXPECT_EQ(at("n_maybe"), 7.0);
  EXPECT_EQ(at("strictly_visible"), 1.0);
  EXPECT_EQ(at("strictly_not_visible"), 0.0);
}

}  // namespace
}  // namespace propeml
