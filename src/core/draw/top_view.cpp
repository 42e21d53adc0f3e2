#include "propeml/draw/top_view.h"

#include "propeml/common/param_table.h"

#include "propeml/io/io.h"
#include "propeml/map/map_iterator.h"

#include <cairo.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <utility>

namespace propeml {

// ---------------------------------------------------------------------------
// Colour scale

Rgb rssColor(double rss_dbm, double min_dbm, double max_dbm) {
  double t = 0.5;
  if (max_dbm > min_dbm) {
    t = (rss_dbm - min_dbm) / (max_dbm - min_dbm);
    t = t >= 0.0 ? std::min(t, 1.0) : 0.0;  // NaN (rss NaN, an infinite scale): the weak end
  }
  // A Turbo-like ramp (after Google's Turbo, 2019), piecewise linear: dark
  // blue -> blue -> cyan -> green -> yellow -> orange -> red. Bright in the
  // middle, dark at both ends, every hue step distinct.
  struct Stop {
    double t;
    double r, g, b;
  };
  static constexpr Stop kStops[] = {
      {0.00, 40, 25, 120},  {0.15, 50, 95, 225},  {0.30, 30, 190, 235}, {0.45, 50, 225, 120},
      {0.60, 175, 240, 50}, {0.72, 250, 210, 40}, {0.86, 245, 115, 25}, {1.00, 190, 25, 20},
  };
  std::size_t i = 1;
  while (i + 1 < std::size(kStops) && t > kStops[i].t) ++i;
  const Stop& a = kStops[i - 1];
  const Stop& b = kStops[i];
  const double u = (t - a.t) / (b.t - a.t);
  auto mix = [u](double x, double y) { return static_cast<std::uint8_t>(std::lround(x + (y - x) * u)); };
  return Rgb{mix(a.r, b.r), mix(a.g, b.g), mix(a.b, b.b)};
}

template <>
const ParamTable<TopViewParams>& paramTable<TopViewParams>() {
  using P = TopViewParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"pixels_per_m", &P::pixels_per_m, R::leftOpen(0.0, 100.0), "px/m", "Scale of the PNG", ""},
      {"rss_min_dbm", &P::rss_min_dbm, R::closed(-300.0, 100.0), "dBm", "Colour scale: weakest", ""},
      {"rss_max_dbm", &P::rss_max_dbm, R::closed(-300.0, 100.0), "dBm", "... strongest (> rss_min_dbm)", ""},
      {"max_image_px", &P::max_image_px, R::closed(512, 16384), "px", "Larger side of the PNG", ""},
      {"title", &P::title, R::any(), "", "Title of the PNG", ""},
  };
  return t;
}

void TopViewParams::validate() const {
  checkRanges(*this, "top_view.");
  if (!(rss_min_dbm < rss_max_dbm)) {
    throw paramError("top_view.rss_max_dbm", rss_max_dbm, "must be > top_view.rss_min_dbm");
  }
}

Rgb probabilityColor(double p) {
  if (!(p >= 0.0)) p = 0.0;  // NaN: no link
  p = std::min(p, 1.0);
  auto mix = [](double a, double b, double u) { return std::uint8_t(std::lround(a + (b - a) * u)); };
  if (p < 0.5) return Rgb{mix(200, 230, 2 * p), mix(30, 200, 2 * p), mix(30, 40, 2 * p)};
  return Rgb{mix(230, 30, 2 * p - 1), mix(200, 170, 2 * p - 1), mix(40, 60, 2 * p - 1)};
}

// ---------------------------------------------------------------------------
// Drawing (Cairo: the map area is a raster written into the image surface,
// everything else vector with anti-aliased lines and text)

namespace {

constexpr Rgb kBackground{255, 255, 255};  // unknown space
constexpr Rgb kFree{226, 232, 238};        // explored free space
constexpr Rgb kBlack{0, 0, 0};
constexpr Rgb kWhite{255, 255, 255};
constexpr Rgb kFrame{150, 150, 150};
constexpr Rgb kHatch{70, 70, 70};
constexpr Rgb kRadioFill{255, 255, 255};

/// Font sizes [px at ui_scale 1]: legend and labels, title.
constexpr double kTextPx = 14.0;
constexpr double kTitlePx = 18.0;

/// Grey of a wall column with n occupied voxels: 1 -> light, >= 12 -> dark.
Rgb wallGrey(int n) {
  const double t = std::clamp((n - 1) / 11.0, 0.0, 1.0);
  const auto v = static_cast<std::uint8_t>(std::lround(185.0 - 125.0 * t));
  return Rgb{v, v, v};
}

/// Colour of a cell without a link: dimmed towards white...
Rgb dim(const Rgb& c) {
  auto f = [](std::uint8_t v) { return static_cast<std::uint8_t>(std::lround(0.45 * v + 0.55 * 255.0)); };
  return Rgb{f(c.r), f(c.g), f(c.b)};
}
/// ... and hatched: diagonal lines u pixels wide every 5 u pixels.
bool hatched(int x, int y, int u = 1) { return ((x + y) / u) % 5 == 0; }

/// `s` with every byte that is not part of valid UTF-8, and every control
/// character, replaced by '?' (Cairo refuses invalid UTF-8).
std::string printable(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    for (std::size_t k = 1; n > 0 && k < n; ++k) {
      if (i + k >= s.size() || (static_cast<unsigned char>(s[i + k]) >> 6) != 0x2) n = 0;
    }
    if (n == 0 || (n == 1 && (c < 0x20 || c == 0x7F))) {
      out += '?';
      ++i;
    } else {
      out.append(s, i, n);
      i += n;
    }
  }
  return out;
}

