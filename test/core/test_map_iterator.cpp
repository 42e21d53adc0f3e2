#include <gtest/gtest.h>

#include <limits>
#include <map>
#include <optional>
#include <set>
#include <tuple>

#include "propeml/map/map_iterator.h"

namespace propeml {
namespace {

using KeyTuple = std::tuple<int, int, int>;
KeyTuple tupleOf(const octomap::OcTreeKey& k) { return {int(k[0]), int(k[1]), int(k[2])}; }

/// Voxels set in a box of known keys that straddles block borders in x and
/// y (16 voxels = 8 m at 0.5 m; the origin is a block border): x in
/// [-9, 9.5), y in [-4.5, 4), z in [0, 2) m. The floor z in [0, 0.5) and
/// the wall x in [9, 9.5) are occupied, the rest free.
struct Fixture {
  OccupancyMap map;
  std::set<KeyTuple> known, occupied;
  Fixture() {
    const double r = map.resolution();
    for (double x = -9 + 0.5 * r; x < 9.5; x += r) {
      for (double y = -4.5 + 0.5 * r; y < 4; y += r) {
        for (double z = 0.5 * r; z < 2; z += r) {
          const bool occ = z < 0.5 || x > 9;
          EXPECT_TRUE(map.setVoxel({x, y, z}, occ ? VoxelClass::kOccupied : VoxelClass::kFree));
          const std::optional<octomap::OcTreeKey> k = map.keys().keyOf({x, y, z});
          EXPECT_TRUE(k);
          if (!k) continue;
          known.insert(tupleOf(*k));
          if (occ) occupied.insert(tupleOf(*k));
        }
      }
    }
  }
};

TEST(MapTileIterator, EmptyMapGivesNoTile) {
  OccupancyMap map;
  MapTileIterator it(map);
  EXPECT_TRUE(it.isPastEnd());
  EXPECT_TRUE(it.bounds().isEmpty());
  EXPECT_FALSE(it.keyBounds());
  ++it;  // harmless past the end
  EXPECT_TRUE(it.isPastEnd());
  EXPECT_TRUE(occupiedVoxels(map, 100).centres.empty());
  EXPECT_TRUE(map.setVoxel({0, 0, 0}, VoxelClass::kFree));  // no lock left behind
}

TEST(MapTileIterator, VisitsEveryKnownVoxelOnceInBlockAlignedTiles) {
  Fixture f;
  MapTileIterator it(f.map);
  EXPECT_TRUE(it.bounds().isApprox(f.map.knownBounds()));
  EXPECT_TRUE(it.bounds().isApprox(
      Eigen::AlignedBox3d(Eigen::Vector3d(-9, -4.5, 0), Eigen::Vector3d(9.5, 4, 2))));
  std::map<KeyTuple, VoxelClass> seen;
  std::size_t tiles = 0, columns = 0;
  std::set<std::pair<int, int>> tile_origins;
  for (; !it.isPastEnd(); ++it) {
    ++tiles;
    const ColumnTile& t = *it;
    // inside one block column: 16 x 16 at most, never across a block border
    EXPECT_EQ(int(t.minKey()[0]) / 16, int(t.maxKey()[0]) / 16);
    EXPECT_EQ(int(t.minKey()[1]) / 16, int(t.maxKey()[1]) / 16);
    EXPECT_TRUE(tile_origins.insert({int(t.minKey()[0]) / 16, int(t.minKey()[1]) / 16}).second);
    EXPECT_LE(t.numColumns(), ColumnTile::kMaxColumns);
    std::set<std::size_t> cols;
    std::size_t n_columns = 0;
    t.forEachColumn([&](const octomap::OcTreeKey& k, std::size_t col) {
      EXPECT_LT(col, ColumnTile::kMaxColumns);
      EXPECT_EQ(col, t.column(k));
      EXPECT_TRUE(cols.insert(col).second) << "column indices are distinct";
      ++n_columns;
    });
    EXPECT_EQ(n_columns, t.numColumns());
    columns += n_columns;
    int last_z = -1;
    t.forEachVoxel(it.view(), [&](const octomap::OcTreeKey& k, VoxelClass c, std::size_t col) {
      EXPECT_GE(int(k[2]), last_z) << "z outermost";
      last_z = k[2];
      EXPECT_EQ(col, t.column(k));
      EXPECT_TRUE(cols.count(col));
      EXPECT_TRUE(seen.emplace(tupleOf(k), c).second) << "visited twice";
    });
  }
  // x: keys -18 .. 18 from the centre, in the blocks -32.., -16.., 0.., 16.. (4 tiles);
  // y: keys -9 .. 7, in the blocks -16.., 0.. (2 tiles): 37 x 17 columns
  EXPECT_EQ(columns, 37u * 17u);
  EXPECT_EQ(tiles, 4u * 2u);
  EXPECT_EQ(seen.size(), f.known.size());
  for (const KeyTuple& k : f.known) {
    ASSERT_TRUE(seen.count(k));
    EXPECT_EQ(seen[k], f.occupied.count(k) ? VoxelClass::kOccupied : VoxelClass::kFree);
  }
  // past the end: the view is released, a writer on this thread goes on
  EXPECT_TRUE(f.map.setVoxel({20, 0, 0}, VoxelClass::kOccupied));
}

TEST(MapTileIterator, RegionKeepsTheVoxelsWhoseCentreLiesInIt) {
  Fixture f;
  // x in [0.2, 1.3]: centres 0.25, 0.75, 1.25; y in [-0.1, 0.1]: none (centres at +-0.25)
  EXPECT_TRUE(MapTileIterator(f.map, Eigen::AlignedBox3d(Eigen::Vector3d(0.2, -0.1, 0), Eigen::Vector3d(1.3, 0.1, 2)))
                  .isPastEnd());
  MapTileIterator it(f.map, Eigen::AlignedBox3d(Eigen::Vector3d(0.2, -0.3, 0.3), Eigen::Vector3d(1.3, 0.3, 0.8)));
  ASSERT_FALSE(it.isPastEnd());
  EXPECT_TRUE(
      it.bounds().isApprox(Eigen::AlignedBox3d(Eigen::Vector3d(0, -0.5, 0.5), Eigen::Vector3d(1.5, 0.5, 1))));
  std::set<KeyTuple> seen;
  for (; !it.isPastEnd(); ++it) {
    it->forEachVoxel(it.view(), [&](const octomap::OcTreeKey& k, VoxelClass, std::size_t) {
      const Eigen::Vector3d c = f.map.keys().centre(k);
      EXPECT_GE(c.x(), 0.2);
      EXPECT_LE(c.x(), 1.3);
      seen.insert(tupleOf(k));
    });
  }
  EXPECT_EQ(seen.size(), 3u * 2u * 1u);  // centres x 0.25, 0.75, 1.25; y -0.25, 0.25; z 0.75
  // a region around everything is the known bounds; outside / empty / NaN: nothing
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(MapTileIterator(f.map, Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-inf), Eigen::Vector3d::Constant(inf)))
                  .bounds()
                  .isApprox(f.map.knownBounds()));
  EXPECT_TRUE(MapTileIterator(f.map, Eigen::AlignedBox3d(Eigen::Vector3d(50, 50, 0), Eigen::Vector3d(60, 60, 1)))
                  .isPastEnd());
  EXPECT_TRUE(MapTileIterator(f.map, Eigen::AlignedBox3d()).isPastEnd());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(MapTileIterator(f.map, Eigen::AlignedBox3d(Eigen::Vector3d(nan, 0, 0), Eigen::Vector3d(1, 1, 1)))
                  .isPastEnd());
}

