// Inputs found by the libFuzzer targets (test/fuzz) that crashed or hung, as
// core tests. Each input is also kept in its target's seed corpus
// (test/fuzz/corpus/<target>/regression-*), so CI's fuzz stage replays it.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "propeml/models/models.h"
#include "propeml/map/occupancy_map.h"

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

// fuzz_model, regression-timeout-8x962-hidden-in-103-bytes: a 103-byte model
// file whose header asks for 8 hidden layers of 962 units. The reader built
// that network (7.4 M weights, Adam state, random initialisation: seconds
// under ASan, 100+ MB) before finding that the file holds no weights. It now
// reads and checks the whole file first; the fuzz stage of CI replays this
// input with a 10 s limit.
TEST(FuzzRegressions, AModelFileAskingForAHugeNetworkIsRefusedFromItsContent) {
  const std::string path = ::testing::TempDir() + "/propeml_huge_header.model";
  {
    std::ofstream out(path, std::ios::binary);
    out << "propeml-model/1\nmodel nn_all\npropeml-mlp/1\ninputs 1\nhidden 962\nlayers 8\ntrained 1\n"
           "target 7-0.626692101\n";
  }
  auto m = loadModel(path);
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().find(path), std::string::npos) << m.error();
  // The same header with the right input count, statistics and a weight
  // count that does not match: refused before any network is built.
  {
    std::ofstream out(path, std::ios::binary);
    out << "propeml-model/1\nmodel nn_vis\npropeml-mlp/1\ninputs 3\nhidden 1024\nlayers 8\ntrained 1\n"
           "target 70 10\nx_mean 0 0 0\nx_std 1 1 1\nparameters 5 1 2 3 4 5\nend\n";
  }
  m = loadModel(path);
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().find("parameter count"), std::string::npos) << m.error();
}

}  // namespace
}  // namespace propeml
