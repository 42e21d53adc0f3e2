#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <thread>
#include <tuple>

#include "propeml/io/io.h"
#include "propeml/models/models.h"
#include "propeml/decisions/signal_map.h"
#include "test_util.h"

namespace propeml {
namespace {

using test::kNaN;

/// Sets every voxel (resolution 0.5) whose centre lies in [lo, hi) to c.
void fillBox(OccupancyMap& map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, VoxelClass c) {
  const double r = map.resolution();
  for (double x = lo.x() + 0.5 * r; x < hi.x(); x += r) {
    for (double y = lo.y() + 0.5 * r; y < hi.y(); y += r) {
      for (double z = lo.z() + 0.5 * r; z < hi.z(); z += r) ASSERT_TRUE(map.setVoxel({x, y, z}, c));
    }
  }
}

/// A 20 m x 4 m corridor (x in [0, 20], y in [0, 4]) at 0.5 m: a floor of
/// occupied voxels (z in [-0.5, 0]) under 3 m of free voxels.
void corridor(OccupancyMap& map, double z0 = 0.0) {
  fillBox(map, {0, 0, z0 - 0.5}, {20, 4, z0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, z0}, {20, 4, z0 + 3}, VoxelClass::kFree);
}

// --- parameters ---------------------------------------------------------------

TEST(SignalMapParams, DefaultsAreValid) { EXPECT_NO_THROW(SignalMapParams().validate()); }

TEST(SignalMapParams, EachBadValueNamesItsKey) {
  struct Case {
    const char* key;
    void (*set)(SignalMapParams&, double);
    std::vector<double> bad;
  };
  const Case cases[] = {
      {"signal_map.resolution_m", [](SignalMapParams& p, double v) { p.resolution_m = v; }, {0.0, -1.0, 20.5, kNaN}},
      {"signal_map.antenna_height_m", [](SignalMapParams& p, double v) { p.antenna_height_m = v; }, {0.0, 5.1, kNaN}},
      {"signal_map.floor_search_m", [](SignalMapParams& p, double v) { p.floor_search_m = v; }, {0.0, 21.0, kNaN}},
      {"signal_map.min_clearance_m", [](SignalMapParams& p, double v) { p.min_clearance_m = v; }, {-0.1, 10.5, kNaN}},
      {"signal_map.refresh_period_s",
       [](SignalMapParams& p, double v) { p.refresh_period_s = v; },
       {0.4, 3601.0, kNaN}},
      {"signal_map.connectivity_threshold_dbm",
       [](SignalMapParams& p, double v) { p.connectivity_threshold_dbm = v; },
       {-201.0, 51.0, kNaN}},
      {"signal_map.max_cells", [](SignalMapParams& p, double v) { p.max_cells = std::size_t(v); }, {0.0}},
      {"signal_map.threads", [](SignalMapParams& p, double v) { p.threads = int(v); }, {0.0, 65.0, -1.0}},
  };
  OccupancyMap map;
  corridor(map);
  for (const Case& c : cases) {
    for (double v : c.bad) {
      SignalMapParams p;
      c.set(p, v);
      try {
        p.validate();
        ADD_FAILURE() << "no error for " << c.key << " = " << v;
      } catch (const ParamError& e) {
        EXPECT_NE(std::string(e.what()).find(std::string(c.key) + " = "), std::string::npos) << e.what();
      }
      // the query functions report it as an error, they do not throw
      auto cells = signalMapCells(map, p);
      ASSERT_FALSE(cells);
      EXPECT_NE(cells.error().find(c.key), std::string::npos) << cells.error();
    }
  }
}

TEST(SignalMapParams, ResolutionBelowTheMapResolutionIsAnError) {
  OccupancyMap map;  // 0.5 m
  corridor(map);
  SignalMapParams p;
  p.resolution_m = 0.25;
  EXPECT_NO_THROW(p.validate());  // valid by itself
  auto cells = signalMapCells(map, p);
  ASSERT_FALSE(cells);
  EXPECT_NE(cells.error().find("signal_map.resolution_m = 0.25"), std::string::npos) << cells.error();
  EXPECT_NE(cells.error().find("map resolution"), std::string::npos) << cells.error();
  p.resolution_m = 0.5;  // equal is fine
  EXPECT_TRUE(signalMapCells(map, p));
}

// --- candidate cells -------------------------------------------------------------

TEST(SignalMapCells, CorridorGivesOneCellPerBinAtAntennaHeightAboveTheFloor) {
  OccupancyMap map;
  corridor(map);
  SignalMapParams p;  // 1 m bins, antenna 0.5 m
  bool truncated = true;
  auto cells = signalMapCells(map, p, &truncated);
  ASSERT_TRUE(cells) << cells.error();
  EXPECT_FALSE(truncated);
  ASSERT_EQ(cells->size(), 20u * 4u);
  std::set<std::pair<int, int>> bins;
  for (const auto& c : *cells) {
    EXPECT_DOUBLE_EQ(c.z(), 0.0 + 0.5);  // floor top face z = 0
    // four voxel columns per 1 m bin: the mean is the bin centre
    EXPECT_DOUBLE_EQ(c.x() - std::floor(c.x()), 0.5);
    EXPECT_DOUBLE_EQ(c.y() - std::floor(c.y()), 0.5);
    EXPECT_EQ(map.classAt(c), VoxelClass::kFree);
    bins.insert({int(std::floor(c.x())), int(std::floor(c.y()))});
  }
  EXPECT_EQ(bins.size(), 80u);
  // sorted by bin index: x, then y, then z
  for (std::size_t i = 1; i < cells->size(); ++i) {
    const auto& a = (*cells)[i - 1];
    const auto& b = (*cells)[i];
    EXPECT_TRUE(std::make_tuple(a.x(), a.y(), a.z()) < std::make_tuple(b.x(), b.y(), b.z())) << i;
  }
  // bins of 2 m: 10 x 2 cells
  p.resolution_m = 2.0;
  auto coarse = signalMapCells(map, p);
  ASSERT_TRUE(coarse);
  EXPECT_EQ(coarse->size(), 20u);
  // bins of 0.5 m: one per voxel column
  p.resolution_m = 0.5;
  auto fine = signalMapCells(map, p);
  ASSERT_TRUE(fine);
  EXPECT_EQ(fine->size(), 40u * 8u);
  // another antenna height
  p.resolution_m = 1.0;
  p.antenna_height_m = 1.7;
  auto high = signalMapCells(map, p);
  ASSERT_TRUE(high);
  ASSERT_EQ(high->size(), 80u);
  for (const auto& c : *high) EXPECT_DOUBLE_EQ(c.z(), 1.7);
}

TEST(SignalMapCells, NoCellOverUnknownOffTheFloorOrWhereTheAntennaIsNotFree) {
  OccupancyMap map;
  corridor(map);
  // x in [20, 24]: free space over unknown (no floor ever seen)
  fillBox(map, {20, 0, 0}, {24, 4, 3}, VoxelClass::kFree);
  // x in [24, 28]: a floor, but only one free layer: the antenna (0.5 m) is in unknown space
  fillBox(map, {24, 0, -0.5}, {28, 4, 0}, VoxelClass::kOccupied);
  fillBox(map, {24, 0, 0}, {28, 4, 0.5}, VoxelClass::kFree);
  // x in [28, 32]: a floor under an unknown layer under free space
  fillBox(map, {28, 0, -1.0}, {32, 4, -0.5}, VoxelClass::kOccupied);
  fillBox(map, {28, 0, 0}, {32, 4, 3}, VoxelClass::kFree);
  // x in [32, 36]: a maybe-occupied floor is a floor
  fillBox(map, {32, 0, -0.5}, {36, 4, 0}, VoxelClass::kMaybeOccupied);
  fillBox(map, {32, 0, 0}, {36, 4, 3}, VoxelClass::kFree);
  auto cells = signalMapCells(map, SignalMapParams());
  ASSERT_TRUE(cells) << cells.error();
  EXPECT_EQ(cells->size(), 20u * 4u + 4u * 4u);
  for (const auto& c : *cells) {
    EXPECT_TRUE(c.x() < 20 || (c.x() > 32 && c.x() < 36)) << c.transpose();
    EXPECT_DOUBLE_EQ(c.z(), 0.5);
    // the voxel under the antenna's floor is known and not free
    const VoxelClass floor = map.classAt(Eigen::Vector3d(c.x(), c.y(), -0.25));
    EXPECT_TRUE(floor == VoxelClass::kOccupied || floor == VoxelClass::kMaybeOccupied);
  }
  // floor_search_m below half a voxel: the lowest free voxel's centre is
  // 0.25 m above the floor, so no floor is within reach
  SignalMapParams p;
  p.floor_search_m = 0.2;
  auto none = signalMapCells(map, p);
  ASSERT_TRUE(none);
  EXPECT_TRUE(none->empty());
}

TEST(SignalMapCells, NoCellWithoutHeadroomUnderALowCeiling) {
  OccupancyMap map;
  corridor(map);
  // a ceiling 1 m above the floor over x in [10, 20] (e.g. the top of a partly mapped wall under a roof)
  fillBox(map, {10, 0, 1.0}, {20, 4, 3.0}, VoxelClass::kOccupied);
  SignalMapParams p;  // min_clearance_m 1.5
  auto cells = signalMapCells(map, p);
  ASSERT_TRUE(cells) << cells.error();
  EXPECT_EQ(cells->size(), 10u * 4u);
  for (const auto& c : *cells) EXPECT_LT(c.x(), 10.0);
  p.min_clearance_m = 1.0;  // the ceiling's underside is exactly 1 m up: enough
  auto low = signalMapCells(map, p);
  ASSERT_TRUE(low);
  EXPECT_EQ(low->size(), 20u * 4u);
  p.min_clearance_m = 0.0;  // no check
  auto none = signalMapCells(map, p);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->size(), 20u * 4u);
}

TEST(SignalMapCells, TwoLevelCorridorGivesTwoLevels) {
  OccupancyMap map;
  corridor(map, 0.0);  // floor top 0, free to 3
  corridor(map, 3.5);  // a slab [3, 3.5] over it, free 3.5 .. 6.5
  auto cells = signalMapCells(map, SignalMapParams());
  ASSERT_TRUE(cells) << cells.error();
  ASSERT_EQ(cells->size(), 2u * 80u);
  std::map<double, int> levels;
  for (const auto& c : *cells) levels[c.z()]++;
  ASSERT_EQ(levels.size(), 2u);
  EXPECT_EQ(levels[0.5], 80);
  EXPECT_EQ(levels[4.0], 80);
}

TEST(SignalMapCells, SteppedFloorKeepsTheCellInFreeSpace) {
  OccupancyMap map;
  // one 2 m bin: a raised floor (top 1.5) for x in [0.5, 1.5] between two low ones (top 0)
  fillBox(map, {0, 0, -0.5}, {0.5, 2, 0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {0.5, 2, 2}, VoxelClass::kFree);
  fillBox(map, {0.5, 0, 1.0}, {1.5, 2, 1.5}, VoxelClass::kOccupied);
  fillBox(map, {0.5, 0, 1.5}, {1.5, 2, 3.5}, VoxelClass::kFree);
  fillBox(map, {1.5, 0, -0.5}, {2, 2, 0}, VoxelClass::kOccupied);
  fillBox(map, {1.5, 0, 0}, {2, 2, 2}, VoxelClass::kFree);
  SignalMapParams p;
  p.resolution_m = 2.0;
  p.antenna_height_m = 0.4;  // points at z 0.4 and 1.9: one z bin
  // the mean of the bin's points, (1.0, 1.0, 1.15), is inside the raised floor
  ASSERT_EQ(map.classAt(Eigen::Vector3d(1.0, 1.0, 1.15)), VoxelClass::kOccupied);
  auto cells = signalMapCells(map, p);
  ASSERT_TRUE(cells) << cells.error();
  ASSERT_EQ(cells->size(), 1u);
  const Eigen::Vector3d c = (*cells)[0];
  EXPECT_EQ(map.classAt(c), VoxelClass::kFree) << c.transpose();
  // one of the bin's own points nearest to the mean: on the raised floor, next to the middle
  EXPECT_NEAR(c.z(), 1.9, 1e-12);
  EXPECT_NEAR(std::fabs(c.x() - 1.0), 0.25, 1e-12);
  EXPECT_NEAR(std::fabs(c.y() - 1.0), 0.25, 1e-12);
}

TEST(SignalMapCells, TruncatedToMaxCellsInOrder) {
  OccupancyMap map;
  corridor(map);
  auto all = signalMapCells(map, SignalMapParams());
  ASSERT_TRUE(all);
  SignalMapParams p;
  p.max_cells = 10;
  bool truncated = false;
  auto some = signalMapCells(map, p, &truncated);
  ASSERT_TRUE(some);
  EXPECT_TRUE(truncated);
  ASSERT_EQ(some->size(), 10u);
  for (std::size_t i = 0; i < 10; ++i) EXPECT_EQ((*some)[i], (*all)[i]);
  p.max_cells = 80;  // exactly all: not truncated
  EXPECT_TRUE(signalMapCells(map, p, &truncated));
  EXPECT_FALSE(truncated);
}

TEST(SignalMapCells, EmptyMapHasNoCell) {
  OccupancyMap map;
  auto cells = signalMapCells(map, SignalMapParams());
  ASSERT_TRUE(cells);
  EXPECT_TRUE(cells->empty());
}

// --- computeSignalMap --------------------------------------------------------------

/// simple_path_loss fitted on exact PL = 40 + 10 * 2.5 * log10(d).
std::unique_ptr<PathLossModel> logDistanceModel() {
  std::vector<Example> ex;
  for (double d = 1.0; d < 100.0; d *= 1.3) {
    Example e;
    e.features.distance_m = d;
    e.features.log10_distance = std::log10(d);
    e.path_loss_db = 40.0 + 25.0 * std::log10(d);
    ex.push_back(e);
  }
  auto m = makeModel("simple_path_loss");
  EXPECT_TRUE(m) << m.error();
  auto r = m.value()->fit(ex);
  EXPECT_TRUE(r) << r.error();
  return std::move(m.value());
}

std::vector<StaticRadio> twoRadios() {
  return {{"base", Eigen::Vector3d(1.0, 2.0, 1.5), 20.0}, {"relay", Eigen::Vector3d(17.0, 1.0, 1.2), 10.0}};
}

TEST(ComputeSignalMap, BestRadioOfEveryCellFromTheModel) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  const auto model = logDistanceModel();
  const auto radios = twoRadios();
  SignalMapParams p;
  p.connectivity_threshold_dbm = -45.0;
  auto sm = computeSignalMap(map, extractor, *model, radios, p);
  ASSERT_TRUE(sm) << sm.error();
  ASSERT_EQ(sm->cells.size(), 80u);
  EXPECT_EQ(sm->candidate_cells, 80u);
  EXPECT_FALSE(sm->truncated);
  EXPECT_EQ(sm->links, 160u);
  EXPECT_EQ(sm->radios.size(), 2u);
  EXPECT_EQ(sm->connectivity_threshold_dbm, -45.0);
  EXPECT_EQ(sm->resolution_m, 1.0);
  EXPECT_GT(sm->compute_s, 0.0);
  auto cells = signalMapCells(map, p);
  ASSERT_TRUE(cells);
  std::size_t connected = 0, by_relay = 0;
  for (std::size_t i = 0; i < sm->cells.size(); ++i) {
    const SignalCell& c = sm->cells[i];
    EXPECT_EQ(c.position, (*cells)[i]);
    ASSERT_TRUE(std::isfinite(c.rss_dbm));
    double best = -std::numeric_limits<double>::infinity();
    int best_r = -1;
    for (std::size_t r = 0; r < radios.size(); ++r) {
      auto f = extractor.compute(map, radios[r].position, c.position);
      ASSERT_TRUE(f) << f.error();
      const double rss = radios[r].tx_power_dbm - model->predict(*f);
      // and by hand: the fitted line is the truth
      const double d = (c.position - radios[r].position).norm();
      EXPECT_NEAR(rss, radios[r].tx_power_dbm - 40.0 - 25.0 * std::log10(d), 1e-3);
      if (rss > best) best = rss, best_r = int(r);
    }
    EXPECT_DOUBLE_EQ(c.rss_dbm, best);
    EXPECT_EQ(c.best_radio, best_r);
    EXPECT_EQ(c.connected, c.rss_dbm >= -45.0);
    connected += c.connected;
    by_relay += c.best_radio == 1;
  }
  // both radios serve some cells; the link ends somewhere in the corridor
  EXPECT_GT(by_relay, 0u);
  EXPECT_LT(by_relay, 80u);
  EXPECT_GT(connected, 0u);
  EXPECT_LT(connected, 80u);
}

TEST(ComputeSignalMap, ThreadsGiveIdenticalResults) {
  OccupancyMap map;
  corridor(map);
  corridor(map, 3.5);
  const LinkFeatureExtractor extractor;
  // a conventional model and an MLP (predict through clones)
  std::vector<std::unique_ptr<PathLossModel>> models;
  models.push_back(logDistanceModel());
  {
    MlpParams mp;
    mp.max_epochs = 20;
    auto nn = makeModel("nn_all", mp);
    ASSERT_TRUE(nn);
    std::vector<Example> ex;
    for (int i = 0; i < 200; ++i) {
      Example e;
      e.features.log10_distance = 0.1 + 0.01 * i;
      e.features.n_free = i % 17;
      e.features.n_occupied = i % 5;
      e.features.strictly_visible = i % 5 == 0;
      e.path_loss_db = 40 + 22 * e.features.log10_distance + 3.0 * e.features.n_occupied;
      ex.push_back(e);
    }
    ASSERT_TRUE(nn.value()->fit(ex));
    models.push_back(std::move(nn.value()));
  }
  for (const auto& model : models) {
    SignalMapParams p;
    p.resolution_m = 0.5;  // 640 cells: several chunks per thread
    p.threads = 1;
    auto one = computeSignalMap(map, extractor, *model, twoRadios(), p);
    p.threads = 3;
    auto three = computeSignalMap(map, extractor, *model, twoRadios(), p);
    ASSERT_TRUE(one) << one.error();
    ASSERT_TRUE(three) << three.error();
    ASSERT_EQ(one->cells.size(), 640u);
    ASSERT_EQ(one->cells.size(), three->cells.size());
    EXPECT_EQ(one->links, three->links);
    for (std::size_t i = 0; i < one->cells.size(); ++i) {
      EXPECT_EQ(one->cells[i].position, three->cells[i].position);
      EXPECT_EQ(one->cells[i].rss_dbm, three->cells[i].rss_dbm) << model->name() << " " << i;
      EXPECT_EQ(one->cells[i].best_radio, three->cells[i].best_radio);
      EXPECT_EQ(one->cells[i].connected, three->cells[i].connected);
      EXPECT_TRUE(std::isfinite(one->cells[i].rss_dbm));
    }
  }
}

TEST(ComputeSignalMap, PairsWithoutFeaturesAreSkippedAndCellsWithoutRadioOmitted) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  const auto model = logDistanceModel();
  auto cells = signalMapCells(map, SignalMapParams());
  ASSERT_TRUE(cells);
  // a radio exactly at the first cell: tx == rx has no features
  std::vector<StaticRadio> radios = {{"at_cell", (*cells)[0], 20.0}};
  auto sm = computeSignalMap(map, extractor, *model, radios, SignalMapParams());
  ASSERT_TRUE(sm) << sm.error();
  EXPECT_EQ(sm->cells.size(), cells->size() - 1);
  EXPECT_EQ(sm->links, cells->size() - 1);
  EXPECT_EQ(sm->cells[0].position, (*cells)[1]);
  // with a second radio the cell is kept, served by it
  radios.push_back({"other", Eigen::Vector3d(10, 2, 1), 0.0});
  sm = computeSignalMap(map, extractor, *model, radios, SignalMapParams());
  ASSERT_TRUE(sm);
  EXPECT_EQ(sm->cells.size(), cells->size());
  EXPECT_EQ(sm->cells[0].best_radio, 1);
  // a link longer than features.max_link_distance_m is skipped the same way
  FeatureParams fp;
  fp.max_link_distance_m = 5.0;
  const LinkFeatureExtractor short_range(fp);
  sm = computeSignalMap(map, short_range, *model, {{"base", Eigen::Vector3d(1, 2, 1), 20.0}}, SignalMapParams());
  ASSERT_TRUE(sm);
  EXPECT_GT(sm->cells.size(), 0u);
  EXPECT_LT(sm->cells.size(), cells->size());
  for (const auto& c : sm->cells) EXPECT_LE((c.position - Eigen::Vector3d(1, 2, 1)).norm(), 5.0);
}

