// Sub-voxel surface planes (MapParams::surface_planes): antennas next to a
// floor, a wall or a ceiling see what the radio sees, in a scanned tunnel with
// a known answer.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <optional>

#include "propeml/features/link_features.h"
#include "propeml/io/synthetic.h"

namespace propeml {
namespace {

/// Points on the plane z = z0 over the square [x0, x0 + w) x [y0, y0 + w), n x n.
std::vector<Eigen::Vector3f> floorPatch(double x0, double y0, double z0, double w, int n) {
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      pts.emplace_back(float(x0 + (i + 0.5) * w / n), float(y0 + (j + 0.5) * w / n), float(z0));
    }
  }
  return pts;
}

TEST(SurfacePlanes, AFlatPatchInAVoxelGivesItsPlaneOrientedToTheSensor) {
  OccupancyMap map;  // 0.5 m voxels
  // Hits at z = 0.1 inside the voxel [0, 0.5)^3, seen from above.
  ASSERT_TRUE(map.insertScan({0.25, 0.25, 2.0}, floorPatch(0.02, 0.02, 0.1, 0.46, 6)));
  MapReadView v = map.read();
  const std::optional<octomap::OcTreeKey> key = v.keys().keyOf({0.25, 0.25, 0.1});
  ASSERT_TRUE(key);
  const octomap::OcTreeKey k = *key;
  ASSERT_EQ(v.classAt(k), VoxelClass::kOccupied);
  const SurfacePlane* s = v.surfaceOf(k);
  ASSERT_NE(s, nullptr);
  EXPECT_TRUE(s->oriented);
  EXPECT_NEAR(s->normal.z(), 1.0, 1e-5);                 // up: towards the sensor
  EXPECT_NEAR(s->offset_m, 0.1 - 0.25, 1e-5);           // z = 0.1 in a voxel centred at 0.25
  EXPECT_EQ(map.numSurfacePlanes(), 1u);
  // Above the plane: air; below: solid.
  EXPECT_FALSE(v.insideObstacle({0.25, 0.25, 0.3}));
  EXPECT_TRUE(v.insideObstacle({0.25, 0.25, 0.05}));
  // A horizontal segment through the voxel at z = 0.3 stays in air; one going
  // down through the plane enters the obstacle at z = 0.1.
  const Eigen::Vector3d x(1, 0, 0), down(0, 0, -1);
  EXPECT_EQ(v.obstacleEntry(k, {0.0, 0.25, 0.3}, x, 0.0, 0.5), std::numeric_limits<double>::infinity());
  EXPECT_NEAR(v.obstacleEntry(k, {0.25, 0.25, 0.45}, down, 0.0, 0.45), 0.35, 1e-5);
  // From inside the floor, the way up reaches air at the plane.
  EXPECT_NEAR(v.airEntry(k, {0.25, 0.25, 0.02}, Eigen::Vector3d(0, 0, 1), 0.0, 0.48), 0.08, 1e-5);
}