std::string formatNumber(double v, int decimals) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(decimals);
  os << v;
  return os.str();
}

/// Thin drawing helpers over a Cairo context, in the context's user units.
class Pen {
 public:
  explicit Pen(cairo_t* cr) : cr_(cr) {}
  cairo_t* cr() const { return cr_; }
  void colour(Rgb c) { cairo_set_source_rgb(cr_, c.r / 255.0, c.g / 255.0, c.b / 255.0); }
  /// [x0, x1) x [y0, y1), filled.
  void fill(double x0, double y0, double x1, double y1, Rgb c) {
    colour(c);
    cairo_rectangle(cr_, x0, y0, x1 - x0, y1 - y0);
    cairo_fill(cr_);
  }
  /// Outline of [x0, x1) x [y0, y1), `t` thick, inside the rectangle.
  void frame(double x0, double y0, double x1, double y1, Rgb c, double t = 1) {
    colour(c);
    cairo_set_line_width(cr_, t);
    cairo_rectangle(cr_, x0 + 0.5 * t, y0 + 0.5 * t, x1 - x0 - t, y1 - y0 - t);
    cairo_stroke(cr_);
  }
  void disc(double cx, double cy, double r, Rgb c) {
    colour(c);
    cairo_new_sub_path(cr_);
    cairo_arc(cr_, cx, cy, r, 0.0, 2.0 * M_PI);
    cairo_fill(cr_);
  }
  void line(double x0, double y0, double x1, double y1, double width, Rgb c) {
    colour(c);
    cairo_set_line_width(cr_, width);
    cairo_move_to(cr_, x0, y0);
    cairo_line_to(cr_, x1, y1);
    cairo_stroke(cr_);
  }
  /// Diagonal hatching lines (every 5 units, 1 unit wide) over [x0, x1) x [y0, y1).
  void hatch(double x0, double y0, double x1, double y1, Rgb c) {
    cairo_save(cr_);
    cairo_rectangle(cr_, x0, y0, x1 - x0, y1 - y0);
    cairo_clip(cr_);
    colour(c);
    cairo_set_line_width(cr_, 1.0);
    for (double d = std::floor((x0 + y0) / 5.0) * 5.0; d <= x1 + y1; d += 5.0) {
      cairo_move_to(cr_, d - y0 + 1.0, y0 - 1.0);
      cairo_line_to(cr_, d - y1 - 1.0, y1 + 1.0);
    }
    cairo_stroke(cr_);
    cairo_restore(cr_);
  }
  /// A filled arrow head at (x, y) pointing along (dx, dy) (unit vector), `len` long.
  void arrowHead(double x, double y, double dx, double dy, double len, Rgb c) {
    colour(c);
    cairo_move_to(cr_, x, y);
    cairo_line_to(cr_, x - len * dx - 0.5 * len * dy, y - len * dy + 0.5 * len * dx);
    cairo_line_to(cr_, x - len * dx + 0.5 * len * dy, y - len * dy - 0.5 * len * dx);
    cairo_close_path(cr_);
    cairo_fill(cr_);
  }