TEST(ComputeSignalMap, Errors) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  const auto model = logDistanceModel();
  auto none = computeSignalMap(map, extractor, *model, {}, SignalMapParams());
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().find("no static radio"), std::string::npos) << none.error();
  auto nan_pos = computeSignalMap(map, extractor, *model, {{"r1", Eigen::Vector3d(kNaN, 0, 0), 20.0}},
                                  SignalMapParams());
  ASSERT_FALSE(nan_pos);
  EXPECT_NE(nan_pos.error().find("'r1'"), std::string::npos) << nan_pos.error();
  EXPECT_NE(nan_pos.error().find("position"), std::string::npos) << nan_pos.error();
  auto inf_power = computeSignalMap(
      map, extractor, *model, {{"r2", Eigen::Vector3d(1, 1, 1), std::numeric_limits<double>::infinity()}},
      SignalMapParams());
  ASSERT_FALSE(inf_power);
  EXPECT_NE(inf_power.error().find("'r2'"), std::string::npos) << inf_power.error();
  SignalMapParams p;
  p.threads = 0;
  auto bad = computeSignalMap(map, extractor, *model, twoRadios(), p);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("signal_map.threads = 0"), std::string::npos) << bad.error();
  p = SignalMapParams();
  p.resolution_m = 0.3;
  bad = computeSignalMap(map, extractor, *model, twoRadios(), p);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("signal_map.resolution_m"), std::string::npos) << bad.error();
}