TEST(SurfacePlanes, AScanThatChangesNoPlaneNorClassLeavesTheMapsVersion) {
  auto offsetAfter = [](const OccupancyMap& map) {
    const MapReadView v = map.read();
    const SurfacePlane* s = v.surfaceOf(*v.keys().keyOf({0.25, 0.25, 0.1}));
    return s ? double(s->offset_m) : std::numeric_limits<double>::quiet_NaN();
  };
  const Eigen::Vector3d sensor(0.25, 0.25, 2.0);
  OccupancyMap map;
  ASSERT_TRUE(map.insertScan(sensor, floorPatch(0.02, 0.02, 0.1, 0.46, 6)));
  EXPECT_NEAR(offsetAfter(map), 0.1 - 0.25, 1e-6);
  // the same hits again: the same plane, no class changed: the map is as it was
  std::uint64_t v = map.version();
  ASSERT_TRUE(map.insertScan(sensor, floorPatch(0.02, 0.02, 0.1, 0.46, 6)));
  EXPECT_EQ(map.version(), v);
  // 5 mm higher: the plane moves to the fit of all the hits
  ASSERT_TRUE(map.insertScan(sensor, floorPatch(0.02, 0.02, 0.105, 0.46, 6)));
  EXPECT_NE(map.version(), v);
  EXPECT_NEAR(offsetAfter(map), (0.1 + 0.1 + 0.105) / 3.0 - 0.25, 1e-5);
  // a voxel whose hits give no plane (a floor and a wall in it): scanned
  // again, there is no plane to remove and the map is as it was
  std::vector<Eigen::Vector3f> corner = floorPatch(5.02, 0.02, 0.05, 0.46, 5);
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) corner.emplace_back(5.45f, float(0.02 + 0.09 * i), float(0.05 + 0.09 * j));
  }
  const std::size_t planes = map.numSurfacePlanes();
  ASSERT_TRUE(map.insertScan({5.25, 0.25, 2.0}, corner));
  v = map.version();
  ASSERT_TRUE(map.insertScan({5.25, 0.25, 2.0}, corner));
  EXPECT_EQ(map.version(), v);
  EXPECT_EQ(map.numSurfacePlanes(), planes);
}

TEST(SurfacePlanes, ACornerOrTooFewHitsStaySolid) {
  OccupancyMap map;
  // A floor and a wall in one voxel: not a plane.
  std::vector<Eigen::Vector3f> corner = floorPatch(0.02, 0.02, 0.05, 0.46, 5);
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) corner.emplace_back(0.45f, float(0.02 + 0.09 * i), float(0.05 + 0.09 * j));
  }
  ASSERT_TRUE(map.insertScan({0.25, 0.25, 2.0}, corner));
  // Four hits in another voxel: too few for a plane.
  ASSERT_TRUE(map.insertScan({5.25, 0.25, 2.0}, floorPatch(5.0, 0.0, 0.1, 0.5, 2)));
  MapReadView v = map.read();
  const std::optional<octomap::OcTreeKey> key1 = v.keys().keyOf({0.25, 0.25, 0.25}),
                                          key2 = v.keys().keyOf({5.25, 0.25, 0.1});
  ASSERT_TRUE(key1);
  ASSERT_TRUE(key2);
  const octomap::OcTreeKey k1 = *key1, k2 = *key2;
  ASSERT_EQ(v.classAt(k1), VoxelClass::kOccupied);
  ASSERT_EQ(v.classAt(k2), VoxelClass::kOccupied);
  EXPECT_EQ(v.surfaceOf(k1), nullptr);
  EXPECT_EQ(v.surfaceOf(k2), nullptr);
  EXPECT_TRUE(v.insideObstacle({0.25, 0.25, 0.3}));
  EXPECT_EQ(v.obstacleEntry(k1, {0.0, 0.25, 0.3}, Eigen::Vector3d(1, 0, 0), 0.0, 0.5), 0.0);
}

