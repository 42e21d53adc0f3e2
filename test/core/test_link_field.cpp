#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "propeml/features/link_field.h"
#include "propeml/features/radio.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/models/models.h"

namespace propeml {
namespace {

/// Sets every voxel (resolution 0.5) whose centre lies in [lo, hi) to c.
void fillBox(OccupancyMap& map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, VoxelClass c) {
  const double r = map.resolution();
  for (double x = lo.x() + 0.5 * r; x < hi.x(); x += r) {
    for (double y = lo.y() + 0.5 * r; y < hi.y(); y += r) {
      for (double z = lo.z() + 0.5 * r; z < hi.z(); z += r) ASSERT_TRUE(map.setVoxel({x, y, z}, c));
    }
  }
}

MapParams halfMetre() {
  MapParams p;
  p.resolution_m = 0.5;
  return p;
}

/// A 20 m x 20 m room, 3 m high (rock floor and ceiling 0.5 m thick), with
/// one 2 m x 2 m pillar from floor to ceiling at x, y in [9, 11].
void pillarRoom(OccupancyMap& map) {
  fillBox(map, {0, 0, -0.5}, {20, 20, 0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 3}, {20, 20, 3.5}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {20, 20, 3}, VoxelClass::kFree);
  fillBox(map, {9, 9, 0}, {11, 11, 3}, VoxelClass::kOccupied);
}

struct FieldResult {
  std::vector<LinkFeatureSet> features;
  std::vector<unsigned char> ok;
};

FieldResult sweep(const OccupancyMap& map, const LinkFeatureExtractor& ex, const Eigen::Vector3d& radio,
                  const std::vector<Eigen::Vector3d>& cells, const LinkFieldParams& params = LinkFieldParams()) {
  auto field = LinkField::build(map, ex, cells, {radio}, params);
  EXPECT_TRUE(field) << field.error();
  FieldResult r;
  if (field) field.value().compute(map, 0, r.features, r.ok);
  return r;
}

const Eigen::Vector3d kRadio(2.25, 10.25, 1.25);  // a voxel centre, in the room's west half

TEST(LinkField, PillarOnTheLineOfSight) {
  OccupancyMap map(halfMetre());
  pillarRoom(map);
  const LinkFeatureExtractor ex;
  // Straight east behind the pillar, along a row of voxel centres: the
  // line crosses the 4 pillar voxels (x 9..11), 33 voxels in all.
  const Eigen::Vector3d behind(18.25, 10.25, 1.25);
  const FieldResult r = sweep(map, ex, kRadio, {behind});
  ASSERT_EQ(r.ok.size(), 1u);
  ASSERT_EQ(r.ok[0], 1);
  const LinkFeatureSet& f = r.features[0];
  const double d = 16.0;
  EXPECT_DOUBLE_EQ(f.distance_m, d);
  EXPECT_EQ(f.n_voxels(), 33);
  EXPECT_EQ(f.n_occupied, 4);
  EXPECT_EQ(f.n_free, 29);
  EXPECT_EQ(f.n_maybe + f.n_unknown, 0);
  EXPECT_NEAR(f.occupied_length_m, 2.0, 1e-5);
  EXPECT_NEAR(f.free_length_m, 14.0, 1e-5);
  EXPECT_TRUE(f.strictly_not_visible);
  EXPECT_FALSE(f.strictly_visible);
  // The samples lie every d / 32 = 0.5 m from 0.25 m on (the extractor's);
  // inside the pillar the nearest free edge is 0.75 m away (its north face,
  // y = 11; the floor and ceiling rock are farther below and above), and
  // the worst of the samples inside it (t = 6.75 ... 8.75 m) is the one
  // nearest an end: t = 6.75 m, at the pillar's face.
  const double lambda = ex.params().wavelength_m();
  EXPECT_NEAR(f.max_v, fresnelV(0.75, 6.75, d - 6.75, lambda), 1e-5);
  EXPECT_DOUBLE_EQ(f.max_v_distance_m, 6.75);
  EXPECT_NEAR(f.diffraction_loss_db, knifeEdgeLoss_db(f.max_v), 1e-9);

  // The exact per-link features: the same numbers, every one of them.
  const auto exact = ex.compute(map, kRadio, behind);
  ASSERT_TRUE(exact) << exact.error();
  const std::vector<double> a = linkFeatureValues(f), b = linkFeatureValues(*exact);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-9) << linkFeatureNames()[i];
}

TEST(LinkField, OpenFloorIsVisibleWithTheExactVoxelCount) {
  OccupancyMap map(halfMetre());
  pillarRoom(map);
  const LinkFeatureExtractor ex;
  // Off every axis, clear of the pillar; the floor 1.25 m below is beyond
  // the first Fresnel zone (0.47 m at mid-link): max_v = -sqrt(2), no loss.
  const std::vector<Eigen::Vector3d> cells = {{6.25, 16.25, 1.25}, {2.25, 18.25, 1.25}, {16.25, 2.25, 1.25}};
  const FieldResult r = sweep(map, ex, kRadio, cells);
  for (std::size_t i = 0; i < cells.size(); ++i) {
    SCOPED_TRACE(i);
    ASSERT_EQ(r.ok[i], 1);
    const auto exact = ex.compute(map, kRadio, cells[i]);
    ASSERT_TRUE(exact);
    EXPECT_EQ(r.features[i].n_voxels(), exact->n_voxels());
    EXPECT_TRUE(r.features[i].strictly_visible);
    EXPECT_TRUE(exact->strictly_visible);
    EXPECT_EQ(r.features[i].n_free, exact->n_free);
    EXPECT_EQ(r.features[i].free_length_m, exact->free_length_m);
    EXPECT_NEAR(r.features[i].max_v, -std::sqrt(2.0), 1e-9);
    EXPECT_EQ(r.features[i].diffraction_loss_db, 0.0);
  }
}

TEST(LinkField, FloorWithinTheFresnelZone) {
  // A radio and a cell 0.25 m above a rock floor, 10 m apart along x: the
  // floor's top face is 0.25 m below every sample (the ceiling and the
  // sides are open), so the worst sample is the one nearest mid-link,
  // where the first Fresnel zone is widest (samples every 0.5 m from
  // 0.25 m: t = 4.75 and 5.25 m tie; the first one is kept).
  OccupancyMap map(halfMetre());
  fillBox(map, {0, 0, -0.5}, {20, 4, 0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {20, 4, 2}, VoxelClass::kFree);
  const LinkFeatureExtractor ex;
  const Eigen::Vector3d radio(2.25, 2.25, 0.25), cell(12.25, 2.25, 0.25);
  const FieldResult r = sweep(map, ex, radio, {cell});
  ASSERT_EQ(r.ok[0], 1);
  const double lambda = ex.params().wavelength_m();
  const double expected = fresnelV(-0.25, 4.75, 5.25, lambda);
  // the field's clearance is stored in steps of 10 m / 32000 (0.3 mm)
  EXPECT_NEAR(r.features[0].max_v, expected, 2e-3);
  EXPECT_NEAR(r.features[0].max_v_distance_m, 4.75, 1e-9);
  const auto exact = ex.compute(map, radio, cell);
  ASSERT_TRUE(exact);
  EXPECT_NEAR(exact->max_v, expected, 1e-9);
  EXPECT_NEAR(r.features[0].diffraction_loss_db, exact->diffraction_loss_db, 0.02);
}

TEST(LinkField, WallAtAnAngleToTheLink) {
  // A wall along x (rock at y in [4, 4.5]) and links from (2.25, 2.25)
  // rising at 20 and 30 degrees towards it, 3 m long, 1 m above a floor
  // far below the Fresnel zone: the worst clearance is to the wall along
  // the link's horizontal perpendicular, which lies between two of the
  // field's stored ways; their interpolation is exact for a planar wall,
  // up to the sample's offset from its voxel's centre.
  OccupancyMap map(halfMetre());
  fillBox(map, {0, 0, -3.0}, {20, 4, -2.5}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, -2.5}, {20, 4, 3}, VoxelClass::kFree);
  fillBox(map, {0, 4, -2.5}, {20, 4.5, 3}, VoxelClass::kOccupied);
  const LinkFeatureExtractor ex;
  const Eigen::Vector3d radio(2.25, 2.25, 1.0);
  for (double deg : {20.0, 30.0}) {
    SCOPED_TRACE(deg);
    const double a = deg * 3.14159265358979323846 / 180.0;
    const Eigen::Vector3d cell = radio + 3.0 * Eigen::Vector3d(std::cos(a), std::sin(a), 0.0);
    LinkFieldParams params;
    params.exact_radius_voxels = 0;
    const FieldResult r = sweep(map, ex, radio, {cell}, params);
    ASSERT_EQ(r.ok[0], 1);
    const auto exact = ex.compute(map, radio, cell);
    ASSERT_TRUE(exact);
    EXPECT_TRUE(exact->strictly_visible);
    ASSERT_GT(exact->max_v, -std::sqrt(2.0));  // the wall is inside the zone somewhere
    EXPECT_NEAR(r.features[0].max_v, exact->max_v, 0.05 * std::fabs(exact->max_v));
    EXPECT_NEAR(r.features[0].diffraction_loss_db, exact->diffraction_loss_db, 0.3);
  }
}

TEST(LinkField, LTunnelAroundTheCorner) {
  // An L of 4 m x 3 m drifts in rock: east along y in [0, 4], then north at
  // x in [16, 20]. Rock (occupied) fills the rest of [-2, 22]^2.
  OccupancyMap map(halfMetre());
  fillBox(map, {-2, -2, -0.5}, {22, 22, 3.5}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {20, 4, 3}, VoxelClass::kFree);
  fillBox(map, {16, 0, 0}, {20, 20, 3}, VoxelClass::kFree);
  const LinkFeatureExtractor ex;
  const Eigen::Vector3d radio(2.25, 2.25, 1.25);
  const std::vector<Eigen::Vector3d> cells = {{14.25, 2.25, 1.25},   // down the first leg: visible
                                              {18.25, 16.25, 1.25},  // round the corner: through rock
                                              {18.25, 8.25, 1.25}};  // just round the corner
  const FieldResult r = sweep(map, ex, radio, cells);
  for (std::size_t i = 0; i < cells.size(); ++i) ASSERT_EQ(r.ok[i], 1);
  std::vector<LinkFeatureSet> exact;
  for (const auto& c : cells) exact.push_back(ex.compute(map, radio, c).value());
  // the first leg: visible, the same counts; the drift's walls (2.25 m
  // and 1.75 m away) and floor (1.25 m) are beyond the Fresnel zone
  EXPECT_TRUE(r.features[0].strictly_visible);
  EXPECT_EQ(r.features[0].n_voxels(), exact[0].n_voxels());
  EXPECT_EQ(r.features[0].n_free, exact[0].n_free);
  EXPECT_EQ(r.features[0].diffraction_loss_db, exact[0].diffraction_loss_db);
  // round the corner: through rock. The line of sight is the extractor's
  // tally: the same numbers. The worst sample is deep in the solid rock,
  // whose depth to the drifts' walls the field reads from its stored
  // distances: within 6 % of the extractor's v (the sub-voxel offset is
  // corrected along each stored way, not along the walls' normals).
  for (std::size_t i = 1; i < cells.size(); ++i) {
    SCOPED_TRACE(i);
    const LinkFeatureSet &a = r.features[i], &b = exact[i];
    EXPECT_TRUE(b.strictly_not_visible);
    EXPECT_TRUE(a.strictly_not_visible);
    EXPECT_EQ(a.n_occupied, b.n_occupied);
    EXPECT_EQ(a.n_free, b.n_free);
    EXPECT_EQ(a.n_unknown, b.n_unknown);
    EXPECT_EQ(a.occupied_length_m, b.occupied_length_m);
    EXPECT_GT(b.max_v, 1.0);
    EXPECT_NEAR(a.max_v, b.max_v, 0.06 * b.max_v);
    EXPECT_NEAR(a.diffraction_loss_db, b.diffraction_loss_db, 0.6);
    EXPECT_EQ(a.reflection_loss_db, b.reflection_loss_db);
  }
}

TEST(LinkField, CellsNearTheRadioGetTheExactFeatures) {
  OccupancyMap map(halfMetre());
  pillarRoom(map);
  const LinkFeatureExtractor ex;
  const std::vector<Eigen::Vector3d> cells = {{3.1, 11.0, 1.0}, {4.0, 9.3, 0.8}, {2.25, 10.25, 1.26}};
  const FieldResult r = sweep(map, ex, kRadio, cells);
  for (std::size_t i = 0; i < 2; ++i) {
    ASSERT_EQ(r.ok[i], 1);
    EXPECT_EQ(linkFeatureValues(r.features[i]), linkFeatureValues(ex.compute(map, kRadio, cells[i]).value()));
  }
  EXPECT_EQ(r.ok[2], 0);  // 1 cm from the radio: below min_link_distance_m, as the extractor refuses it
  EXPECT_FALSE(ex.compute(map, kRadio, cells[2]));
}

TEST(LinkField, BadInputIsRefused) {
  OccupancyMap map(halfMetre());
  pillarRoom(map);
  const LinkFeatureExtractor ex;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto bad = LinkField::build(map, ex, {{1, 1, 1}, {nan, 0, 0}}, {kRadio});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("cell 1"), std::string::npos) << bad.error();
  auto far = LinkField::build(map, ex, {{1, 1, 1}}, {{1e6, 0, 0}});
  ASSERT_FALSE(far);
  EXPECT_NE(far.error().find("radio 0"), std::string::npos) << far.error();
  LinkFieldParams small;
  small.max_voxels = 1000;
  auto big = LinkField::build(map, ex, {{1, 1, 1}, {19, 19, 2}}, {kRadio}, small);
  ASSERT_FALSE(big);
  EXPECT_NE(big.error().find("max_voxels"), std::string::npos) << big.error();
  auto ok = LinkField::build(map, ex, {{1, 1, 1}}, {kRadio});
  ASSERT_TRUE(ok);
  std::vector<LinkFeatureSet> out;
  std::vector<unsigned char> flags;
  EXPECT_THROW(ok.value().compute(map, 1, out, flags), std::out_of_range);
}


