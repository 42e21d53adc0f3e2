// The radio graph predicted on a map, a position's connection through it,
// and the signal map's per-cell connectivity (connectivity_map.h,
// computeSignalMap with a graph), on a corridor whose answers follow from a
// log-distance model fitted exactly.
#include <cairo.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "propeml/decisions/connectivity_map.h"
#include "propeml/models/models.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/draw/top_view.h"
#include "test_util.h"

namespace propeml {
namespace {

void fillBox(OccupancyMap& map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, VoxelClass c) {
  const double r = map.resolution();
  for (double x = lo.x() + 0.5 * r; x < hi.x(); x += r) {
    for (double y = lo.y() + 0.5 * r; y < hi.y(); y += r) {
      for (double z = lo.z() + 0.5 * r; z < hi.z(); z += r) ASSERT_TRUE(map.setVoxel({x, y, z}, c));
    }
  }
}

/// A 60 m x 4 m corridor at 0.5 m: an occupied floor under 3 m of free space.
void corridor(OccupancyMap& map) {
  fillBox(map, {0, 0, -0.5}, {60, 4, 0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {60, 4, 3}, VoxelClass::kFree);
}

/// Model `name` fitted on `ex` with no novelty width: the training links
/// have no voxel counts, so every link of a test map would be novel
/// (UncertaintyParams::novelty_std_db), and the tests here are about the
/// paths, not about the width.
std::unique_ptr<PathLossModel> fittedWithoutNovelty(const std::string& name, const std::vector<Example>& ex) {
  UncertaintyParams u;
  u.novelty_std_db = 0.0;
  auto m = makeModel(name, MlpParams(), u);
  EXPECT_TRUE(m) << m.error();
  auto r = m.value()->fit(ex);
  EXPECT_TRUE(r) << r.error();
  return std::move(m.value());
}

/// simple_path_loss fitted on exact PL = 40 + 25 log10(d).
std::unique_ptr<PathLossModel> logDistanceModel() {
  std::vector<Example> ex;
  for (double d = 1.0; d < 200.0; d *= 1.3) {
    Example e;
    e.features.distance_m = d;
    e.features.log10_distance = std::log10(d);
    e.path_loss_db = 40.0 + 25.0 * std::log10(d);
    ex.push_back(e);
  }
  return fittedWithoutNovelty("simple_path_loss", ex);
}

double pl(double d) { return 40.0 + 25.0 * std::log10(d); }

struct Fixture {
  OccupancyMap map;
  LinkFeatureExtractor extractor;
  std::unique_ptr<PathLossModel> model = logDistanceModel();
  std::vector<RadioVertex> vertices = {
      {"base", RadioVertexKind::kBase, Eigen::Vector3d(1.0, 2.0, 1.5), 20.0},
      {"relay1", RadioVertexKind::kRelay, Eigen::Vector3d(20.0, 2.0, 1.5), 20.0},
      {"robot1", RadioVertexKind::kRobot, Eigen::Vector3d(38.0, 2.0, 1.0), 15.0},
      {"robot2", RadioVertexKind::kRobot, Eigen::Vector3d(55.0, 2.0, 1.0), 15.0},
  };
  RadioGraphParams params;
  /// the static radios of `vertices` (the base, relay1)
  std::vector<StaticRadio> radios = {{"base", vertices[0].position_m, 20.0}, {"relay1", vertices[1].position_m, 20.0}};
  Fixture() {
    corridor(map);
    params.connectivity_threshold_dbm = -55.0;  // the base reaches 25 m, the relay 25 m on, robot1 (-56 dBm) barely
  }
};

/// Cells of 2 m at the fixture's threshold, and the moves between them.
SignalMapParams coarseCells() {
  SignalMapParams sp;
  sp.resolution_m = 2.0;
  sp.connectivity_threshold_dbm = -55.0;
  return sp;
}
CellGraphParams coarseCellGraph() {
  CellGraphParams cp;
  cp.resolution_m = 2.0;
  cp.max_step_m = 1.2;
  cp.snap_distance_m = 3.0;
  return cp;
}

TEST(PredictRadioGraph, EdgesArePredictedInTheWeakerDirectionAndRobotsDoNotRelay) {
  Fixture f;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  // every pair but robot1-robot2
  ASSERT_EQ(g->edges.size(), 5u);
  for (const RadioEdge& e : g->edges) {
    EXPECT_FALSE(g->vertices[e.a].kind == RadioVertexKind::kRobot && g->vertices[e.b].kind == RadioVertexKind::kRobot);
    const RadioVertex& a = g->vertices[e.a];
    const RadioVertex& b = g->vertices[e.b];
    const double d = (a.position_m - b.position_m).norm();
    const double weaker = std::min(a.tx_power_dbm, b.tx_power_dbm);
    EXPECT_NEAR(e.rss_dbm, weaker - pl(d), 1e-3) << a.id << "-" << b.id;
    auto feat = f.extractor.compute(f.map, a.position_m, b.position_m);
    ASSERT_TRUE(feat) << feat.error();
    EXPECT_NEAR(e.p_link, f.model->linkProbability(*feat, weaker, -55.0), 1e-12);
    EXPECT_FALSE(e.measured);
  }
  // robot1 at 37 m from the base, 18 m from relay1: through the relay if that is more probable
  const Connectivity& c = g->connectivity[2];
  ASSERT_TRUE(c.connected());
  const auto edge = [&](std::size_t a, std::size_t b) {
    for (const RadioEdge& e : g->edges) {
      if (std::min(e.a, e.b) == std::min(a, b) && std::max(e.a, e.b) == std::max(a, b)) return e;
    }
    return RadioEdge();
  };
  const double direct = edge(0, 2).p_link, via = edge(0, 1).p_link * edge(1, 2).p_link;
  EXPECT_NEAR(c.p_connected, std::max(direct, via), 1e-12);
  EXPECT_EQ(c.hops, via > direct ? 2 : 1);
  EXPECT_EQ(c.path.front(), 2u);
  EXPECT_EQ(c.path.back(), 0u);
}

TEST(PredictRadioGraph, ARecentMeasurementMakesAMeasuredEdgeAnOldOneDoesNot) {
  Fixture f;
  // relay1 hears the base at -30 dBm (predicted -52 dBm at 19 m)
  std::vector<LinkMeasurement> m = {{0, 1, 50.0, -30.0, 20.0}};  // too old
  for (int i = 0; i < 30; ++i) m.push_back({i % 2 ? 0u : 1u, i % 2 ? 1u : 0u, 91.0 + 0.25 * i, -30.0, 20.0});
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, m, 100.0, f.params);
  ASSERT_TRUE(g) << g.error();
  bool found = false;
  for (const RadioEdge& e : g->edges) {
    if (!(e.a == 0 && e.b == 1)) continue;  // solveRadioGraph orders a < b
    found = true;
    EXPECT_TRUE(e.measured);
    EXPECT_EQ(e.n_measurements, 30u);  // both directions; the report at t = 50 s is older than the 10 s window
    const double predicted = 20.0 - pl(19.0);
    EXPECT_GT(e.rss_dbm, predicted + 5.0);  // pulled towards the measurements
    EXPECT_LT(e.rss_dbm, -30.0 + 1e-9);
    EXPECT_GT(e.p_link, 0.99);
  }
  EXPECT_TRUE(found);
}

TEST(PredictRadioGraph, NoBaseIsAnError) {
  Fixture f;
  f.vertices[0].kind = RadioVertexKind::kRelay;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_FALSE(g);
  EXPECT_NE(g.error().find("no base"), std::string::npos) << g.error();
}

TEST(ConnectPosition, BestFirstRadioTimesItsPathAndTheBottleneck) {
  Fixture f;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  for (const double x : {3.0, 20.0, 30.0, 45.0}) {
    const Eigen::Vector3d p(x, 2.0, 0.5);
    auto c = connectPosition(f.map, f.extractor, *f.model, *g, p);
    ASSERT_TRUE(c) << c.error();
    // by hand: max over base and relay of p_link(radio -> p) x p_connected(radio)
    double best = 0.0;
    std::size_t first = 99;
    for (std::size_t r : {std::size_t(0), std::size_t(1)}) {
      const RadioVertex& v = g->vertices[r];
      auto feat = f.extractor.compute(f.map, v.position_m, p);
      ASSERT_TRUE(feat);
      const double pr = f.model->linkProbability(*feat, v.tx_power_dbm, -55.0) * g->connectivity[r].p_connected;
      if (pr > best) best = pr, first = r;
    }
    EXPECT_NEAR(c->p_connected, best, 1e-12) << x;
    if (best <= 0.0) {
      EXPECT_FALSE(c->connected());
      continue;
    }
    ASSERT_FALSE(c->path.empty());
    EXPECT_EQ(c->path.front(), first);
    EXPECT_EQ(c->path.back(), 0u);
    EXPECT_EQ(c->hops, g->connectivity[first].hops + 1);
    const double first_rss = g->vertices[first].tx_power_dbm - pl((g->vertices[first].position_m - p).norm());
    EXPECT_NEAR(c->bottleneck_rss_dbm, std::min(first_rss, g->connectivity[first].bottleneck_rss_dbm), 1e-3);
  }
  auto bad = connectPosition(f.map, f.extractor, *f.model, *g,
                             Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0));
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("not finite"), std::string::npos);
}

