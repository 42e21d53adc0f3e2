// mission_to_bag: converts missions and reads the bags back with rosbag::View.
// No roscore, no sleeps.

#include <gtest/gtest.h>

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2/buffer_core.h>
#include <tf2_msgs/TFMessage.h>

#include <propeml/KeyedScan.h>
#include <propeml/PoseGraphUpdate.h>
#include <propeml/RelayAnnouncement.h>
#include <propeml/RssMeasurement.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <dirent.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <vector>

#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "test_util.h"

namespace {

/// A fresh directory, removed with everything in it at the end of the scope.
using ScopedDir = propeml::test::TempDir;

struct RunResult {
  int code = -1;
  std::string out, err;
};

using propeml::test::readFile;

void writeFile(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
  ASSERT_TRUE(bool(f)) << path;
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'') q += "'\\''";
    else q += c;
  }
  return q + "'";
}

RunResult runTool(const std::vector<std::string>& args) {
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  std::string cmd = quote(MISSION_TO_BAG_EXE);
  for (const auto& a : args) cmd += " " + quote(a);
  cmd += " >" + dir + "/out.txt 2>" + dir + "/err.txt";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = readFile(dir + "/out.txt");
  r.err = readFile(dir + "/err.txt");
  return r;
}

bool fileExists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0;
}

/// Names of the files in a directory holding ".tmp".
std::vector<std::string> temporaries(const std::string& dir) {
  std::vector<std::string> out;
  if (DIR* d = opendir(dir.c_str())) {
    while (const dirent* e = readdir(d)) {
      if (std::strstr(e->d_name, ".tmp")) out.push_back(e->d_name);
    }
    closedir(d);
  }
  return out;
}

/// `key: value` of the params yaml (top-level keys only).
double yamlNumber(const std::string& yaml, const std::string& key) {
  const auto p = yaml.find("\n" + key + ": ");
  if (p == std::string::npos) return std::nan("");
  return std::strtod(yaml.c_str() + p + key.size() + 3, nullptr);
}

/// Every message of a bag, in bag order.
struct BagContents {
  std::vector<std::pair<std::string, ros::Time>> order;  // (topic, time)
  std::map<std::string, std::size_t> counts;
  std::vector<std::pair<ros::Time, geometry_msgs::TransformStamped>> tfs;  // /tf
  std::vector<std::pair<ros::Time, tf2_msgs::TFMessage>> statics;          // /tf_static messages
  std::map<std::string, std::string> latching;  // topic -> its connection header's "latching"
  std::map<std::string, std::vector<std::pair<ros::Time, sensor_msgs::PointCloud2>>> clouds;
  std::vector<std::pair<ros::Time, propeml::RssMeasurement>> rss;
  std::vector<std::pair<ros::Time, propeml::RelayAnnouncement>> relays;
};

BagContents readBag(const std::string& path) {
  BagContents c;
  rosbag::Bag bag(path, rosbag::bagmode::Read);
  rosbag::View view(bag);
  for (const rosbag::ConnectionInfo* ci : view.getConnections()) {
    const auto it = ci->header ? ci->header->find("latching") : ros::M_string::const_iterator();
    c.latching[ci->topic] = ci->header && it != ci->header->end() ? it->second : "";
  }
  for (const rosbag::MessageInstance& m : view) {
    c.order.emplace_back(m.getTopic(), m.getTime());
    ++c.counts[m.getTopic()];
    if (m.getTopic() == "/tf_static") {
      auto tf = m.instantiate<tf2_msgs::TFMessage>();
      EXPECT_TRUE(tf) << m.getDataType();
      if (tf) c.statics.emplace_back(m.getTime(), *tf);
    } else if (auto tf = m.instantiate<tf2_msgs::TFMessage>()) {
      EXPECT_EQ(tf->transforms.size(), 1u);
      for (const auto& t : tf->transforms) c.tfs.emplace_back(m.getTime(), t);
    } else if (auto pc = m.instantiate<sensor_msgs::PointCloud2>()) {
      c.clouds[m.getTopic()].emplace_back(m.getTime(), *pc);
    } else if (auto r = m.instantiate<propeml::RssMeasurement>()) {
      c.rss.emplace_back(m.getTime(), *r);
    } else if (auto a = m.instantiate<propeml::RelayAnnouncement>()) {
      c.relays.emplace_back(m.getTime(), *a);
    } else {
      ADD_FAILURE() << "unexpected message type " << m.getDataType() << " on " << m.getTopic();
    }
  }
  bag.close();
  return c;
}

/// A tf2 buffer holding every transform of the bag (/tf_static as static).
std::unique_ptr<tf2::BufferCore> tfBuffer(const BagContents& bag) {
  auto buffer = std::make_unique<tf2::BufferCore>(ros::Duration(3600.0));
  for (const auto& [t, msg] : bag.statics) {
    for (const auto& tf : msg.transforms) EXPECT_TRUE(buffer->setTransform(tf, "mission_to_bag", true));
  }
  for (const auto& [t, tf] : bag.tfs) EXPECT_TRUE(buffer->setTransform(tf, "mission_to_bag"));
  return buffer;
}

/// Scans in [t0, t1] whose robot has no pose row at the scan's time.
std::size_t scansOffPoseRows(const propeml::Mission& m, double t0, double t1) {
  std::size_t n = 0;
  for (const auto& s : m.scans) {
    if (s.t_s < t0 || s.t_s > t1) continue;
    bool on_row = false;
    for (const auto& p : m.poses.at(s.robot_id)) on_row = on_row || p.t_s == s.t_s;
    n += on_row ? 0 : 1;
  }
  return n;
}

std::vector<Eigen::Vector3f> cloudPoints(const sensor_msgs::PointCloud2& c) {
  std::vector<Eigen::Vector3f> pts(c.width * c.height);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    float xyz[3];
    std::memcpy(xyz, &c.data[i * c.point_step], sizeof xyz);
    pts[i] = Eigen::Vector3f(xyz[0], xyz[1], xyz[2]);
  }
  return pts;
}

// ---------------------------------------------------------------------------
// The first 30 s of the bundled urban mission

