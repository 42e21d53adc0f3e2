// Our PCD reader against files written by PCL itself (all three encodings,
// extra fields, NaN points). A separate binary: PCL drags in VTK and OpenNI2,
// whose own static destructors trip ThreadSanitizer, so the core tests do not
// link it.
#include <gtest/gtest.h>

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>

#include "propeml/io/io.h"
#include "test_util.h"

namespace propeml {
namespace {

using test::tempDir;

TEST(PcdAgainstPcl, RoundTripAllThreeEncodings) {
  const auto tmp = tempDir();
  const std::string& dir = tmp.path();
  std::vector<Eigen::Vector3f> pts = {{1.5f, -2.25f, 3.0f}, {0, 0, 0}, {100.125f, 7, -1}};
  ASSERT_EQ(savePcd(dir + "/b.pcd", pts).error(), "");
  auto b = loadPcd(dir + "/b.pcd");
  ASSERT_TRUE(b) << b.error();
  EXPECT_EQ(b.value(), pts);

  pcl::PointCloud<pcl::PointXYZ> cloud;
  for (const auto& p : pts) cloud.push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  pcl::PCDWriter w;
  ASSERT_EQ(w.writeASCII(dir + "/a.pcd", cloud, 8), 0);
  ASSERT_EQ(w.writeBinaryCompressed(dir + "/c.pcd", cloud), 0);
  for (const char* name : {"/a.pcd", "/c.pcd"}) {
    auto r = loadPcd(dir + name);
    ASSERT_TRUE(r) << r.error();
    ASSERT_EQ(r->size(), pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) EXPECT_TRUE(r.value()[i].isApprox(pts[i], 1e-6f)) << name;
  }
}

TEST(PcdAgainstPcl, ExtraFieldsAndNaNPoints) {
  const auto tmp = tempDir();
  const std::string& dir = tmp.path();
  pcl::PointCloud<pcl::PointXYZI> cloud;
  for (int i = 0; i < 1000; ++i) {
    pcl::PointXYZI p;
    p.x = 0.5f * i;
    p.y = -0.25f * i;
    p.z = i % 7 == 0 ? std::numeric_limits<float>::quiet_NaN() : 1.0f + i;
    p.intensity = float(i % 13);
    cloud.push_back(p);
  }
  pcl::PCDWriter w;
  ASSERT_EQ(w.writeBinary(dir + "/b.pcd", cloud), 0);
  ASSERT_EQ(w.writeBinaryCompressed(dir + "/c.pcd", cloud), 0);
  ASSERT_EQ(w.writeASCII(dir + "/a.pcd", cloud), 0);
  for (const char* name : {"/b.pcd", "/c.pcd", "/a.pcd"}) {
    auto r = loadPcd(dir + name);
    ASSERT_TRUE(r) << r.error();
    ASSERT_EQ(r->size(), cloud.size()) << name;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      const auto& q = r.value()[i];
      EXPECT_NEAR(q.x(), cloud[i].x, 1e-4f) << name << " " << i;
      EXPECT_NEAR(q.y(), cloud[i].y, 1e-4f) << name << " " << i;
      if (std::isnan(cloud[i].z)) {
        EXPECT_TRUE(std::isnan(q.z())) << name << " " << i;
      } else {
        EXPECT_NEAR(q.z(), cloud[i].z, 1e-3f) << name << " " << i;
      }
    }
  }
}

}  // namespace
}  // namespace propeml
