// Unit tests of the node's rviz markers (pure functions, no roscore).
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include <sensor_msgs/point_cloud2_iterator.h>

#include "propeml/ros/connectivity_services.h"
#include "propeml/ros/conversions.h"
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

// --- connectivity ------------------------------------------------------------------

/// twoCellMap with connectivity: cell 0 well connected through the base,
/// cell 1 weakly through relay1, cell 2 not at all.
SignalMap connectedMap() {
  SignalMap m = twoCellMap();
  m.has_connectivity = true;
  m.cells[0].p_connected = 0.95;
  m.cells[0].first_radio = 0;
  m.cells[0].hops = 1;
  m.cells[1].p_connected = 0.3;
  m.cells[1].first_radio = 1;
  m.cells[1].hops = 2;
  m.cells[2].p_connected = 0.0;
  m.cells[2].first_radio = -1;
  m.cells[2].hops = -1;
  return m;
}

/// base - relay1 - robot1: a chain, the robot through the relay.
RadioGraph chain() {
  std::vector<RadioVertex> v = {{"base", RadioVertexKind::kBase, Eigen::Vector3d(0, 0, 1), 20.0},
                                {"relay1", RadioVertexKind::kRelay, Eigen::Vector3d(20, 0, 1), 10.0},
                                {"robot1", RadioVertexKind::kRobot, Eigen::Vector3d(40, 0, 1), 15.0}};
  std::vector<RadioEdge> e(3);
  e[0].a = 0, e[0].b = 1, e[0].rss_dbm = -60, e[0].std_db = 4, e[0].p_link = 0.9;
  e[1].a = 1, e[1].b = 2, e[1].rss_dbm = -70, e[1].std_db = 4, e[1].p_link = 0.8, e[1].measured = true,
  e[1].n_measurements = 3;
  e[2].a = 0, e[2].b = 2, e[2].rss_dbm = -100, e[2].std_db = 4, e[2].p_link = 0.001;
  auto g = solveRadioGraph(v, e, RadioGraphParams());
  EXPECT_TRUE(g) << g.error();
  return g.value();
}

TEST(ConnectivityMarkers, CellsSplitAtPMinColouredByPConnectedAndHatchedBelow) {
  const SignalMap m = connectedMap();
  const auto arr = connectivityMarkers(m, 0.8, header());
  const auto* strong = find(arr, "connected", 0);
  const auto* weak = find(arr, "weakly_connected", 0);
  const auto* hatch = find(arr, "hatch", 0);
  ASSERT_TRUE(strong && weak && hatch);
  ASSERT_EQ(strong->points.size(), 1u);
  ASSERT_EQ(weak->points.size(), 2u);
  EXPECT_EQ(strong->colors.size(), strong->points.size());
  EXPECT_EQ(weak->colors.size(), weak->points.size());
  EXPECT_DOUBLE_EQ(strong->points[0].x, 2.0);
  const Rgb c = linkProbabilityColor(0.95);
  EXPECT_NEAR(strong->colors[0].g, c.g / 255.0, 1e-6);
  EXPECT_GT(strong->colors[0].a, weak->colors[0].a);  // faint below p_min
  EXPECT_NEAR(weak->colors[0].r, linkProbabilityColor(0.3).r / 255.0, 1e-6);
  EXPECT_EQ(hatch->type, visualization_msgs::Marker::LINE_LIST);
  EXPECT_EQ(hatch->points.size(), 4u);  // one diagonal (two points) per weak cell
  EXPECT_DOUBLE_EQ(strong->scale.x, m.resolution_m * 0.95);
  // p_min 0.2: cell 1 is connected now
  EXPECT_EQ(find(connectivityMarkers(m, 0.2, header()), "connected", 0)->points.size(), 2u);
  // no connectivity: deletes
  SignalMap none = twoCellMap();
  const auto empty = connectivityMarkers(none, 0.8, header());
  ASSERT_EQ(empty.markers.size(), 3u);
  for (const auto& mk : empty.markers) EXPECT_EQ(mk.action, visualization_msgs::Marker::DELETE) << mk.ns;
}

