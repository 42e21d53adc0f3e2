// Unit tests of the node's rviz markers (pure functions, no roscore).
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "propeml/ros/markers.h"

namespace propeml {
namespace {

std_msgs::Header header() {
  std_msgs::Header h;
  h.frame_id = "map";
  h.stamp = ros::Time(1234, 5);
  return h;
}

SignalMap twoCellMap() {
  SignalMap m;
  m.resolution_m = 2.0;
  m.connectivity_threshold_dbm = -85.0;
  m.radios.push_back({"base", Eigen::Vector3d(1.0, 2.0, 1.5), 20.0});
  m.radios.push_back({"relay1", Eigen::Vector3d(10.0, 2.0, 1.5), 10.0});
  SignalCell a;
  a.position = Eigen::Vector3d(2.0, 2.0, 0.7);
  a.rss_dbm = -40.0;
  a.connected = true;
  a.p_link = 0.99;
  SignalCell b;
  b.position = Eigen::Vector3d(4.0, 2.0, 0.4);
  b.rss_dbm = -95.0;
  b.connected = false;
  b.p_link = 0.1;
  m.cells = {a, b, a};
  return m;
}

const visualization_msgs::Marker* find(const visualization_msgs::MarkerArray& arr, const std::string& ns, int id) {
  for (const auto& m : arr.markers) {
    if (m.ns == ns && m.id == id) return &m;
  }
  return nullptr;
}

TEST(SignalMapMarkers, CellsSplitByLinkColouredByRssRadiosLabelled) {
  const SignalMap m = twoCellMap();
  const TopViewParams tv;
  const Eigen::AlignedBox3d box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(20, 30, 5));
  const auto arr = signalMapMarkers(m, box, tv, "nn_all", header());
  std::set<std::pair<std::string, int>> ids;
  for (const auto& mk : arr.markers) {
    EXPECT_TRUE(ids.insert({mk.ns, mk.id}).second) << "duplicate marker " << mk.ns << " " << mk.id;
    EXPECT_EQ(mk.header.frame_id, "map");
    EXPECT_EQ(mk.header.stamp, ros::Time(1234, 5));
    EXPECT_NEAR(mk.pose.orientation.w, mk.type == visualization_msgs::Marker::CUBE_LIST ? 1.0 : mk.pose.orientation.w,
                1e-12);
  }
  const auto* link = find(arr, "rss_link", 0);
  const auto* nolink = find(arr, "rss_no_link", 0);
  ASSERT_TRUE(link && nolink);
  ASSERT_EQ(link->points.size(), 2u);
  ASSERT_EQ(link->colors.size(), 2u);
  ASSERT_EQ(nolink->points.size(), 1u);
  EXPECT_EQ(link->action, visualization_msgs::Marker::ADD);
  EXPECT_DOUBLE_EQ(link->scale.x, 2.0 * 0.95);
  EXPECT_DOUBLE_EQ(nolink->points[0].x, 4.0);
  EXPECT_FLOAT_EQ(link->colors[0].a, 0.9f);
  EXPECT_FLOAT_EQ(nolink->colors[0].a, 0.3f);
  const Rgb strong = rssColor(-40.0, tv.rss_min_dbm, tv.rss_max_dbm);
  EXPECT_FLOAT_EQ(link->colors[0].r, float(strong.r) / 255.0f);
  EXPECT_FLOAT_EQ(link->colors[0].g, float(strong.g) / 255.0f);
  // p_link: every cell, 0.15 m above, coloured by its probability
  const auto* pl = find(arr, "p_link", 0);
  ASSERT_TRUE(pl);
  ASSERT_EQ(pl->points.size(), 3u);
  EXPECT_NEAR(pl->points[1].z, 0.4 + 0.15, 1e-9);
  const Rgb likely = linkProbabilityColor(0.99), unlikely = linkProbabilityColor(0.1);
  EXPECT_FLOAT_EQ(pl->colors[0].g, float(likely.g) / 255.0f);
  EXPECT_FLOAT_EQ(pl->colors[1].r, float(unlikely.r) / 255.0f);
  EXPECT_GT(likely.g, likely.r);      // green
  EXPECT_GT(unlikely.r, unlikely.g);  // red
  // legend: beside the box's +x side, at the lowest cell's height, a bar of 20 and 5 + 1 labels
  const auto* bar = find(arr, "legend", 0);
  ASSERT_TRUE(bar);
  ASSERT_EQ(bar->points.size(), 20u);
  EXPECT_DOUBLE_EQ(bar->points[0].x, 23.0);
  EXPECT_DOUBLE_EQ(bar->points[0].z, 0.4);
  for (int i = 1; i <= 5; ++i) ASSERT_TRUE(find(arr, "legend", i)) << i;
  EXPECT_NE(find(arr, "legend", 1)->text.find("dBm"), std::string::npos);
  const auto* title = find(arr, "legend", 10);
  ASSERT_TRUE(title);
  EXPECT_NE(title->text.find("nn_all"), std::string::npos) << title->text;
  EXPECT_NE(title->text.find("-85 dBm"), std::string::npos) << title->text;
  // radios: sphere + label each
  for (int i = 0; i < 2; ++i) {
    const auto* s = find(arr, "radios", 2 * i);
    const auto* t = find(arr, "radios", 2 * i + 1);
    ASSERT_TRUE(s && t);
    EXPECT_EQ(s->type, visualization_msgs::Marker::SPHERE);
    EXPECT_DOUBLE_EQ(s->pose.position.x, m.radios[i].position.x());
    EXPECT_EQ(t->type, visualization_msgs::Marker::TEXT_VIEW_FACING);
    EXPECT_NE(t->text.find(m.radios[i].id), std::string::npos);
    EXPECT_GT(t->pose.position.z, s->pose.position.z);
  }
  EXPECT_EQ(arr.markers.size(), 2u + 1u + 1u + 5u + 1u + 4u);  // cells, p_link, bar, labels, title, radios
}

TEST(SignalMapMarkers, EmptyCellListsAreDeletesAndAnEmptyBoxIsNoCrash) {
  SignalMap m;
  const auto arr = signalMapMarkers(m, Eigen::AlignedBox3d(), TopViewParams(), "visibility", header());
  const auto* link = find(arr, "rss_link", 0);
  ASSERT_TRUE(link);
  EXPECT_EQ(link->action, visualization_msgs::Marker::DELETE);
  EXPECT_EQ(find(arr, "rss_no_link", 0)->action, visualization_msgs::Marker::DELETE);
  for (const auto& mk : arr.markers) {
    for (const auto& p : mk.points) EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
  }
}

/// A box room scanned from its centre: the occupied voxels are its walls.
void scanRoom(OccupancyMap& map) {
  std::vector<Eigen::Vector3f> pts;
  for (float a = -4.0f; a <= 4.0f; a += 0.25f) {
    for (float z = -1.0f; z <= 1.0f; z += 0.25f) {
      pts.emplace_back(a, 4.0f, z);
      pts.emplace_back(a, -4.0f, z);
      pts.emplace_back(4.0f, a, z);
      pts.emplace_back(-4.0f, a, z);
    }
  }
  EXPECT_TRUE(map.insertScan(Eigen::Vector3d::Zero(), pts));
}

TEST(OccupiedVoxelsMarker, EveryOccupiedVoxelOnceGreyByHeightAndCapped) {
  OccupancyMap map{MapParams()};
  scanRoom(map);
  const Eigen::AlignedBox3d box = map.knownBounds();
  ASSERT_FALSE(box.isEmpty());
  const auto occ = occupiedVoxelsMarker(map, box, header());
  EXPECT_EQ(occ.ns, "occupied");
  EXPECT_EQ(occ.type, visualization_msgs::Marker::CUBE_LIST);
  EXPECT_DOUBLE_EQ(occ.scale.x, map.resolution());
  ASSERT_GT(occ.points.size(), 100u);
  ASSERT_EQ(occ.points.size(), occ.colors.size());
  std::set<std::tuple<long, long, long>> seen;
  for (std::size_t i = 0; i < occ.points.size(); ++i) {
    const Eigen::Vector3d c(occ.points[i].x, occ.points[i].y, occ.points[i].z);
    EXPECT_EQ(map.classAt(c), VoxelClass::kOccupied) << c.transpose();
    // walls only: |x| or |y| near 4 m
    EXPECT_GT(std::max(std::fabs(c.x()), std::fabs(c.y())), 3.0) << c.transpose();
    EXPECT_TRUE(seen.insert({std::lround(c.x() * 100), std::lround(c.y() * 100), std::lround(c.z() * 100)}).second);
    const float g = occ.colors[i].r;
    EXPECT_GE(g, 0.35f - 1e-6f);
    EXPECT_LE(g, 0.85f + 1e-6f);
    EXPECT_EQ(occ.colors[i].g, g);
  }
  // grey rises with height
  std::size_t lo = 0, hi = 0;
  for (std::size_t i = 0; i < occ.points.size(); ++i) {
    if (occ.points[i].z < occ.points[lo].z) lo = i;
    if (occ.points[i].z > occ.points[hi].z) hi = i;
  }
  EXPECT_LT(occ.colors[lo].r, occ.colors[hi].r);
  EXPECT_EQ(occupiedVoxelsMarker(map, box, header(), 7).points.size(), 7u);
  EXPECT_TRUE(occupiedVoxelsMarker(map, Eigen::AlignedBox3d(), header()).points.empty());
}

}  // namespace
}  // namespace propeml
