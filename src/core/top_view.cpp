#include "propeml/top_view.h"

#include "propeml/io.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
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

void TopViewParams::validate() const {
  auto bad = [](const char* k, auto v, const char* req) { return paramError(std::string("top_view.") + k, v, req); };
  if (!(pixels_per_m > 0 && pixels_per_m <= 100)) throw bad("pixels_per_m", pixels_per_m, "must be in (0, 100]");
  if (!(rss_min_dbm >= -300 && rss_min_dbm <= 100)) throw bad("rss_min_dbm", rss_min_dbm, "must be in [-300, 100] dBm");
  if (!(rss_max_dbm >= -300 && rss_max_dbm <= 100)) throw bad("rss_max_dbm", rss_max_dbm, "must be in [-300, 100] dBm");
  if (!(rss_min_dbm < rss_max_dbm)) throw bad("rss_max_dbm", rss_max_dbm, "must be > top_view.rss_min_dbm");
  if (max_image_px < 512 || max_image_px > 16384) throw bad("max_image_px", max_image_px, "must be in [512, 16384]");
}

// ---------------------------------------------------------------------------
// PNG

namespace {

void put32(std::string& out, std::uint32_t v) {
  out.push_back(char((v >> 24) & 0xFF));
  out.push_back(char((v >> 16) & 0xFF));
  out.push_back(char((v >> 8) & 0xFF));
  out.push_back(char(v & 0xFF));
}

/// One PNG chunk: length, type, data, CRC-32 of type + data.
void putChunk(std::string& out, const char type[4], const std::uint8_t* data, std::size_t n) {
  put32(out, static_cast<std::uint32_t>(n));
  const std::size_t type_at = out.size();
  out.append(type, 4);
  out.append(reinterpret_cast<const char*>(data), n);
  const uLong crc = crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(out.data() + type_at),
                          static_cast<uInt>(n + 4));
  put32(out, static_cast<std::uint32_t>(crc));
}


}  // namespace

std::string writePng(const std::string& path, int width, int height, const std::vector<std::uint8_t>& rgb) {
  // A bound on memory too: 2^28 pixels (16384 x 16384) is 768 MB of RGB.
  if (width < 1 || height < 1 || std::int64_t(width) * std::int64_t(height) > (std::int64_t(1) << 28)) {
    return path + ": bad image size " + std::to_string(width) + " x " + std::to_string(height);
  }
  const std::size_t row = 3 * std::size_t(width);
  if (rgb.size() != row * std::size_t(height)) {
    return path + ": " + std::to_string(rgb.size()) + " bytes of pixels for " + std::to_string(width) + " x " +
           std::to_string(height) + " RGB";
  }
  std::vector<std::uint8_t> raw((row + 1) * std::size_t(height));
  for (int y = 0; y < height; ++y) {
    std::uint8_t* dst = raw.data() + std::size_t(y) * (row + 1);
    dst[0] = 0;  // filter type None
    std::copy_n(rgb.data() + std::size_t(y) * row, row, dst + 1);
  }
  uLongf z_size = compressBound(static_cast<uLong>(raw.size()));
  std::vector<std::uint8_t> z(z_size);
  if (compress2(z.data(), &z_size, raw.data(), static_cast<uLong>(raw.size()), 6) != Z_OK) {
    return path + ": zlib compression failed";
  }
  std::string png("\x89PNG\r\n\x1a\n", 8);
  std::array<std::uint8_t, 13> ihdr{};
  for (int i = 0; i < 4; ++i) {
    ihdr[std::size_t(i)] = std::uint8_t((std::uint32_t(width) >> (24 - 8 * i)) & 0xFF);
    ihdr[std::size_t(4 + i)] = std::uint8_t((std::uint32_t(height) >> (24 - 8 * i)) & 0xFF);
  }
  ihdr[8] = 8;   // bit depth
  ihdr[9] = 2;   // colour type: RGB
  ihdr[10] = 0;  // compression: deflate
  ihdr[11] = 0;  // filter method 0
  ihdr[12] = 0;  // no interlace
  putChunk(png, "IHDR", ihdr.data(), ihdr.size());
  putChunk(png, "IDAT", z.data(), z_size);
  putChunk(png, "IEND", nullptr, 0);
  return writeFileAtomically(path, png);
}