TEST(LinkField, SignalMapFromLinkFields) {
  // The pillar room seen by two radios: the signal map from link fields
  // has the same cells and links as the per-link one, its RSS within a
  // fraction of a dB (the model reads the diffraction term), the same
  // result on 1 and 2 threads, and says that it ran.
  OccupancyMap map(halfMetre());
  pillarRoom(map);
  const LinkFeatureExtractor ex;
  std::vector<Example> examples;
  for (double x = 1.25; x < 20; x += 1.5) {
    for (double y = 0.75; y < 20; y += 1.75) {
      const auto f = ex.compute(map, kRadio, {x, y, 0.5});
      if (!f) continue;
      Example e;
      e.features = *f;
      e.path_loss_db = 40.0 + 20.0 * f->log10_distance + f->diffraction_loss_db + 2.0 * f->n_occupied;
      examples.push_back(e);
    }
  }
  auto model = makeModel("knife_edge");
  ASSERT_TRUE(model);
  ASSERT_TRUE(model.value()->fit(examples));
  const std::vector<StaticRadio> radios = {{"a", kRadio, 20.0}, {"b", {17.75, 4.25, 1.25}, 17.0}};
  SignalMapParams p;
  const auto exact = computeSignalMap(map, ex, *model.value(), radios, p);
  ASSERT_TRUE(exact) << exact.error();
  EXPECT_FALSE(exact->link_field);
  p.link_field = true;
  const auto field = computeSignalMap(map, ex, *model.value(), radios, p);
  ASSERT_TRUE(field) << field.error();
  EXPECT_TRUE(field->link_field);
  ASSERT_EQ(field->cells.size(), exact->cells.size());
  EXPECT_EQ(field->links, exact->links);
  ASSERT_GT(field->cells.size(), 300u);
  std::size_t close = 0;
  for (std::size_t i = 0; i < field->cells.size(); ++i) {
    ASSERT_EQ(field->cells[i].position, exact->cells[i].position);
    EXPECT_NEAR(field->cells[i].rss_dbm, exact->cells[i].rss_dbm, 3.0);
    close += std::fabs(field->cells[i].rss_dbm - exact->cells[i].rss_dbm) <= 0.5 ? 1 : 0;
  }
  EXPECT_GE(double(close), 0.95 * double(field->cells.size()));
  p.threads = 2;
  const auto two = computeSignalMap(map, ex, *model.value(), radios, p);
  ASSERT_TRUE(two);
  ASSERT_EQ(two->cells.size(), field->cells.size());
  for (std::size_t i = 0; i < two->cells.size(); ++i) {
    EXPECT_EQ(two->cells[i].rss_dbm, field->cells[i].rss_dbm);
    EXPECT_EQ(two->cells[i].p_link, field->cells[i].p_link);
  }
}

}  // namespace
}  // namespace propeml
