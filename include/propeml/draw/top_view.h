#pragma once
/// @file propeml/draw/top_view.h
/// A top view of the map and its signal map as a PNG picture for people
/// (operators, reports), and the RSS colour scale shared with the node's
/// rviz markers. The map is read only through read views (never tree()).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/decisions/signal_map.h"

namespace propeml {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb& o) const { return r == o.r && g == o.g && b == o.b; }
  bool operator!=(const Rgb& o) const { return !(*this == o); }
};

/// Colour of an RSS value on the scale [min_dbm, max_dbm] (clamped): the
/// Turbo-like ramp, dark blue (weak) -> cyan -> green -> yellow -> red (strong).
/// NaN is the weak end; if !(max_dbm > min_dbm) every value gets the middle.
Rgb rssColor(double rss_dbm, double min_dbm, double max_dbm);

/// Colour of a probability (p_link, p_connected): red (0) -> yellow (0.5)
/// -> green (1), clamped; NaN is 0. Also the node's rviz markers' scale.
Rgb probabilityColor(double p);

struct TopViewParams {
  double pixels_per_m = 8.0;    ///< (0, 100]
  double rss_min_dbm = -100.0;  ///< colour scale, [-300, 100], min < max
  double rss_max_dbm = -30.0;
  /// The image's larger side is at most this [px] (pixels_per_m reduced if needed), [512, 16384].
  int max_image_px = 4096;
  std::string title;  ///< drawn at the top (may be empty)
  /// Throws ParamError naming the key (`top_view.<field>`) and the value.
  void validate() const;
};

/// Fixed parts of the picture around the map area [px], at ui_scale 1 (a
/// picture with a larger side of ~2000 px or more draws them, and every
/// text, dot and line, TopViewLayout::ui_scale times larger).
constexpr int kTopViewMargin = 16;        ///< left of and right of the map area
constexpr int kTopViewTitleHeight = 40;   ///< above the map area
constexpr int kTopViewBottomHeight = 56;  ///< below the map area (scale bar, axes)
constexpr int kTopViewLegendWidth = 190;  ///< right of the map area's right margin
constexpr int kTopViewLegendHeight = 400;  ///< least height of the map-area row (the legend needs it)

/// Where things are in the picture.
struct TopViewLayout {
  int width = 0, height = 0;  ///< image size [px]
  /// Size of the decorations (text, legend, dots): round(larger map side [px]
  /// at the requested pixels_per_m, at most max_image_px) / 1000), in [1, 4].
  int ui_scale = 1;
  double pixels_per_m = 0.0;  ///< used (TopViewParams::pixels_per_m, reduced to fit max_image_px)
  /// World rectangle (x, y) drawn in the map area [m]: the known voxels'
  /// bounds grown to hold every signal cell and radio.
  Eigen::AlignedBox2d area;
  int map_x = 0, map_y = 0;  ///< top-left pixel of the map area
  int map_w = 0, map_h = 0;  ///< map area size [px]: ceil(area size * pixels_per_m)
  /// Map areas side by side: 1 (the RSS view), or 2 when the signal map
  /// has connectivity (SignalMap::has_connectivity): the connectivity view,
  /// the same area and scale, starts at column conn_x.
  int panels = 1;
  int conn_x = 0;  ///< first column of the connectivity view (panels == 2): map_x + map_w + ui_scale kTopViewMargin
  /// Pixel (column, row) holding the map-frame point (x, y): x to the
  /// right, y up. May lie outside the image.
  Eigen::Vector2i pixelOf(double x, double y) const;
};

/// The layout writeTopViewPng uses for this map, signal map and params
/// (params must be valid). With u = ui_scale and n = panels: width = n
/// map_w + u ((n + 1) kTopViewMargin + kTopViewLegendWidth); height =
/// max(map_h, u kTopViewLegendHeight) + u (kTopViewTitleHeight +
/// kTopViewBottomHeight); the map areas are vertically centred in their
/// row; pixels_per_m is reduced so that the n areas fit max_image_px.
TopViewLayout topViewLayout(const OccupancyMap& map, const SignalMap& signal, const TopViewParams& p);

/// A top view (x right, y up: the REP-103 map frame seen from above) of the
/// occupied voxels (grey, darker = more occupied voxels in the column; a
/// column with free voxels shows as free), the explored free space (light),
/// the signal-map cells colour-coded by rssColor over the free pixels of
/// their square (cells whose p_link, the probability of a link at the
/// connectivity threshold, is below 0.5 dimmed and hatched, so a person sees
/// where the link ends; of several cells over one column
/// the strongest is drawn), the static radios (a white, black-ringed dot
/// centred on the radio's pixel, and its id, placed clear of other dots and
/// labels where possible), a legend (colour bar with dBm ticks, the
/// connectivity threshold marked, symbols, counts), a scale bar in metres,
/// the map axes and the title, as an 8-bit RGB PNG (the PNG file's bytes).
/// Drawn with Cairo: the map area is a raster (one exact colour per pixel),
/// the rest anti-aliased vector lines and text in the system's sans-serif
/// font (DejaVu Sans on Debian); invalid UTF-8 and control characters in
/// the title and radio ids draw as '?'. With connectivity
/// (SignalMap::has_connectivity) a second view beside the RSS view shows
/// the same map with each cell coloured by p_connected, its probability of
/// a connection to a base through the relays (probabilityColor; of several
/// cells over one column the best connected; cells below SignalMap::p_min
/// dimmed and hatched), the radios, a colour bar 0 .. 1 under it with the
/// count of connected cells, and a caption over each view. The map is read through read views
/// only. An error for bad params or when Cairo fails (e.g. out of memory).
Expected<std::string> renderTopViewPng(const OccupancyMap& map, const SignalMap& signal, const TopViewParams& p);

/// renderTopViewPng written to `path` atomically (temp + rename). Fails as
/// renderTopViewPng does, or naming the path when it cannot be written.
Expected<void> writeTopViewPng(const std::string& path, const OccupancyMap& map, const SignalMap& signal,
                               const TopViewParams& p);

}  // namespace propeml