class UrbanWindow : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new ScopedDir;
    mission_dir_ = new std::string(std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1");
    result_ = new RunResult(runTool({*mission_dir_, dir_->path() + "/urban.bag", "--params", dir_->path() + "/urban.yaml",
                                     "--duration-s", "30"}));
    auto m = propeml::loadMission(*mission_dir_);
    mission_ = m ? new propeml::Mission(m.value()) : nullptr;
    if (result_->code == 0 && fileExists(dir_->path() + "/urban.bag")) bag_ = new BagContents(readBag(dir_->path() + "/urban.bag"));
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete mission_dir_;
    delete result_;
    delete mission_;
    delete bag_;
  }
  void SetUp() override {
    ASSERT_NE(mission_, nullptr);
    ASSERT_EQ(result_->code, 0) << result_->err;
    ASSERT_NE(bag_, nullptr);
    t0_ = mission_->startTime();
    t1_ = t0_ + 30.0;
    const std::string yaml = readFile(dir_->path() + "/urban.yaml");
    // the offset is the bag tool's: a comment for the reader, no parameter of the node
    EXPECT_EQ(yaml.find("mission_time_offset_s"), std::string::npos) << yaml;
    offset_ = yamlNumber(yaml, "# time_offset_s");
    ASSERT_TRUE(std::isfinite(offset_));
  }
  bool in(double t) const { return t >= t0_ && t <= t1_; }
  double mt(const ros::Time& t) const { return t.toSec() - offset_; }  // bag -> mission time

  static ScopedDir* dir_;
  static std::string* mission_dir_;
  static RunResult* result_;
  static propeml::Mission* mission_;
  static BagContents* bag_;
  double t0_ = 0, t1_ = 0, offset_ = 0;
};
ScopedDir* UrbanWindow::dir_ = nullptr;
std::string* UrbanWindow::mission_dir_ = nullptr;
RunResult* UrbanWindow::result_ = nullptr;
propeml::Mission* UrbanWindow::mission_ = nullptr;
BagContents* UrbanWindow::bag_ = nullptr;

TEST_F(UrbanWindow, CountsPerTopicEqualTheMissionRowsInTheWindow) {
  std::size_t robot_poses = 0, scans = 0, rss = 0, statics = 0;
  std::map<std::string, std::size_t> per_robot;
  for (const auto& r : mission_->radios) {
    for (const auto& p : mission_->poses.at(r.id)) {
      if (!in(p.t_s)) continue;
      if (r.isStatic()) ++statics;  // one row per static radio in this mission: one put-down each
      else ++robot_poses;
    }
  }
  for (const auto& s : mission_->scans) {
    if (in(s.t_s)) {
      ++scans;
      ++per_robot["/" + s.robot_id + "/points"];
    }
  }
  for (const auto& r : mission_->rss) rss += in(r.t_s);
  ASSERT_GT(scans, 0u);
  ASSERT_GT(rss, 0u);
  ASSERT_GT(statics, 0u);
  // a base_link transform at every pose row and at every scan off the pose
  // rows (none here: the scans sit on pose rows); no lidar transform on /tf
  const std::size_t off_rows = scansOffPoseRows(*mission_, t0_, t1_);
  EXPECT_EQ(off_rows, 0u);
  EXPECT_EQ(bag_->counts["/tf"], robot_poses + off_rows);
  EXPECT_EQ(bag_->counts["/tf_static"], 1u);
  EXPECT_EQ(bag_->counts["/rss"], rss);
  EXPECT_EQ(bag_->counts["/relays"], statics);
  for (const auto& [topic, n] : per_robot) EXPECT_EQ(bag_->counts[topic], n) << topic;
  std::size_t total = 0;
  for (const auto& [topic, n] : bag_->counts) total += n;
  EXPECT_EQ(total, 1 + robot_poses + off_rows + scans + rss + statics);
  EXPECT_NE(result_->out.find("/rss"), std::string::npos) << result_->out;
}

TEST_F(UrbanWindow, TimeOffsetMakesBagTimesPositiveAndStampsAreOrdered) {
  EXPECT_EQ(offset_, 1000.0);  // the mission starts at 0
  EXPECT_NE(result_->out.find("1000.0"), std::string::npos) << result_->out;
  ASSERT_FALSE(bag_->order.empty());
  EXPECT_NEAR(mt(bag_->order.front().second), t0_, 1e-6);
  std::map<std::string, ros::Time> last;
  ros::Time prev;
  for (const auto& [topic, t] : bag_->order) {
    EXPECT_GE(t, prev);
    prev = t;
    if (last.count(topic)) {
      EXPECT_GE(t, last[topic]) << topic;
    }
    last[topic] = t;
    EXPECT_GE(mt(t), t0_ - 1e-6);
    EXPECT_LE(mt(t), t1_ + 1e-6);
  }
  for (const auto& [t, tf] : bag_->tfs) EXPECT_EQ(tf.header.stamp, t);
  for (const auto& [t, r] : bag_->rss) EXPECT_EQ(r.header.stamp, t);
  for (const auto& [topic, v] : bag_->clouds) {
    for (const auto& [t, c] : v) EXPECT_EQ(c.header.stamp, t) << topic;
  }
}

TEST_F(UrbanWindow, RobotTransformsArePoseRows) {
  std::vector<std::pair<double, std::pair<std::string, Eigen::Vector3d>>> expected;
  for (const auto& r : mission_->radios) {
    if (r.isStatic()) continue;
    for (const auto& p : mission_->poses.at(r.id)) {
      if (in(p.t_s)) expected.push_back({p.t_s, {r.id + "/base_link", p.position}});
    }
  }
  ASSERT_FALSE(expected.empty());  // else nothing is compared
  std::size_t matched = 0;
  for (const auto& [t, tf] : bag_->tfs) {
    EXPECT_EQ(tf.header.frame_id, "map");
    EXPECT_EQ(tf.transform.rotation.w, 1.0);
    EXPECT_EQ(tf.transform.rotation.x, 0.0);
    EXPECT_NE(tf.child_frame_id.find("/base_link"), std::string::npos) << tf.child_frame_id;
    for (const auto& e : expected) {
      if (e.second.first == tf.child_frame_id && std::fabs(e.first - mt(t)) < 1e-6) {
        EXPECT_NEAR(tf.transform.translation.x, e.second.second.x(), 1e-9);
        EXPECT_NEAR(tf.transform.translation.y, e.second.second.y(), 1e-9);
        EXPECT_NEAR(tf.transform.translation.z, e.second.second.z(), 1e-9);
        ++matched;
        break;
      }
    }
  }
  EXPECT_EQ(matched, expected.size());
  EXPECT_EQ(bag_->tfs.size(), expected.size());
}