  /// Selects the font (DejaVu Sans or the system's sans-serif) at `px` em size.
  void font(double px, bool bold = false) {
    cairo_select_font_face(cr_, "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                           bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr_, px);
  }
  /// Advance width of `s` in the current font.
  double textWidth(const std::string& s) {
    cairo_text_extents_t e;
    cairo_text_extents(cr_, printable(s).c_str(), &e);
    return e.x_advance;
  }
  /// Height of the capitals of the current font (the text's box height here).
  double capHeight() {
    cairo_text_extents_t e;
    cairo_text_extents(cr_, "H", &e);
    return -e.y_bearing;
  }
  /// Text with its left end at x and the top of its capitals at y; with a
  /// halo (an outline in `halo`, readable over any background) if given.
  void text(double x, double y, const std::string& s, Rgb ink, const Rgb* halo = nullptr, double halo_w = 0) {
    const std::string t = printable(s);
    cairo_move_to(cr_, x, y + capHeight());
    if (halo) {
      cairo_text_path(cr_, t.c_str());
      colour(*halo);
      cairo_set_line_width(cr_, 2.0 * halo_w);
      cairo_set_line_join(cr_, CAIRO_LINE_JOIN_ROUND);
      cairo_stroke_preserve(cr_);
      colour(ink);
      cairo_fill(cr_);
    } else {
      colour(ink);
      cairo_show_text(cr_, t.c_str());
    }
  }

 private:
  cairo_t* cr_;
};

/// The occupancy of the map area, per pixel, from the voxel columns each
/// pixel covers: the most occupied voxels of a wall column (occupied voxels
/// and no free one) and whether a column has a free voxel. Memory is per
/// pixel (bounded by max_image_px), whatever the size of the map.
struct PixelOccupancy {
  std::vector<std::uint16_t> wall;
  std::vector<std::uint8_t> free;
};

PixelOccupancy pixelOccupancy(const OccupancyMap& map, const TopViewLayout& L) {
  PixelOccupancy out;
  out.wall.assign(std::size_t(L.map_w) * std::size_t(L.map_h), 0);
  out.free.assign(out.wall.size(), 0);
  const double res = map.resolution();
  const double ppm = L.pixels_per_m;
  std::array<std::uint16_t, ColumnTile::kMaxColumns> occupied;
  std::array<std::uint8_t, ColumnTile::kMaxColumns> free;
  // the columns over the map area (a scan integrated since the layout may
  // have grown the known bounds: those columns are not drawn)
  const Eigen::AlignedBox3d region(
      Eigen::Vector3d(L.area.min().x(), L.area.min().y(), -std::numeric_limits<double>::infinity()),
      Eigen::Vector3d(L.area.max().x(), L.area.max().y(), std::numeric_limits<double>::infinity()));
  for (MapTileIterator it(map, region); !it.isPastEnd(); ++it) {
    occupied.fill(0);
    free.fill(0);
    it->forEachVoxel(it.view(), [&](const octomap::OcTreeKey&, VoxelClass cls, std::size_t i) {
      if (cls == VoxelClass::kFree) {
        free[i] = 1;
      } else if (cls == VoxelClass::kOccupied && occupied[i] < 65535) {
        ++occupied[i];
      }
    });
    // splat the tile's columns onto the pixels they cover (at least one)
    it->forEachColumn([&](const octomap::OcTreeKey& k, std::size_t i) {
      if (!free[i] && !occupied[i]) return;
      const double x0 = double(int(k[0]) - kKeyCentre) * res, y0 = double(int(k[1]) - kKeyCentre) * res;
      const double left = (x0 - L.area.min().x()) * ppm, top = (L.area.max().y() - y0 - res) * ppm;
      const int ia = std::max(0, int(std::floor(left + 1e-9)));
      const int ib = std::min(L.map_w - 1, std::max(ia, int(std::ceil(left + res * ppm - 1e-9)) - 1));
      const int ja = std::max(0, int(std::floor(top + 1e-9)));
      const int jb = std::min(L.map_h - 1, std::max(ja, int(std::ceil(top + res * ppm - 1e-9)) - 1));
      for (int j = ja; j <= jb; ++j) {
        for (int x = ia; x <= ib; ++x) {
          const std::size_t q = std::size_t(j) * std::size_t(L.map_w) + std::size_t(x);
          if (free[i]) {
            out.free[q] = 1;
          } else {
            out.wall[q] = std::max(out.wall[q], occupied[i]);
          }
        }
      }
    });
  }
  return out;
}

/// The cell edge of a signal map [m] (1 for a nonsensical one).
double cellSize(const SignalMap& s) { return s.resolution_m >= 0.01 && s.resolution_m <= 100 ? s.resolution_m : 1.0; }

/// 1, 2 or 5 times a power of ten, at most `v` (v > 0).
double niceBelow(double v) {
  const double e = std::pow(10.0, std::floor(std::log10(v)));
  for (double m : {5.0, 2.0, 1.0}) {
    if (m * e <= v) return m * e;
  }
  return e;
}

/// The legend panel in unit coordinates (the caller scales it by ui_scale),
/// origin top-left, `height` tall: the colour bar with its dBm ticks and the
/// connectivity threshold, the symbols, counts, and the map axes at the
/// bottom.
void drawLegend(Pen& pen, const SignalMap& signal, const TopViewParams& p, double cell_m, double height) {
  const double lx = 0;
  double ly = 0;
  pen.font(kTextPx);
  pen.text(lx, ly, "RSS [dBm]", kBlack);
  const double bar_x = lx + 2, bar_w = 22, bar_y = ly + 26, bar_h = 180;
  const double span = p.rss_max_dbm - p.rss_min_dbm;
  const double thr = signal.connectivity_threshold_dbm;
  auto barY = [&](double v) { return bar_y + std::round((p.rss_max_dbm - v) / span * bar_h); };
  for (int y = 0; y < int(bar_h); ++y) {  // one row per unit: the exact colours of the scale
    const double v = p.rss_max_dbm - span * (y + 0.5) / bar_h;
    const Rgb c = rssColor(v, p.rss_min_dbm, p.rss_max_dbm);
    pen.fill(bar_x, bar_y + y, bar_x + bar_w, bar_y + y + 1, v >= thr ? c : dim(c));
  }
  if (thr > p.rss_min_dbm) {
    const double y = std::min(std::max(barY(thr), bar_y), bar_y + bar_h);
    pen.hatch(bar_x, y, bar_x + bar_w, bar_y + bar_h, kHatch);
  }
  pen.frame(bar_x - 1, bar_y - 1, bar_x + bar_w + 1, bar_y + bar_h + 1, kBlack);
  double step = 5;
  for (double s : {5.0, 10.0, 20.0, 50.0, 100.0}) {
    step = s;
    if (span / s <= 8) break;
  }
  const double cap = pen.capHeight();
  for (double v = std::ceil(p.rss_min_dbm / step) * step; v <= p.rss_max_dbm + 1e-9; v += step) {
    const double y = std::min(barY(v), bar_y + bar_h - 1);
    pen.fill(bar_x + bar_w, y, bar_x + bar_w + 5, y + 1, kBlack);
    pen.text(bar_x + bar_w + 8, y + 0.5 - 0.5 * cap, formatNumber(v, 0), kBlack);
  }
  if (thr >= p.rss_min_dbm && thr <= p.rss_max_dbm) {
    // the threshold: a bold line across the bar, dotted past the tick labels to "link"
    const double y = barY(thr);
    const double tx = bar_x + bar_w + 8 + pen.textWidth("-100") + 8;
    pen.fill(bar_x - 4, y - 1, bar_x + bar_w + 4, y + 1, kBlack);
    for (double x = bar_x + bar_w + 4; x < tx - 2; x += 4) pen.fill(x, y - 1, x + 2, y + 1, kBlack);
    pen.text(tx, y - 0.5 * cap, "link", kBlack);
  }
  ly = bar_y + bar_h + 16;
  auto item = [&](const std::string& label) {
    pen.text(lx + 30, ly + 10 - 0.5 * cap, label, kBlack);
    ly += 24;
  };
  pen.disc(lx + 12, ly + 10.5, 7.0, kBlack);
  pen.disc(lx + 12, ly + 10.5, 4.5, kRadioFill);
  item("radio");
  {
    const Rgb c = rssColor(thr - 5.0, p.rss_min_dbm, p.rss_max_dbm);
    pen.fill(lx + 2, ly + 2, lx + 22, ly + 19, dim(c));
    pen.hatch(lx + 2, ly + 2, lx + 22, ly + 19, kHatch);
    pen.frame(lx + 1, ly + 1, lx + 23, ly + 20, kFrame);
    item("link unlikely");
    pen.text(lx + 30, ly - 4, "P(>= " + formatNumber(thr, 0) + " dBm) < 0.5", kBlack);
    ly += 20;
  }
  pen.fill(lx + 2, ly + 2, lx + 22, ly + 19, wallGrey(6));
  item("wall");
  pen.fill(lx + 2, ly + 2, lx + 22, ly + 19, kFree);
  pen.frame(lx + 1, ly + 1, lx + 23, ly + 20, kFrame);
  item("free");
  std::size_t linked = 0;
  for (const SignalCell& c : signal.cells) linked += c.p_link >= 0.5 ? 1 : 0;
  ly += 6;
  pen.text(lx, ly, std::to_string(signal.cells.size()) + " cells", kBlack);
  ly += 20;
  pen.text(lx, ly, std::to_string(linked) + " linked", kBlack);
  ly += 20;
  pen.text(lx, ly, "cell " + formatNumber(cell_m, cell_m < 1 ? 1 : 0) + (signal.truncated ? " m, cut" : " m"),
           kBlack);
  // the map axes, x right and y up
  const double ax = lx + 8, ay = height - 12;
  pen.line(ax, ay, ax + 30, ay, 2, kBlack);
  pen.line(ax, ay + 1, ax, ay - 30, 2, kBlack);
  pen.arrowHead(ax + 38, ay, 1, 0, 10, kBlack);
  pen.arrowHead(ax, ay - 38, 0, -1, 10, kBlack);
  pen.text(ax + 44, ay - 0.5 * cap, "x", kBlack);
  pen.text(ax + 8, ay - 44, "y", kBlack);
}

}  // namespace

