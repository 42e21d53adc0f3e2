#include <cairo.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>

#include "propeml/models/models.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/draw/top_view.h"
#include "test_util.h"

namespace propeml {
namespace {

// --- the PNG, read back with Cairo's own PNG reader (libpng) -------------------

struct Png {
  int width = 0, height = 0;
  int bit_depth = 0, colour_type = -1;  ///< from the IHDR chunk
  std::vector<std::uint32_t> px;        ///< 0x00RRGGBB (or 0xAARRGGBB), row-major
  Rgb at(int x, int y) const {
    const std::uint32_t v = px[std::size_t(y) * std::size_t(width) + std::size_t(x)];
    return Rgb{std::uint8_t((v >> 16) & 0xFF), std::uint8_t((v >> 8) & 0xFF), std::uint8_t(v & 0xFF)};
  }
  /// Pixels of [x0, x1) x [y0, y1) darker than `max_sum` (r + g + b).
  int dark(int x0, int y0, int x1, int y1, int max_sum = 180) const {
    int n = 0;
    for (int y = std::max(y0, 0); y < std::min(y1, height); ++y) {
      for (int x = std::max(x0, 0); x < std::min(x1, width); ++x) {
        const Rgb c = at(x, y);
        n += int(c.r) + c.g + c.b <= max_sum;
      }
    }
    return n;
  }
};

/// Empty message on success.
std::string readPng(const std::string& path, Png& png) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "cannot open";
  const std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // the signature, then IHDR: width, height, bit depth, colour type
  if (s.size() < 33 || s.compare(0, 8, std::string("\x89PNG\r\n\x1a\n", 8)) != 0) return "no PNG signature";
  if (s.compare(12, 4, "IHDR") != 0) return "no IHDR first";
  png.bit_depth = std::uint8_t(s[24]);
  png.colour_type = std::uint8_t(s[25]);
  cairo_surface_t* img = cairo_image_surface_create_from_png(path.c_str());
  if (cairo_surface_status(img) != CAIRO_STATUS_SUCCESS) {
    const std::string err = cairo_status_to_string(cairo_surface_status(img));
    cairo_surface_destroy(img);
    return err;
  }
  cairo_surface_flush(img);
  png.width = cairo_image_surface_get_width(img);
  png.height = cairo_image_surface_get_height(img);
  const int stride = cairo_image_surface_get_stride(img);
  const unsigned char* data = cairo_image_surface_get_data(img);
  for (int y = 0; y < png.height; ++y) {
    const auto* row = reinterpret_cast<const std::uint32_t*>(data + std::ptrdiff_t(y) * stride);
    png.px.insert(png.px.end(), row, row + png.width);
  }
  const cairo_format_t format = cairo_image_surface_get_format(img);
  cairo_surface_destroy(img);
  if (format != CAIRO_FORMAT_RGB24 && format != CAIRO_FORMAT_ARGB32) return "not an RGB image";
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
  ASSERT_EQ(writeTopViewPng(path, map, sm, p).error(), "");
  EXPECT_FALSE(std::ifstream(path + ".tmp").good());
  Png png;
  ASSERT_EQ(readPng(path, png), "");
  EXPECT_EQ(png.bit_depth, 8);
  EXPECT_EQ(png.colour_type, 2);  // RGB, no alpha
  // the file holds exactly the rendered bytes
  const auto rendered = renderTopViewPng(map, sm, p);
  ASSERT_TRUE(rendered) << rendered.error();
  std::ifstream in(path, std::ios::binary);
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()), rendered.value());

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
    if (c.p_link >= 0.5) {  // a link is likely: solid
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
  // text was drawn: the title row has dark (anti-aliased black) pixels from
  // the left margin on, and only as far as the title's ~26 characters reach
  const int title_ink = png.dark(0, 0, png.width, kTopViewTitleHeight);
  EXPECT_GT(title_ink, 150);
  EXPECT_GT(png.dark(kTopViewMargin, 0, kTopViewMargin + 40, kTopViewTitleHeight), 20);  // "Co"
  EXPECT_EQ(png.dark(png.width - 60, 0, png.width, kTopViewTitleHeight), 0);
  // the legend: "RSS [dBm]" above the bar, tick labels right of it, the
  // symbols' labels below it, the axes at the bottom
  const int lx = L.map_x + L.map_w + kTopViewMargin, ly = kTopViewTitleHeight;
  EXPECT_GT(png.dark(lx, ly, lx + 100, ly + 20), 60);
  EXPECT_GT(png.dark(lx + 30, ly + 20, lx + 70, ly + 210), 60);
  EXPECT_GT(png.dark(lx + 30, ly + 220, lx + 120, ly + 320), 100);
  EXPECT_GT(png.dark(lx, png.height - 60, lx + 70, png.height), 80);
  // nothing dark between the colour bar's ticks and the legend's right edge, below "link"
  EXPECT_EQ(png.dark(lx + 130, ly + 20, png.width, ly + 210), 0);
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
  sm.cells.push_back({Eigen::Vector3d(5.5, 0.5, 0.5), -90.0, 0, true, 3.0, 1.0});
  sm.cells.push_back({Eigen::Vector3d(5.5, 0.5, 4.0), -40.0, 0, true, 3.0, 1.0});
  sm.cells.push_back({Eigen::Vector3d(7.5, 0.5, 4.0), -95.0, 0, true, 3.0, 1.0});
  sm.cells.push_back({Eigen::Vector3d(7.5, 0.5, 0.5), -60.0, 0, true, 3.0, 1.0});
  const auto tmp = test::tempDir();
  const std::string path = tmp / "two.png";
  const TopViewParams p;
  ASSERT_EQ(writeTopViewPng(path, map, sm, p).error(), "");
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
  ASSERT_EQ(writeTopViewPng(path, map, sm, p).error(), "");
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
  ASSERT_EQ(writeTopViewPng(path, map, sm, p).error(), "");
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
  ASSERT_EQ(writeTopViewPng(path, map, sm, p).error(), "");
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
  const std::string err = writeTopViewPng("/nonexistent_propeml_dir/top.png", map, sm, TopViewParams()).error();
  EXPECT_NE(err.find("/nonexistent_propeml_dir/top.png"), std::string::npos) << err;
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  EXPECT_FALSE(writeTopViewPng(dir, map, sm, TopViewParams()));  // a directory
  TopViewParams p;
  p.pixels_per_m = 0;
  EXPECT_NE(writeTopViewPng(dir + "/x.png", map, sm, p).error().find("top_view.pixels_per_m = 0"), std::string::npos);
  p = TopViewParams();
  p.rss_min_dbm = -20;
  EXPECT_NE(writeTopViewPng(dir + "/x.png", map, sm, p).error().find("top_view.rss_max_dbm"), std::string::npos);
  p = TopViewParams();
  p.max_image_px = 100;
  EXPECT_THROW(p.validate(), ParamError);
  EXPECT_FALSE(std::ifstream(dir + "/x.png").good());
  // nothing known, no cell, no radio: still a (blank) picture
  OccupancyMap empty;
  Png png;
  ASSERT_EQ(writeTopViewPng(dir + "/empty.png", empty, SignalMap(), TopViewParams()).error(), "");
  ASSERT_EQ(readPng(dir + "/empty.png", png), "");
  EXPECT_GT(png.width, 0);
  // a signal map with NaN / unknown radios never crashes
  SignalMap odd = sm;
  odd.radios.push_back({"nan", Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()), 0});
  odd.cells.push_back({Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()), -50, 0, true});
  odd.radios.push_back({"far", Eigen::Vector3d(1e7, 0, 1), 0});  // outside the addressable map
  odd.resolution_m = 0;
  EXPECT_EQ(writeTopViewPng(dir + "/odd.png", map, odd, TopViewParams()).error(), "");
  // invalid UTF-8 and control characters in ids and the title: drawn as '?', never an error
  SignalMap bytes = sm;
  bytes.radios.push_back({"bad\xff\x01id\xe2\x82", Eigen::Vector3d(10, 2, 1), 0});
  TopViewParams odd_title;
  odd_title.title = "t\xc3(\n\t\x7f";
  ASSERT_EQ(writeTopViewPng(dir + "/bytes.png", map, bytes, odd_title).error(), "");
  ASSERT_EQ(readPng(dir + "/bytes.png", png), "");
  EXPECT_GT(png.dark(0, 0, 80, kTopViewTitleHeight), 20);  // the title was drawn
  const TopViewLayout L = topViewLayout(map, odd, TopViewParams());
  EXPECT_TRUE(L.area.isApprox(topViewLayout(map, sm, TopViewParams()).area));
  EXPECT_DOUBLE_EQ(L.pixels_per_m, 8.0);
}

}  // namespace
}  // namespace propeml