// One latched /tf_static message first: base_link -> lidar of each robot,
// the offset of the scans (0.2 m below the antenna in this mission).
TEST_F(UrbanWindow, StaticLidarTransformsAreLatchedAndTheScanOffset) {
  ASSERT_EQ(bag_->statics.size(), 1u);
  EXPECT_EQ(bag_->latching["/tf_static"], "1");
  EXPECT_NE(bag_->latching["/tf"], "1");
  for (const auto& [topic, t] : bag_->order) EXPECT_LE(bag_->statics[0].first, t) << topic;  // the first message
  EXPECT_NEAR(mt(bag_->statics[0].first), t0_, 1e-6);
  const auto& transforms = bag_->statics[0].second.transforms;
  ASSERT_EQ(transforms.size(), 2u);
  std::set<std::string> robots;
  for (const auto& tf : transforms) {
    SCOPED_TRACE(tf.child_frame_id);
    const std::string robot = tf.header.frame_id.substr(0, tf.header.frame_id.find('/'));
    robots.insert(robot);
    EXPECT_EQ(tf.header.frame_id, robot + "/base_link");
    EXPECT_EQ(tf.child_frame_id, robot + "/lidar");
    EXPECT_NEAR(tf.transform.translation.x, 0.0, 1e-9);
    EXPECT_NEAR(tf.transform.translation.y, 0.0, 1e-9);
    EXPECT_NEAR(tf.transform.translation.z, -0.2, 1e-9);
    EXPECT_EQ(tf.transform.rotation.w, 1.0);
    EXPECT_NE(result_->out.find("lidar offset:  " + robot + "/base_link -> " + robot + "/lidar (0.0000, 0.0000, -0.2000) m"),
              std::string::npos)
        << result_->out;
  }
  EXPECT_EQ(robots, (std::set<std::string>{"robot1", "robot2"}));
}

TEST_F(UrbanWindow, CloudPlusLidarTransformIsThePcd) {
  std::vector<const propeml::ScanRecord*> scans;
  for (const auto& s : mission_->scans) {
    if (in(s.t_s)) scans.push_back(&s);
  }
  ASSERT_GE(scans.size(), 3u);
  const auto buffer = tfBuffer(*bag_);
  for (const propeml::ScanRecord* s : {scans[0], scans[2], scans.back()}) {
    SCOPED_TRACE(s->path);
    const auto& clouds = bag_->clouds["/" + s->robot_id + "/points"];
    const sensor_msgs::PointCloud2* cloud = nullptr;
    for (const auto& [t, c] : clouds) {
      if (std::fabs(mt(t) - s->t_s) < 1e-6) cloud = &c;
    }
    ASSERT_NE(cloud, nullptr);
    EXPECT_EQ(cloud->header.frame_id, s->robot_id + "/lidar");
    const geometry_msgs::TransformStamped lookup = buffer->lookupTransform("map", cloud->header.frame_id, cloud->header.stamp);
    const geometry_msgs::TransformStamped* lidar = &lookup;
    ASSERT_EQ(cloud->fields.size(), 3u);
    const char* names[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(cloud->fields[k].name, names[k]);
      EXPECT_EQ(cloud->fields[k].offset, 4u * k);
      EXPECT_EQ(cloud->fields[k].datatype, sensor_msgs::PointField::FLOAT32);
      EXPECT_EQ(cloud->fields[k].count, 1u);
    }
    EXPECT_EQ(cloud->point_step, 12u);
    EXPECT_EQ(cloud->height, 1u);
    EXPECT_EQ(cloud->row_step, 12u * cloud->width);
    EXPECT_EQ(cloud->data.size(), std::size_t(cloud->row_step));
    EXPECT_FALSE(cloud->is_bigendian);
    const auto pcd = propeml::loadPcd(s->path);
    ASSERT_TRUE(pcd.ok()) << pcd.error();
    const auto pts = cloudPoints(*cloud);
    ASSERT_EQ(pts.size(), pcd->size());
    bool finite = true;
    std::size_t compared = 0;
    const Eigen::Vector3f tr(float(lidar->transform.translation.x), float(lidar->transform.translation.y),
                             float(lidar->transform.translation.z));
    EXPECT_NEAR(lidar->transform.translation.x, s->origin.x(), 1e-9);
    EXPECT_NEAR(lidar->transform.translation.y, s->origin.y(), 1e-9);
    EXPECT_NEAR(lidar->transform.translation.z, s->origin.z(), 1e-9);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3f& p = (*pcd)[i];
      if (!p.allFinite()) {
        finite = false;
        continue;
      }
      ASSERT_LT((pts[i] + tr - p).cwiseAbs().maxCoeff(), 1e-4f) << "point " << i;
      ++compared;
    }
    EXPECT_GT(compared, pts.size() / 2);  // a LiDAR scan: mostly returns
    EXPECT_EQ(cloud->is_dense, finite);
  }
}