TEST(SurfacePlanes, SetVoxelAndClearForgetThePlane_AndTheSwitchTurnsThemOff) {
  OccupancyMap map;
  ASSERT_TRUE(map.insertScan({0.25, 0.25, 2.0}, floorPatch(0.02, 0.02, 0.1, 0.46, 6)));
  ASSERT_EQ(map.numSurfacePlanes(), 1u);
  ASSERT_TRUE(map.setVoxel({0.25, 0.25, 0.1}, VoxelClass::kOccupied));
  EXPECT_EQ(map.numSurfacePlanes(), 0u);
  // New hits make a new surface from them alone.
  ASSERT_TRUE(map.insertScan({0.25, 0.25, 2.0}, floorPatch(0.02, 0.02, 0.3, 0.46, 6)));
  ASSERT_EQ(map.numSurfacePlanes(), 1u);
  {
    MapReadView v = map.read();
    const std::optional<octomap::OcTreeKey> key = v.keys().keyOf({0.25, 0.25, 0.3});
    ASSERT_TRUE(key);
    const octomap::OcTreeKey k = *key;
    ASSERT_NE(v.surfaceOf(k), nullptr);
    EXPECT_NEAR(v.surfaceOf(k)->offset_m, 0.3 - 0.25, 1e-5);
  }
  map.clear();
  EXPECT_EQ(map.numSurfacePlanes(), 0u);

  MapParams off;
  off.surface_planes = false;
  OccupancyMap plain(off);
  ASSERT_TRUE(plain.insertScan({0.25, 0.25, 2.0}, floorPatch(0.02, 0.02, 0.1, 0.46, 6)));
  EXPECT_EQ(plain.numSurfacePlanes(), 0u);
  MapReadView v = plain.read();
  EXPECT_TRUE(v.insideObstacle({0.25, 0.25, 0.3}));

  FeatureParams fp;
  fp.end_clearance_m = -0.5;
  try {
    fp.validate();
    ADD_FAILURE() << "no error";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("features.end_clearance_m = -0.5"), std::string::npos) << e.what();
  }
  MapParams bad;
  bad.surface_max_thickness_m = 0.0;
  try {
    bad.validate();
    ADD_FAILURE() << "no error";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("map.surface_max_thickness_m = 0"), std::string::npos) << e.what();
  }
}

/// An L tunnel whose surfaces lie inside voxels, as real ones do (not on the
/// 0.5 m voxel faces): a drift 4.2 m wide and 3 m high along +x (floor
/// z = 0.1, ceiling z = 3.1, walls y = +-2.1, x in [-2, 60.2]) and a branch
/// along +y at x in [56, 60.2], scanned along its centre line at 1.1 m
/// every 2 m (16 x 1024 beams, +-15 deg, 3 cm range noise).
BoxWorld offsetLTunnel() {
  return BoxWorld({Eigen::AlignedBox3d(Eigen::Vector3d(-2, -2.1, 0.1), Eigen::Vector3d(60.2, 2.1, 3.1)),
                   Eigen::AlignedBox3d(Eigen::Vector3d(56, -2.1, 0.1), Eigen::Vector3d(60.2, 40, 3.1))});
}

const OccupancyMap& scannedTunnel(bool planes) {
  static std::map<bool, std::unique_ptr<OccupancyMap>> maps;
  auto& m = maps[planes];
  if (!m) {
    MapParams p;
    p.surface_planes = planes;
    m = std::make_unique<OccupancyMap>(p);
    const BoxWorld world = offsetLTunnel();
    LidarModel lidar;
    lidar.range_noise_m = 0.03;
    std::uint64_t seed = 1;
    for (Eigen::Vector3d o : straightAndLTunnelRoute(2.0)) {
      o.z() += 0.1;
      EXPECT_TRUE(m->insertScan(o, simulateScan(world, o, lidar, seed++)));
    }
  }
  return *m;
}

LinkFeatureSet linkOn(const OccupancyMap& map, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx) {
  auto f = LinkFeatureExtractor().compute(map, tx, rx);
  EXPECT_TRUE(f) << f.error();
  return f ? f.value() : LinkFeatureSet();
}

// Antennas of the known-answer links.
const Eigen::Vector3d kFloorRelayA(10.0, 0.0, 0.4);      // 0.3 m above the floor
const Eigen::Vector3d kFloorRelayB(40.0, 0.6, 0.4);
const Eigen::Vector3d kWallAntenna(20.0, 2.05, 1.6);     // 5 cm from the wall y = 2.1
const Eigen::Vector3d kCeilingAntenna(30.0, -0.5, 3.0);  // 10 cm under the ceiling
const Eigen::Vector3d kRobot(45.0, -1.0, 1.0);           // 0.9 m above the floor
const Eigen::Vector3d kBranchRelay(58.0, 30.0, 0.4);     // round the corner: through rock from the drift