TEST(ComputeSignalMap, TruncationAndEmptyMap) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  const auto model = logDistanceModel();
  SignalMapParams p;
  p.max_cells = 7;
  auto sm = computeSignalMap(map, extractor, *model, twoRadios(), p);
  ASSERT_TRUE(sm);
  EXPECT_TRUE(sm->truncated);
  EXPECT_EQ(sm->candidate_cells, 80u);
  EXPECT_EQ(sm->cells.size(), 7u);
  EXPECT_EQ(sm->links, 14u);
  OccupancyMap empty;
  auto e = computeSignalMap(empty, extractor, *model, twoRadios(), SignalMapParams());
  ASSERT_TRUE(e) << e.error();
  EXPECT_TRUE(e->cells.empty());
  EXPECT_EQ(e->links, 0u);
}

TEST(ComputeSignalMap, ScanBuiltMapGivesFiniteValuesWhileScansAreIntegrated) {
  // The node's situation: a refresh on a worker thread while scans arrive.
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  const auto model = logDistanceModel();
  std::atomic<bool> stop{false}, writer_ended{false};
  std::atomic<int> scans{0};
  std::thread writer([&] {
    std::vector<Eigen::Vector3f> pts;
    for (int i = 0; i < 200; ++i) pts.emplace_back(float(0.1 * i), 3.9f, 2.9f);
    while (!stop) {
      auto st = map.insertScan({10, 2, 1}, pts);
      if (!st) {
        ADD_FAILURE() << st.error();
        break;
      }
      ++scans;
    }
    writer_ended = true;
  });
  // the writer is integrating when the first refresh starts (whether a scan
  // lands inside a given refresh is up to the scheduler: TSan checks the rest)
  while (scans == 0 && !writer_ended) std::this_thread::yield();
  SignalMapParams p;
  p.resolution_m = 0.5;
  p.threads = 2;
  std::vector<Expected<SignalMap>> maps;
  for (int k = 0; k < 3; ++k) maps.push_back(computeSignalMap(map, extractor, *model, twoRadios(), p));
  stop = true;
  writer.join();  // before any ASSERT: a fatal failure must not leave it running
  EXPECT_GE(scans, 1);
  for (const auto& sm : maps) {
    ASSERT_TRUE(sm) << sm.error();
    EXPECT_GE(sm->cells.size(), 40u * 8u);  // at least the corridor's floor
    for (const auto& c : sm->cells) ASSERT_TRUE(std::isfinite(c.rss_dbm));
  }
}