// /tf and /tf_static of the bag in a tf2 buffer: the lidar (base_link pose
// + static offset) is the scan origin at every cloud stamp, the antenna
// interpolates between pose rows.
TEST_F(UrbanWindow, Tf2LookupsAtCloudAndRssStamps) {
  const auto owned = tfBuffer(*bag_);
  tf2::BufferCore& buffer = *owned;
  std::size_t clouds = 0;
  for (const auto& [topic, v] : bag_->clouds) {
    for (const auto& [t, c] : v) {
      const auto tf = buffer.lookupTransform("map", c.header.frame_id, c.header.stamp);
      bool found = false;
      for (const auto& s : mission_->scans) {
        if (std::fabs(s.t_s - mt(t)) < 1e-6 && "/" + s.robot_id + "/points" == topic) {
          found = true;
          EXPECT_NEAR(tf.transform.translation.x, s.origin.x(), 1e-9);
          EXPECT_NEAR(tf.transform.translation.y, s.origin.y(), 1e-9);
          EXPECT_NEAR(tf.transform.translation.z, s.origin.z(), 1e-9);
        }
      }
      EXPECT_TRUE(found) << topic << " " << t;
      ++clouds;
    }
  }
  EXPECT_GT(clouds, 0u);
  // a robot's antenna between two pose rows (0.5 s apart): linear interpolation
  const auto& rows = mission_->poses.at("robot1");
  ASSERT_GE(rows.size(), 2u);
  const double t = 0.5 * (rows[0].t_s + rows[1].t_s);
  const auto tf = buffer.lookupTransform("map", "robot1/base_link", ros::Time(t + offset_));
  const Eigen::Vector3d expected = 0.5 * (rows[0].position + rows[1].position);
  EXPECT_NEAR(tf.transform.translation.x, expected.x(), 1e-6);
  EXPECT_NEAR(tf.transform.translation.y, expected.y(), 1e-6);
  EXPECT_NEAR(tf.transform.translation.z, expected.z(), 1e-6);
}

TEST_F(UrbanWindow, RssMessagesAreTheRssRows) {
  std::vector<const propeml::RssRecord*> rows;
  for (const auto& r : mission_->rss) {
    if (in(r.t_s)) rows.push_back(&r);
  }
  ASSERT_FALSE(rows.empty());  // else nothing is compared
  ASSERT_EQ(bag_->rss.size(), rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& [t, msg] = bag_->rss[i];
    SCOPED_TRACE("rss.csv line " + std::to_string(rows[i]->line));
    EXPECT_NEAR(mt(t), rows[i]->t_s, 1e-6);
    EXPECT_EQ(msg.tx_id, rows[i]->tx_id);
    EXPECT_EQ(msg.rx_id, rows[i]->rx_id);
    EXPECT_NEAR(msg.rss_dbm, rows[i]->rss_dbm, 1e-4);
    EXPECT_TRUE(std::isnan(msg.noise_dbm));
  }
}

TEST_F(UrbanWindow, RelayAnnouncementsAreTheStaticRadiosPutDown) {
  ASSERT_FALSE(bag_->relays.empty());
  for (const auto& [t, a] : bag_->relays) {
    SCOPED_TRACE(a.radio_id);
    const propeml::Radio* r = mission_->radio(a.radio_id);
    ASSERT_NE(r, nullptr);
    ASSERT_TRUE(r->isStatic());
    EXPECT_EQ(a.kind, r->kind == propeml::RadioKind::kBase ? propeml::RelayAnnouncement::BASE
                                                          : propeml::RelayAnnouncement::RELAY);
    EXPECT_FLOAT_EQ(a.tx_power_dbm, float(r->tx_power_dbm));
    EXPECT_EQ(a.header.frame_id, "map");
    EXPECT_EQ(a.header.stamp, t);
    const auto& rows = mission_->poses.at(a.radio_id);
    bool found = false;
    for (const auto& p : rows) {
      if (std::fabs(p.t_s - mt(t)) < 1e-6) {
        found = true;
        EXPECT_NEAR(a.position.x, p.position.x(), 1e-9);
        EXPECT_NEAR(a.position.y, p.position.y(), 1e-9);
        EXPECT_NEAR(a.position.z, p.position.z(), 1e-9);
      }
    }
    EXPECT_TRUE(found);
  }
  EXPECT_EQ(bag_->relays.front().second.radio_id, "base");
}

TEST_F(UrbanWindow, ParamsYamlListsEveryRobot) {
  const std::string yaml = readFile(dir_->path() + "/urban.yaml");
  EXPECT_EQ(yaml.rfind("# generated by mission_to_bag from ", 0), 0u) << yaml;
  EXPECT_NE(yaml.find("\nmap_frame: map\n"), std::string::npos) << yaml;
  EXPECT_NEAR(yamlNumber(yaml, "  noise_floor_dbm"), mission_->noise_floor_dbm, 1e-9) << yaml;
  EXPECT_NEAR(yamlNumber(yaml, "  carrier_frequency_hz"), mission_->carrier_frequency_hz, 1e-3) << yaml;
  std::size_t robots = 0;
  for (const auto& r : mission_->radios) {
    if (r.isStatic()) {
      EXPECT_EQ(yaml.find("id: " + r.id + "\n"), std::string::npos) << r.id;
      continue;
    }
    ++robots;
    const auto at = yaml.find("  - id: " + r.id + "\n");
    ASSERT_NE(at, std::string::npos) << r.id << "\n" << yaml;
    const std::string block = yaml.substr(at, yaml.find("cloud_topics", at) + 40 - at);
    EXPECT_NE(block.find("radio_id: " + r.id + "\n"), std::string::npos) << block;
    EXPECT_NE(block.find("pose_source: tf\n"), std::string::npos) << block;
    EXPECT_NE(block.find("frame: " + r.id + "/base_link\n"), std::string::npos) << block;
    EXPECT_NE(block.find("antenna_offset_m: [0.0, 0.0, 0.0]\n"), std::string::npos) << block;
    EXPECT_NE(block.find("cloud_topics: [" + r.id + "/points]\n"), std::string::npos) << block;
    EXPECT_NEAR(yamlNumber(block, "    tx_power_dbm"), r.tx_power_dbm, 1e-9) << block;
  }
  EXPECT_EQ(robots, 2u);
  // the node's subscriptions are relative names (remapped in launch files), not parameters
  EXPECT_EQ(yaml.find("rss_topic"), std::string::npos);
  EXPECT_EQ(yaml.find("relay_topic"), std::string::npos);
  // written atomically: no temporary left
  EXPECT_TRUE(temporaries(dir_->path()).empty());
}

