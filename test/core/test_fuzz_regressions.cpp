// Inputs found by the libFuzzer targets (test/fuzz) that crashed or hung, as
// core tests. Each input is also kept in its target's seed corpus
// (test/fuzz/corpus/<target>/regression-*), so CI's fuzz stage replays it.
#include <gtest/gtest.h>

#include <vector>

#include "propeml/occupancy_map.h"

namespace propeml {
namespace {

// fuzz_pointcloud2, regression-crash-ray-of-float-length-0: a sensor origin on
// a voxel border (0) and a point 5.7e-29 m beside it, across the border. The
// ray's float length is 0, OctoMap's computeRayKeys divided by it and walked
// the voxels forever, writing past the end of its ray buffer (ASan:
// heap-buffer-overflow in KeyRay::addKey). A point within 1 mm of the origin
// is now a ray of length 0: one hit, in the origin's voxel.
TEST(FuzzRegressions, PointAHairAcrossAVoxelBorderFromTheOrigin) {
  for (const float d : {-5.7020719e-29f, 5.7020719e-29f, -1e-40f, -1e-12f}) {
    OccupancyMap map;
    const std::vector<Eigen::Vector3f> pts = {{0.0f, d, d}};
    auto r = map.insertScan(Eigen::Vector3d::Zero(), pts);
    ASSERT_TRUE(r.ok()) << r.error();
    EXPECT_EQ(r->points_used, 1u);
    EXPECT_EQ(r->voxels_updated, 1u) << "offset " << d;
    EXPECT_EQ(map.numKnownVoxels(), 1u) << "offset " << d;
    EXPECT_EQ(map.classAt(Eigen::Vector3d(0.1, 0.1, 0.1)), VoxelClass::kOccupied);
  }
  // Farther than 1 mm the ray is cast as before: the border is crossed.
  OccupancyMap map;
  auto r = map.insertScan(Eigen::Vector3d::Zero(), {{0.0f, -0.1f, 0.0f}});
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_EQ(map.classAt(Eigen::Vector3d(0.0, -0.1, 0.0)), VoxelClass::kOccupied);
}

}  // namespace
}  // namespace propeml