TEST(ComputeSignalMapWithGraph, EveryCellConnectsThroughItsBestFirstRadio) {
  Fixture f;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  const std::vector<StaticRadio>& radios = f.radios;
  SignalMapParams sp;
  sp.connectivity_threshold_dbm = -55.0;
  auto without = computeSignalMap(f.map, f.extractor, *f.model, radios, sp);
  auto with = computeSignalMap(f.map, f.extractor, *f.model, radios, sp, &*g);
  ASSERT_TRUE(without) << without.error();
  ASSERT_TRUE(with) << with.error();
  EXPECT_FALSE(without->has_connectivity);
  EXPECT_TRUE(with->has_connectivity);
  ASSERT_EQ(with->cells.size(), without->cells.size());
  ASSERT_GT(with->cells.size(), 100u);
  std::size_t via_relay = 0, connected = 0;
  for (std::size_t i = 0; i < with->cells.size(); ++i) {
    const SignalCell& c = with->cells[i];
    EXPECT_EQ(c.position, without->cells[i].position);
    EXPECT_EQ(c.rss_dbm, without->cells[i].rss_dbm);  // the RSS view does not change
    auto byHand = connectPosition(f.map, f.extractor, *f.model, *g, c.position);
    ASSERT_TRUE(byHand);
    EXPECT_NEAR(c.p_connected, byHand->p_connected, 1e-12);
    EXPECT_EQ(c.hops, byHand->hops);
    EXPECT_EQ(c.first_radio, byHand->path.empty() ? -1 : int(byHand->path.front()));
    via_relay += c.first_radio == 1;
    connected += c.p_connected >= 0.5;
    EXPECT_LE(c.p_connected, c.p_link + 1e-12);  // never above its best single link
  }
  EXPECT_GT(via_relay, 0u);
  EXPECT_GT(connected, 0u);
  EXPECT_LT(connected, with->cells.size());
}