// ---------------------------------------------------------------------------
// Layout

Eigen::Vector2i TopViewLayout::pixelOf(double x, double y) const {
  const double cx = std::floor((x - area.min().x()) * pixels_per_m);
  const double cy = std::floor((area.max().y() - y) * pixels_per_m);
  auto clampInt = [](double v) { return std::isnan(v) ? -1000000000 : int(std::clamp(v, -1e9, 1e9)); };
  return Eigen::Vector2i(map_x + clampInt(cx), map_y + clampInt(cy));
}

TopViewLayout topViewLayout(const OccupancyMap& map, const SignalMap& signal, const TopViewParams& p) {
  TopViewLayout L;
  Eigen::AlignedBox2d area;
  const Eigen::AlignedBox3d known = map.knownBounds();
  if (!known.isEmpty()) {
    area.extend(known.min().head<2>());
    area.extend(known.max().head<2>());
  }
  // only what lies in the addressable map (+-16 km at 0.5 m): a stray
  // position must not shrink the picture to nothing
  const KeyCoder& keys = map.keys();
  const double r = cellSize(signal);
  for (const SignalCell& c : signal.cells) {
    if (!keys.addressable(c.position)) continue;
    const Eigen::Vector2d lo(std::floor(c.position.x() / r) * r, std::floor(c.position.y() / r) * r);
    area.extend(lo);
    area.extend(Eigen::Vector2d(lo + Eigen::Vector2d::Constant(r)));
  }
  for (const StaticRadio& radio : signal.radios) {
    if (keys.addressable(radio.position)) area.extend(radio.position.head<2>());
  }
  if (area.isEmpty()) area = Eigen::AlignedBox2d(Eigen::Vector2d(-5, -5), Eigen::Vector2d(5, 5));
  for (int i = 0; i < 2; ++i) {  // at least 1 m either way
    if (area.sizes()[i] < 1.0) {
      const double m = 0.5 * (area.min()[i] + area.max()[i]);
      area.min()[i] = m - 0.5;
      area.max()[i] = m + 0.5;
    }
  }
  L.area = area;
  const double W = area.sizes().x(), H = area.sizes().y();
  const double side = std::min(std::max(W, H) * p.pixels_per_m, double(p.max_image_px));
  const int u = std::clamp(int(std::lround(side / 1000.0)), 1, 4);
  L.ui_scale = u;
  const int n = signal.has_connectivity ? 2 : 1;
  L.panels = n;
  const int avail_w = (p.max_image_px - u * ((n + 1) * kTopViewMargin + kTopViewLegendWidth)) / n;
  const int avail_h = p.max_image_px - u * (kTopViewTitleHeight + kTopViewBottomHeight);
  double ppm = p.pixels_per_m;
  if (std::ceil(W * ppm) > avail_w || std::ceil(H * ppm) > avail_h) {
    ppm = std::min(avail_w / W, avail_h / H) * (1.0 - 1e-12);
  }
  L.pixels_per_m = ppm;
  L.map_w = std::max(1, int(std::ceil(W * ppm)));
  L.map_h = std::max(1, int(std::ceil(H * ppm)));
  const int row_h = std::max(L.map_h, u * kTopViewLegendHeight);
  L.width = n * L.map_w + u * ((n + 1) * kTopViewMargin + kTopViewLegendWidth);
  L.height = row_h + u * (kTopViewTitleHeight + kTopViewBottomHeight);
  L.map_x = u * kTopViewMargin;
  L.map_y = u * kTopViewTitleHeight + (row_h - L.map_h) / 2;
  L.conn_x = L.map_x + L.map_w + u * kTopViewMargin;
  return L;
}

