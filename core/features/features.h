// Surface feature identification (Zhang & Huang, "A density control based
// adaptive hexahedral mesh generation algorithm", section 2.1): faces (SF),
// characteristic edges (CL) chained into feature curves, and characteristic
// vertices (CV).
//
// SF: triangles grown across manifold edges whose dihedral angle (the angle
// between the two unit normals) is below the feature angle. Open and
// non-manifold edges stop the growth.
// CL: every edge not shared by two triangles of the same SF: edges between two
// different SF, open edges and non-manifold edges; and every manifold edge whose
// dihedral angle is above the feature angle even inside one SF (a crease that
// fades out: the SF grows around its end, so the crease ends in a CV there).
// CV: vertices where 3 or more CL meet, ends of open chains (1 CL), and
// vertices with exactly 2 CL where the polyline turns by more than the feature
// angle.
// Curves are the CL chained into polylines between CV; a loop of CL without
// any CV is one closed curve with no corner.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/types.h"

namespace hex::features {

struct FeatureOptions {
  double feature_angle_deg = 30;  ///< degrees, in (0, 180)
};

struct Features {
  std::size_t surfaces = 0;  ///< number of SF
  std::vector<uint32_t>
      surface_id;  ///< #T, SF id per triangle, in [0, surfaces)
  /// 2 * #E, CL edges as vertex pairs (a < b), sorted ascending by (a, b).
  std::vector<uint32_t> edges;
  std::vector<uint32_t> edge_curve;  ///< #E, curve id of each CL edge
  std::vector<uint32_t>
      curve_offsets;  ///< #C + 1, curve c = curve_vertices[off[c], off[c+1])
  /// Polyline vertex ids of every curve, in walking order. A closed polyline
  /// (first vertex
  /// == last vertex) repeats its first vertex at the end. Each curve has >= 2
  /// entries.
  std::vector<uint32_t> curve_vertices;
  /// #C, 1 when the curve's polyline is closed (starts and ends at the same
  /// vertex). A closed curve without corners has no CV at all; a loop that
  /// passes one CV starts and ends at it (and is also closed).
  std::vector<uint8_t> curve_closed;
  std::vector<uint32_t> corners;  ///< CV vertex ids, ascending
  /// #V: 0 = not on a CL, 1 = on a CL (not a corner), 2 = CV.
  std::vector<uint8_t> vertex_kind;

  std::size_t FeatureEdgeCount() const { return edge_curve.size(); }
  std::size_t CurveCount() const { return curve_closed.size(); }
};

/// Identifies SF, CL and CV of a repaired surface (consistently oriented, with
/// Surface::neighbors filled in). Deterministic: ids follow the smallest
/// triangle / edge index. SF ids are assigned in order of each face's smallest
/// triangle index; curve ids in order of their first CL edge (corner-bounded
/// curves first, then corner-free loops). An empty surface gives empty
/// features. A zero-area triangle has a zero normal, so it joins no neighbour's
/// SF (for feature angles up to 90 degrees).
/// @param s  surface with 3*#V positions, 3*#T triangles and 3*#T neighbors.
Features IdentifyFeatures(const Surface& s, const FeatureOptions& o);

/// VTK legacy ASCII polydata for --dump-features: all surface vertices as
/// POINTS, the CV as VERTICES, each CL edge as a 2-point LINE, the triangles as
/// POLYGONS. Cell arrays in one FIELD block (cells in VTK order: vertices,
/// lines, polygons): "sf" (SF id, -1 on vertices and lines), "curve" (curve id,
/// -1 on vertices and polygons), "kind" (0 = CV, 1 = CL, 2 = triangle).
std::string FeaturesVtk(const Surface& s, const Features& f);

}  // namespace hex::features
