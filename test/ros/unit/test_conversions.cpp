// Unit tests of the ROS <-> core conversions (no roscore).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <vector>

#include "propeml/ros/conversions.h"
#include "test_util.h"

namespace propeml {
namespace {

using sensor_msgs::PointCloud2;
using sensor_msgs::PointField;

using test::kNaNf;

Eigen::Isometry3d someTransform() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, 2.0, 3.0).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1.5, -2.0, 3.25);
  return T;
}

std::vector<Eigen::Vector3f> somePoints() {
  return {{1.0f, 0.0f, 0.0f}, {0.0f, 2.0f, 0.0f}, {-3.5f, 4.25f, 10.0f}, {100.0f, -50.0f, 0.5f}, {0.0f, 0.0f, 0.0f}};
}

PointField makeField(const char* name, std::uint32_t offset, std::uint8_t type) {
  PointField f;
  f.name = name;
  f.offset = offset;
  f.datatype = type;
  f.count = 1;
  return f;
}

template <typename T>
void put(PointCloud2& c, std::size_t at, T v) {
  ASSERT_LE(at + sizeof(T), c.data.size());
  std::memcpy(c.data.data() + at, &v, sizeof(T));
}

template <typename T>
T get(const PointCloud2& c, std::size_t at) {
  T v{};
  EXPECT_LE(at + sizeof(T), c.data.size());
  if (at + sizeof(T) <= c.data.size()) std::memcpy(&v, c.data.data() + at, sizeof(T));
  return v;
}

// ---------------------------------------------------------------------------
// pointsToCloud

TEST(PointsToCloud, Layout) {
  const auto pts = somePoints();
  const PointCloud2 c = pointsToCloud(pts, "velodyne");
  EXPECT_EQ(c.header.frame_id, "velodyne");
  EXPECT_EQ(c.height, 1u);
  EXPECT_EQ(c.width, pts.size());
  ASSERT_EQ(c.fields.size(), 3u);
  const char* names[3] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(c.fields[i].name, names[i]);
    EXPECT_EQ(c.fields[i].offset, 4u * i);
    EXPECT_EQ(c.fields[i].datatype, PointField::FLOAT32);
    EXPECT_EQ(c.fields[i].count, 1u);
  }
  EXPECT_EQ(c.point_step, 12u);
  EXPECT_EQ(c.row_step, 12u * pts.size());
  EXPECT_EQ(c.data.size(), 12u * pts.size());
  EXPECT_FALSE(c.is_bigendian);
  EXPECT_TRUE(c.is_dense);
  EXPECT_EQ(get<float>(c, 2 * 12 + 4), 4.25f);
}

TEST(PointsToCloud, NaNPointMakesItNotDense) {
  const PointCloud2 c = pointsToCloud({{1.0f, 2.0f, 3.0f}, {kNaNf, 0.0f, 0.0f}}, "f");
  EXPECT_FALSE(c.is_dense);
}

// ---------------------------------------------------------------------------
// cloudToPoints

TEST(CloudToPoints, RoundTripWithIdentity) {
  const auto pts = somePoints();
  const auto r = cloudToPoints(pointsToCloud(pts, "f"), Eigen::Isometry3d::Identity());
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->size(), pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) EXPECT_EQ((*r)[i], pts[i]) << i;
}

TEST(CloudToPoints, AppliesRotationAndTranslation) {
  const auto pts = somePoints();
  const Eigen::Isometry3d T = someTransform();
  const auto r = cloudToPoints(pointsToCloud(pts, "f"), T);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->size(), pts.size());
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d t = T.translation();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3d want = R * pts[i].cast<double>() + t;
    EXPECT_LT(((*r)[i].cast<double>() - want).norm(), 1e-4 * (1.0 + want.norm())) << i;
  }
  // not just a translation: the rotation is applied (and not its inverse)
  const Eigen::Vector3d p0 = (*r)[0].cast<double>();
  EXPECT_GT((p0 - (pts[0].cast<double>() + t)).norm(), 0.1);
  EXPECT_GT((p0 - (R.transpose() * pts[0].cast<double>() + t)).norm(), 0.1);
  // rotation-then-translation, not translation-then-rotation: the origin maps to t
  EXPECT_LT(((*r)[4].cast<double>() - t).norm(), 1e-5);
}