TEST(RadioGraphMarkers, EdgesColouredByPLinkPathsOnTopVerticesLabelled) {
  const RadioGraph g = chain();
  const auto arr = radioGraphMarkers(g, header(), 0.01);
  const auto* edges = find(arr, "edges", 0);
  const auto* measured = find(arr, "measured_edges", 0);
  const auto* paths = find(arr, "paths", 0);
  const auto* vertices = find(arr, "vertices", 0);
  ASSERT_TRUE(edges && measured && paths && vertices);
  EXPECT_EQ(edges->points.size(), 2u);     // base-relay1 (base-robot1 is below 0.01)
  EXPECT_EQ(measured->points.size(), 2u);  // relay1-robot1
  EXPECT_GT(measured->scale.x, edges->scale.x);
  EXPECT_NEAR(edges->colors[0].g, linkProbabilityColor(0.9).g / 255.0, 1e-6);
  EXPECT_NEAR(measured->colors[0].r, linkProbabilityColor(0.8).r / 255.0, 1e-6);
  // the paths: robot1 -> relay1 -> base and relay1 -> base share an edge: 2 edges, 4 points
  EXPECT_EQ(paths->points.size(), 4u);
  ASSERT_EQ(vertices->points.size(), 3u);
  EXPECT_DOUBLE_EQ(vertices->points[2].x, 40.0);
  for (int i = 0; i < 3; ++i) {
    const auto* label = find(arr, "labels", i);
    ASSERT_TRUE(label);
    EXPECT_NE(label->text.find(g.vertices[std::size_t(i)].id), std::string::npos);
  }
  EXPECT_NE(find(arr, "labels", 2)->text.find("p=0.72 2 hops"), std::string::npos) << find(arr, "labels", 2)->text;
  // an empty graph: deletes, no crash
  const auto empty = radioGraphMarkers(RadioGraph(), header());
  for (const auto& mk : empty.markers) EXPECT_EQ(mk.action, visualization_msgs::Marker::DELETE) << mk.ns;
}

TEST(RadioGraphToMsg, VerticesWithPathsAndEdgesById) {
  const RadioGraph g = chain();
  const auto m = radioGraphToMsg(g, header());
  EXPECT_EQ(m.header.frame_id, "map");
  ASSERT_EQ(m.vertices.size(), 3u);
  EXPECT_EQ(m.vertices[0].kind, propeml::RadioNode::BASE);
  EXPECT_EQ(m.vertices[1].kind, propeml::RadioNode::RELAY);
  EXPECT_EQ(m.vertices[2].kind, propeml::RadioNode::ROBOT);
  EXPECT_EQ(m.vertices[2].path, (std::vector<std::string>{"robot1", "relay1", "base"}));
  EXPECT_NEAR(m.vertices[2].p_connected, 0.72, 1e-12);
  EXPECT_EQ(m.vertices[2].hops, 2);
  EXPECT_DOUBLE_EQ(m.vertices[2].bottleneck_rss_dbm, -70.0);
  EXPECT_EQ(m.vertices[0].hops, 0);
  EXPECT_EQ(m.vertices[0].path, (std::vector<std::string>{"base"}));
  ASSERT_EQ(m.edges.size(), 3u);
  EXPECT_EQ(m.edges[1].a, "relay1");
  EXPECT_EQ(m.edges[1].b, "robot1");
  EXPECT_TRUE(m.edges[1].measured);
  EXPECT_EQ(m.edges[1].n_measurements, 3u);
  EXPECT_DOUBLE_EQ(m.edges[1].p_link, 0.8);
  EXPECT_DOUBLE_EQ(m.edges[1].rss_std_db, 4.0);
  EXPECT_DOUBLE_EQ(m.connectivity_threshold_dbm, -85.0);
}

TEST(PathToMsg, PosesAtThePointsFacingTheNext) {
  const std::vector<Eigen::Vector3d> pts = {{0, 0, 0.5}, {1, 0, 0.5}, {1, 1, 0.6}};
  const nav_msgs::Path p = pathToMsg(pts, header());
  EXPECT_EQ(p.header.frame_id, "map");
  ASSERT_EQ(p.poses.size(), 3u);
  EXPECT_DOUBLE_EQ(p.poses[2].pose.position.z, 0.6);
  EXPECT_NEAR(p.poses[0].pose.orientation.w, 1.0, 1e-12);  // facing +x
  EXPECT_NEAR(p.poses[1].pose.orientation.z, std::sin(M_PI / 4), 1e-12);  // facing +y
  EXPECT_NEAR(p.poses[2].pose.orientation.z, std::sin(M_PI / 4), 1e-12);  // the last keeps it
  EXPECT_EQ(p.poses[1].header.frame_id, "map");
  EXPECT_TRUE(pathToMsg({}, header()).poses.empty());
}

