// Inputs found by the libFuzzer targets (test/fuzz) that crashed or hung,
// as unit tests (no roscore). Each input is also kept in the target's seed
// corpus (test/fuzz/corpus/<target>/regression-*), so CI's fuzz stage replays it.
#include <gtest/gtest.h>

#include "propeml/ros/conversions.h"

namespace propeml {
namespace {

// fuzz_pointcloud2, regression-timeout-width0-height4e9: a cloud of 0 x ~4e9
// points with point_step 0 and no data passed every size check (0 points need
// no data) and then walked ~4e9 empty rows: seconds of the integration
// thread per message. It is now an empty cloud, at once.
TEST(FuzzRegressions, CloudWithNoColumnsAndBillionsOfRowsIsEmpty) {
  sensor_msgs::PointCloud2 c;
  for (const char* name : {"x", "y", "z"}) {
    sensor_msgs::PointField f;
    f.name = name;
    f.offset = 0;
    f.datatype = sensor_msgs::PointField::FLOAT32;
    f.count = 1;
    c.fields.push_back(f);
  }
  c.point_step = 4;
  c.width = 0;
  c.height = 4000000000u;
  c.row_step = 0;
  auto pts = cloudToPoints(c, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(pts.ok()) << pts.error();
  EXPECT_TRUE(pts->empty());

  // Rows of a cloud with point_step 0 and points: still refused.
  c.width = 2;
  c.height = 1;
  c.point_step = 0;
  EXPECT_FALSE(cloudToPoints(c, Eigen::Isometry3d::Identity()).ok());
}

}  // namespace
}  // namespace propeml