TEST(CloudToPoints, Float64FieldsInAnyOrderWithPaddingAndRows) {
  // 2 rows x 2 points; z, y, x FLOAT64 at offsets 0, 8, 16, an intensity
  // FLOAT32 at 24, point_step 32, row_step padded to 72.
  PointCloud2 c;
  c.height = 2;
  c.width = 2;
  c.fields = {makeField("z", 0, PointField::FLOAT64), makeField("y", 8, PointField::FLOAT64),
              makeField("x", 16, PointField::FLOAT64), makeField("intensity", 24, PointField::FLOAT32)};
  c.point_step = 32;
  c.row_step = 72;
  c.data.assign(c.row_step * c.height, 0xAB);  // padding is garbage
  const std::vector<Eigen::Vector3d> pts = {{1.25, -2.5, 3.0}, {4.0, 5.5, -6.0}, {7.0, 8.0, 9.5}, {-10.0, 0.125, 0.0}};
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const std::size_t at = (i / 2) * c.row_step + (i % 2) * c.point_step;
    put<double>(c, at + 0, pts[i].z());
    put<double>(c, at + 8, pts[i].y());
    put<double>(c, at + 16, pts[i].x());
    put<float>(c, at + 24, 99.0f);
  }
  const Eigen::Isometry3d T = someTransform();
  const auto r = cloudToPoints(c, T);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->size(), 4u);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3d want = T * pts[i];
    EXPECT_LT(((*r)[i].cast<double>() - want).norm(), 1e-4 * (1.0 + want.norm())) << i;
  }
}

TEST(CloudToPoints, MixedFloat32AndExtraFields) {
  // x, y, z FLOAT32 after an 8-byte timestamp, point_step 24 (e.g. an Ouster layout)
  PointCloud2 c;
  c.height = 1;
  c.width = 2;
  c.fields = {makeField("t", 0, PointField::FLOAT64), makeField("x", 8, PointField::FLOAT32),
              makeField("y", 12, PointField::FLOAT32), makeField("z", 16, PointField::FLOAT32)};
  c.point_step = 24;
  c.row_step = 48;
  c.data.assign(48, 0);
  put<float>(c, 8, 1.0f);
  put<float>(c, 12, 2.0f);
  put<float>(c, 16, 3.0f);
  put<float>(c, 24 + 8, -1.0f);
  put<float>(c, 24 + 12, -2.0f);
  put<float>(c, 24 + 16, -3.0f);
  const auto r = cloudToPoints(c, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ((*r)[0], Eigen::Vector3f(1.0f, 2.0f, 3.0f));
  EXPECT_EQ((*r)[1], Eigen::Vector3f(-1.0f, -2.0f, -3.0f));
}

TEST(CloudToPoints, MissingZFieldIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.fields.pop_back();  // no z
  const auto r = cloudToPoints(c, Eigen::Isometry3d::Identity());
  EXPECT_FALSE(r.ok());
  EXPECT_FALSE(r.error().empty());
}

TEST(CloudToPoints, NoFieldsIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.fields.clear();
  EXPECT_FALSE(cloudToPoints(c, Eigen::Isometry3d::Identity()).ok());
}

TEST(CloudToPoints, OtherFieldTypeIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.fields[1].datatype = PointField::INT32;
  const auto r = cloudToPoints(c, Eigen::Isometry3d::Identity());
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.error().find('y'), std::string::npos) << r.error();
}

TEST(CloudToPoints, TruncatedDataIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.data.resize(c.data.size() - 1);  // width * point_step > data
  const auto r = cloudToPoints(c, Eigen::Isometry3d::Identity());
  EXPECT_FALSE(r.ok());
  EXPECT_FALSE(r.error().empty());
}

TEST(CloudToPoints, MissingRowIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.height = 2;  // the data holds one row only
  EXPECT_FALSE(cloudToPoints(c, Eigen::Isometry3d::Identity()).ok());
}

TEST(CloudToPoints, RowStepShorterThanTheRowIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.row_step = c.point_step * c.width - 1;
  EXPECT_FALSE(cloudToPoints(c, Eigen::Isometry3d::Identity()).ok());
}

TEST(CloudToPoints, PointStepSmallerThanAFieldIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.point_step = 8;  // z at offset 8 does not fit
  c.row_step = 8 * c.width;
  const auto r = cloudToPoints(c, Eigen::Isometry3d::Identity());
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.error().find('z'), std::string::npos) << r.error();
}

TEST(CloudToPoints, Float64FieldOverrunningPointStepIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.fields[2].datatype = PointField::FLOAT64;  // z: 8 bytes at offset 8 > point_step 12
  EXPECT_FALSE(cloudToPoints(c, Eigen::Isometry3d::Identity()).ok());
}

