#include "propeml/ros/markers.h"

#include "propeml/map/map_iterator.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <utility>

#include "log_util.h"
#include "propeml/ros/conversions.h"

namespace propeml {

namespace {

std_msgs::ColorRGBA colour(const Rgb& c, float alpha) {
  std_msgs::ColorRGBA m;
  m.r = float(c.r) / 255.0f;
  m.g = float(c.g) / 255.0f;
  m.b = float(c.b) / 255.0f;
  m.a = alpha;
  return m;
}

}  // namespace

Rgb linkProbabilityColor(double p) { return probabilityColor(p); }

namespace {

visualization_msgs::Marker baseMarker(const std_msgs::Header& header) {
  visualization_msgs::Marker base;
  base.header = header;
  base.pose.orientation.w = 1.0;
  base.action = visualization_msgs::Marker::ADD;
  return base;
}

visualization_msgs::Marker text(const visualization_msgs::Marker& base, const std::string& ns, int id,
                                const Eigen::Vector3d& at, double height, const std::string& s) {
  visualization_msgs::Marker t = base;
  t.ns = ns;
  t.id = id;
  t.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
  t.pose.position = toPointMsg(at);
  t.scale.z = height;
  t.color.r = t.color.g = t.color.b = t.color.a = 1.0f;
  t.text = s;
  return t;
}

}  // namespace

visualization_msgs::MarkerArray signalMapMarkers(const SignalMap& m, const Eigen::AlignedBox3d& known_bounds,
                                                 const TopViewParams& tv, const std::string& model,
                                                 const std_msgs::Header& header) {
  visualization_msgs::MarkerArray arr;
  const visualization_msgs::Marker base = baseMarker(header);

  // cells: with a link (opaque) and without (faint)
  for (int connected = 1; connected >= 0; --connected) {
    visualization_msgs::Marker c = base;
    c.ns = connected ? "rss_link" : "rss_no_link";
    c.id = 0;
    c.type = visualization_msgs::Marker::CUBE_LIST;
    c.scale.x = c.scale.y = m.resolution_m * 0.95;
    c.scale.z = 0.1;
    for (const SignalCell& cell : m.cells) {
      if (cell.connected != bool(connected)) continue;
      c.points.push_back(toPointMsg(cell.position));
      c.colors.push_back(colour(rssColor(cell.rss_dbm, tv.rss_min_dbm, tv.rss_max_dbm), connected ? 0.9f : 0.3f));
    }
    if (c.points.empty()) c.action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(c);
  }
  // p_link: the probability of a link at the connectivity threshold, red (0) -> yellow (0.5) -> green (1),
  // just above the RSS cells (toggle the namespaces in rviz to see one or the other)
  {
    visualization_msgs::Marker c = base;
    c.ns = "p_link";
    c.id = 0;
    c.type = visualization_msgs::Marker::CUBE_LIST;
    c.scale.x = c.scale.y = m.resolution_m * 0.95;
    c.scale.z = 0.1;
    for (const SignalCell& cell : m.cells) {
      c.points.push_back(toPointMsg(cell.position + Eigen::Vector3d(0, 0, 0.15)));
      c.colors.push_back(colour(linkProbabilityColor(cell.p_link), 0.9f));
    }
    if (c.points.empty()) c.action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(c);
  }
  // legend: a colour bar beside the map with dBm labels
  Eigen::AlignedBox3d box = known_bounds;
  if (box.isEmpty()) box.extend(Eigen::Vector3d::Zero());
  // at the cells' height: a top-down view cut below the ceiling still shows it
  double z0 = box.min().z();
  if (!m.cells.empty()) {
    z0 = m.cells.front().position.z();
    for (const SignalCell& c : m.cells) z0 = std::min(z0, c.position.z());
  }
  const double x0 = box.max().x() + 3.0, y0 = box.min().y();
  const double bar_len = std::max(10.0, 0.5 * (box.max().y() - box.min().y()));
  const int steps = 20;
  visualization_msgs::Marker bar = base;
  bar.ns = "legend";
  bar.id = 0;
  bar.type = visualization_msgs::Marker::CUBE_LIST;
  bar.scale.x = 1.0;
  bar.scale.y = bar_len / steps;
  bar.scale.z = 0.1;
  for (int i = 0; i < steps; ++i) {
    const double rss = tv.rss_min_dbm + (tv.rss_max_dbm - tv.rss_min_dbm) * (i + 0.5) / steps;
    bar.points.push_back(toPointMsg({x0, y0 + bar_len * (i + 0.5) / steps, z0}));
    bar.colors.push_back(colour(rssColor(rss, tv.rss_min_dbm, tv.rss_max_dbm), 1.0f));
  }
  arr.markers.push_back(bar);
  for (int i = 0; i <= 4; ++i) {
    arr.markers.push_back(text(base, "legend", 1 + i, {x0 + 2.5, y0 + bar_len * i / 4.0, z0}, 1.0,
                               fmt(tv.rss_min_dbm + (tv.rss_max_dbm - tv.rss_min_dbm) * i / 4.0, 0) + " dBm"));
  }
  arr.markers.push_back(text(base, "legend", 10, {x0, y0 + bar_len + 2.0, z0}, 1.2,
                             "predicted RSS (" + model + "), link >= " + fmt(m.connectivity_threshold_dbm, 0) +
                                 " dBm"));
  // radios
  for (std::size_t i = 0; i < m.radios.size(); ++i) {
    visualization_msgs::Marker s = base;
    s.ns = "radios";
    s.id = int(2 * i);
    s.type = visualization_msgs::Marker::SPHERE;
    s.pose.position = toPointMsg(m.radios[i].position);
    s.scale.x = s.scale.y = s.scale.z = 0.8;
    s.color.r = 1.0f;
    s.color.g = 0.2f;
    s.color.b = 1.0f;
    s.color.a = 1.0f;
    arr.markers.push_back(s);
    // beside the sphere, readable from above
    visualization_msgs::Marker t =
        text(base, "radios", int(2 * i + 1), m.radios[i].position + Eigen::Vector3d(0.0, 1.0, 1.2), 1.0,
             m.radios[i].id + " (" + fmt(m.radios[i].tx_power_dbm, 0) + " dBm)");
    arr.markers.push_back(t);
  }
  return arr;
}

visualization_msgs::MarkerArray connectivityMarkers(const SignalMap& m, double p_min, const std_msgs::Header& header) {
  visualization_msgs::MarkerArray arr;
  const visualization_msgs::Marker base = baseMarker(header);
  visualization_msgs::Marker strong = base, weak = base, hatch = base;
  strong.ns = "connected";
  weak.ns = "weakly_connected";
  hatch.ns = "hatch";
  for (auto* c : {&strong, &weak}) {
    c->type = visualization_msgs::Marker::CUBE_LIST;
    c->scale.x = c->scale.y = m.resolution_m * 0.95;
    c->scale.z = 0.1;
  }
  hatch.type = visualization_msgs::Marker::LINE_LIST;
  hatch.scale.x = std::max(0.03, 0.06 * m.resolution_m);  // line width
  hatch.color.r = hatch.color.g = hatch.color.b = 0.1f;
  hatch.color.a = 0.8f;
  if (m.has_connectivity) {
    const double h = 0.45 * m.resolution_m;
    for (const SignalCell& cell : m.cells) {
      const double p = std::isfinite(cell.p_connected) ? cell.p_connected : 0.0;
      const bool ok = p >= p_min;
      visualization_msgs::Marker& c = ok ? strong : weak;
      c.points.push_back(toPointMsg(cell.position));
      c.colors.push_back(colour(linkProbabilityColor(p), ok ? 0.9f : 0.35f));
      if (ok) continue;
      const Eigen::Vector3d top = cell.position + Eigen::Vector3d(0, 0, 0.06);
      hatch.points.push_back(toPointMsg(top + Eigen::Vector3d(-h, -h, 0)));
      hatch.points.push_back(toPointMsg(top + Eigen::Vector3d(h, h, 0)));
    }
  }
  for (auto* c : {&strong, &weak, &hatch}) {
    if (c->points.empty()) c->action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(*c);
  }
  return arr;
}

visualization_msgs::MarkerArray radioGraphMarkers(const RadioGraph& g, const std_msgs::Header& header,
                                                  double min_p_link) {
  visualization_msgs::MarkerArray arr;
  const visualization_msgs::Marker base = baseMarker(header);
  visualization_msgs::Marker predicted = base, measured = base, paths = base, vertices = base;
  predicted.ns = "edges";
  measured.ns = "measured_edges";
  paths.ns = "paths";
  vertices.ns = "vertices";
  for (auto* c : {&predicted, &measured, &paths}) c->type = visualization_msgs::Marker::LINE_LIST;
  predicted.scale.x = 0.08;
  measured.scale.x = 0.2;
  paths.scale.x = 0.3;
  paths.color.r = paths.color.g = paths.color.b = paths.color.a = 1.0f;
  vertices.type = visualization_msgs::Marker::SPHERE_LIST;
  vertices.scale.x = vertices.scale.y = vertices.scale.z = 1.0;
  const std::size_t n = g.vertices.size();
  for (const RadioEdge& e : g.edges) {
    if (e.a >= n || e.b >= n || !(e.p_link >= min_p_link)) continue;
    visualization_msgs::Marker& c = e.measured ? measured : predicted;
    const std_msgs::ColorRGBA col = colour(linkProbabilityColor(e.p_link), 0.8f);
    c.points.push_back(toPointMsg(g.vertices[e.a].position_m));
    c.points.push_back(toPointMsg(g.vertices[e.b].position_m));
    c.colors.push_back(col);
    c.colors.push_back(col);
  }
  // the edges of the most probable paths (each once), slightly above the others
  std::set<std::pair<std::size_t, std::size_t>> on_path;
  for (std::size_t i = 0; i < n && i < g.connectivity.size(); ++i) {
    const std::vector<std::size_t>& path = g.connectivity[i].path;
    for (std::size_t k = 1; k < path.size(); ++k) {
      const auto key = std::minmax(path[k - 1], path[k]);
      if (path[k - 1] >= n || path[k] >= n || !on_path.insert(key).second) continue;
      paths.points.push_back(toPointMsg(g.vertices[path[k - 1]].position_m + Eigen::Vector3d(0, 0, 0.1)));
      paths.points.push_back(toPointMsg(g.vertices[path[k]].position_m + Eigen::Vector3d(0, 0, 0.1)));
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    const RadioVertex& v = g.vertices[i];
    const Connectivity c = i < g.connectivity.size() ? g.connectivity[i] : Connectivity();
    vertices.points.push_back(toPointMsg(v.position_m));
    vertices.colors.push_back(v.kind == RadioVertexKind::kBase ? colour(Rgb{40, 90, 230}, 1.0f)
                                                               : colour(linkProbabilityColor(c.p_connected), 1.0f));
  }
  for (auto* c : {&predicted, &measured, &paths, &vertices}) {
    if (c->points.empty()) c->action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(*c);
  }
  for (std::size_t i = 0; i < n; ++i) {
    const RadioVertex& v = g.vertices[i];
    const Connectivity c = i < g.connectivity.size() ? g.connectivity[i] : Connectivity();
    std::string label = v.id + " (" + toString(v.kind) + ")";
    if (v.kind != RadioVertexKind::kBase) {
      label += c.connected() ? " p=" + fmt(c.p_connected, 2) + " " + std::to_string(c.hops) + " hops" : " no path";
    }
    arr.markers.push_back(text(base, "labels", int(i), v.position_m + Eigen::Vector3d(0.0, 0.0, 1.5), 0.9, label));
  }
  return arr;
}

visualization_msgs::Marker occupiedVoxelsMarker(const OccupancyMap& map, const Eigen::AlignedBox3d& bounds,
                                                const std_msgs::Header& header, std::size_t max_voxels) {
  visualization_msgs::Marker occ = baseMarker(header);
  occ.ns = "occupied";
  occ.id = 0;
  occ.type = visualization_msgs::Marker::CUBE_LIST;
  occ.scale.x = occ.scale.y = occ.scale.z = map.resolution();
  if (bounds.isEmpty()) return occ;
  const OccupiedVoxels voxels = occupiedVoxels(map, max_voxels, &bounds);  // a read view per row of tiles
  const double zr = std::max(1e-6, bounds.max().z() - bounds.min().z());
  for (const Eigen::Vector3d& c : voxels.centres) {
    occ.points.push_back(toPointMsg(c));
    const float g = float(0.35 + 0.5 * (c.z() - bounds.min().z()) / zr);
    std_msgs::ColorRGBA col;
    col.r = col.g = col.b = g;
    col.a = 1.0f;
    occ.colors.push_back(col);
  }
  return occ;
}

}  // namespace propeml