// ---------------------------------------------------------------------------
// Drawing

namespace {

/// The 5x7 font: '#' is ink. Lower case has its own glyphs.
struct GlyphDef {
  char c;
  const char* rows[7];
};

// clang-format off
const GlyphDef kGlyphs[] = {
    {' ', {".....", ".....", ".....", ".....", ".....", ".....", "....."}},
    {'A', {".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"}},
    {'B', {"####.", "#...#", "#...#", "####.", "#...#", "#...#", "####."}},
    {'C', {".###.", "#...#", "#....", "#....", "#....", "#...#", ".###."}},
    {'D', {"###..", "#..#.", "#...#", "#...#", "#...#", "#..#.", "###.."}},
    {'E', {"#####", "#....", "#....", "####.", "#....", "#....", "#####"}},
    {'F', {"#####", "#....", "#....", "####.", "#....", "#....", "#...."}},
    {'G', {".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".####"}},
    {'H', {"#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"}},
    {'I', {".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."}},
    {'J', {"..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##.."}},
    {'K', {"#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#"}},
    {'L', {"#....", "#....", "#....", "#....", "#....", "#....", "#####"}},
    {'M', {"#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#"}},
    {'N', {"#...#", "#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#"}},
    {'O', {".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."}},
    {'P', {"####.", "#...#", "#...#", "####.", "#....", "#....", "#...."}},
    {'Q', {".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#"}},
    {'R', {"####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#"}},
    {'S', {".####", "#....", "#....", ".###.", "....#", "....#", "####."}},
    {'T', {"#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#.."}},
    {'U', {"#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."}},
    {'V', {"#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."}},
    {'W', {"#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#."}},
    {'X', {"#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#"}},
    {'Y', {"#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#.."}},
    {'Z', {"#####", "....#", "...#.", "..#..", ".#...", "#....", "#####"}},
    {'a', {".....", ".....", ".###.", "....#", ".####", "#...#", ".####"}},
    {'b', {"#....", "#....", "#.##.", "##..#", "#...#", "#...#", "####."}},
    {'c', {".....", ".....", ".###.", "#....", "#....", "#...#", ".###."}},
    {'d', {"....#", "....#", ".##.#", "#..##", "#...#", "#...#", ".####"}},
    {'e', {".....", ".....", ".###.", "#...#", "#####", "#....", ".###."}},
    {'f', {"..##.", ".#..#", ".#...", "###..", ".#...", ".#...", ".#..."}},
    {'g', {".....", ".####", "#...#", "#...#", ".####", "....#", ".###."}},
    {'h', {"#....", "#....", "#.##.", "##..#", "#...#", "#...#", "#...#"}},
    {'i', {"..#..", ".....", ".##..", "..#..", "..#..", "..#..", ".###."}},
    {'j', {"...#.", ".....", "..##.", "...#.", "...#.", "#..#.", ".##.."}},
    {'k', {"#....", "#....", "#..#.", "#.#..", "##...", "#.#..", "#..#."}},
    {'l', {".##..", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."}},
    {'m', {".....", ".....", "##.#.", "#.#.#", "#.#.#", "#...#", "#...#"}},
    {'n', {".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#"}},
    {'o', {".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###."}},
    {'p', {".....", "####.", "#...#", "#...#", "####.", "#....", "#...."}},
    {'q', {".....", ".####", "#...#", "#...#", ".####", "....#", "....#"}},
    {'r', {".....", ".....", "#.##.", "##..#", "#....", "#....", "#...."}},
    {'s', {".....", ".....", ".####", "#....", ".###.", "....#", "####."}},
    {'t', {".#...", ".#...", "###..", ".#...", ".#...", ".#..#", "..##."}},
    {'u', {".....", ".....", "#...#", "#...#", "#...#", "#..##", ".##.#"}},
    {'v', {".....", ".....", "#...#", "#...#", "#...#", ".#.#.", "..#.."}},
    {'w', {".....", ".....", "#...#", "#...#", "#.#.#", "#.#.#", ".#.#."}},
    {'x', {".....", ".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#"}},
    {'y', {".....", "#...#", "#...#", "#...#", ".####", "....#", ".###."}},
    {'z', {".....", ".....", "#####", "...#.", "..#..", ".#...", "#####"}},
    {'0', {".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."}},
    {'1', {"..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."}},
    {'2', {".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"}},
    {'3', {"#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###."}},
    {'4', {"...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."}},
    {'5', {"#####", "#....", "####.", "....#", "....#", "#...#", ".###."}},
    {'6', {"..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###."}},
    {'7', {"#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."}},
    {'8', {".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."}},
    {'9', {".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##.."}},
    {'-', {".....", ".....", ".....", "#####", ".....", ".....", "....."}},
    {'.', {".....", ".....", ".....", ".....", ".....", ".##..", ".##.."}},
    {'_', {".....", ".....", ".....", ".....", ".....", ".....", "#####"}},
    {':', {".....", ".##..", ".##..", ".....", ".##..", ".##..", "....."}},
    {'/', {".....", "....#", "...#.", "..#..", ".#...", "#....", "....."}},
    {'(', {"...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#."}},
    {')', {".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#..."}},
    {'[', {".###.", ".#...", ".#...", ".#...", ".#...", ".#...", ".###."}},
    {']', {".###.", "...#.", "...#.", "...#.", "...#.", "...#.", ".###."}},
    {'>', {".#...", "..#..", "...#.", "....#", "...#.", "..#..", ".#..."}},
    {'<', {"...#.", "..#..", ".#...", "#....", ".#...", "..#..", "...#."}},
    {'=', {".....", ".....", "#####", ".....", "#####", ".....", "....."}},
    {'%', {"##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##"}},
    {',', {".....", ".....", ".....", ".....", ".##..", "..#..", ".#..."}},
    {'+', {".....", "..#..", "..#..", "#####", "..#..", "..#..", "....."}},
    {'?', {".###.", "#...#", "....#", "...#.", "..#..", ".....", "..#.."}},
};
// clang-format on

/// Glyph bitmaps by character (7 rows of 5 bits, bit 4 = leftmost);
/// characters without a glyph draw as '?'.
class Font {
 public:
  static const Font& get() {
    static const Font f;
    return f;
  }
  const std::array<std::uint8_t, 7>& glyph(char c) const {
    const auto u = static_cast<unsigned char>(c);
    return has_[u] ? bits_[u] : bits_[static_cast<unsigned char>('?')];
  }

 private:
  Font() {
    for (const GlyphDef& g : kGlyphs) {
      const auto u = static_cast<unsigned char>(g.c);
      for (int r = 0; r < 7; ++r) {
        std::uint8_t b = 0;
        for (int i = 0; i < 5; ++i) b = std::uint8_t((b << 1) | (g.rows[r][i] == '#' ? 1 : 0));
        bits_[u][std::size_t(r)] = b;
      }
      has_[u] = true;
    }
  }
  std::array<std::array<std::uint8_t, 7>, 256> bits_{};
  std::array<bool, 256> has_{};
};

constexpr Rgb kBackground{255, 255, 255};  // unknown space
constexpr Rgb kFree{226, 232, 238};        // explored free space
constexpr Rgb kBlack{0, 0, 0};
constexpr Rgb kWhite{255, 255, 255};
constexpr Rgb kFrame{150, 150, 150};
constexpr Rgb kHatch{70, 70, 70};
constexpr Rgb kRadioFill{255, 255, 255};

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

class Canvas {
 public:
  Canvas(int w, int h, Rgb fill) : w_(w), h_(h), px_(std::size_t(w) * std::size_t(h) * 3) {
    for (std::size_t i = 0; i < px_.size(); i += 3) {
      px_[i] = fill.r;
      px_[i + 1] = fill.g;
      px_[i + 2] = fill.b;
    }
  }
  int width() const { return w_; }
  int height() const { return h_; }
  const std::vector<std::uint8_t>& pixels() const { return px_; }

  void set(int x, int y, Rgb c) {
    if (x < 0 || y < 0 || x >= w_ || y >= h_) return;
    std::uint8_t* p = &px_[(std::size_t(y) * std::size_t(w_) + std::size_t(x)) * 3];
    p[0] = c.r;
    p[1] = c.g;
    p[2] = c.b;
  }
  /// Pixels [x0, x1) x [y0, y1).
  void fill(int x0, int y0, int x1, int y1, Rgb c) {
    x0 = std::max(x0, 0), y0 = std::max(y0, 0), x1 = std::min(x1, w_), y1 = std::min(y1, h_);
    for (int y = y0; y < y1; ++y) {
      for (int x = x0; x < x1; ++x) set(x, y, c);
    }
  }
  /// Outline of [x0, x1) x [y0, y1), `t` pixels thick, inside the rectangle.
  void frame(int x0, int y0, int x1, int y1, Rgb c, int t = 1) {
    fill(x0, y0, x1, y0 + t, c);
    fill(x0, y1 - t, x1, y1, c);
    fill(x0, y0, x0 + t, y1, c);
    fill(x1 - t, y0, x1, y1, c);
  }
  void disc(int cx, int cy, double r, Rgb c) {
    const int R = int(std::ceil(r));
    for (int dy = -R; dy <= R; ++dy) {
      for (int dx = -R; dx <= R; ++dx) {
        if (dx * dx + dy * dy <= r * r) set(cx + dx, cy + dy, c);
      }
    }
  }
  /// Text with its top-left corner at (x, y), glyphs scaled `s` times,
  /// optionally with a one-pixel halo (readable over any background).
  void text(int x, int y, const std::string& s, int scale, Rgb ink, const Rgb* halo = nullptr) {
    if (halo) {
      const int t = std::max(1, scale / 2);  // halo thickness
      for (int dy = -t; dy <= t; ++dy) {
        for (int dx = -t; dx <= t; ++dx) {
          if (dx != 0 || dy != 0) glyphs(x + dx, y + dy, s, scale, *halo);
        }
      }
    }
    glyphs(x, y, s, scale, ink);
  }
  /// Copies `src` with its top-left corner at (x, y), each pixel as s x s.
  void blit(const Canvas& src, int x, int y, int s) {
    for (int j = 0; j < src.h_; ++j) {
      for (int i = 0; i < src.w_; ++i) {
        const std::uint8_t* q = &src.px_[(std::size_t(j) * std::size_t(src.w_) + std::size_t(i)) * 3];
        fill(x + i * s, y + j * s, x + (i + 1) * s, y + (j + 1) * s, Rgb{q[0], q[1], q[2]});
      }
    }
  }
  static int textWidth(const std::string& s, int scale) { return s.empty() ? 0 : int(s.size()) * 6 * scale - scale; }
  static int textHeight(int scale) { return 7 * scale; }

 private:
  void glyphs(int x, int y, const std::string& s, int scale, Rgb ink) {
    const Font& font = Font::get();
    for (char ch : s) {
      const auto& g = font.glyph(ch);
      for (int r = 0; r < 7; ++r) {
        for (int i = 0; i < 5; ++i) {
          if (g[std::size_t(r)] & (1u << (4 - i))) {
            fill(x + i * scale, y + r * scale, x + (i + 1) * scale, y + (r + 1) * scale, ink);
          }
        }
      }
      x += 6 * scale;
    }
  }

  int w_, h_;
  std::vector<std::uint8_t> px_;
};

std::string formatNumber(double v, int decimals) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(decimals);
  os << v;
  return os.str();
}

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
  const Eigen::AlignedBox3d box = map.knownBounds();  // before any view: it takes the lock itself
  if (box.isEmpty()) return out;
  const KeyCoder& keys = map.keys();
  const double res = map.resolution();
  const double half = 0.5 * res;
  octomap::OcTreeKey kmin, kmax;
  if (!keys.keyOf(box.min() + Eigen::Vector3d::Constant(half), kmin) ||
      !keys.keyOf(box.max() - Eigen::Vector3d::Constant(half), kmax)) {
    return out;
  }
  const double ppm = L.pixels_per_m;
  constexpr int B = ClassGrid::kBlockSize;
  std::array<std::uint16_t, B * B> occupied;
  std::array<std::uint8_t, B * B> free;
  // Tiles of 16 x 16 columns, z outermost: one hash per 16^3 block. A view
  // per row of tiles keeps the shared lock short.
  for (int tx = int(kmin[0]) / B * B; tx <= int(kmax[0]); tx += B) {
    const int xa = std::max(tx, int(kmin[0])), xb = std::min(tx + B - 1, int(kmax[0]));
    MapReadView view = map.read();
    for (int ty = int(kmin[1]) / B * B; ty <= int(kmax[1]); ty += B) {
      const int ya = std::max(ty, int(kmin[1])), yb = std::min(ty + B - 1, int(kmax[1]));
      occupied.fill(0);
      free.fill(0);
      octomap::OcTreeKey k;
      for (int kz = kmin[2]; kz <= kmax[2]; ++kz) {
        k[2] = static_cast<octomap::key_type>(kz);
        for (int ky = ya; ky <= yb; ++ky) {
          k[1] = static_cast<octomap::key_type>(ky);
          for (int kx = xa; kx <= xb; ++kx) {
            k[0] = static_cast<octomap::key_type>(kx);
            const VoxelClass cls = view.classAt(k);
            const std::size_t i = std::size_t((ky - ty) * B + (kx - tx));
            if (cls == VoxelClass::kFree) {
              free[i] = 1;
            } else if (cls == VoxelClass::kOccupied && occupied[i] < 65535) {
              ++occupied[i];
            }
          }
        }
      }
      // splat the tile's columns onto the pixels they cover (at least one)
      for (int ky = ya; ky <= yb; ++ky) {
        for (int kx = xa; kx <= xb; ++kx) {
          const std::size_t i = std::size_t((ky - ty) * B + (kx - tx));
          if (!free[i] && !occupied[i]) continue;
          const double x0 = double(kx - kKeyCentre) * res, y0 = double(ky - kKeyCentre) * res;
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
        }
      }
    }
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

/// The legend panel at unit scale, origin top-left: the colour bar with its
/// dBm ticks and the connectivity threshold, the symbols, counts, and the map
/// axes at the bottom.
void drawLegend(Canvas& img, const SignalMap& signal, const TopViewParams& p, double cell_m) {
  const int lx = 0;
  int ly = 0;
  img.text(lx, ly, "RSS [dBm]", 2, kBlack);
  const int bar_x = lx + 2, bar_w = 22, bar_y = ly + 26, bar_h = 180;
  const double span = p.rss_max_dbm - p.rss_min_dbm;
  const double thr = signal.connectivity_threshold_dbm;
  for (int y = 0; y < bar_h; ++y) {
    const double v = p.rss_max_dbm - span * (y + 0.5) / bar_h;
    const Rgb c = rssColor(v, p.rss_min_dbm, p.rss_max_dbm);
    for (int x = bar_x; x < bar_x + bar_w; ++x) {
      img.set(x, bar_y + y, v >= thr ? c : (hatched(x, bar_y + y) ? kHatch : dim(c)));
    }
  }
  img.frame(bar_x - 1, bar_y - 1, bar_x + bar_w + 1, bar_y + bar_h + 1, kBlack);
  double step = 5;
  for (double s : {5.0, 10.0, 20.0, 50.0, 100.0}) {
    step = s;
    if (span / s <= 8) break;
  }
  auto barY = [&](double v) { return bar_y + int(std::lround((p.rss_max_dbm - v) / span * bar_h)); };
  for (double v = std::ceil(p.rss_min_dbm / step) * step; v <= p.rss_max_dbm + 1e-9; v += step) {
    const int y = std::min(barY(v), bar_y + bar_h - 1);
    img.fill(bar_x + bar_w, y, bar_x + bar_w + 5, y + 1, kBlack);
    img.text(bar_x + bar_w + 8, y - 6, formatNumber(v, 0), 2, kBlack);
  }
  if (thr >= p.rss_min_dbm && thr <= p.rss_max_dbm) {
    // the threshold: a bold line across the bar, dotted past the tick labels to "link"
    const int y = barY(thr);
    const int tx = bar_x + bar_w + 8 + Canvas::textWidth("-100", 2) + 8;
    img.fill(bar_x - 4, y - 1, bar_x + bar_w + 4, y + 1, kBlack);
    for (int x = bar_x + bar_w + 4; x < tx - 2; x += 4) img.fill(x, y - 1, x + 2, y + 1, kBlack);
    img.text(tx, y - 7, "link", 2, kBlack);
  }
  ly = bar_y + bar_h + 16;
  auto item = [&](const std::string& label) {
    img.text(lx + 30, ly + 3, label, 2, kBlack);
    ly += 24;
  };
  img.disc(lx + 11, ly + 10, 7.0, kBlack);
  img.disc(lx + 11, ly + 10, 4.5, kRadioFill);
  item("radio");
  {
    const Rgb c = rssColor(thr - 5.0, p.rss_min_dbm, p.rss_max_dbm);
    for (int y = ly + 2; y < ly + 19; ++y) {
      for (int x = lx + 2; x < lx + 22; ++x) img.set(x, y, hatched(x, y) ? kHatch : dim(c));
    }
    img.frame(lx + 1, ly + 1, lx + 23, ly + 20, kFrame);
    item("no link");
    img.text(lx + 30, ly - 2, "< " + formatNumber(thr, 0) + " dBm", 2, kBlack);
    ly += 20;
  }
  img.fill(lx + 2, ly + 2, lx + 22, ly + 19, wallGrey(6));
  item("wall");
  img.fill(lx + 2, ly + 2, lx + 22, ly + 19, kFree);
  img.frame(lx + 1, ly + 1, lx + 23, ly + 20, kFrame);
  item("free");
  std::size_t linked = 0;
  for (const SignalCell& c : signal.cells) linked += c.connected ? 1 : 0;
  ly += 6;
  img.text(lx, ly, std::to_string(signal.cells.size()) + " cells", 2, kBlack);
  ly += 20;
  img.text(lx, ly, std::to_string(linked) + " linked", 2, kBlack);
  ly += 20;
  img.text(lx, ly, "cell " + formatNumber(cell_m, cell_m < 1 ? 1 : 0) + (signal.truncated ? " m, cut" : " m"), 2,
           kBlack);
  // the map axes, x right and y up
  const int ax = lx + 8, ay = img.height() - 12;
  img.fill(ax, ay - 1, ax + 34, ay + 1, kBlack);
  img.fill(ax - 1, ay - 34, ax + 1, ay, kBlack);
  for (int d = 0; d < 5; ++d) {  // arrow heads
    img.fill(ax + 34 - d, ay - 1 - d, ax + 35 - d, ay + 1 + d, kBlack);
    img.fill(ax - 1 - d, ay - 34 + d, ax + 1 + d, ay - 33 + d, kBlack);
  }
  img.text(ax + 40, ay - 7, "x", 2, kBlack);
  img.text(ax + 6, ay - 40, "y", 2, kBlack);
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
  const int avail_w = p.max_image_px - u * (2 * kTopViewMargin + kTopViewLegendWidth);
  const int avail_h = p.max_image_px - u * (kTopViewTitleHeight + kTopViewBottomHeight);
  double ppm = p.pixels_per_m;
  if (std::ceil(W * ppm) > avail_w || std::ceil(H * ppm) > avail_h) {
    ppm = std::min(avail_w / W, avail_h / H) * (1.0 - 1e-12);
  }
  L.pixels_per_m = ppm;
  L.map_w = std::max(1, int(std::ceil(W * ppm)));
  L.map_h = std::max(1, int(std::ceil(H * ppm)));
  const int row_h = std::max(L.map_h, u * kTopViewLegendHeight);
  L.width = L.map_w + u * (2 * kTopViewMargin + kTopViewLegendWidth);
  L.height = row_h + u * (kTopViewTitleHeight + kTopViewBottomHeight);
  L.map_x = u * kTopViewMargin;
  L.map_y = u * kTopViewTitleHeight + (row_h - L.map_h) / 2;
  return L;
}

// ---------------------------------------------------------------------------
// The picture

std::string writeTopViewPng(const std::string& path, const OccupancyMap& map, const SignalMap& signal,
                            const TopViewParams& p) {
  try {
    p.validate();
  } catch (const ParamError& e) {
    return e.what();
  }
  const TopViewLayout L = topViewLayout(map, signal, p);
  Canvas img(L.width, L.height, kWhite);
  const double ppm = L.pixels_per_m;
  const int u = L.ui_scale;

  // --- occupancy: per pixel, the voxel columns it covers. A pixel is a wall
  // if one of them has occupied voxels and no free one, else free if one has
  // a free voxel, else unknown.
  enum : std::uint8_t { kPixUnknown = 0, kPixFree = 1, kPixWall = 2 };
  const PixelOccupancy occ = pixelOccupancy(map, L);
  std::vector<std::uint8_t> kind(std::size_t(L.map_w) * std::size_t(L.map_h), kPixUnknown);
  for (int j = 0; j < L.map_h; ++j) {
    for (int i = 0; i < L.map_w; ++i) {
      const std::size_t q = std::size_t(j) * std::size_t(L.map_w) + std::size_t(i);
      Rgb c = kBackground;
      std::uint8_t k = kPixUnknown;
      if (occ.wall[q] > 0) {
        c = wallGrey(occ.wall[q]);
        k = kPixWall;
      } else if (occ.free[q]) {
        c = kFree;
        k = kPixFree;
      }
      kind[std::size_t(j) * std::size_t(L.map_w) + std::size_t(i)] = k;
      img.set(L.map_x + i, L.map_y + j, c);
    }
  }

  // --- signal cells: the strongest of each column, painted over the free
  // pixels of its square (walls and unknown space stay visible)
  const double r = cellSize(signal);
  std::map<std::pair<long long, long long>, std::size_t> best;
  for (std::size_t k = 0; k < signal.cells.size(); ++k) {
    const SignalCell& c = signal.cells[k];
    if (!map.keys().addressable(c.position) || !std::isfinite(c.rss_dbm)) continue;
    const std::pair<long long, long long> bin(static_cast<long long>(std::floor(c.position.x() / r)),
                                              static_cast<long long>(std::floor(c.position.y() / r)));
    auto it = best.find(bin);
    if (it == best.end()) {
      best.emplace(bin, k);
    } else if (c.rss_dbm > signal.cells[it->second].rss_dbm) {
      it->second = k;
    }
  }
  for (const auto& [bin, k] : best) {
    const SignalCell& c = signal.cells[k];
    const Eigen::Vector2i a = L.pixelOf(double(bin.first) * r, double(bin.second + 1) * r);
    const Eigen::Vector2i b = L.pixelOf(double(bin.first + 1) * r, double(bin.second) * r);
    const Rgb colour = rssColor(c.rss_dbm, p.rss_min_dbm, p.rss_max_dbm);
    const Rgb faded = dim(colour);
    for (int y = std::max(a.y(), L.map_y); y < std::min(b.y(), L.map_y + L.map_h); ++y) {
      for (int x = std::max(a.x(), L.map_x); x < std::min(b.x(), L.map_x + L.map_w); ++x) {
        if (kind[std::size_t(y - L.map_y) * std::size_t(L.map_w) + std::size_t(x - L.map_x)] != kPixFree) continue;
        img.set(x, y, c.connected ? colour : (hatched(x, y, u) ? kHatch : faded));
      }
    }
  }
  img.frame(L.map_x - 1, L.map_y - 1, L.map_x + L.map_w + 1, L.map_y + L.map_h + 1, kFrame);

  // --- radios: every dot, then the labels, each at the first of eight places
  // around its dot that overlaps no dot, no earlier label, the legend, the
  // scale bar or the title (else where it overlaps least)
  struct Box {
    int x0, y0, x1, y1;
  };
  const int lx = L.map_x + L.map_w + u * kTopViewMargin;  // the legend column
  const int sb_y = L.map_y + L.map_h + 18 * u;             // the scale bar
  const double len_m = niceBelow(std::max(L.map_w / 3.0, 1.0) / ppm);
  const int len_px = std::max(1, int(std::lround(len_m * ppm)));
  const std::string len_text = formatNumber(len_m, len_m < 1 ? 1 : 0) + " m";
  std::vector<Box> taken = {
      {lx - 4 * u, 0, L.width, L.height},
      {L.map_x, sb_y - 6 * u, L.map_x + len_px + 8 * u + Canvas::textWidth(len_text, 2 * u), sb_y + 10 * u},
      {u * kTopViewMargin, 10 * u, u * kTopViewMargin + Canvas::textWidth(p.title, 2 * u),
       14 * u + Canvas::textHeight(2 * u)}};
  std::vector<std::pair<Eigen::Vector2i, const StaticRadio*>> dots;
  for (const StaticRadio& radio : signal.radios) {
    if (!map.keys().addressable(radio.position)) continue;
    const Eigen::Vector2i q = L.pixelOf(radio.position.x(), radio.position.y());
    img.disc(q.x(), q.y(), 7.0 * u, kBlack);
    img.disc(q.x(), q.y(), 4.5 * u, kRadioFill);
    dots.emplace_back(q, &radio);
    taken.push_back({q.x() - 8 * u, q.y() - 8 * u, q.x() + 9 * u, q.y() + 9 * u});
  }
  for (const auto& [q, radio] : dots) {
    const int w = Canvas::textWidth(radio->id, 2 * u), h = Canvas::textHeight(2 * u);
    const int x = q.x(), y = q.y(), a = 11 * u, b = 8 * u;
    // right, left, above, below (centred, then flush left / right of the dot)
    const Box places[] = {{x + a, y - h / 2, x + a + w, y - h / 2 + h}, {x - a - w, y - h / 2, x - a, y - h / 2 + h},
                          {x - w / 2, y - a - h, x - w / 2 + w, y - a},   {x - w / 2, y + a, x - w / 2 + w, y + a + h},
                          {x + b - w, y - a - h, x + b, y - a},           {x + b - w, y + a, x + b, y + a + h},
                          {x - b, y - a - h, x - b + w, y - a},           {x - b, y + a, x - b + w, y + a + h}};
    const Box* pick = nullptr;
    long best = std::numeric_limits<long>::max();
    for (const Box& c : places) {
      if (c.x0 < 0 || c.y0 < 0 || c.x1 > L.width || c.y1 > L.height) continue;
      long overlap = 0;
      for (const Box& t : taken) {
        const long ox = std::min(c.x1 + 2 * u, t.x1) - std::max(c.x0 - 2 * u, t.x0);
        const long oy = std::min(c.y1 + 2 * u, t.y1) - std::max(c.y0 - 2 * u, t.y0);
        if (ox > 0 && oy > 0) overlap += ox * oy;
      }
      if (overlap < best) {
        best = overlap;
        pick = &c;
      }
      if (overlap == 0) break;
    }
    if (!pick) pick = &places[0];  // nowhere inside: clipped
    img.text(pick->x0, pick->y0, radio->id, 2 * u, kBlack, &kWhite);
    taken.push_back(*pick);
  }

  // --- title
  if (!p.title.empty()) img.text(u * kTopViewMargin, 12 * u, p.title, 2 * u, kBlack);

  // --- scale bar (under the map)
  img.fill(L.map_x, sb_y, L.map_x + len_px, sb_y + 4 * u, kBlack);
  img.fill(L.map_x, sb_y - 4 * u, L.map_x + 2 * u, sb_y + 8 * u, kBlack);
  img.fill(L.map_x + len_px - 2 * u, sb_y - 4 * u, L.map_x + len_px, sb_y + 8 * u, kBlack);
  img.text(L.map_x + len_px + 8 * u, sb_y - 5 * u, len_text, 2 * u, kBlack);

  // --- legend and axes: drawn at unit scale, copied in u times larger
  Canvas legend(kTopViewLegendWidth, kTopViewLegendHeight + kTopViewBottomHeight, kWhite);
  drawLegend(legend, signal, p, r);
  img.blit(legend, lx, u * kTopViewTitleHeight, u);
  return writePng(path, img.width(), img.height(), img.pixels());
}

}  // namespace propeml
