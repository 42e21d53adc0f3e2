#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>

#include "propeml/models.h"
#include "propeml/signal_map.h"
#include "propeml/top_view.h"
#include "test_util.h"

namespace propeml {
namespace {

// --- a minimal PNG reader (8-bit RGB, filter 0 only: what writePng makes) ----

struct Png {
  int width = 0, height = 0;
  int bit_depth = 0, colour_type = 0, interlace = -1;
  std::vector<std::uint8_t> rgb;
  bool filters_zero = true;
  bool crcs_ok = true;
  std::vector<std::string> chunks;
  Rgb at(int x, int y) const {
    const std::size_t i = (std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3;
    return Rgb{rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};

/// zlib's uncompress(), looked up at run time: the test binary does not link
/// zlib itself (propeml_core links it privately), but it is loaded with
/// libpropeml_core, so this is the system zlib, independent of our writer.
using UncompressFn = int (*)(unsigned char* dest, unsigned long* dest_len, const unsigned char* src,
                             unsigned long src_len);
UncompressFn zlibUncompress() {
  void* lib = dlopen("libz.so.1", RTLD_NOW | RTLD_NOLOAD);
  if (!lib) lib = dlopen("libz.so.1", RTLD_NOW);
  return lib ? reinterpret_cast<UncompressFn>(dlsym(lib, "uncompress")) : nullptr;
}

/// CRC-32 of PNG (ISO 3309, reflected, polynomial 0xEDB88320), bit by bit:
/// an implementation of our own, independent of the writer's zlib crc32().
std::uint32_t crc32Png(const std::uint8_t* p, std::size_t n) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return c ^ 0xFFFFFFFFu;
}

std::uint32_t be32(const std::string& s, std::size_t at) {
  return (std::uint32_t(std::uint8_t(s[at])) << 24) | (std::uint32_t(std::uint8_t(s[at + 1])) << 16) |
         (std::uint32_t(std::uint8_t(s[at + 2])) << 8) | std::uint32_t(std::uint8_t(s[at + 3]));
}

/// Empty message on success.
std::string readPng(const std::string& path, Png& png) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "cannot open";
  const std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (s.size() < 8 || s.compare(0, 8, std::string("\x89PNG\r\n\x1a\n", 8)) != 0) return "no PNG signature";
  std::string idat;
  for (std::size_t at = 8; at + 12 <= s.size();) {
    const std::uint32_t n = be32(s, at);
    if (at + 12 + n > s.size()) return "truncated chunk";
    const std::string type = s.substr(at + 4, 4);
    png.chunks.push_back(type);
    const std::uint32_t crc = crc32Png(reinterpret_cast<const std::uint8_t*>(s.data() + at + 4), n + 4);
    if (crc != be32(s, at + 8 + n)) png.crcs_ok = false;
    if (type == "IHDR") {
      if (n != 13) return "IHDR length";
      png.width = int(be32(s, at + 8));
      png.height = int(be32(s, at + 12));
      png.bit_depth = std::uint8_t(s[at + 16]);
      png.colour_type = std::uint8_t(s[at + 17]);
      png.interlace = std::uint8_t(s[at + 20]);
    } else if (type == "IDAT") {
      idat += s.substr(at + 8, n);
    }
    at += 12 + n;
  }
  const std::size_t row = 1 + 3 * std::size_t(png.width);
  std::vector<std::uint8_t> raw(row * std::size_t(png.height));
  const UncompressFn uncompress = zlibUncompress();
  if (!uncompress) return "zlib's uncompress() not found";
  unsigned long raw_size = raw.size();
  if (uncompress(raw.data(), &raw_size, reinterpret_cast<const unsigned char*>(idat.data()), idat.size()) != 0 ||
      raw_size != raw.size()) {
    return "IDAT does not inflate to the image size";
  }
  for (int y = 0; y < png.height; ++y) {
    const std::uint8_t* r = raw.data() + std::size_t(y) * row;
    if (r[0] != 0) png.filters_zero = false;
    png.rgb.insert(png.rgb.end(), r + 1, r + row);
  }
  return "";
}

// --- rssColor -----------------------------------------------------------------

TEST(RssColor, EndsClampAndRamp) {
  const Rgb weak = rssColor(-100, -100, -30), strong = rssColor(-30, -100, -30);
  EXPECT_EQ(rssColor(-150, -100, -30), weak);
  EXPECT_EQ(rssColor(-1e9, -100, -30), weak);
  EXPECT_EQ(rssColor(std::numeric_limits<double>::quiet_NaN(), -100, -30), weak);
  EXPECT_EQ(rssColor(0, -100, -30), strong);
  EXPECT_EQ(rssColor(1e9, -100, -30), strong);
  // weak: dark blue; strong: red; the middle is green
  EXPECT_GT(weak.b, weak.r);
  EXPECT_GT(weak.b, weak.g);
  EXPECT_LT(int(weak.r) + weak.g + weak.b, 255);
  EXPECT_GT(strong.r, 2 * strong.g);
  EXPECT_GT(strong.r, 2 * strong.b);
  const Rgb mid = rssColor(-100 + 0.45 * 70, -100, -30);
  EXPECT_GT(mid.g, mid.r);
  EXPECT_GT(mid.g, mid.b);
  // blue fades and red grows along the ramp's ends
  EXPECT_GT(rssColor(-90, -100, -30).b, rssColor(-40, -100, -30).b);
  EXPECT_GT(rssColor(-40, -100, -30).r, rssColor(-90, -100, -30).r);
  // neighbouring values get close colours (no jumps)
  for (double v = -100; v < -30; v += 0.5) {
    const Rgb a = rssColor(v, -100, -30), b = rssColor(v + 0.5, -100, -30);
    EXPECT_LE(std::abs(int(a.r) - int(b.r)) + std::abs(int(a.g) - int(b.g)) + std::abs(int(a.b) - int(b.b)), 30) << v;
  }
  // a degenerate scale: the middle colour, never a crash
  EXPECT_EQ(rssColor(-50, -60, -60), rssColor(-95, -60, -60));
}

// --- writePng ---------------------------------------------------------------------

TEST(Png, WritesADecodableRgbImage) {
  const int w = 5, h = 3;
  std::vector<std::uint8_t> rgb(std::size_t(w * h * 3));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const std::size_t i = std::size_t(y * w + x) * 3;
      rgb[i] = std::uint8_t(10 * x);
      rgb[i + 1] = std::uint8_t(100 + 20 * y);
      rgb[i + 2] = std::uint8_t(x * y);
    }
  }
  const auto tmp = test::tempDir();
  const std::string path = tmp / "t.png";
  ASSERT_EQ(writePng(path, w, h, rgb), "");
  EXPECT_FALSE(std::ifstream(path + ".tmp").good());
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  EXPECT_EQ(png.width, w);
  EXPECT_EQ(png.height, h);
  EXPECT_EQ(png.bit_depth, 8);
  EXPECT_EQ(png.colour_type, 2);
  EXPECT_EQ(png.interlace, 0);
  EXPECT_TRUE(png.filters_zero);
  EXPECT_TRUE(png.crcs_ok);
  ASSERT_GE(png.chunks.size(), 3u);
  EXPECT_EQ(png.chunks.front(), "IHDR");
  EXPECT_EQ(png.chunks.back(), "IEND");
  EXPECT_EQ(png.rgb, rgb);
  EXPECT_EQ(png.at(4, 2), (Rgb{40, 140, 8}));
  EXPECT_EQ(png.at(0, 0), (Rgb{0, 100, 0}));
}

TEST(Png, ErrorsAreMessagesNeverCrashes) {
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  EXPECT_NE(writePng(dir + "/a.png", 0, 1, {}), "");
  EXPECT_NE(writePng(dir + "/a.png", 2, 2, std::vector<std::uint8_t>(11)), "");
  EXPECT_NE(writePng(dir + "/a.png", 100000, 100000, {}), "");
  const std::string err = writePng("/nonexistent_propeml_dir/a.png", 1, 1, {1, 2, 3});
  EXPECT_NE(err.find("/nonexistent_propeml_dir/a.png"), std::string::npos) << err;
  EXPECT_NE(writePng(dir, 1, 1, {1, 2, 3}), "");  // a directory
  EXPECT_FALSE(std::ifstream(dir + "/a.png").good());
}

// --- writeTopViewPng ----------------------------------------------------------------

void fillBox(OccupancyMap& map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, VoxelClass c) {
  const double r = map.resolution();
  for (double x = lo.x() + 0.5 * r; x < hi.x(); x += r) {
    for (double y = lo.y() + 0.5 * r; y < hi.y(); y += r) {
      for (double z = lo.z() + 0.5 * r; z < hi.z(); z += r) ASSERT_TRUE(map.setVoxel({x, y, z}, c));
    }
  }
}

/// A 20 m x 4 m corridor (floor, 3 m of free space) between two walls of
/// one voxel, x in [0, 20], y in [-0.5, 4.5].
void walledCorridor(OccupancyMap& map) {
  fillBox(map, {0, 0, -0.5}, {20, 4, 0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {20, 4, 3}, VoxelClass::kFree);
  fillBox(map, {0, -0.5, -0.5}, {20, 0, 3}, VoxelClass::kOccupied);
  fillBox(map, {0, 4, -0.5}, {20, 4.5, 1}, VoxelClass::kOccupied);  // a lower wall on this side (3 voxels)
}

SignalMap corridorSignalMap(const OccupancyMap& map, double threshold_dbm) {
  std::vector<Example> ex;
  for (double d = 1.0; d < 100.0; d *= 1.3) {
    Example e;
    e.features.log10_distance = std::log10(d);
    e.path_loss_db = 40.0 + 25.0 * std::log10(d);
    ex.push_back(e);
  }
  auto m = makeModel("simple_path_loss");
  EXPECT_TRUE(m);
  EXPECT_TRUE(m.value()->fit(ex));
  SignalMapParams p;
  p.connectivity_threshold_dbm = threshold_dbm;
  const std::vector<StaticRadio> radios = {{"base", Eigen::Vector3d(2.3, 2.2, 1.5), 20.0},
                                           {"relay_1", Eigen::Vector3d(16.6, 1.8, 1.2), 0.0}};
  auto sm = computeSignalMap(map, LinkFeatureExtractor(), *m.value(), radios, p);
  EXPECT_TRUE(sm) << sm.error();
  return sm.value();
}

TEST(TopView, PictureOfACorridor) {
  OccupancyMap map;
  walledCorridor(map);
  const SignalMap sm = corridorSignalMap(map, -45.0);
  TopViewParams p;
  p.title = "Corridor: test [1/2] (a_b)";
  const auto tmp = test::tempDir();
  const std::string path = tmp / "top.png";
  ASSERT_EQ(writeTopViewPng(path, map, sm, p), "");
  EXPECT_FALSE(std::ifstream(path + ".tmp").good());
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  EXPECT_TRUE(png.filters_zero);
  EXPECT_TRUE(png.crcs_ok);

  // size: the known bounds (20 m x 5 m) at 8 px/m, plus the fixed frame
  const int map_w = 160, map_h = 40;
  EXPECT_EQ(png.width, map_w + 2 * kTopViewMargin + kTopViewLegendWidth);
  EXPECT_EQ(png.height, std::max(map_h, kTopViewLegendHeight) + kTopViewTitleHeight + kTopViewBottomHeight);
  const TopViewLayout L = topViewLayout(map, sm, p);
  EXPECT_EQ(L.width, png.width);
  EXPECT_EQ(L.height, png.height);
  EXPECT_EQ(L.map_w, map_w);
  EXPECT_EQ(L.map_h, map_h);
  EXPECT_DOUBLE_EQ(L.pixels_per_m, 8.0);
  EXPECT_TRUE(L.area.min().isApprox(Eigen::Vector2d(0, -0.5)));
  EXPECT_TRUE(L.area.max().isApprox(Eigen::Vector2d(20, 4.5)));
  // y up: the top-left map pixel is (x_min, y_max)
  EXPECT_EQ(L.pixelOf(0.01, 4.49), Eigen::Vector2i(L.map_x, L.map_y));
  EXPECT_EQ(L.pixelOf(19.99, -0.49), Eigen::Vector2i(L.map_x + map_w - 1, L.map_y + map_h - 1));

  // the radios: white dot, black ring
  for (const StaticRadio& r : sm.radios) {
    const Eigen::Vector2i q = L.pixelOf(r.position.x(), r.position.y());
    EXPECT_EQ(png.at(q.x(), q.y()), (Rgb{255, 255, 255})) << r.id;
    EXPECT_EQ(png.at(q.x(), q.y() - 6), (Rgb{0, 0, 0})) << r.id;
    EXPECT_EQ(png.at(q.x() - 6, q.y()), (Rgb{0, 0, 0})) << r.id;
  }
  // a strong cell (connected) away from the radios' dots and labels: its exact colour
  std::size_t checked = 0, hatched = 0;
  for (const SignalCell& c : sm.cells) {
    if (c.position.y() < 3.0) continue;  // the row y in [3, 4]: clear of the labels at y ~ 2
    const Eigen::Vector2i q = L.pixelOf(c.position.x(), c.position.y());
    const Rgb drawn = png.at(q.x(), q.y());
    const Rgb colour = rssColor(c.rss_dbm, p.rss_min_dbm, p.rss_max_dbm);
    if (c.connected) {
      EXPECT_EQ(drawn, colour) << c.position.transpose();
      ++checked;
    } else {
      // dimmed or hatched: never the solid colour, over every pixel of a 4 x 4 patch
      int solid = 0;
      for (int dy = -2; dy < 2; ++dy) {
        for (int dx = -2; dx < 2; ++dx) solid += png.at(q.x() + dx, q.y() + dy) == colour;
      }
      EXPECT_EQ(solid, 0) << c.position.transpose();
      ++hatched;
    }
  }
  EXPECT_GT(checked, 3u);
  EXPECT_GT(hatched, 3u);
  // the walls: grey, the taller one (7 occupied voxels per column) darker than the lower (3)
  const Eigen::Vector2i wall_lo = L.pixelOf(5.1, -0.2), wall_hi = L.pixelOf(5.1, 4.2);  // clear of the labels
  const Rgb tall = png.at(wall_lo.x(), wall_lo.y()), low = png.at(wall_hi.x(), wall_hi.y());
  EXPECT_EQ(tall.r, tall.g);
  EXPECT_EQ(tall.g, tall.b);
  EXPECT_EQ(low.r, low.b);
  EXPECT_LT(tall.r, low.r);
  EXPECT_LT(low.r, 200);
  // outside the map area and the legend: white
  EXPECT_EQ(png.at(2, png.height / 2), (Rgb{255, 255, 255}));
  // the colour bar of the legend holds the strong colour at its top
  bool strong_in_legend = false;
  const Rgb strong = rssColor(p.rss_max_dbm, p.rss_min_dbm, p.rss_max_dbm);
  for (int y = kTopViewTitleHeight; y < png.height && !strong_in_legend; ++y) {
    for (int x = L.map_x + L.map_w + kTopViewMargin; x < png.width; ++x) {
      const Rgb c = png.at(x, y);
      strong_in_legend |= std::abs(c.r - strong.r) + std::abs(c.g - strong.g) + std::abs(c.b - strong.b) <= 6;
    }
  }
  EXPECT_TRUE(strong_in_legend);
  // text was drawn (title row has black pixels)
  int title_ink = 0;
  for (int y = 0; y < kTopViewTitleHeight; ++y) {
    for (int x = 0; x < png.width; ++x) title_ink += png.at(x, y) == Rgb{0, 0, 0};
  }
  EXPECT_GT(title_ink, 100);
}

TEST(TopView, TwoLevelsDrawTheStrongerCell) {
  OccupancyMap map;
  fillBox(map, {0, 0, -0.5}, {10, 2, 0}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 0}, {10, 2, 3}, VoxelClass::kFree);
  fillBox(map, {0, 0, 3}, {10, 2, 3.5}, VoxelClass::kOccupied);
  fillBox(map, {0, 0, 3.5}, {10, 2, 6.5}, VoxelClass::kFree);
  SignalMap sm;
  sm.resolution_m = 1.0;
  sm.connectivity_threshold_dbm = -200;
  sm.cells.push_back({Eigen::Vector3d(5.5, 0.5, 0.5), -90.0, 0, true});
  sm.cells.push_back({Eigen::Vector3d(5.5, 0.5, 4.0), -40.0, 0, true});
  sm.cells.push_back({Eigen::Vector3d(7.5, 0.5, 4.0), -95.0, 0, true});
  sm.cells.push_back({Eigen::Vector3d(7.5, 0.5, 0.5), -60.0, 0, true});
  const auto tmp = test::tempDir();
  const std::string path = tmp / "two.png";
  const TopViewParams p;
  ASSERT_EQ(writeTopViewPng(path, map, sm, p), "");
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  const TopViewLayout L = topViewLayout(map, sm, p);
  const Eigen::Vector2i a = L.pixelOf(5.5, 0.5), b = L.pixelOf(7.5, 0.5);
  EXPECT_EQ(png.at(a.x(), a.y()), rssColor(-40, p.rss_min_dbm, p.rss_max_dbm));
  EXPECT_EQ(png.at(b.x(), b.y()), rssColor(-60, p.rss_min_dbm, p.rss_max_dbm));
}

TEST(TopView, LargeMapIsScaledDownToMaxImagePx) {
  OccupancyMap map;
  walledCorridor(map);
  const SignalMap sm = corridorSignalMap(map, -85.0);
  TopViewParams p;
  p.pixels_per_m = 100;
  p.max_image_px = 1000;
  const TopViewLayout L = topViewLayout(map, sm, p);
  EXPECT_LT(L.pixels_per_m, 100.0);
  EXPECT_LE(std::max(L.width, L.height), 1000);
  EXPECT_GE(L.width, 990);  // the width limits: used to the full
  const auto tmp = test::tempDir();
  const std::string path = tmp / "big.png";
  ASSERT_EQ(writeTopViewPng(path, map, sm, p), "");
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  EXPECT_EQ(png.width, L.width);
  EXPECT_EQ(png.height, L.height);
}

TEST(TopView, ZoomedOutPixelsKeepThinWalls) {
  OccupancyMap map;
  walledCorridor(map);
  const SignalMap sm;  // no radio dot over the walls at this scale
  TopViewParams p;
  p.pixels_per_m = 1;  // a pixel covers 2 x 2 voxel columns
  const TopViewLayout L = topViewLayout(map, sm, p);
  EXPECT_EQ(L.map_w, 20);
  EXPECT_EQ(L.map_h, 5);
  const auto tmp = test::tempDir();
  const std::string path = tmp / "small.png";
  ASSERT_EQ(writeTopViewPng(path, map, sm, p), "");
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  // the bottom row of pixels (y in [-0.5, 0.5]) holds the 0.5 m wall and free space: wall
  const Eigen::Vector2i q = L.pixelOf(5.2, 0.0);
  EXPECT_EQ(q.y(), L.map_y + L.map_h - 1);
  const Rgb c = png.at(q.x(), q.y());
  EXPECT_EQ(c.r, c.g);
  EXPECT_EQ(c.g, c.b);
  EXPECT_LT(c.r, 200);
}

TEST(TopView, BigPicturesDrawLargerDecorations) {
  OccupancyMap map;
  walledCorridor(map);
  const SignalMap sm = corridorSignalMap(map, -85.0);
  TopViewParams p;
  p.pixels_per_m = 100;  // 2000 px wide map area
  const TopViewLayout L = topViewLayout(map, sm, p);
  EXPECT_EQ(L.ui_scale, 2);
  EXPECT_DOUBLE_EQ(L.pixels_per_m, 100.0);
  EXPECT_EQ(L.map_w, 2000);
  EXPECT_EQ(L.width, 2000 + 2 * (2 * kTopViewMargin + kTopViewLegendWidth));
  EXPECT_EQ(L.height, 2 * kTopViewLegendHeight + 2 * (kTopViewTitleHeight + kTopViewBottomHeight));
  const auto tmp = test::tempDir();
  const std::string path = tmp / "u2.png";
  ASSERT_EQ(writeTopViewPng(path, map, sm, p), "");
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  EXPECT_EQ(png.width, L.width);
  // the dots are twice as large: ring at 12 px, white at 8 px from the centre
  const Eigen::Vector2i q = L.pixelOf(sm.radios[0].position.x(), sm.radios[0].position.y());
  EXPECT_EQ(png.at(q.x() + 8, q.y()), (Rgb{255, 255, 255}));
  EXPECT_EQ(png.at(q.x() + 12, q.y()), (Rgb{0, 0, 0}));
}

TEST(TopView, ErrorsAndEmptyInputs) {
  OccupancyMap map;
  walledCorridor(map);
  const SignalMap sm = corridorSignalMap(map, -85.0);
  const std::string err = writeTopViewPng("/nonexistent_propeml_dir/top.png", map, sm, TopViewParams());
  EXPECT_NE(err.find("/nonexistent_propeml_dir/top.png"), std::string::npos) << err;
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  EXPECT_NE(writeTopViewPng(dir, map, sm, TopViewParams()), "");  // a directory
  TopViewParams p;
  p.pixels_per_m = 0;
  EXPECT_NE(writeTopViewPng(dir + "/x.png", map, sm, p).find("top_view.pixels_per_m = 0"), std::string::npos);
  p = TopViewParams();
  p.rss_min_dbm = -20;
  EXPECT_NE(writeTopViewPng(dir + "/x.png", map, sm, p).find("top_view.rss_max_dbm"), std::string::npos);
  p = TopViewParams();
  p.max_image_px = 100;
  EXPECT_THROW(p.validate(), ParamError);
  EXPECT_FALSE(std::ifstream(dir + "/x.png").good());
  // nothing known, no cell, no radio: still a (blank) picture
  OccupancyMap empty;
  Png png;
  ASSERT_EQ(writeTopViewPng(dir + "/empty.png", empty, SignalMap(), TopViewParams()), "");
  ASSERT_EQ(readPng(dir + "/empty.png", png), "");
  EXPECT_GT(png.width, 0);
  // a signal map with NaN / unknown radios never crashes
  SignalMap odd = sm;
  odd.radios.push_back({"nan", Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()), 0});
  odd.cells.push_back({Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()), -50, 0, true});
  odd.radios.push_back({"far", Eigen::Vector3d(1e7, 0, 1), 0});  // outside the addressable map
  odd.resolution_m = 0;
  EXPECT_EQ(writeTopViewPng(dir + "/odd.png", map, odd, TopViewParams()), "");
  const TopViewLayout L = topViewLayout(map, odd, TopViewParams());
  EXPECT_TRUE(L.area.isApprox(topViewLayout(map, sm, TopViewParams()).area));
  EXPECT_DOUBLE_EQ(L.pixels_per_m, 8.0);
}

}  // namespace
}  // namespace propeml