// ---------------------------------------------------------------------------
// The picture

namespace {

struct CairoDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};

cairo_status_t appendToString(void* closure, const unsigned char* data, unsigned int length) {
  static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
  return CAIRO_STATUS_SUCCESS;
}

/// The pixels of an RGB24 image surface, written directly (between a flush
/// and a mark_dirty of the surface).
class Raster {
 public:
  explicit Raster(cairo_surface_t* surface)
      : data_(cairo_image_surface_get_data(surface)), stride_(cairo_image_surface_get_stride(surface)) {}
  /// RGB24: one native-endian 0x00RRGGBB word per pixel.
  void set(int x, int y, Rgb c) {
    std::uint32_t* row = reinterpret_cast<std::uint32_t*>(data_ + std::ptrdiff_t(y) * stride_);
    row[x] = (std::uint32_t(c.r) << 16) | (std::uint32_t(c.g) << 8) | std::uint32_t(c.b);
  }

 private:
  unsigned char* data_;
  int stride_;
};

/// What a pixel of the map area shows under the signal.
enum PixelKind : std::uint8_t { kPixUnknown = 0, kPixFree = 1, kPixWall = 2 };

/// Paints the map area of each view by occupancy: a pixel is a wall if one
/// of the voxel columns it covers has occupied voxels and no free one, else
/// free if one has a free voxel, else unknown. Returns each pixel's kind
/// (row-major over map_w x map_h).
std::vector<std::uint8_t> drawOccupancy(Raster& raster, const OccupancyMap& map, const TopViewLayout& L) {
  const PixelOccupancy occ = pixelOccupancy(map, L);
  std::vector<std::uint8_t> kind(std::size_t(L.map_w) * std::size_t(L.map_h), kPixUnknown);
  for (int j = 0; j < L.map_h; ++j) {
    for (int i = 0; i < L.map_w; ++i) {
      const std::size_t q = std::size_t(j) * std::size_t(L.map_w) + std::size_t(i);
      Rgb c = kBackground;
      if (occ.wall[q] > 0) {
        c = wallGrey(occ.wall[q]);
        kind[q] = kPixWall;
      } else if (occ.free[q]) {
        c = kFree;
        kind[q] = kPixFree;
      }
      raster.set(L.map_x + i, L.map_y + j, c);
      if (L.panels == 2) raster.set(L.conn_x + i, L.map_y + j, c);
    }
  }
  return kind;
}

/// A column of signal cells: the cell-sized square (x, y) / cell edge, floored.
using CellColumn = std::pair<long long, long long>;

/// Per column, the index of the cell with the largest `value` (the first of
/// equals). Cells outside the addressable map are left out, and so are those
/// whose value is not finite if `finite_only`.
std::map<CellColumn, std::size_t> bestCellPerColumn(const OccupancyMap& map, const SignalMap& signal,
                                                    double SignalCell::*value, bool finite_only) {
  const double r = cellSize(signal);
  std::map<CellColumn, std::size_t> best;
  for (std::size_t k = 0; k < signal.cells.size(); ++k) {
    const SignalCell& c = signal.cells[k];
    if (!map.keys().addressable(c.position) || (finite_only && !std::isfinite(c.*value))) continue;
    const CellColumn bin(static_cast<long long>(std::floor(c.position.x() / r)),
                         static_cast<long long>(std::floor(c.position.y() / r)));
    auto it = best.find(bin);
    if (it == best.end()) {
      best.emplace(bin, k);
    } else if (c.*value > signal.cells[it->second].*value) {
      it->second = k;
    }
  }
  return best;
}