// A window starting later: the static radios put down before it are
// announced at its start (stamp: when they were put down).
TEST(MissionToBag, RadiosPutDownBeforeTheWindowAreAnnouncedAtItsStart) {
  const std::string mission_dir = std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1";
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const auto r = runTool({mission_dir, dir + "/late.bag", "--start-s", "30", "--duration-s", "10"});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto m = propeml::loadMission(mission_dir);
  ASSERT_TRUE(m.ok());
  const double t0 = m->startTime() + 30.0, offset = 1000.0;
  std::map<std::string, double> put_down;  // static radios down before t0
  for (const auto& radio : m->radios) {
    if (!radio.isStatic()) continue;
    for (const auto& p : m->poses.at(radio.id)) {
      if (p.t_s < t0) put_down[radio.id] = p.t_s;
    }
  }
  ASSERT_FALSE(put_down.empty());
  const BagContents bag = readBag(dir + "/late.bag");
  ASSERT_EQ(bag.relays.size(), put_down.size());
  for (const auto& [t, a] : bag.relays) {
    EXPECT_NEAR(t.toSec() - offset, t0, 1e-6) << a.radio_id;
    ASSERT_TRUE(put_down.count(a.radio_id)) << a.radio_id;
    EXPECT_NEAR(a.header.stamp.toSec() - offset, put_down[a.radio_id], 1e-6) << a.radio_id;
  }
  ASSERT_FALSE(bag.order.empty());
  EXPECT_NEAR(bag.order.front().second.toSec() - offset, t0, 1e-6);
  EXPECT_LE(bag.order.back().second.toSec() - offset, t0 + 10.0 + 1e-6);
}

