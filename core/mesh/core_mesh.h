// From the background grid to hexahedral meshes: the grid itself as hexes, and the jagged
// core mesh (paper section 2.3: the grid cells inside the solid).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/geometry/bvh.h"
#include "core/grid/grid.h"
#include "core/types.h"

namespace hex::mesh {

using hex::FractionFn;

struct GridMeshResult {
  Status status = Status::kOk;
  std::string message;
  HexMesh mesh;  ///< every leaf of the grid, origin kGrid
};

/// The grid's leaves as a conforming hex mesh (shared nodes). This build handles uniform
/// grids (all leaves one level); a mixed-level grid gives kNotImplemented until the
/// 3-refinement transition templates land.
GridMeshResult GridToHexMesh(const grid::Grid& grid);

/// Every leaf of any grid (uniform or mixed-level) as a hex, origin kGrid, corners shared
/// where they coincide, level per hex, no quality values. On a mixed-level grid this is NOT
/// a conforming mesh: a coarse leaf's face meets 9 finer faces with hanging nodes. It is
/// for looking at the background grid (--dump-grid), not for analysis. Needs fewer than
/// 2^21 finest-level cells along each axis (grid::RefineToField keeps 2^20).
HexMesh LeavesToHexMesh(const grid::Grid& g);

struct CoreResult {
  Status status = Status::kOk;
  std::string message;
  HexMesh mesh;                       ///< kept cells, origin kCore, nodes compacted
  std::size_t inside_cells = 0;       ///< cells with 8 corners and centre inside
  std::size_t removed_for_manifold = 0;  ///< inside cells removed to make the boundary manifold
  std::vector<Warning> warnings;
};

/// The jagged core mesh: the cells of a uniform grid whose 8 corners and centre are inside
/// the solid (generalised winding number >= 0.5), then cells removed until the boundary is a
/// 2-manifold (no two kept cells meet only along an edge or at a vertex, and no two empty
/// regions touch that way), so the matching stage gets a clean quad surface.
/// Only nodes of cells near the surface (overlapping a triangle's bounding box) are
/// classified one by one; the others take the status of their connected region (flood fill
/// through surface-free cells), one winding-number evaluation per region.
/// kNotImplemented for mixed-level grids; kCancelled if progress returned false; kEmptyInput
/// when no cell is inside (grid too coarse for the model: message says so).
/// `bvh` must be built from `surface`.
CoreResult ExtractCore(const grid::Grid& grid, const Surface& surface, const geometry::Bvh& bvh,
                       const FractionFn& progress = nullptr);

/// Boundary faces of a hex mesh: faces used by one hex, as 4 node ids each, oriented
/// outward (the hex's own kHexFaces order), in hex order.
std::vector<uint32_t> BoundaryQuads(const HexMesh& mesh);

}  // namespace hex::mesh