TEST(MapTileIterator, ABoolVisitStopsTheTile) {
  Fixture f;
  MapTileIterator it(f.map);
  int n = 0;
  const bool all = it->forEachVoxel(it.view(), [&](const octomap::OcTreeKey&, VoxelClass, std::size_t) {
    return ++n < 5;
  });
  EXPECT_FALSE(all);
  EXPECT_EQ(n, 5);
  int m = 0;
  EXPECT_FALSE(it->forEachColumn([&](const octomap::OcTreeKey&, std::size_t) { return ++m < 3; }));
  EXPECT_EQ(m, 3);
  it.releaseView();  // the lock is released: a writer on this thread goes on
  EXPECT_TRUE(f.map.setVoxel({0.25, 0.25, 0.25}, VoxelClass::kFree));
}

TEST(OccupiedVoxels, CentresOfEveryOccupiedVoxelUpToTheLimit) {
  Fixture f;
  const OccupiedVoxels all = occupiedVoxels(f.map, 1000000);
  EXPECT_FALSE(all.truncated);
  EXPECT_TRUE(all.bounds.isApprox(f.map.knownBounds()));
  std::set<KeyTuple> got;
  for (const Eigen::Vector3d& c : all.centres) {
    const std::optional<octomap::OcTreeKey> k = f.map.keys().keyOf(c);
    ASSERT_TRUE(k);
    EXPECT_TRUE(f.map.keys().centre(*k).isApprox(c));
    EXPECT_TRUE(got.insert(tupleOf(*k)).second);
  }
  EXPECT_EQ(got, f.occupied);
  const OccupiedVoxels few = occupiedVoxels(f.map, 7);
  EXPECT_TRUE(few.truncated);
  ASSERT_EQ(few.centres.size(), 7u);
  for (const Eigen::Vector3d& c : few.centres) EXPECT_EQ(f.map.classAt(c), VoxelClass::kOccupied);
  // the wall only (x > 9)
  const Eigen::AlignedBox3d wall(Eigen::Vector3d(9, -10, -10), Eigen::Vector3d(10, 10, 10));
  const OccupiedVoxels w = occupiedVoxels(f.map, 1000000, &wall);
  EXPECT_EQ(w.centres.size(), 17u * 4u);  // y 17 voxels x z 4
  for (const Eigen::Vector3d& c : w.centres) EXPECT_GT(c.x(), 9.0);
  EXPECT_TRUE(occupiedVoxels(f.map, 0).centres.empty());
  EXPECT_TRUE(occupiedVoxels(f.map, 0).truncated);
}

TEST(MapReadView, KnownBoundsAsTheViewSeesThem) {
  OccupancyMap map;
  {
    MapReadView v = map.read();
    EXPECT_TRUE(v.knownBounds().isEmpty());
    EXPECT_EQ(v.numKnownVoxels(), 0u);
  }
  ASSERT_TRUE(map.setVoxel({1.2, -3.4, 0.1}, VoxelClass::kOccupied));
  ASSERT_TRUE(map.setVoxel({-2.2, 5.1, 2.6}, VoxelClass::kFree));
  MapReadView v = map.read();
  EXPECT_EQ(v.numKnownVoxels(), 2u);
  EXPECT_TRUE(v.knownBounds().isApprox(
      Eigen::AlignedBox3d(Eigen::Vector3d(-2.5, -3.5, 0), Eigen::Vector3d(1.5, 5.5, 3))));
  const std::optional<KeyBox> keys = v.knownKeyBounds();
  ASSERT_TRUE(keys);
  EXPECT_TRUE(v.keys().centre(keys->lo).isApprox(Eigen::Vector3d(-2.25, -3.25, 0.25)));
  EXPECT_TRUE(v.keys().centre(keys->hi).isApprox(Eigen::Vector3d(1.25, 5.25, 2.75)));
}

}  // namespace
}  // namespace propeml