/// The visibility model fitted on PL = 40 + 20 log10(d) in line of sight,
/// 60 + 30 log10(d) without: a wall across the corridor changes the
/// predictions behind it.
std::unique_ptr<PathLossModel> visibilityModel() {
  std::vector<Example> ex;
  for (double d = 1.0; d < 200.0; d *= 1.3) {
    for (bool los : {true, false}) {
      Example e;
      e.features.distance_m = d;
      e.features.log10_distance = std::log10(d);
      e.features.strictly_visible = los;
      e.path_loss_db = los ? 40.0 + 20.0 * std::log10(d) : 60.0 + 30.0 * std::log10(d);
      ex.push_back(e);
    }
  }
  return fittedWithoutNovelty("visibility", ex);
}

TEST(ConnectivityMap, PastMaxCellsItKeepsTheCellsAroundTheRobotsNotTheFirstInOrder) {
  // The 60 m corridor has 60 cells of 2 m; at most 12 of them: the 12
  // nearest a robot (robot1 at x = 38, robot2 at x = 55), so both robots
  // have their own cell to be advised from. (The first 12 in the sorted
  // order are x < 8: neither robot had a cell.)
  Fixture f;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  const std::vector<StaticRadio>& radios = f.radios;
  SignalMapParams sp = coarseCells();
  const CellGraphParams cp = coarseCellGraph();
  auto all = signalMapCells(f.map, sp);
  ASSERT_TRUE(all) << all.error();
  ASSERT_GT(all->size(), 12u);
  sp.max_cells = 12;
  auto m = computeConnectivityMap(f.map, f.extractor, *f.model, radios, sp, *g, cp, 0.8);
  ASSERT_TRUE(m) << m.error();
  EXPECT_TRUE(m->signal_map->truncated);
  EXPECT_EQ(m->signal_map->candidate_cells, all->size());
  ASSERT_EQ(m->cells.size(), 12u);
  // the kept cells are the 12 nearest a robot, in the sorted order
  auto robotDistance = [&](const Eigen::Vector3d& c) {
    return std::min((c - f.vertices[2].position_m).norm(), (c - f.vertices[3].position_m).norm());
  };
  std::vector<double> d;
  for (const Eigen::Vector3d& c : *all) d.push_back(robotDistance(c));
  std::sort(d.begin(), d.end());
  for (std::size_t i = 0; i < m->cells.size(); ++i) {
    EXPECT_LE(robotDistance(m->cells.cell(i)), d[11] + 1e-9) << i;
    if (i > 0) {
      EXPECT_LT(m->cells.cell(i - 1).x(), m->cells.cell(i).x() + 1e-9);
    }
  }
  for (std::size_t r : {2u, 3u}) {
    auto c = m->cells.snap(f.vertices[r].position_m);
    EXPECT_TRUE(c) << f.vertices[r].id << ": " << c.error();
  }
  // the same bound for the cells alone, around given points
  const std::vector<Eigen::Vector3d> near = {f.vertices[3].position_m};
  bool truncated = false;
  auto some = signalMapCells(f.map, sp, &truncated, &near);
  ASSERT_TRUE(some);
  EXPECT_TRUE(truncated);
  ASSERT_EQ(some->size(), 12u);
  for (const Eigen::Vector3d& c : *some) EXPECT_GT(c.x(), 40.0);
  auto first = signalMapCells(f.map, sp);  // no points: the first in order, as before
  ASSERT_TRUE(first);
  for (std::size_t i = 0; i < first->size(); ++i) EXPECT_EQ((*first)[i], (*all)[i]);
}