// --keyed: the first 60 s of the urban mission as a SLAM sends it, robot1 out
// of range in [20, 40) s: every scan a keyed scan (its cloud in the keyframe
// frame, the keyframe pose drifted), the late ones written at 40 s with their
// own stamps, the reports too, and corrections carrying the true poses of
// every keyframe before them; no tf, no clouds.
TEST(MissionToBag, KeyedWritesDriftedKeyframesLateBurstsAndCorrections) {
  const std::string mission_dir = std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1";
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const auto r = runTool({mission_dir, dir + "/keyed.bag", "--params", dir + "/keyed.yaml", "--duration-s", "60",
                          "--keyed", "--out-of-range", "robot1:20:40", "--loop-min-age-s", "20", "--drift-seed", "3"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("keyed: "), std::string::npos) << r.out;
  const auto m = propeml::loadMission(mission_dir);
  ASSERT_TRUE(m.ok());
  const double t0 = m->startTime(), offset = 1000.0;
  const std::string yaml = readFile(dir + "/keyed.yaml");
  EXPECT_NE(yaml.find("pose_source: keyframes"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("keyed_scan_topic: robot1/keyed_scans"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("pose_graph_topic: robot1/pose_graph"), std::string::npos) << yaml;
  rosbag::Bag bag(dir + "/keyed.bag", rosbag::bagmode::Read);
  rosbag::View view(bag);
  std::map<std::uint64_t, std::pair<ros::Time, propeml::KeyedScan>> keyed;  // key -> (bag time, message)
  std::map<std::string, std::set<std::uint64_t>> seen;  // robot -> keys written so far
  std::size_t corrections = 0, late_rss = 0, rss = 0, late_keyed = 0;
  std::map<std::string, std::size_t> last_correction;  // robot -> keys of its last correction
  double last_t = 0.0;
  for (const rosbag::MessageInstance& mi : view) {
    const double bt = mi.getTime().toSec() - offset;
    EXPECT_GE(bt, last_t - 1e-9) << "bag order";
    last_t = bt;
    EXPECT_EQ(mi.getTopic().find("/tf"), std::string::npos) << mi.getTopic();
    EXPECT_EQ(mi.getTopic().find("/points"), std::string::npos) << mi.getTopic();
    if (auto k = mi.instantiate<propeml::KeyedScan>()) {
      ASSERT_EQ(mi.getTopic(), "/" + k->robot_id + "/keyed_scans");
      ASSERT_LT(k->key, m->scans.size());
      const propeml::ScanRecord& s = m->scans[k->key];
      EXPECT_EQ(s.robot_id, k->robot_id);
      const double stamp = k->header.stamp.toSec() - offset;
      EXPECT_NEAR(stamp, s.t_s, 1e-6);
      const bool out = k->robot_id == "robot1" && s.t_s >= t0 + 20.0 && s.t_s < t0 + 40.0;
      EXPECT_NEAR(bt, out ? t0 + 40.0 : s.t_s, 1e-6) << "key " << k->key;
      late_keyed += out;
      // the cloud: the PCD's points in the keyframe frame (the scan origin, no turn)
      const auto pcd = propeml::loadPcd(s.path);
      ASSERT_TRUE(pcd.ok());
      const auto pts = cloudPoints(k->cloud);
      ASSERT_EQ(pts.size(), pcd->size());
      for (std::size_t i = 0; i < pts.size(); i += 97) {
        EXPECT_NEAR((pts[i].cast<double>() + s.origin - pcd.value()[i].cast<double>()).norm(), 0.0, 1e-4);
      }
      EXPECT_TRUE(seen[k->robot_id].insert(k->key).second) << "key " << k->key << " twice";
      keyed[k->key] = {mi.getTime(), *k};
    } else if (auto u = mi.instantiate<propeml::PoseGraphUpdate>()) {
      ASSERT_EQ(mi.getTopic(), "/" + u->robot_id + "/pose_graph");
      ASSERT_EQ(u->keys.size(), u->poses.size());
      // the true poses of keyframes already written (every one of the robot up to its stamp)
      std::set<std::uint64_t> before;
      for (std::size_t i = 0; i < u->keys.size(); ++i) {
        const std::uint64_t key = u->keys[i];
        ASSERT_TRUE(seen[u->robot_id].count(key)) << "a correction of key " << key << " before its scan";
        const propeml::ScanRecord& s = m->scans[key];
        EXPECT_LE(s.t_s, u->header.stamp.toSec() - offset + 1e-6);
        const auto& p = u->poses[i];
        EXPECT_NEAR((Eigen::Vector3d(p.position.x, p.position.y, p.position.z) - s.origin).norm(), 0.0, 1e-9);
        EXPECT_NEAR(std::abs(p.orientation.w), 1.0, 1e-12);
        before.insert(key);
      }
      for (const std::uint64_t key : seen[u->robot_id]) {
        if (m->scans[key].t_s <= u->header.stamp.toSec() - offset + 1e-6) {
          EXPECT_TRUE(before.count(key)) << key;
        }
      }
      // written 0.5 s after its closing keyframe is delivered (robot1's late ones: at 40.5 s)
      const double closing = u->header.stamp.toSec() - offset;
      const bool out = u->robot_id == "robot1" && closing >= t0 + 20.0 && closing < t0 + 40.0;
      EXPECT_NEAR(bt, (out ? t0 + 40.0 : closing) + 0.5, 1e-6);
      last_correction[u->robot_id] = u->keys.size();
      ++corrections;
    } else if (auto q = mi.instantiate<propeml::RssMeasurement>()) {
      const double stamp = q->header.stamp.toSec() - offset;
      const bool out = (q->tx_id == "robot1" || q->rx_id == "robot1") && stamp >= t0 + 20.0 && stamp < t0 + 40.0;
      EXPECT_NEAR(bt, out ? t0 + 40.0 : stamp, 1e-6);
      late_rss += out;
      ++rss;
    } else {
      EXPECT_EQ(mi.getTopic(), "/relays") << mi.getDataType();
    }
  }
  bag.close();
  // every scan of a robot in the window, once
  std::size_t scans = 0;
  for (const auto& s : m->scans) {
    if (s.t_s <= t0 + 60.0 && m->radio(s.robot_id) && m->radio(s.robot_id)->kind == propeml::RadioKind::kRobot) ++scans;
  }
  EXPECT_EQ(keyed.size(), scans);
  std::size_t robot1_out = 0;  // robot1's scans stamped in [20, 40) s
  for (const auto& s : m->scans) robot1_out += s.robot_id == "robot1" && s.t_s >= t0 + 20.0 && s.t_s < t0 + 40.0;
  EXPECT_GT(robot1_out, 3u);
  EXPECT_EQ(late_keyed, robot1_out);
  EXPECT_GT(late_rss, 5u);
  EXPECT_GT(rss, late_rss);
  // each robot's last correction covers all its keyframes (final_correction)
  for (const auto& [robot, keys] : seen) {
    ASSERT_TRUE(last_correction.count(robot)) << robot;
    EXPECT_EQ(last_correction[robot], keys.size()) << robot;
  }
  EXPECT_GE(corrections, seen.size());
  // drift: most keyframes off their true pose, by less than 20 % of the route so far
  std::size_t off = 0;
  for (const auto& [key, tk] : keyed) {
    const auto& p = tk.second.pose.position;
    const double e = (Eigen::Vector3d(p.x, p.y, p.z) - m->scans[key].origin).norm();
    off += e > 1e-3;
    EXPECT_LT(e, 0.2 * 60.0 * 3.0) << key;
  }
  EXPECT_GT(off, keyed.size() / 2);
}

// ---------------------------------------------------------------------------
// A small hand-made mission: relay outlier and put-down rules, an unreadable
// PCD, non-finite points, the mission's own frame, epoch times (no offset).

/// Writes the mission into `dir`; returns `dir`.
std::string smallMission(const std::string& dir, double t_base) {
  auto T = [&](double t) {
    std::ostringstream os;
    os.precision(17);
    os << t_base + t;
    return os.str();
  };
  writeFile(dir + "/mission.yaml",
            "format: propeml-mission/1\nname: small\nframe_id: world\ncarrier_frequency_hz: 5.8e9\n"
            "noise_floor_dbm: -90.5\n");
  writeFile(dir + "/radios.csv", "radio_id,kind,tx_power_dbm\nbase,base,20\nr1,relay,17\nrb,robot,15.5\n");
  std::string poses = "t_s,radio_id,x_m,y_m,z_m\n" + T(0) + ",base,0,0,1.5\n";
  // r1: put down, nudged by 5 mm (no new announcement), an outlier row
  // (50 m off the per-axis median x = 1), put down again 1 m away, same place again
  poses += T(1) + ",r1,0,0,0\n" + T(2) + ",r1,0.005,0,0\n" + T(3) + ",r1,50,0,0\n" + T(4) + ",r1,1,0,0\n" + T(5) +
           ",r1,1,0,0\n";
  for (int i = 0; i <= 5; ++i) poses += T(i) + ",rb," + std::to_string(i) + ",2,0.9\n";
  writeFile(dir + "/poses.csv", poses);
  mkdir((dir + "/clouds").c_str(), 0755);
  std::vector<Eigen::Vector3f> pts = {{1, 2, 3}, {4, 5, 6}, {std::nanf(""), 0, 0}};
  EXPECT_EQ(propeml::savePcd(dir + "/clouds/good.pcd", pts).error(), "");
  writeFile(dir + "/clouds/bad.pcd", "this is not a PCD file\n");
  writeFile(dir + "/scans.csv", "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n" + T(1) +
                                    ",rb,1,2,0.7,clouds/good.pcd\n" + T(2) + ",rb,2,2,0.7,clouds/bad.pcd\n");
  writeFile(dir + "/rss.csv", "t_s,tx_id,rx_id,rss_dbm\n" + T(1) + ",base,rb,-40\n" + T(1) + ",r1,rb,-50.25\n" +
                                  T(3) + ",rb,r1,-60\n");
  return dir;
}

TEST(MissionToBag, SmallMissionRulesAndEpochTimes) {
  const double t_base = 1600000000.0;
  const ScopedDir mission;
  const std::string mission_dir = smallMission(mission.path(), t_base);
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const auto r = runTool({mission_dir, dir + "/small.bag", "--params", dir + "/small.yaml"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("bad.pcd"), std::string::npos) << r.err;  // warned and skipped
  const BagContents bag = readBag(dir + "/small.bag");
  EXPECT_EQ(bag.counts.at("/tf"), 6u);  // 6 pose rows; the scans sit on pose rows
  EXPECT_EQ(bag.counts.at("/tf_static"), 1u);
  ASSERT_EQ(bag.statics.size(), 1u);
  ASSERT_EQ(bag.statics[0].second.transforms.size(), 1u);
  const auto& lidar = bag.statics[0].second.transforms[0];  // origin z 0.7, antenna z 0.9
  EXPECT_EQ(lidar.header.frame_id, "rb/base_link");
  EXPECT_EQ(lidar.child_frame_id, "rb/lidar");
  EXPECT_NEAR(lidar.transform.translation.z, -0.2, 1e-9);
  EXPECT_EQ(bag.counts.at("/rb/points"), 1u);
  EXPECT_EQ(bag.counts.at("/rss"), 3u);
  // base at 0; r1 at 1 (0,0,0) and at 4 (1,0,0): the 5 mm nudge, the outlier
  // and the repeated row are not announced
  ASSERT_EQ(bag.relays.size(), 3u);
  EXPECT_EQ(bag.relays[0].second.radio_id, "base");
  EXPECT_EQ(bag.relays[0].second.kind, propeml::RelayAnnouncement::BASE);
  EXPECT_EQ(bag.relays[1].second.radio_id, "r1");
  EXPECT_EQ(bag.relays[1].second.kind, propeml::RelayAnnouncement::RELAY);
  EXPECT_NEAR(bag.relays[1].first.toSec(), t_base + 1, 1e-6);
  EXPECT_EQ(bag.relays[1].second.position.x, 0.0);
  EXPECT_NEAR(bag.relays[2].first.toSec(), t_base + 4, 1e-6);
  EXPECT_EQ(bag.relays[2].second.position.x, 1.0);
  EXPECT_FLOAT_EQ(bag.relays[2].second.tx_power_dbm, 17.0f);
  EXPECT_EQ(bag.relays[2].second.header.frame_id, "world");
  // times are already > 1000 s: no offset
  EXPECT_NEAR(bag.order.front().second.toSec(), t_base, 1e-6);
  const auto& cloud = bag.clouds.at("/rb/points").front().second;
  EXPECT_EQ(cloud.header.frame_id, "rb/lidar");
  EXPECT_FALSE(cloud.is_dense);  // a NaN point
  const auto pts = cloudPoints(cloud);
  ASSERT_EQ(pts.size(), 3u);
  EXPECT_NEAR((pts[1] - Eigen::Vector3f(3, 3, 5.3f)).norm(), 0.0f, 1e-5f);
  EXPECT_TRUE(std::isnan(pts[2].x()));
  for (const auto& [t, tf] : bag.tfs) EXPECT_EQ(tf.header.frame_id, "world");
  const std::string yaml = readFile(dir + "/small.yaml");
  EXPECT_EQ(yamlNumber(yaml, "# time_offset_s"), 0.0) << yaml;
  EXPECT_NE(yaml.find("\nmap_frame: world\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("  noise_floor_dbm: -90.5\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("  carrier_frequency_hz: 5800000000.0\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("    tx_power_dbm: 15.5\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("  - id: rb\n"), std::string::npos) << yaml;
}

/// The small mission with other scans (same PCD).
std::string smallMissionScans(const std::string& dir, const std::vector<std::string>& rows) {
  smallMission(dir, 0.0);
  std::string scans = "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n";
  for (const auto& r : rows) scans += r + ",clouds/good.pcd\n";
  writeFile(dir + "/scans.csv", scans);
  return dir;
}

// A scan between two pose rows gets a base_link transform at its own stamp
// (origin - offset): the tf2 lookup at the cloud's stamp is the exact origin.
TEST(MissionToBag, ScansBetweenPoseRowsGetABaseTransformAtTheirStamp) {
  const ScopedDir mission;
  // rb at (i, 2, 0.9) at t = i; scans 0.2 m below its pose, at t = 1 (a row) and 2.25 (between rows)
  const std::string mission_dir = smallMissionScans(mission.path(), {"1,rb,1,2,0.7", "2.25,rb,2.25,2,0.7"});
  const ScopedDir scoped;
  const auto r = runTool({mission_dir, scoped.path() + "/b.bag"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("1 of them at scan stamps without a pose row"), std::string::npos) << r.out;
  const BagContents bag = readBag(scoped.path() + "/b.bag");
  EXPECT_EQ(bag.counts.at("/tf"), 6u + 1u);
  const auto buffer = tfBuffer(bag);
  const auto& clouds = bag.clouds.at("/rb/points");
  ASSERT_EQ(clouds.size(), 2u);
  const double origin_x[2] = {1.0, 2.25};
  for (int i = 0; i < 2; ++i) {
    const auto tf = buffer->lookupTransform("world", clouds[i].second.header.frame_id, clouds[i].second.header.stamp);
    EXPECT_NEAR(tf.transform.translation.x, origin_x[i], 1e-12);
    EXPECT_NEAR(tf.transform.translation.y, 2.0, 1e-12);
    EXPECT_NEAR(tf.transform.translation.z, 0.7, 1e-12);
  }
  // the extra base_link transform is origin - offset, the interpolated pose
  bool found = false;
  for (const auto& [t, tf] : bag.tfs) {
    if (std::fabs(t.toSec() - 1002.25) > 1e-6) continue;
    found = true;
    EXPECT_EQ(tf.child_frame_id, "rb/base_link");
    EXPECT_NEAR(tf.transform.translation.x, 2.25, 1e-12);
    EXPECT_NEAR(tf.transform.translation.z, 0.9, 1e-12);
  }
  EXPECT_TRUE(found);
}

// A lidar offset that changes (a scan 5 cm higher) or that no pose gives:
// refused with exit 2 naming the robot and the way out; with
// --per-scan-lidar-tf the old layout (map -> lidar at every scan, no /tf_static).
TEST(MissionToBag, ANonConstantLidarOffsetIsRefusedUnlessPerScanTransforms) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"1,rb,1,2,0.7", "2,rb,2,2,0.75", "3,rb,3,2,0.7"}, "scans.csv:3"},
      {{"1,rb,1,2,0.7", "1.5,rb,1.5,2,0.7015"}, "1.5 mm off"},
      {{"9,rb,5,2,0.7"}, "none of its 1 scans has a known pose"},  // last pose row at t = 5
  };
  for (const auto& [rows, needle] : cases) {
    SCOPED_TRACE(needle);
    const ScopedDir mission;
    const std::string mission_dir = smallMissionScans(mission.path(), rows);
    const ScopedDir scoped;
    auto r = runTool({mission_dir, scoped.path() + "/x.bag"});
    EXPECT_EQ(r.code, 2);
    EXPECT_NE(r.err.find("robot 'rb'"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--per-scan-lidar-tf"), std::string::npos) << r.err;
    EXPECT_FALSE(fileExists(scoped.path() + "/x.bag"));
    r = runTool({mission_dir, scoped.path() + "/x.bag", "--per-scan-lidar-tf"});
    ASSERT_EQ(r.code, 0) << r.err;
    const BagContents bag = readBag(scoped.path() + "/x.bag");
    EXPECT_EQ(bag.counts.count("/tf_static"), 0u);
    const auto buffer = tfBuffer(bag);
    std::size_t lidar_tfs = 0;
    for (const auto& [t, tf] : bag.tfs) lidar_tfs += tf.child_frame_id == "rb/lidar";
    EXPECT_EQ(lidar_tfs, rows.size());
    const auto& clouds = bag.clouds.at("/rb/points");
    ASSERT_EQ(clouds.size(), rows.size());
    const auto m = propeml::loadMission(mission_dir);
    ASSERT_TRUE(m.ok());
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const auto tf = buffer->lookupTransform("world", "rb/lidar", clouds[i].second.header.stamp);
      EXPECT_NEAR(tf.transform.translation.z, m->scans[i].origin.z(), 1e-12);
    }
  }
}

TEST(MissionToBag, MapFrameOption) {
  const ScopedDir mission;
  const std::string mission_dir = smallMission(mission.path(), 0.0);
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const auto r = runTool({mission_dir, dir + "/f.bag", "--map-frame", "odom", "--duration-s", "1"});
  ASSERT_EQ(r.code, 0) << r.err;
  const BagContents bag = readBag(dir + "/f.bag");
  ASSERT_FALSE(bag.tfs.empty());
  ASSERT_FALSE(bag.relays.empty());  // the base, put down at 0
  for (const auto& [t, tf] : bag.tfs) EXPECT_EQ(tf.header.frame_id, "odom");
  for (const auto& [t, a] : bag.relays) EXPECT_EQ(a.header.frame_id, "odom");
  EXPECT_NEAR(bag.order.front().second.toSec(), 1000.0, 1e-9);  // mission starts at 0
  EXPECT_LE(bag.order.back().second.toSec(), 1001.0 + 1e-9);
}

// ---------------------------------------------------------------------------
// Errors: exit status 2 and a message naming the problem, never a crash

TEST(MissionToBag, NonexistentMissionDirectory) {
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const auto r = runTool({dir + "/no_such_mission", dir + "/x.bag"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("no_such_mission"), std::string::npos) << r.err;
  EXPECT_FALSE(fileExists(dir + "/x.bag"));
}

TEST(MissionToBag, MalformedArguments) {
  const std::string mission_dir = std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1";
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{mission_dir, dir + "/x.bag", "--duration-s", "abc"}, "--duration-s"},
      {{mission_dir, dir + "/x.bag", "--duration-s", "-1"}, "--duration-s"},
      {{mission_dir, dir + "/x.bag", "--start-s", "1e999"}, "--start-s"},
      {{mission_dir, dir + "/x.bag", "--start-s"}, "--start-s"},
      {{mission_dir, dir + "/x.bag", "--start-s", "100000"}, "lasts"},  // after the mission end
      {{mission_dir, dir + "/x.bag", "--map-frame", "/map"}, "--map-frame"},
      {{mission_dir, dir + "/x.bag", "--bogus"}, "--bogus"},
      {{mission_dir}, "OUT.bag is required"},
      {{mission_dir, dir + "/x.bag", dir + "/y.bag"}, "y.bag"},  // not expected
      {{mission_dir, dir + "/x.bag", "--params", dir + "/x.bag"}, "the same file"},
  };
  for (const auto& [args, needle] : cases) {
    const auto r = runTool(args);
    EXPECT_EQ(r.code, 2) << needle;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("(see mission_to_bag --help)"), std::string::npos) << r.err;
  }
  EXPECT_FALSE(fileExists(dir + "/x.bag"));
  const auto help = runTool({"--help"});
  EXPECT_EQ(help.code, 0) << help.err;
  for (const char* word : {"--start-s", "--duration-s", "--map-frame", "--params", "--per-scan-lidar-tf", "/tf_static",
                           "<robot>/base_link -> <robot>/lidar"}) {
    EXPECT_NE(help.out.find(word), std::string::npos) << word << "\n" << help.out;
  }
}

TEST(MissionToBag, UnwritableOutputs) {
  const ScopedDir mission;
  const std::string mission_dir = smallMission(mission.path(), 0.0);
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  auto r = runTool({mission_dir, dir + "/no_such_dir/x.bag"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("no_such_dir/x.bag"), std::string::npos) << r.err;
  r = runTool({mission_dir, dir + "/x.bag", "--params", dir + "/no_such_dir/x.yaml"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("no_such_dir/x.yaml"), std::string::npos) << r.err;
  EXPECT_FALSE(fileExists(dir + "/x.bag"));
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(MissionToBag, MalformedMission) {
  const ScopedDir mission;
  const std::string mission_dir = smallMission(mission.path(), 0.0);
  writeFile(mission_dir + "/mission.yaml", "format: propeml-mission/2\n");
  const ScopedDir scoped;
  const std::string& dir = scoped.path();
  const auto r = runTool({mission_dir, dir + "/x.bag"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("mission.yaml"), std::string::npos) << r.err;
  EXPECT_FALSE(fileExists(dir + "/x.bag"));
}

}  // namespace