// A refresh must not starve scan integration. That rests on two things:
// (1) computeSignalMap's workers hold a view for one round (kRound in
// signal_map.cpp) and then all release it; (2) the map's lock prefers
// writers, so the view a worker takes next waits behind a waiting scan.
// (2) is tested deterministically on the lock itself and through the map in
// test_occupancy_map.cpp (WriterPreferringMutex.AWaitingWriterGoesBeforeANewReader,
// OccupancyMap.AWaitingWriterGoesBeforeANewReadView). (1) is not tested here:
// a round ends on the wall clock, so any refresh-level check needs a sleep or
// a time threshold (the test that stood here measured the writer's worst
// wait against the refresh time, and checked nothing at all when the refresh
// took under 50 ms). A deterministic one needs a hook in signal_map.cpp.

// --- CSV ------------------------------------------------------------------------

TEST(SignalMapCsv, WritesEveryCellAtomically) {
  OccupancyMap map;
  corridor(map);
  const auto model = logDistanceModel();
  SignalMapParams p;
  p.connectivity_threshold_dbm = -45.0;
  auto sm = computeSignalMap(map, LinkFeatureExtractor(), *model, twoRadios(), p);
  ASSERT_TRUE(sm);
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  const std::string path = dir + "/signal_map.csv";
  ASSERT_EQ(writeSignalMapCsv(path, *sm).error(), "");
  EXPECT_FALSE(std::ifstream(path + ".tmp").good());
  auto t = CsvTable::read(path);
  ASSERT_TRUE(t) << t.error();
  ASSERT_EQ(t->requireColumns({"x_m", "y_m", "z_m", "rss_dbm", "best_radio_id", "connected"}).error(), "");
  ASSERT_EQ(t->rows(), sm->cells.size());
  for (std::size_t i = 0; i < t->rows(); ++i) {
    const SignalCell& c = sm->cells[i];
    EXPECT_NEAR(t->number(i, "x_m").value(), c.position.x(), 1e-3);
    EXPECT_NEAR(t->number(i, "z_m").value(), c.position.z(), 1e-3);
    EXPECT_NEAR(t->number(i, "rss_dbm").value(), c.rss_dbm, 0.006);
    EXPECT_EQ(t->text(i, "best_radio_id"), sm->radios[std::size_t(c.best_radio)].id);
    EXPECT_EQ(t->text(i, "connected"), c.connected ? "1" : "0");
  }
  const std::string err = writeSignalMapCsv("/nonexistent_propeml_dir/signal_map.csv", *sm).error();
  EXPECT_NE(err.find("/nonexistent_propeml_dir/signal_map.csv"), std::string::npos) << err;
  SignalMap bad = *sm;
  bad.radios[0].id = "a,b";
  EXPECT_NE(writeSignalMapCsv(path, bad).error().find("radio id 'a,b' cannot be written"), std::string::npos);
}