TEST(ConnectivityMapCache, AChangeNearSomeLinksComputesThemAgainReusesTheOthersAndGivesTheMapWithoutCache) {
  Fixture f;
  const auto model = visibilityModel();
  auto g = predictRadioGraph(f.map, f.extractor, *model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  const std::vector<StaticRadio>& radios = f.radios;
  SignalMapParams sp = coarseCells();
  const CellGraphParams cp = coarseCellGraph();
  SignalMapCache cache;
  auto connectivity = [&](SignalMapCache* c) {
    auto m = computeConnectivityMap(f.map, f.extractor, *model, radios, sp, *g, cp, 0.8, c);
    EXPECT_TRUE(m) << m.error();
    return m ? m.value() : ConnectivityMap();
  };
  auto expectSame = [](const ConnectivityMap& got, const ConnectivityMap& want) {
    ASSERT_EQ(got.p_connected, want.p_connected);
    ASSERT_EQ(got.cells.size(), want.cells.size());
    const SignalMap &a = *got.signal_map, &b = *want.signal_map;
    ASSERT_EQ(a.cells.size(), b.cells.size());
    EXPECT_EQ(a.links, b.links);
    for (std::size_t i = 0; i < a.cells.size(); ++i) {
      EXPECT_EQ(a.cells[i].position, b.cells[i].position) << i;
      EXPECT_EQ(a.cells[i].rss_dbm, b.cells[i].rss_dbm) << i;
      EXPECT_EQ(a.cells[i].p_link, b.cells[i].p_link) << i;
      EXPECT_EQ(a.cells[i].best_radio, b.cells[i].best_radio) << i;
      EXPECT_EQ(a.cells[i].first_radio, b.cells[i].first_radio) << i;
      EXPECT_EQ(a.cells[i].hops, b.cells[i].hops) << i;
    }
  };
  const ConnectivityMap first = connectivity(&cache);
  expectSame(first, connectivity(nullptr));
  EXPECT_EQ(first.signal_map->links_reused, 0u);
  ASSERT_GT(first.signal_map->cells.size(), 40u);
  const ConnectivityMap again = connectivity(&cache);  // nothing changed: every link reused
  expectSame(again, first);
  EXPECT_EQ(again.signal_map->links_reused, again.signal_map->links);

  // a wall across the corridor at x = 50 m
  fillBox(f.map, {50.0, 0.0, 0.0}, {50.5, 4.0, 3.0}, VoxelClass::kOccupied);
  const ConnectivityMap cached = connectivity(&cache), fresh = connectivity(nullptr);
  expectSame(cached, fresh);
  const SignalMap& m = *cached.signal_map;
  EXPECT_GT(m.blocks_changed, 0u);
  std::size_t near_start = 0, behind = 0, behind_changed = 0;
  for (const SignalCell& c : m.cells) {
    if (c.position.x() < 25.0) ++near_start;  // both radios' links end 25 m or more before the wall's block
    if (c.position.x() <= 52.0) continue;
    ++behind;  // both radios' links cross the wall
    for (const SignalCell& b : first.signal_map->cells) behind_changed += b.position == c.position && b.rss_dbm != c.rss_dbm;
  }
  ASSERT_GT(near_start, 5u);
  ASSERT_GT(behind, 2u);
  EXPECT_EQ(behind_changed, behind);  // computed again: their reuse would have been wrong
  EXPECT_GE(m.links_reused, 2 * near_start);
  EXPECT_LE(m.links_reused, m.links - 2 * behind);
}

/// The PNG's pixels (cairo RGB24/ARGB32 words 0x00RRGGBB), or empty.
std::vector<std::uint32_t> readPixels(const std::string& path, int& w, int& h) {
  std::vector<std::uint32_t> px;
  cairo_surface_t* img = cairo_image_surface_create_from_png(path.c_str());
  if (cairo_surface_status(img) == CAIRO_STATUS_SUCCESS) {
    cairo_surface_flush(img);
    w = cairo_image_surface_get_width(img);
    h = cairo_image_surface_get_height(img);
    const int stride = cairo_image_surface_get_stride(img);
    const unsigned char* data = cairo_image_surface_get_data(img);
    for (int y = 0; y < h; ++y) {
      const auto* row = reinterpret_cast<const std::uint32_t*>(data + std::ptrdiff_t(y) * stride);
      px.insert(px.end(), row, row + w);
    }
  }
  cairo_surface_destroy(img);
  return px;
}

Rgb rgbOf(std::uint32_t v) { return Rgb{std::uint8_t(v >> 16), std::uint8_t(v >> 8), std::uint8_t(v)}; }

TEST(TopViewWithConnectivity, ASecondViewColouredByPConnectedBesideAnUnchangedRssView) {
  Fixture f;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  const std::vector<StaticRadio>& radios = f.radios;
  SignalMapParams sp;
  sp.connectivity_threshold_dbm = -55.0;
  auto without = computeSignalMap(f.map, f.extractor, *f.model, radios, sp);
  auto with = computeSignalMap(f.map, f.extractor, *f.model, radios, sp, &*g);
  ASSERT_TRUE(without && with);
  EXPECT_DOUBLE_EQ(with->p_min, 0.8);  // the default
  const TopViewParams tp;
  const TopViewLayout L1 = topViewLayout(f.map, *without, tp), L2 = topViewLayout(f.map, *with, tp);
  EXPECT_EQ(L1.panels, 1);
  EXPECT_EQ(L2.panels, 2);
  EXPECT_EQ(L2.map_w, L1.map_w);
  EXPECT_EQ(L2.map_x, L1.map_x);
  EXPECT_EQ(L2.conn_x, L2.map_x + L2.map_w + L2.ui_scale * kTopViewMargin);
  EXPECT_EQ(L2.width, 2 * L2.map_w + L2.ui_scale * (3 * kTopViewMargin + kTopViewLegendWidth));
  EXPECT_EQ(L1.width, L1.map_w + L1.ui_scale * (2 * kTopViewMargin + kTopViewLegendWidth));
  const auto tmp = test::tempDir();
  ASSERT_TRUE(writeTopViewPng(tmp / "rss.png", f.map, *without, tp));
  ASSERT_TRUE(writeTopViewPng(tmp / "both.png", f.map, *with, tp));
  int w1 = 0, h1 = 0, w2 = 0, h2 = 0;
  const auto a = readPixels(tmp / "rss.png", w1, h1), b = readPixels(tmp / "both.png", w2, h2);
  ASSERT_EQ(w2, L2.width);
  ASSERT_EQ(h2, L2.height);
  ASSERT_EQ(h1, h2);
  std::size_t strong = 0, weak = 0;
  for (const SignalCell& c : with->cells) {
    // cell centres away from the radio dots and their labels (up to ~8 m at 8 px/m)
    if ((c.position - radios[0].position).head<2>().norm() < 10.0 ||
        (c.position - radios[1].position).head<2>().norm() < 10.0) {
      continue;
    }
    const Eigen::Vector2i q = L2.pixelOf(std::floor(c.position.x()) + 0.5, std::floor(c.position.y()) + 0.5);
    // the RSS view is the same picture
    EXPECT_EQ(a[std::size_t(q.y()) * std::size_t(w1) + std::size_t(q.x())],
              b[std::size_t(q.y()) * std::size_t(w2) + std::size_t(q.x())]);
    const Rgb got = rgbOf(b[std::size_t(q.y()) * std::size_t(w2) + std::size_t(q.x() + L2.conn_x - L2.map_x)]);
    if (c.p_connected >= 0.8) {
      EXPECT_EQ(got, probabilityColor(c.p_connected)) << c.position.transpose();
      ++strong;
    } else {
      EXPECT_NE(got, probabilityColor(c.p_connected)) << c.position.transpose();  // dimmed or hatched
      ++weak;
    }
  }
  EXPECT_GT(strong, 10u);  // x in [30, 45): the relay's reach
  EXPECT_GT(weak, 10u);    // beyond
}

TEST(SignalMapCsvWithConnectivity, ThreeMoreColumns) {
  Fixture f;
  auto g = predictRadioGraph(f.map, f.extractor, *f.model, f.vertices, {}, 0.0, f.params);
  ASSERT_TRUE(g) << g.error();
  const std::vector<StaticRadio>& radios = f.radios;
  SignalMapParams sp;
  sp.connectivity_threshold_dbm = -55.0;
  auto with = computeSignalMap(f.map, f.extractor, *f.model, radios, sp, &*g);
  ASSERT_TRUE(with);
  const auto tmp = test::tempDir();
  ASSERT_TRUE(writeSignalMapCsv(tmp / "cells.csv", *with));
  std::ifstream in(tmp / "cells.csv");
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "x_m,y_m,z_m,rss_dbm,best_radio_id,connected,rss_std_db,p_link,p_connected,first_radio_id,hops");
  std::size_t rows = 0;
  while (std::getline(in, line)) {
    const SignalCell& c = with->cells[rows++];
    std::vector<std::string> cols;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) cols.push_back(x);
    if (!line.empty() && line.back() == ',') cols.push_back("");
    ASSERT_EQ(cols.size(), 11u) << line;
    EXPECT_NEAR(std::stod(cols[8]), c.p_connected, 1e-4);
    EXPECT_EQ(cols[9], c.first_radio >= 0 ? radios[std::size_t(c.first_radio)].id : std::string());
    EXPECT_EQ(std::stoi(cols[10]), c.hops);
  }
  EXPECT_EQ(rows, with->cells.size());
}

}  // namespace
}  // namespace propeml