TEST(SurfacePlanes, TunnelAntennasNearSurfacesAreStrictlyVisible) {
  const OccupancyMap& map = scannedTunnel(true);
  EXPECT_GT(map.numSurfacePlanes(), 1000u);
  struct Link {
    const char* what;
    Eigen::Vector3d tx, rx;
  };
  const Link visible[] = {
      {"floor relay - floor relay", kFloorRelayA, kFloorRelayB},
      {"floor relay - robot", kFloorRelayA, kRobot},
      {"wall antenna - robot", kWallAntenna, kRobot},
      {"wall antenna - floor relay", kWallAntenna, kFloorRelayB},
      {"ceiling antenna - floor relay", kCeilingAntenna, kFloorRelayA},
      {"ceiling antenna - robot", kCeilingAntenna, kRobot},
  };
  for (const Link& l : visible) {
    const LinkFeatureSet f = linkOn(map, l.tx, l.rx);
    EXPECT_TRUE(f.strictly_visible) << l.what << ": free " << f.n_free << " occupied " << f.n_occupied << " maybe "
                                    << f.n_maybe << " unknown " << f.n_unknown;
    EXPECT_EQ(f.n_occupied, 0) << l.what;
    EXPECT_NEAR(f.free_length_m, f.distance_m, 1e-4) << l.what;  // the DDA's float arithmetic
    const LinkFeatureSet back = linkOn(map, l.rx, l.tx);
    EXPECT_TRUE(back.strictly_visible) << l.what << " (reversed)";
  }
  // Through the rock round the corner: still blocked.
  for (const Eigen::Vector3d& a : {kFloorRelayA, kWallAntenna, kCeilingAntenna}) {
    const LinkFeatureSet f = linkOn(map, a, kBranchRelay);
    EXPECT_TRUE(f.strictly_not_visible) << a.transpose();
    EXPECT_GT(f.n_occupied, 0);
    EXPECT_GT(f.diffraction_loss_db, 10.0) << a.transpose();
  }
}

TEST(SurfacePlanes, FloorRelayHeightIsItsHeightAboveTheFloor) {
  const LinkFeatureSet f = linkOn(scannedTunnel(true), kFloorRelayA, kRobot);
  ASSERT_TRUE(f.tx_floor_found);
  EXPECT_NEAR(f.tx_height_m, 0.3, 0.05);  // the floor plane, not the top of its voxel (0.5 m)
  ASSERT_TRUE(f.rx_floor_found);
  EXPECT_NEAR(f.rx_height_m, 0.9, 0.05);
  // The floor 0.3 m below the Fresnel zone of a 35 m link obstructs part of it:
  // a diffraction term, but no blocked line of sight (v < 0 here).
  EXPECT_LT(f.max_v, 0.0);
}

/// A drift with its surfaces inside voxels (floor z = 0.1, wall y = 2.1,
/// ceiling z = 3.2), scanned from above the floor every 0.5 m along x in
/// [0, 24] by a sensor at (x, 0, 1.6) whose hits are a 0.1 m grid on each
/// surface: every surface voxel is hit in every scan that sees it, so it is
/// occupied (OctoMap counts a voxel hit and crossed in one scan as hit).
void scanDriftSurfaces(OccupancyMap& map) {
  for (double x = 0.0; x <= 24.0; x += 0.5) {
    std::vector<Eigen::Vector3f> pts;
    for (double u = x - 0.5; u < x + 0.5; u += 0.1) {
      for (double y = -1.95; y < 2.1; y += 0.1) pts.emplace_back(float(u), float(y), 0.1f);   // floor
      for (double y = -1.95; y < 2.1; y += 0.1) pts.emplace_back(float(u), float(y), 3.2f);   // ceiling
      for (double z = 0.15; z < 3.2; z += 0.1) pts.emplace_back(float(u), 2.1f, float(z));   // wall
    }
    ASSERT_TRUE(map.insertScan({x, 0.0, 1.6}, pts));
  }
}

