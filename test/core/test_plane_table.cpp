// The map's flat table of surface planes (propeml/map/plane_table.h) against
// std::unordered_map, through insertions, replacements and deletions that
// wrap around the end of the table and break probe runs.
#include <gtest/gtest.h>

#include <random>
#include <unordered_map>
#include <vector>

#include "propeml/map/key_coder.h"
#include "propeml/map/plane_table.h"

namespace propeml {
namespace {

SurfacePlane planeWith(float offset) {
  SurfacePlane p;
  p.offset_m = offset;
  p.oriented = offset > 0.0f;
  return p;
}

/// Every id of `ref` is found with its plane, the sizes agree, and forEach visits each once.
void expectSame(const PlaneTable& t, const std::unordered_map<std::uint64_t, SurfacePlane>& ref,
                const std::vector<std::uint64_t>& ids) {
  ASSERT_EQ(t.size(), ref.size());
  for (const std::uint64_t id : ids) {
    const auto it = ref.find(id);
    const SurfacePlane* p = t.find(id);
    if (it == ref.end()) {
      EXPECT_EQ(p, nullptr) << id;
    } else {
      ASSERT_NE(p, nullptr) << id;
      EXPECT_EQ(p->offset_m, it->second.offset_m) << id;
      EXPECT_EQ(p->oriented, it->second.oriented) << id;
    }
  }
  std::size_t visited = 0;
  t.forEach([&](std::uint64_t id, const SurfacePlane& p) {
    ++visited;
    const auto it = ref.find(id);
    ASSERT_NE(it, ref.end()) << id;
    EXPECT_EQ(p.offset_m, it->second.offset_m);
  });
  EXPECT_EQ(visited, ref.size());
}

TEST(PlaneTable, AgreesWithAnUnorderedMapThroughRandomSetsAndErases) {
  // Ids of voxels of a few neighbouring blocks (as a map's planes are):
  // many share a hash neighbourhood, so probe runs form and get cut.
  std::vector<std::uint64_t> ids;
  for (int x = 0; x < 24; ++x) {
    for (int y = 0; y < 12; ++y) {
      for (int z = 0; z < 6; ++z) {
        ids.push_back(keyId(octomap::OcTreeKey(octomap::key_type(32760 + x), octomap::key_type(32700 + y),
                                               octomap::key_type(32766 + z))));
      }
    }
  }
  PlaneTable t;
  std::unordered_map<std::uint64_t, SurfacePlane> ref;
  EXPECT_EQ(t.find(ids[0]), nullptr);
  EXPECT_FALSE(t.erase(ids[0]));
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::size_t> pick(0, ids.size() - 1);
  std::uniform_int_distribution<int> op(0, 9);
  for (int step = 0; step < 20000; ++step) {
    const std::uint64_t id = ids[pick(rng)];
    const int o = op(rng);
    // grow for the first half, then mostly erase (the table empties and refills)
    if (o < (step < 10000 ? 6 : 3)) {
      const SurfacePlane p = planeWith(float(step) * 1e-3f - 5.0f);
      t.set(id, p);
      ref[id] = p;
    } else {
      EXPECT_EQ(t.erase(id), ref.erase(id) == 1) << "step " << step;
    }
    if (step % 1000 == 999) expectSame(t, ref, ids);
  }
  expectSame(t, ref, ids);
  for (const std::uint64_t id : ids) {
    t.erase(id);
    ref.erase(id);
  }
  expectSame(t, ref, ids);
  EXPECT_TRUE(t.empty());
  t.set(ids[3], planeWith(1.0f));
  t.clear();
  EXPECT_EQ(t.find(ids[3]), nullptr);
  EXPECT_EQ(t.size(), 0u);
}

}  // namespace
}  // namespace propeml