TEST(RelayAdviceToMsg, ActionNamePathAndFigures) {
  RelayAdvice a;
  a.action = RelayAction::kGoBack;
  a.drop_position = Eigen::Vector3d(3, 4, 0.5);
  a.drop_p_connected = 0.93;
  a.robot_p_connected = 0.4;
  a.cells_gained = 12;
  a.cells_target = 30;
  a.path = {{10, 4, 0.5}, {3, 4, 0.5}};
  a.reason = "go back";
  const auto m = relayAdviceToMsg(a, "r1", header());
  EXPECT_EQ(m.robot_id, "r1");
  EXPECT_EQ(m.action, propeml::RelaySuggestion::GO_BACK);
  EXPECT_EQ(m.action_name, "go_back");
  EXPECT_DOUBLE_EQ(m.drop_position.y, 4.0);
  EXPECT_DOUBLE_EQ(m.drop_p_connected, 0.93);
  EXPECT_DOUBLE_EQ(m.robot_p_connected, 0.4);
  EXPECT_EQ(m.cells_gained, 12u);
  EXPECT_EQ(m.cells_target, 30u);
  ASSERT_EQ(m.path.poses.size(), 2u);
  EXPECT_EQ(m.reason, "go back");
  a.action = RelayAction::kDropNow;
  EXPECT_EQ(relayAdviceToMsg(a, "r1", header()).action, propeml::RelaySuggestion::DROP_NOW);
  a.action = RelayAction::kKeepGoing;
  EXPECT_EQ(relayAdviceToMsg(a, "r1", header()).action_name, "keep_going");
  a.action = RelayAction::kNoneKnown;
  EXPECT_EQ(relayAdviceToMsg(a, "r1", header()).action, propeml::RelaySuggestion::NONE_KNOWN);
}

TEST(WithConnectivityFields, AppendsPConnectedHopsAndFirstRadioPerCell) {
  const SignalMap m = connectedMap();
  const auto cloud = withConnectivityFields(signalMapToCloud(m, TopViewParams(), "map"), m);
  ASSERT_EQ(cloud.width, 3u);
  sensor_msgs::PointCloud2ConstIterator<float> x(cloud, "x"), rss(cloud, "rss_dbm"), pc(cloud, "p_connected"),
      pl(cloud, "p_link");
  sensor_msgs::PointCloud2ConstIterator<std::int32_t> hops(cloud, "hops"), first(cloud, "first_radio");
  for (std::size_t i = 0; i < 3; ++i, ++x, ++rss, ++pc, ++pl, ++hops, ++first) {
    EXPECT_FLOAT_EQ(x[0], float(m.cells[i].position.x()));
    EXPECT_FLOAT_EQ(*rss, float(m.cells[i].rss_dbm));  // the old fields survive
    EXPECT_FLOAT_EQ(*pl, float(m.cells[i].p_link));
    EXPECT_FLOAT_EQ(*pc, float(m.cells[i].p_connected));
    EXPECT_EQ(*hops, m.cells[i].hops);
    EXPECT_EQ(*first, m.cells[i].first_radio);
  }
  // without connectivity: 0 and -1
  const SignalMap none = twoCellMap();
  const auto c2 = withConnectivityFields(signalMapToCloud(none, TopViewParams(), "map"), none);
  sensor_msgs::PointCloud2ConstIterator<float> pc2(c2, "p_connected");
  sensor_msgs::PointCloud2ConstIterator<std::int32_t> h2(c2, "hops");
  EXPECT_EQ(*pc2, 0.0f);
  EXPECT_EQ(*h2, -1);
  // a cloud of another size is returned unchanged
  SignalMap fewer = m;
  fewer.cells.pop_back();
  const auto c3 = withConnectivityFields(signalMapToCloud(fewer, TopViewParams(), "map"), m);
  EXPECT_EQ(c3.fields.size(), signalMapToCloud(fewer, TopViewParams(), "map").fields.size());
}

}  // namespace
}  // namespace propeml
