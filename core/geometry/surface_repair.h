// From an STL triangle soup to a clean indexed surface with adjacency (Surface).
#pragma once

#include <string>
#include <vector>

#include "core/types.h"

namespace hex::geometry {

struct RepairOptions {
  /// Second welding pass: vertices closer than weld_tolerance * bbox diagonal are merged
  /// (after the exact, bit-identical pass).
  double weld_tolerance = 1e-9;
};

struct RepairResult {
  Status status = Status::kOk;   ///< kEmptyInput when nothing is left after repair
  std::string message;
  Surface surface;
  SurfaceStats stats;
  /// One entry per kind of repair or defect found, e.g. code "degenerate_removed",
  /// "duplicates_removed", "open_edges", "nonmanifold_edges", "reoriented",
  /// "inverted_shell", "self_intersection_suspected"; messages give counts and the first
  /// few triangle indices (input-file numbering).
  std::vector<Warning> warnings;
};

/// Welds vertices (exactly, then within the tolerance), drops degenerate (zero-area after
/// welding, repeated vertex) and duplicate triangles (same vertex set, either orientation),
/// builds edge adjacency, counts open and non-manifold edges and shells, orients each shell
/// consistently (breadth-first across manifold edges) and outward (positive signed volume;
/// for open shells the sign of the volume relative to the shell centroid decides).
///
/// Details (see surface_repair.cpp for the reasoning):
///  - Vertex ids follow first appearance in the soup; Surface::source[t] is the input
///    triangle index; output triangles keep input order. Results are deterministic and
///    identical natively and in WASM (no hash-order dependence).
///  - Degenerate = repeated vertex after welding, or height over the longest edge
///    <= 2^-22 * largest |coordinate| (about 4 float32 rounding steps).
///  - Tolerance welding is transitive (union-find); a cluster keeps the position of its
///    first-seen vertex.
///  - stats.shells counts components connected through any shared edge (manifold or
///    not). Orientation is propagated across manifold edges only; each such patch is
///    turned outward by its signed volume about its shell's area centroid (patches whose
///    volume is rounding noise, e.g. folded double sheets, keep their file orientation).
///    Closed patches entirely inside another closed patch (winding-number test at up to
///    16 sample points) alternate by nesting depth: odd depth = cavity, oriented inward.
///  - stats.volume is the sum of the oriented patch volumes (material volume when closed).
///  - Warning codes: welded_tolerance, degenerate_removed, duplicates_removed, open_edges
///    (edge count and boundary loops), nonmanifold_edges (count, first vertex pairs),
///    reoriented, inverted_shells, non_orientable, cavities, self_intersection_suspected
///    (closed shells partly inside each other; triangle intersections are not searched
///    for), nesting_skipped, shells (more than one).
/// Errors: kEmptyInput (no triangles, or none left after repair), kInvalidStl (non-finite
/// coordinate), kInvalidOption (weld_tolerance outside [0, 1)), kInternal (bad soup size
/// or out of memory).
RepairResult RepairSurface(const TriangleSoup& soup, const RepairOptions& options = {});

}  // namespace hex::geometry
