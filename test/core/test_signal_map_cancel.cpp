// Cancelling a signal-map refresh (computeSignalMap's CancelToken, both
// paths; the connectivity map; LinkField): a token set before the call
// does no work, one set from another thread mid-refresh stops it, and the
// previous refresh (the cache) survives either. No sleeps: a model that
// pauses at a known prediction (cancel_hook.h) marks "mid-refresh".
#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "cancel_hook.h"
#include "propeml/common/cancel.h"
#include "propeml/decisions/connectivity_map.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/features/link_field.h"

namespace propeml {
namespace {

using test::corridor;
using test::twoRadios;

SignalMapParams params(bool link_field, int threads) {
  SignalMapParams p;
  p.resolution_m = 0.5;
  p.link_field = link_field;
  p.threads = threads;
  return p;
}

constexpr std::size_t kCells = 320, kLinks = 2 * kCells;

void expectSameMap(const SignalMap& a, const SignalMap& b) {
  ASSERT_EQ(a.cells.size(), b.cells.size());
  for (std::size_t i = 0; i < a.cells.size(); ++i) {
    EXPECT_EQ(a.cells[i].position, b.cells[i].position);
    EXPECT_EQ(a.cells[i].rss_dbm, b.cells[i].rss_dbm);
    EXPECT_EQ(a.cells[i].best_radio, b.cells[i].best_radio);
  }
}

TEST(CancelSignalMap, TokenSetBeforeTheCallDoesNoWorkAndKeepsTheCache) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  for (const bool field : {false, true}) {
    SCOPED_TRACE(field ? "link field" : "per link");
    auto hook = std::make_shared<test::PredictionHook>();
    const test::HookedModel model(hook);
    SignalMapCache cache;
    auto first = computeSignalMap(map, extractor, model, twoRadios(), params(field, 2), nullptr, &cache);
    ASSERT_TRUE(first) << first.error();
    ASSERT_EQ(first->cells.size(), kCells);
    const std::size_t predicted = hook->predictions, kept = cache.links();
    EXPECT_EQ(predicted, kLinks);
    CancelToken token;
    token.cancel();
    auto cancelled = computeSignalMap(map, extractor, model, twoRadios(), params(field, 2), nullptr, &cache, &token);
    ASSERT_FALSE(cancelled);
    EXPECT_EQ(cancelled.error(), kCancelledError);
    EXPECT_EQ(hook->predictions, predicted);  // no prediction
    EXPECT_EQ(cache.links(), kept);           // the previous refresh is still there
    EXPECT_EQ(cache.empty(), field);          // (a field refresh keeps no features)
    token.reset();
    auto again = computeSignalMap(map, extractor, model, twoRadios(), params(field, 2), nullptr, &cache, &token);
    ASSERT_TRUE(again) << again.error();
    if (!field) {
      EXPECT_EQ(again->links_reused, kLinks);  // incremental: the map did not change
    }
    expectSameMap(*first, *again);
  }
}

TEST(CancelSignalMap, ConnectivityMapWithATokenSetBeforeTheCall) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  auto hook = std::make_shared<test::PredictionHook>();
  const test::HookedModel model(hook);
  const auto radios = twoRadios();
  auto graph = solveRadioGraph({{"base", RadioVertexKind::kBase, radios[0].position, radios[0].tx_power_dbm},
                                {"relay", RadioVertexKind::kRelay, radios[1].position, radios[1].tx_power_dbm}},
                               {}, RadioGraphParams());
  ASSERT_TRUE(graph) << graph.error();
  CancelToken token;
  token.cancel();
  auto c = computeConnectivityMap(map, extractor, model, radios, params(false, 1), graph.value(), CellGraphParams(),
                                  0.8, nullptr, &token);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error(), kCancelledError);
  EXPECT_EQ(hook->predictions, 0u);
  token.reset();
  c = computeConnectivityMap(map, extractor, model, radios, params(false, 1), graph.value(), CellGraphParams(), 0.8,
                             nullptr, &token);
  ASSERT_TRUE(c) << c.error();
  EXPECT_EQ(c->signal_map->cells.size(), kCells);
}