/// Paints the free pixels of a column's square, in the view `dx` pixels
/// right of the RSS view: in `colour` if `linked`, else dimmed and hatched.
void paintColumn(Raster& raster, const TopViewLayout& L, const std::vector<std::uint8_t>& kind, const CellColumn& bin,
                 double r, int dx, Rgb colour, bool linked) {
  const Eigen::Vector2i a = L.pixelOf(double(bin.first) * r, double(bin.second + 1) * r);
  const Eigen::Vector2i b = L.pixelOf(double(bin.first + 1) * r, double(bin.second) * r);
  const Rgb faded = dim(colour);
  const int u = L.ui_scale;
  for (int y = std::max(a.y(), L.map_y); y < std::min(b.y(), L.map_y + L.map_h); ++y) {
    for (int x = std::max(a.x(), L.map_x); x < std::min(b.x(), L.map_x + L.map_w); ++x) {
      if (kind[std::size_t(y - L.map_y) * std::size_t(L.map_w) + std::size_t(x - L.map_x)] != kPixFree) continue;
      raster.set(x + dx, y, linked ? colour : (hatched(x + dx, y, u) ? kHatch : faded));
    }
  }
}

/// The map area, a raster: the occupancy, and the signal cells painted over
/// the free pixels of their square (walls and unknown space stay visible):
/// the strongest cell of each column in the RSS view, hatched where a link
/// is unlikely; the best connected one in the connectivity view.
void drawMapArea(cairo_surface_t* surface, const OccupancyMap& map, const SignalMap& signal, const TopViewParams& p,
                 const TopViewLayout& L) {
  cairo_surface_flush(surface);
  Raster raster(surface);
  const std::vector<std::uint8_t> kind = drawOccupancy(raster, map, L);
  const double r = cellSize(signal);
  for (const auto& [bin, k] : bestCellPerColumn(map, signal, &SignalCell::rss_dbm, true)) {
    const SignalCell& c = signal.cells[k];
    paintColumn(raster, L, kind, bin, r, 0, rssColor(c.rss_dbm, p.rss_min_dbm, p.rss_max_dbm), c.p_link >= 0.5);
  }
  if (L.panels == 2) {
    const int dx = L.conn_x - L.map_x;
    for (const auto& [bin, k] : bestCellPerColumn(map, signal, &SignalCell::p_connected, false)) {
      const SignalCell& c = signal.cells[k];
      const double pc = std::isfinite(c.p_connected) ? c.p_connected : 0.0;
      paintColumn(raster, L, kind, bin, r, dx, probabilityColor(pc), pc >= signal.p_min);
    }
  }
  cairo_surface_mark_dirty(surface);
}

/// A rectangle in pixels.
struct Box {
  double x0, y0, x1, y1;
};

/// Where the annotations around the map area go [px], and the sizes of the
/// texts that place them.
struct Annotations {
  int lx = 0;    // the legend column
  int sb_y = 0;  // the scale bar
  double len_m = 0;
  int len_px = 0;
  std::string len_text;
  double title_w = 0, title_h = 0, text_h = 0;
  double cbar_w = 0, cbar_h = 0;  // the connectivity view's colour bar (under it)
  std::string rss_caption = "predicted RSS", conn_caption = "P(connected to a base)";  // over the views
};

/// The annotations' places; leaves the text font selected.
Annotations annotations(Pen& pen, const TopViewLayout& L, const TopViewParams& p) {
  const int u = L.ui_scale;
  const double ppm = L.pixels_per_m;
  Annotations a;
  a.lx = L.width - u * kTopViewLegendWidth;
  a.sb_y = L.map_y + L.map_h + 18 * u;
  a.len_m = niceBelow(std::max(L.map_w / 3.0, 1.0) / ppm);
  a.len_px = std::max(1, int(std::lround(a.len_m * ppm)));
  a.len_text = formatNumber(a.len_m, a.len_m < 1 ? 1 : 0) + " m";
  pen.font(kTitlePx * u, true);
  a.title_w = pen.textWidth(p.title);
  a.title_h = pen.capHeight();
  pen.font(kTextPx * u);
  a.text_h = pen.capHeight();
  a.cbar_w = std::min(double(L.map_w), 160.0 * u);
  a.cbar_h = 8.0 * u;
  return a;
}

/// What a radio's label must not cover: the legend, the scale bar, the
/// title and, with two views, the colour bar and the captions.
std::vector<Box> reservedBoxes(Pen& pen, const TopViewLayout& L, const Annotations& a) {
  const int u = L.ui_scale;
  std::vector<Box> taken = {
      {double(a.lx - 4 * u), 0.0, double(L.width), double(L.height)},
      {double(L.map_x), double(a.sb_y - 6 * u), L.map_x + a.len_px + 8.0 * u + pen.textWidth(a.len_text),
       double(a.sb_y + 10 * u)},
      {double(u * kTopViewMargin), 10.0 * u, u * kTopViewMargin + a.title_w, 14.0 * u + a.title_h}};
  if (L.panels == 2) {
    taken.push_back({double(L.conn_x), double(a.sb_y - 6 * u), double(L.conn_x + L.map_w), double(a.sb_y + 30 * u)});
    for (const auto& [x1, text] : {std::make_pair(L.map_x + L.map_w, a.rss_caption),
                                   std::make_pair(L.conn_x + L.map_w, a.conn_caption)}) {
      const double y0 = L.map_y - 8.0 * u - a.text_h;
      taken.push_back({x1 - pen.textWidth(text), y0, double(x1), double(L.map_y)});
    }
  }
  return taken;
}

