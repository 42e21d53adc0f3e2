#pragma once
/// @file markers.h
/// The node's rviz markers as pure functions of the core types (no node
/// state, no roscore): unit-tested in test/ros/unit/test_markers.cpp.

#include <std_msgs/Header.h>
#include <visualization_msgs/MarkerArray.h>

#include <Eigen/Geometry>
#include <cstddef>
#include <string>

#include "propeml/map/occupancy_map.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/draw/top_view.h"

namespace propeml {

/// Colour of a link probability: red (0) -> yellow (0.5) -> green (1); NaN is 0.
Rgb linkProbabilityColor(double p);

/// ~signal_map_markers: the cells colour-coded by RSS (namespace `rss_link`,
/// opaque; `rss_no_link`, faint: below the connectivity threshold; an empty
/// one is a DELETE), the cells coloured by their p_link (`p_link`, 0.15 m
/// above: linkProbabilityColor), a colour bar with dBm labels beside
/// `known_bounds` (`legend`) and every radio as a sphere with its label
/// (`radios`).
/// `model` names the model in the legend's title.
visualization_msgs::MarkerArray signalMapMarkers(const SignalMap& m, const Eigen::AlignedBox3d& known_bounds,
                                                 const TopViewParams& colours, const std::string& model,
                                                 const std_msgs::Header& header);

/// ~connectivity_markers: the cells coloured by their probability of a
/// connection to a base (SignalCell::p_connected, linkProbabilityColor):
/// `connected` (p >= p_min, opaque), `weakly_connected` (p < p_min, faint)
/// and over the latter a hatch, one diagonal per cell (`hatch`, LINE_LIST),
/// so they read as "not connected" without the colour; an empty list is a
/// DELETE. A map without connectivity (SignalMap::has_connectivity false)
/// gives the three as DELETEs.
visualization_msgs::MarkerArray connectivityMarkers(const SignalMap& m, double p_min, const std_msgs::Header& header);

/// ~radio_graph_markers: every edge of the graph as a line coloured by its
/// p_link (linkProbabilityColor; `edges`, LINE_LIST; measured edges in
/// `measured_edges`, thicker), the edges on the vertices' paths to a base
/// (`paths`, white, on top), each vertex as a sphere coloured by its
/// p_connected (`vertices`: blue for a base) and a label "id p=0.93 2 hops"
/// (`labels`, id = vertex index). Edges with p_link below `min_p_link` are
/// not drawn. Empty lists are DELETEs.
visualization_msgs::MarkerArray radioGraphMarkers(const RadioGraph& g, const std_msgs::Header& header,
                                                  double min_p_link = 0.01);

/// ~map_markers: one CUBE_LIST (namespace `occupied`) of the map's occupied
/// voxels inside `bounds`, grey by height, at most `max_voxels` of them.
/// The map is read by occupiedVoxels() (map_iterator.h: a read view per row
/// of 16 x 16-column tiles, so integration is not held up).
visualization_msgs::Marker occupiedVoxelsMarker(const OccupancyMap& map, const Eigen::AlignedBox3d& bounds,
                                                const std_msgs::Header& header, std::size_t max_voxels = 300000);

}  // namespace propeml