TEST(CloudToPoints, BigEndianIsAnError) {
  PointCloud2 c = pointsToCloud(somePoints(), "f");
  c.is_bigendian = true;
  EXPECT_FALSE(cloudToPoints(c, Eigen::Isometry3d::Identity()).ok());
}

TEST(CloudToPoints, EmptyCloudGivesNoPoints) {
  const auto r = cloudToPoints(pointsToCloud({}, "f"), someTransform());
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_TRUE(r->empty());
}

TEST(CloudToPoints, NaNPointsAreKept) {
  const std::vector<Eigen::Vector3f> pts = {{1.0f, 2.0f, 3.0f}, {kNaNf, kNaNf, kNaNf}, {4.0f, 5.0f, 6.0f}};
  const Eigen::Isometry3d T = someTransform();
  const auto r = cloudToPoints(pointsToCloud(pts, "f"), T);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->size(), 3u);
  EXPECT_FALSE((*r)[1].allFinite());
  EXPECT_TRUE(std::isnan((*r)[1].x()));
  EXPECT_LT(((*r)[0].cast<double>() - T * pts[0].cast<double>()).norm(), 1e-4);
  EXPECT_LT(((*r)[2].cast<double>() - T * pts[2].cast<double>()).norm(), 1e-4);
}

// ---------------------------------------------------------------------------
// toMsg(LinkFeatureSet)

TEST(ToMsg, CopiesEveryLinkFeature) {
  LinkFeatureSet f;
  f.distance_m = 12.5;
  f.log10_distance = 1.0969;
  f.n_free = 3;
  f.n_occupied = 4;
  f.n_maybe = 5;
  f.n_unknown = 6;
  f.free_length_m = 1.25;
  f.occupied_length_m = 2.25;
  f.maybe_length_m = 3.25;
  f.unknown_length_m = 4.25;
  f.not_free_length_m = 9.75;
  f.strictly_visible = true;
  f.strictly_not_visible = false;
  f.tx_height_m = 0.75;
  f.rx_height_m = 0.85;
  f.tx_floor_found = true;
  f.rx_floor_found = false;
  f.reflection_loss_db = -7.5;
  f.max_v = 0.625;
  f.max_v_distance_m = 6.5;
  f.diffraction_loss_db = 11.5;
  f.fresnel_radius_m = 0.95;
  const propeml::LinkFeatures m = toMsg(f);
  EXPECT_EQ(m.distance_m, 12.5);
  EXPECT_EQ(m.log10_distance, 1.0969);
  EXPECT_EQ(m.n_free, 3);
  EXPECT_EQ(m.n_occupied, 4);
  EXPECT_EQ(m.n_maybe, 5);
  EXPECT_EQ(m.n_unknown, 6);
  EXPECT_EQ(m.free_length_m, 1.25);
  EXPECT_EQ(m.occupied_length_m, 2.25);
  EXPECT_EQ(m.maybe_length_m, 3.25);
  EXPECT_EQ(m.unknown_length_m, 4.25);
  EXPECT_EQ(m.not_free_length_m, 9.75);
  EXPECT_TRUE(m.strictly_visible);
  EXPECT_FALSE(m.strictly_not_visible);
  EXPECT_EQ(m.tx_height_m, 0.75);
  EXPECT_EQ(m.rx_height_m, 0.85);
  EXPECT_TRUE(m.tx_floor_found);
  EXPECT_FALSE(m.rx_floor_found);
  EXPECT_EQ(m.reflection_loss_db, -7.5);
  EXPECT_EQ(m.max_v, 0.625);
  EXPECT_EQ(m.max_v_distance_m, 6.5);
  EXPECT_EQ(m.diffraction_loss_db, 11.5);
  EXPECT_EQ(m.fresnel_radius_m, 0.95);

  // the booleans the other way round (a constant true / false would pass one of the two)
  f.strictly_visible = false;
  f.strictly_not_visible = true;
  f.tx_floor_found = false;
  f.rx_floor_found = true;
  const propeml::LinkFeatures m2 = toMsg(f);
  EXPECT_FALSE(m2.strictly_visible);
  EXPECT_TRUE(m2.strictly_not_visible);
  EXPECT_FALSE(m2.tx_floor_found);
  EXPECT_TRUE(m2.rx_floor_found);
}

// ---------------------------------------------------------------------------
// signalMapToCloud