/// Every radio's dot in each view, each dot's box added to `taken`; returns
/// the dots' centres.
std::vector<std::pair<Eigen::Vector2d, const StaticRadio*>> drawRadioDots(Pen& pen, const OccupancyMap& map,
                                                                          const SignalMap& signal,
                                                                          const TopViewLayout& L,
                                                                          std::vector<Box>& taken) {
  const int u = L.ui_scale;
  std::vector<std::pair<Eigen::Vector2d, const StaticRadio*>> dots;
  for (int panel = 0; panel < L.panels; ++panel) {
    const int dx = panel == 0 ? 0 : L.conn_x - L.map_x;
    for (const StaticRadio& radio : signal.radios) {
      if (!map.keys().addressable(radio.position)) continue;
      const Eigen::Vector2i q = L.pixelOf(radio.position.x(), radio.position.y());
      const Eigen::Vector2d c(q.x() + dx + 0.5, q.y() + 0.5);  // the pixel's centre
      pen.disc(c.x(), c.y(), 7.0 * u, kBlack);
      pen.disc(c.x(), c.y(), 4.5 * u, kRadioFill);
      dots.emplace_back(c, &radio);
      taken.push_back({c.x() - 8.5 * u, c.y() - 8.5 * u, c.x() + 8.5 * u, c.y() + 8.5 * u});
    }
  }
  return dots;
}

/// The box of a `w` x `h` label beside the dot at `q`: the first of eight
/// places around it that overlaps nothing in `taken`, else the one that
/// overlaps least (the first place if none is inside the picture).
Box labelPlace(const Eigen::Vector2d& q, double w, double h, const TopViewLayout& L, const std::vector<Box>& taken) {
  const int u = L.ui_scale;
  const double x = q.x(), y = q.y(), a = 11.0 * u, b = 8.0 * u;
  // right, left, above, below (centred, then flush left / right of the dot)
  const Box places[] = {{x + a, y - h / 2, x + a + w, y + h / 2}, {x - a - w, y - h / 2, x - a, y + h / 2},
                        {x - w / 2, y - a - h, x + w / 2, y - a},   {x - w / 2, y + a, x + w / 2, y + a + h},
                        {x + b - w, y - a - h, x + b, y - a},       {x + b - w, y + a, x + b, y + a + h},
                        {x - b, y - a - h, x - b + w, y - a},       {x - b, y + a, x - b + w, y + a + h}};
  const Box* pick = nullptr;
  double best = std::numeric_limits<double>::max();
  for (const Box& c : places) {
    if (c.x0 < 0 || c.y0 < 0 || c.x1 > L.width || c.y1 > L.height) continue;
    double overlap = 0;
    for (const Box& t : taken) {
      const double ox = std::min(c.x1 + 2 * u, t.x1) - std::max(c.x0 - 2 * u, t.x0);
      const double oy = std::min(c.y1 + 2 * u, t.y1) - std::max(c.y0 - 2 * u, t.y0);
      if (ox > 0 && oy > 0) overlap += ox * oy;
    }
    if (overlap < best) {
      best = overlap;
      pick = &c;
    }
    if (overlap == 0) break;
  }
  if (!pick) pick = &places[0];  // nowhere inside: clipped
  return *pick;
}

/// Radios: every dot, then the labels, each at the first of eight places
/// around its dot that overlaps no dot, no earlier label, the legend, the
/// scale bar or the title (else where it overlaps least).
void drawRadios(Pen& pen, const OccupancyMap& map, const SignalMap& signal, const TopViewLayout& L,
                const Annotations& a, std::vector<Box> taken) {
  const int u = L.ui_scale;
  for (const auto& [q, radio] : drawRadioDots(pen, map, signal, L, taken)) {
    const Box place = labelPlace(q, pen.textWidth(radio->id), a.text_h, L, taken);
    pen.text(place.x0, place.y0, radio->id, kBlack, &kWhite, 2.0 * u);
    taken.push_back(place);
  }
}

/// The title, and the scale bar under the map.
void drawTitleAndScaleBar(Pen& pen, const TopViewLayout& L, const TopViewParams& p, const Annotations& a) {
  const int u = L.ui_scale;
  if (!p.title.empty()) {
    pen.font(kTitlePx * u, true);
    pen.text(u * kTopViewMargin, 12 * u, p.title, kBlack);
    pen.font(kTextPx * u);
  }
  const int sb_y = a.sb_y, len_px = a.len_px;
  pen.fill(L.map_x, sb_y, L.map_x + len_px, sb_y + 4 * u, kBlack);
  pen.fill(L.map_x, sb_y - 4 * u, L.map_x + 2 * u, sb_y + 8 * u, kBlack);
  pen.fill(L.map_x + len_px - 2 * u, sb_y - 4 * u, L.map_x + len_px, sb_y + 8 * u, kBlack);
  pen.text(L.map_x + len_px + 8 * u, sb_y + 2 * u - 0.5 * a.text_h, a.len_text, kBlack);
}