TEST(SurfacePlanes, KnownAnswerFloorRelaysWallAndCeilingAntennas) {
  MapParams off;
  off.surface_planes = false;
  OccupancyMap with, without(off);
  scanDriftSurfaces(with);
  scanDriftSurfaces(without);
  EXPECT_EQ(without.numSurfacePlanes(), 0u);
  const Eigen::Vector3d relay_a(1.0, 0.0, 0.4), relay_b(23.0, 0.3, 0.4);  // 0.3 m above the floor
  const Eigen::Vector3d wall(5.0, 2.05, 1.6);                            // 5 cm from the wall
  const Eigen::Vector3d ceiling(8.0, -0.5, 3.1);                         // 10 cm under the ceiling
  const Eigen::Vector3d robot(20.0, 0.0, 1.0);
  struct Link {
    const char* what;
    Eigen::Vector3d tx, rx;
  };
  for (const Link& l : {Link{"relay - relay", relay_a, relay_b}, Link{"wall - robot", wall, robot},
                        Link{"ceiling - robot", ceiling, robot}, Link{"ceiling - relay", ceiling, relay_b},
                        Link{"wall - relay", wall, relay_b}}) {
    // Solid voxels: the antenna's voxel (or the row of floor voxels the
    // relay-relay line runs through) holds surface hits: "blocked".
    const LinkFeatureSet old = linkOn(without, l.tx, l.rx);
    EXPECT_TRUE(old.strictly_not_visible) << l.what;
    EXPECT_GT(old.n_occupied, 0) << l.what;
    // Planes: the line stays on the air side of every surface.
    const LinkFeatureSet f = linkOn(with, l.tx, l.rx);
    EXPECT_TRUE(f.strictly_visible) << l.what << ": occupied " << f.n_occupied << " maybe " << f.n_maybe
                                    << " unknown " << f.n_unknown;
    EXPECT_NEAR(f.free_length_m, f.distance_m, 1e-4) << l.what;
  }
  EXPECT_GT(linkOn(without, relay_a, relay_b).n_occupied, 30);  // every floor voxel of the 22 m line
  // Through the wall into the rock behind it: blocked either way.
  const Eigen::Vector3d behind(12.0, 5.0, 1.0);
  for (const Eigen::Vector3d& a : {relay_a, wall, ceiling}) {
    EXPECT_TRUE(linkOn(with, a, behind).strictly_not_visible) << a.transpose();
    EXPECT_TRUE(linkOn(without, a, behind).strictly_not_visible) << a.transpose();
  }
  // Two-ray heights: the floor plane 0.1 m up, not the top face of its voxel (0.5 m).
  const LinkFeatureSet h = linkOn(with, relay_a, robot);
  EXPECT_NEAR(h.tx_height_m, 0.3, 1e-3);
  EXPECT_NEAR(h.rx_height_m, 0.9, 1e-3);
  EXPECT_NEAR(linkOn(without, relay_a, robot).tx_height_m, FeatureParams().min_antenna_height_m, 1e-9);
}

TEST(SurfacePlanes, EndClearanceFreesOnlyUnknownVoxelsBesideTheAntennas) {
  // Free corridor voxels except an unknown one at each end and one in the middle.
  OccupancyMap map;
  for (double x = 0.25; x < 10.0; x += 0.5) {
    if (x == 0.25 || x == 9.75 || x == 5.25) continue;
    ASSERT_TRUE(map.setVoxel({x, 0.25, 1.25}, VoxelClass::kFree));
  }
  const Eigen::Vector3d a(0.1, 0.25, 1.25), b(9.9, 0.25, 1.25);
  FeatureParams p;
  const LinkFeatureSet f = LinkFeatureExtractor(p).compute(map, a, b).value();
  EXPECT_EQ(f.n_unknown, 1);  // the middle one: unknown space between the radios stays unknown
  EXPECT_FALSE(f.strictly_visible);
  p.end_clearance_m = 0.0;
  EXPECT_EQ(LinkFeatureExtractor(p).compute(map, a, b).value().n_unknown, 3);
  ASSERT_TRUE(map.setVoxel({5.25, 0.25, 1.25}, VoxelClass::kFree));
  EXPECT_TRUE(LinkFeatureExtractor().compute(map, a, b).value().strictly_visible);
}

}  // namespace
}  // namespace propeml