// p_link of a cell: the largest link probability over the radios (the
// model's predictive distribution at connectivity_threshold_dbm), in the CSV too.
TEST(ComputeSignalMap, PLinkIsTheBestRadiosLinkProbability) {
  OccupancyMap map;
  corridor(map);
  auto model = logDistanceModel();
  UncertaintyParams up;
  up.prior_std_db = 6.0;  // the test model has no residuals to learn a scale from: a known std
  model->mutableUncertainty() = ResidualScale(up);
  const auto radios = twoRadios();
  SignalMapParams p;
  p.connectivity_threshold_dbm = -45.0;
  const LinkFeatureExtractor extractor;
  auto sm = computeSignalMap(map, extractor, *model, radios, p);
  ASSERT_TRUE(sm) << sm.error();
  ASSERT_FALSE(sm->cells.empty());
  std::size_t sure = 0, unsure = 0;
  for (const SignalCell& c : sm->cells) {
    double best = 0.0;
    for (const StaticRadio& r : radios) {
      auto f = extractor.compute(map, r.position, c.position);
      ASSERT_TRUE(f) << f.error();
      best = std::max(best, model->linkProbability(*f, r.tx_power_dbm, -45.0));
    }
    EXPECT_NEAR(c.p_link, best, 1e-12);
    EXPECT_DOUBLE_EQ(c.rss_std_db, 6.0);
    EXPECT_GE(c.p_link, 0.0);
    EXPECT_LE(c.p_link, 1.0);
    // connected: the best radio's mean RSS is at or above the threshold, so its P >= 0.5
    if (c.connected) {
      EXPECT_GE(c.p_link, 0.5 - 1e-12);
    }
    sure += c.p_link > 0.99 || c.p_link < 0.01;
    unsure += c.p_link > 0.2 && c.p_link < 0.8;
  }
  EXPECT_GT(sure, 0u);
  EXPECT_GT(unsure, 0u);  // the link's end is uncertain over a few metres
  const auto tmp = test::tempDir();
  const std::string path = tmp.path() + "/signal_map.csv";
  ASSERT_EQ(writeSignalMapCsv(path, *sm).error(), "");
  auto t = CsvTable::read(path);
  ASSERT_TRUE(t) << t.error();
  ASSERT_EQ(t->requireColumns({"rss_std_db", "p_link"}).error(), "");
  for (std::size_t i = 0; i < t->rows(); ++i) {
    EXPECT_NEAR(t->number(i, "p_link").value(), sm->cells[i].p_link, 5.1e-5);
    EXPECT_NEAR(t->number(i, "rss_std_db").value(), 6.0, 0.006);
  }
}

}  // namespace
}  // namespace propeml
