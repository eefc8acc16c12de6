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
RepairResult RepairSurface(const TriangleSoup& soup, const RepairOptions& options = {});

}  // namespace hex::geometry