SignalMap someSignalMap() {
  SignalMap m;
  const double rss[4] = {-100.0, -65.0, -30.0, -85.5};
  const Eigen::Vector3d pos[4] = {{1.5, 2.5, 0.5}, {-3.0, 4.0, 1.25}, {10.0, -20.0, 3.5}, {0.0, 0.0, -1.0}};
  for (int i = 0; i < 4; ++i) {
    SignalCell c;
    c.position = pos[i];
    c.rss_dbm = rss[i];
    c.best_radio = 0;
    c.connected = rss[i] >= -85.0;
    m.cells.push_back(c);
  }
  return m;
}

const PointField* findField(const PointCloud2& c, const std::string& name) {
  for (const auto& f : c.fields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

TEST(SignalMapToCloud, FieldsAndLayout) {
  const SignalMap m = someSignalMap();
  const PointCloud2 c = signalMapToCloud(m, TopViewParams(), "map");
  EXPECT_EQ(c.header.frame_id, "map");
  EXPECT_EQ(c.height, 1u);
  EXPECT_EQ(c.width, m.cells.size());
  ASSERT_EQ(c.fields.size(), 7u);
  const char* names[7] = {"x", "y", "z", "rss_dbm", "rgb", "rss_std_db", "p_link"};
  std::set<std::uint32_t> offsets;
  for (int i = 0; i < 7; ++i) {
    const PointField* f = findField(c, names[i]);
    ASSERT_NE(f, nullptr) << names[i];
    EXPECT_EQ(f->datatype, PointField::FLOAT32) << names[i];
    EXPECT_EQ(f->count, 1u) << names[i];
    EXPECT_LE(f->offset + 4, c.point_step) << names[i];
    EXPECT_EQ(f->offset % 4, 0u) << names[i];
    offsets.insert(f->offset);
  }
  EXPECT_EQ(offsets.size(), 7u);  // no two fields overlap
  EXPECT_GE(c.point_step, 28u);
  EXPECT_GE(c.row_step, c.point_step * c.width);
  EXPECT_GE(c.data.size(), std::size_t(c.row_step) * c.height);
  EXPECT_FALSE(c.is_bigendian);
}

TEST(SignalMapToCloud, ValuesRoundTrip) {
  const SignalMap m = someSignalMap();
  const PointCloud2 c = signalMapToCloud(m, TopViewParams(), "map");
  // x, y, z through the generic reader
  const auto pts = cloudToPoints(c, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(pts.ok()) << pts.error();
  ASSERT_EQ(pts->size(), m.cells.size());
  const PointField* rss = findField(c, "rss_dbm");
  ASSERT_NE(rss, nullptr);
  for (std::size_t i = 0; i < m.cells.size(); ++i) {
    EXPECT_EQ((*pts)[i], m.cells[i].position.cast<float>()) << i;
    EXPECT_EQ(get<float>(c, i * c.point_step + rss->offset), float(m.cells[i].rss_dbm)) << i;
  }
}

TEST(SignalMapToCloud, RgbIsPackedAsRvizExpects) {
  // rviz (and PCL's PointXYZRGB) read a FLOAT32 "rgb" field as the 4 bytes
  // b, g, r, (a) in memory (little-endian uint32 0x00RRGGBB).
  const SignalMap m = someSignalMap();
  TopViewParams colours;
  colours.rss_min_dbm = -100.0;
  colours.rss_max_dbm = -30.0;
  const PointCloud2 c = signalMapToCloud(m, colours, "map");
  const PointField* rgb = findField(c, "rgb");
  ASSERT_NE(rgb, nullptr);
  std::set<std::uint32_t> distinct;
  for (std::size_t i = 0; i < m.cells.size(); ++i) {
    const Rgb want = rssColor(m.cells[i].rss_dbm, colours.rss_min_dbm, colours.rss_max_dbm);
    const std::size_t at = i * c.point_step + rgb->offset;
    EXPECT_EQ(c.data[at + 0], want.b) << i;
    EXPECT_EQ(c.data[at + 1], want.g) << i;
    EXPECT_EQ(c.data[at + 2], want.r) << i;
    const std::uint32_t packed = get<std::uint32_t>(c, at);
    EXPECT_EQ(packed & 0xFFFFFFu, (std::uint32_t(want.r) << 16) | (std::uint32_t(want.g) << 8) | want.b) << i;
    // the float reinterpretation rviz does gives back the same bits
    const float as_float = get<float>(c, at);
    std::uint32_t bits;
    std::memcpy(&bits, &as_float, 4);
    EXPECT_EQ(bits, packed);
    distinct.insert(packed & 0xFFFFFFu);
  }
  EXPECT_GE(distinct.size(), 3u);  // the colour depends on the rss
}

TEST(SignalMapToCloud, ColourScaleFollowsTheParams) {
  SignalMap m;
  SignalCell cell;
  cell.rss_dbm = -60.0;
  m.cells.push_back(cell);
  TopViewParams a, b;
  a.rss_min_dbm = -100.0;
  a.rss_max_dbm = -60.0;  // -60: the strong end
  b.rss_min_dbm = -60.0;
  b.rss_max_dbm = -20.0;  // -60: the weak end
  const PointCloud2 ca = signalMapToCloud(m, a, "map"), cb = signalMapToCloud(m, b, "map");
  ASSERT_NE(findField(ca, "rgb"), nullptr);
  const std::size_t at = findField(ca, "rgb")->offset;
  const Rgb wa = rssColor(-60.0, -100.0, -60.0), wb = rssColor(-60.0, -60.0, -20.0);
  ASSERT_NE(wa, wb);
  EXPECT_EQ(ca.data[at + 2], wa.r);
  EXPECT_EQ(ca.data[at + 0], wa.b);
  EXPECT_EQ(cb.data[at + 2], wb.r);
  EXPECT_EQ(cb.data[at + 0], wb.b);
}

TEST(SignalMapToCloud, EmptyMap) {
  const PointCloud2 c = signalMapToCloud(SignalMap(), TopViewParams(), "map");
  EXPECT_EQ(c.width, 0u);
  EXPECT_EQ(c.fields.size(), 7u);
  EXPECT_TRUE(c.data.empty());
  const auto pts = cloudToPoints(c, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(pts.ok()) << pts.error();
  EXPECT_TRUE(pts->empty());
}

TEST(ToEigen, Point) {
  geometry_msgs::Point p;
  p.x = 1.5;
  p.y = -2.5;
  p.z = 3.75;
  EXPECT_EQ(toEigen(p), Eigen::Vector3d(1.5, -2.5, 3.75));
}

TEST(SignalMapToCloud, FieldsCarryRssStdAndLinkProbability) {
  SignalMap m;
  SignalCell a;
  a.position = Eigen::Vector3d(1.0, 2.0, 0.5);
  a.rss_dbm = -60.0;
  a.rss_std_db = 4.5;
  a.p_link = 0.97;
  SignalCell b = a;
  b.position.x() = 3.0;
  b.p_link = 0.25;
  m.cells = {a, b};
  const sensor_msgs::PointCloud2 c = signalMapToCloud(m, TopViewParams(), "map");
  EXPECT_EQ(c.header.frame_id, "map");
  ASSERT_EQ(c.width, 2u);
  const std::vector<std::string> names = {"x", "y", "z", "rss_dbm", "rgb", "rss_std_db", "p_link"};
  ASSERT_EQ(c.fields.size(), names.size());
  for (std::size_t i = 0; i < names.size(); ++i) EXPECT_EQ(c.fields[i].name, names[i]);
  ASSERT_EQ(c.data.size(), std::size_t(c.point_step) * 2);
  auto at = [&c](std::size_t point, const std::string& name) {
    for (const auto& f : c.fields) {
      if (f.name != name) continue;
      float v;
      std::memcpy(&v, c.data.data() + point * c.point_step + f.offset, 4);
      return v;
    }
    ADD_FAILURE() << "no field " << name;
    return 0.0f;
  };
  EXPECT_FLOAT_EQ(at(0, "x"), 1.0f);
  EXPECT_FLOAT_EQ(at(1, "x"), 3.0f);
  EXPECT_FLOAT_EQ(at(0, "rss_dbm"), -60.0f);
  EXPECT_FLOAT_EQ(at(0, "rss_std_db"), 4.5f);
  EXPECT_FLOAT_EQ(at(0, "p_link"), 0.97f);
  EXPECT_FLOAT_EQ(at(1, "p_link"), 0.25f);
}

geometry_msgs::Quaternion quat(double x, double y, double z, double w) {
  geometry_msgs::Quaternion q;
  q.x = x;
  q.y = y;
  q.z = z;
  q.w = w;
  return q;
}

TEST(CheckPose, FiniteUnitPosesPassAndTheRestIsNamed) {
  const Eigen::Vector3d t(1.0, -2.0, 3.0);
  EXPECT_EQ(checkPose(t, quat(0, 0, 0, 1)).error(), "");
  EXPECT_EQ(checkPose(t, quat(0.5, 0.5, 0.5, 0.5)).error(), "");
  EXPECT_EQ(checkPose(t, quat(0, 0, 0, 1.004)).error(), "");  // |q|^2 = 1.008: within tf2's tolerance (normalised)
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(checkPose(Eigen::Vector3d(nan, 0, 0), quat(0, 0, 0, 1)).error(), "non-finite translation");
  EXPECT_EQ(checkPose(Eigen::Vector3d(0, inf, 0), quat(0, 0, 0, 1)).error(), "non-finite translation");
  EXPECT_EQ(checkPose(t, quat(nan, 0, 0, 1)).error(), "non-finite rotation");
  EXPECT_EQ(checkPose(t, quat(0, 0, -inf, 1)).error(), "non-finite rotation");
  EXPECT_NE(checkPose(t, quat(0, 0, 0, 0)).error().find("not a unit quaternion"), std::string::npos);  // zero
  EXPECT_NE(checkPose(t, quat(0, 0, 0, 2)).error().find("norm 2.0"), std::string::npos);
  EXPECT_NE(checkPose(t, quat(0, 0, 0, 1.006)).error().find("not a unit quaternion"), std::string::npos);  // |q|^2 1.012
}

TEST(StampAhead, OnlyStampsBeyondTheToleranceAreAhead) {
  const ros::Time now(5000.0);
  EXPECT_FALSE(stampAhead(ros::Time(4000.0), now));
  EXPECT_FALSE(stampAhead(now, now));
  EXPECT_FALSE(stampAhead(now + ros::Duration(kMaxStampAhead_s - 0.01), now));
  EXPECT_TRUE(stampAhead(now + ros::Duration(kMaxStampAhead_s + 0.01), now));
  EXPECT_TRUE(stampAhead(ros::Time(4.0e9), now));
  // ROS time 0: a simulated clock not received yet, nothing is ahead
  EXPECT_FALSE(stampAhead(ros::Time(4.0e9), ros::Time()));
}

/// Clouds whose sizes or fields lie are refused with a reason, never read out of bounds.
TEST(CloudToPoints, LyingSizesAreRefused) {
  const sensor_msgs::PointCloud2 good = pointsToCloud(somePoints(), "lidar");
  ASSERT_TRUE(cloudToPoints(good, Eigen::Isometry3d::Identity()));
  std::vector<std::pair<std::string, sensor_msgs::PointCloud2>> bad;
  auto add = [&](const std::string& name, auto change) {
    sensor_msgs::PointCloud2 c = good;
    change(c);
    bad.emplace_back(name, c);
  };
  add("data short of width x height", [](PointCloud2& c) { c.data.resize(c.data.size() - 1); });
  add("point_step 0", [](PointCloud2& c) { c.point_step = 0; });
  add("row_step below width x point_step", [](PointCloud2& c) { c.row_step -= 1; });
  add("x beyond point_step", [](PointCloud2& c) { c.fields[0].offset = c.point_step; });
  add("z ends beyond point_step", [](PointCloud2& c) { c.fields[2].offset = c.point_step - 2; });
  add("FLOAT64 z beyond point_step", [](PointCloud2& c) { c.fields[2].datatype = PointField::FLOAT64; });
  add("no z", [](PointCloud2& c) { c.fields.pop_back(); });
  add("INT32 x", [](PointCloud2& c) { c.fields[0].datatype = PointField::INT32; });
  add("big-endian", [](PointCloud2& c) { c.is_bigendian = true; });
  add("4e9 rows", [](PointCloud2& c) {
    c.width = 1;
    c.height = 4000000000u;
    c.row_step = c.point_step;
  });
  add("2^32-1 x 2^32-1 points", [](PointCloud2& c) { c.width = c.height = 0xffffffffu; });
  for (const auto& [name, c] : bad) {
    auto r = cloudToPoints(c, Eigen::Isometry3d::Identity());
    EXPECT_FALSE(r) << name;
    if (!r) {
      EXPECT_FALSE(r.error().empty()) << name;
    }
  }
  // no point (width 0) whatever the data: an empty scan
  PointCloud2 empty = good;
  empty.width = 0;
  auto r = cloudToPoints(empty, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->empty());
}

}  // namespace
}  // namespace propeml