/// The connectivity view's colour bar, its p_min mark and the count; the
/// captions over the views.
void drawConnectivityScale(Pen& pen, const SignalMap& signal, const TopViewLayout& L, const Annotations& a) {
  const int u = L.ui_scale;
  const double cbar_w = a.cbar_w, cbar_h = a.cbar_h, text_h = a.text_h;
  const double bx = L.conn_x, by = a.sb_y - 2 * u;
  const int steps = std::max(1, int(cbar_w));
  for (int i = 0; i < steps; ++i) {
    const double pc = (i + 0.5) / steps;
    const Rgb c = probabilityColor(pc);
    pen.fill(bx + i, by, bx + i + 1, by + cbar_h, pc >= signal.p_min ? c : dim(c));
  }
  pen.hatch(bx, by, bx + cbar_w * std::clamp(signal.p_min, 0.0, 1.0), by + cbar_h, kHatch);
  pen.frame(bx - 1, by - 1, bx + cbar_w + 1, by + cbar_h + 1, kBlack);
  std::size_t connected = 0;
  for (const SignalCell& c : signal.cells) connected += c.p_connected >= signal.p_min ? 1 : 0;
  pen.text(bx, by + cbar_h + 4 * u, "0", kBlack);
  pen.text(bx + cbar_w - pen.textWidth("1"), by + cbar_h + 4 * u, "1", kBlack);
  const std::string count = std::to_string(connected) + " of " + std::to_string(signal.cells.size()) +
                            " cells >= " + formatNumber(signal.p_min, 2);
  pen.text(bx + cbar_w + 8 * u, by + 0.5 * cbar_h - 0.5 * text_h, count, kBlack);
  for (const auto& [x1, text] : {std::make_pair(L.map_x + L.map_w, a.rss_caption),
                                 std::make_pair(L.conn_x + L.map_w, a.conn_caption)}) {
    pen.text(x1 - pen.textWidth(text), L.map_y - 6.0 * u - text_h, text, kBlack);
  }
}

/// The surface as PNG bytes, or the Cairo error of the drawing or encoding.
Expected<std::string> encodePng(cairo_surface_t* surface, cairo_t* cr) {
  using Result = Expected<std::string>;
  if (cairo_status(cr) != CAIRO_STATUS_SUCCESS) {
    return Result::failure(std::string("top view: ") + cairo_status_to_string(cairo_status(cr)));
  }
  cairo_surface_flush(surface);
  std::string png;
  const cairo_status_t st = cairo_surface_write_to_png_stream(surface, appendToString, &png);
  if (st != CAIRO_STATUS_SUCCESS) return Result::failure(std::string("top view PNG: ") + cairo_status_to_string(st));
  return png;
}

}  // namespace

Expected<std::string> renderTopViewPng(const OccupancyMap& map, const SignalMap& signal, const TopViewParams& p) {
  using Result = Expected<std::string>;
  if (const auto valid = validateParams(p); !valid) return Result::failure(valid.error());
  const TopViewLayout L = topViewLayout(map, signal, p);
  std::unique_ptr<cairo_surface_t, CairoDeleter> surface(
      cairo_image_surface_create(CAIRO_FORMAT_RGB24, L.width, L.height));
  if (cairo_surface_status(surface.get()) != CAIRO_STATUS_SUCCESS) {
    return Result::failure("top view " + std::to_string(L.width) + " x " + std::to_string(L.height) +
                           " px: " + cairo_status_to_string(cairo_surface_status(surface.get())));
  }
  std::unique_ptr<cairo_t, CairoDeleter> context(cairo_create(surface.get()));
  cairo_t* cr = context.get();
  Pen pen(cr);
  pen.colour(kWhite);
  cairo_paint(cr);

  drawMapArea(surface.get(), map, signal, p, L);
  pen.frame(L.map_x - 1, L.map_y - 1, L.map_x + L.map_w + 1, L.map_y + L.map_h + 1, kFrame);
  if (L.panels == 2) pen.frame(L.conn_x - 1, L.map_y - 1, L.conn_x + L.map_w + 1, L.map_y + L.map_h + 1, kFrame);

  const Annotations a = annotations(pen, L, p);
  drawRadios(pen, map, signal, L, a, reservedBoxes(pen, L, a));
  drawTitleAndScaleBar(pen, L, p, a);
  if (L.panels == 2) drawConnectivityScale(pen, signal, L, a);

  // the legend and axes, in unit coordinates scaled by ui_scale
  const int u = L.ui_scale;
  cairo_save(cr);
  cairo_translate(cr, a.lx, u * kTopViewTitleHeight);
  cairo_scale(cr, u, u);
  drawLegend(pen, signal, p, cellSize(signal), kTopViewLegendHeight + kTopViewBottomHeight);
  cairo_restore(cr);
  return encodePng(surface.get(), cr);
}

Expected<void> writeTopViewPng(const std::string& path, const OccupancyMap& map, const SignalMap& signal,
                               const TopViewParams& p) {
  const Expected<std::string> png = renderTopViewPng(map, signal, p);
  if (!png) return Expected<void>::failure(png.error());
  return writeFileAtomically(path, png.value());
}

}  // namespace propeml