/// A refresh paused at prediction `pause_at` while another thread cancels
/// it: the refresh returns the cancelled error; its predictions.
std::size_t cancelMidRefresh(bool field, int threads, std::size_t pause_at, SignalMapCache* cache) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  auto hook = std::make_shared<test::PredictionHook>();
  hook->pause_at = pause_at;
  const test::HookedModel model(hook);
  CancelToken token;
  std::thread canceller([&] {
    hook->waitReached();
    token.cancel();
    hook->release();
  });
  auto m = computeSignalMap(map, extractor, model, twoRadios(), params(field, threads), nullptr, cache, &token);
  canceller.join();
  EXPECT_FALSE(m);
  if (!m) {
    EXPECT_EQ(m.error(), kCancelledError);
  }
  return hook->predictions;
}

TEST(CancelSignalMap, TokenSetFromAnotherThreadMidRefreshStopsIt) {
  // per link, one thread: the cell in progress (two links) is finished, no other
  EXPECT_LE(cancelMidRefresh(false, 1, 100, nullptr), 102u);
  // two threads: the error all the same (the other thread may have computed every
  // other cell in its round meanwhile, so no bound on the count)
  cancelMidRefresh(false, 2, 100, nullptr);
  // link fields: the radio in progress stops at its next 256 cells
  EXPECT_LE(cancelMidRefresh(true, 1, 100, nullptr), 256u);
  // two threads, one radio each: the paused radio stops at its next 256 cells
  EXPECT_LE(cancelMidRefresh(true, 2, 100, nullptr), 256u + kCells);
}

TEST(CancelSignalMap, PreviousRefreshSurvivesACancelMidRefresh) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  auto hook = std::make_shared<test::PredictionHook>();
  const test::HookedModel model(hook);
  SignalMapCache cache;
  auto first = computeSignalMap(map, extractor, model, twoRadios(), params(false, 2), nullptr, &cache);
  ASSERT_TRUE(first) << first.error();
  const std::size_t kept = cache.links();
  ASSERT_EQ(kept, kLinks);
  // the corridor map of cancelMidRefresh is the same: the cache fits it
  cancelMidRefresh(false, 2, 300, &cache);
  EXPECT_EQ(cache.links(), kept);
  auto again = computeSignalMap(map, extractor, model, twoRadios(), params(false, 2), nullptr, &cache);
  ASSERT_TRUE(again) << again.error();
  EXPECT_EQ(again->links_reused, kLinks);
  expectSameMap(*first, *again);
}

TEST(CancelSignalMap, LinkFieldBuildAndComputeStopAtTheToken) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  auto cells = signalMapCells(map, params(true, 1));
  ASSERT_TRUE(cells) << cells.error();
  const std::vector<Eigen::Vector3d> radios = {twoRadios()[0].position};
  CancelToken token;
  token.cancel();
  auto refused = LinkField::build(map, extractor, *cells, radios, LinkFieldParams(), &token);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error(), kCancelledError);
  token.reset();
  auto field = LinkField::build(map, extractor, *cells, radios, LinkFieldParams(), &token);
  ASSERT_TRUE(field) << field.error();
  std::vector<LinkFeatureSet> out;
  std::vector<unsigned char> ok;
  EXPECT_TRUE(field->compute(map, 0, out, ok, &token));
  std::size_t done = 0;
  for (unsigned char o : ok) done += o;
  EXPECT_GT(done, 0u);
  token.cancel();
  EXPECT_FALSE(field->compute(map, 0, out, ok, &token));
  done = 0;
  for (unsigned char o : ok) done += o;
  EXPECT_EQ(done, 0u);  // stopped before its first chunk
}

// --- the time budget (SignalMapParams::max_refresh_s) -------------------------------

/// The budget's clock: 1 ms per prediction made, so a budget of 0.1 s is 100
/// links (50 cells of two radios) whatever the machine.
std::function<double()> workClock(const std::shared_ptr<test::PredictionHook>& hook) {
  return [hook] { return 0.001 * double(hook->predictions.load()); };
}

TEST(SignalMapBudget, StopsAtTheBudgetKeepsThePreviousValuesAndGoesOnRoundRobin) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  auto hook = std::make_shared<test::PredictionHook>();
  test::HookedModel model(hook);
  SignalMapCache cache;
  cache.setClock(workClock(hook));
  SignalMapParams p = params(false, 1);
  auto full = computeSignalMap(map, extractor, model, twoRadios(), p, nullptr, &cache);
  ASSERT_TRUE(full) << full.error();
  ASSERT_EQ(full->cells.size(), kCells);
  EXPECT_FALSE(full->partial);
  EXPECT_EQ(full->cells_computed, kCells);

  // 10 dB more from every radio: the cells computed show it, the others keep the old value
  std::vector<StaticRadio> louder = twoRadios();
  for (StaticRadio& r : louder) r.tx_power_dbm += 10.0;
  // and a new mean (a fit: the same function), so that every link computed
  // computes its mean, which the budget's clock counts (a link of the same
  // mean would take it over from the cache: SignalMap::means_reused)
  ASSERT_TRUE(model.fit({}));
  p.max_refresh_s = 0.0995;  // 100 predictions (0.1 s exactly would meet rounding)
  constexpr std::size_t kPerRefresh = 50;
  std::vector<int> computed_in(kCells, -1);  // the budgeted refresh that last computed each cell
  for (int refresh = 0; refresh < 13; ++refresh) {  // 13 x 50 > 2 x 320: every cell twice, and round again
    SCOPED_TRACE("budgeted refresh " + std::to_string(refresh));
    auto m = computeSignalMap(map, extractor, model, louder, p, nullptr, &cache);
    ASSERT_TRUE(m) << m.error();
    ASSERT_EQ(m->cells.size(), kCells);  // every cell: computed or carried over
    EXPECT_TRUE(m->partial);
    EXPECT_EQ(m->cells_computed, kPerRefresh);
    EXPECT_EQ(m->links, 2 * kPerRefresh);
    for (std::size_t k = 0; k < kPerRefresh; ++k) computed_in[(refresh * kPerRefresh + k) % kCells] = refresh;
    for (std::size_t i = 0; i < kCells; ++i) {
      const SignalCell& c = m->cells[i];
      EXPECT_EQ(c.position, full->cells[i].position);
      if (computed_in[i] < 0) {  // not reached yet: the full refresh's value, older each time
        EXPECT_EQ(c.rss_dbm, full->cells[i].rss_dbm) << i;
        EXPECT_EQ(c.age_refreshes, refresh + 1) << i;
      } else {
        EXPECT_DOUBLE_EQ(c.rss_dbm, full->cells[i].rss_dbm + 10.0) << i;
        EXPECT_EQ(c.age_refreshes, refresh - computed_in[i]) << i;
      }
    }
  }
  // without the budget: a full refresh again, the same values as the budgeted ones
  p.max_refresh_s = 0.0;
  auto again = computeSignalMap(map, extractor, model, louder, p, nullptr, &cache);
  ASSERT_TRUE(again) << again.error();
  EXPECT_FALSE(again->partial);
  EXPECT_EQ(again->links_reused, kLinks);
  for (std::size_t i = 0; i < kCells; ++i) EXPECT_EQ(again->cells[i].age_refreshes, 0);
}

TEST(SignalMapBudget, FirstRefreshUnderABudgetHasTheCellsItComputedAndTheNextGoesOn) {
  OccupancyMap map;
  corridor(map);
  const LinkFeatureExtractor extractor;
  auto hook = std::make_shared<test::PredictionHook>();
  const test::HookedModel model(hook);
  SignalMapCache cache;
  cache.setClock(workClock(hook));
  SignalMapParams p = params(false, 1);
  p.max_refresh_s = 0.0995;  // 100 predictions (0.1 s exactly would meet rounding)
  auto first = computeSignalMap(map, extractor, model, twoRadios(), p, nullptr, &cache);
  ASSERT_TRUE(first) << first.error();
  EXPECT_TRUE(first->partial);
  EXPECT_EQ(first->cells.size(), 50u);  // nothing to carry over
  auto second = computeSignalMap(map, extractor, model, twoRadios(), p, nullptr, &cache);
  ASSERT_TRUE(second) << second.error();
  EXPECT_EQ(second->cells.size(), 100u);
  EXPECT_EQ(second->cells_computed, 50u);
  EXPECT_EQ(second->links_reused, 0u);  // the 50 new cells: none was computed before
  // without a cache the budget does not apply (nowhere to go on from)
  auto alone = computeSignalMap(map, extractor, model, twoRadios(), p);
  ASSERT_TRUE(alone) << alone.error();
  EXPECT_FALSE(alone->partial);
  EXPECT_EQ(alone->cells.size(), kCells);
}

}  // namespace
}  // namespace propeml
