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

/// Options of the core stage.
struct CoreOptions {
  /// Cells with a node closer to the surface than margin x their own size (longest bounding
  /// box side) are removed too, so the buffer layer of the matching stage has room
  /// (../shared/reference/matching-and-quality.md: under about 0.3 of a cell the layer
  /// cannot keep the condition number under 2). 0 keeps every inside cell.
  double margin = 0;
  /// Also remove cells until every boundary node is seen from outside (one direction within
  /// 87 degrees of every boundary quad's outward normal at it), so a buffer layer can grow
  /// without folding. Set when a matching stage follows.
  bool visible_normals = false;
};

struct CoreResult {
  Status status = Status::kOk;
  std::string message;
  HexMesh mesh;                          ///< kept cells, origin kCore, nodes compacted
  std::size_t inside_cells = 0;          ///< cells with 8 corners and centroid inside
  std::size_t removed_for_margin = 0;    ///< inside cells closer to the surface than the margin
  std::size_t removed_for_manifold = 0;  ///< cells removed to make the boundary manifold
  std::size_t removed_for_visibility = 0;  ///< then removed for visible_normals
  std::vector<Warning> warnings;
};

/// The jagged core mesh of any conforming hex mesh of the background grid (uniform or
/// adaptive, transition elements included): the cells whose 8 corners and centroid are
/// inside the solid (generalised winding number >= 0.5, points on the surface count as
/// outside), minus those closer to the surface than the margin, then cells removed until
/// the boundary is a closed 2-manifold: every boundary edge in exactly two boundary quads
/// and the boundary quads around every boundary vertex one fan (so no two kept cells meet
/// only along an edge or at a vertex, nor do two empty regions). Every piece is kept.
/// Only nodes of cells near the surface (a cell box overlapping a triangle) are classified
/// one by one; the others take the status of their connected far region, one winding-number
/// evaluation per region.
/// kCancelled if progress returned false; kEmptyInput when no cell is kept (message says
/// why). `bvh` must be built from `surface`.
CoreResult ExtractCore(const HexMesh& grid, const Surface& surface, const geometry::Bvh& bvh,
                       const CoreOptions& options = {}, const FractionFn& progress = nullptr);

/// The part of ExtractCore that CoreOptions do not change: which cells of `grid` are inside
/// (8 corners and centroid) and each cell's size (its bounding box's longest side), so that
/// ExtractCore can run with several margins on one grid (the pipeline's margin search)
/// without classifying it again. kCancelled if progress returned false.
struct CoreCells {
  Status status = Status::kOk;
  std::string message;
  std::vector<uint8_t> inside;  ///< #H
  std::vector<double> size;     ///< #H
};
CoreCells ClassifyCells(const HexMesh& grid, const geometry::Bvh& bvh,
                        const FractionFn& progress = nullptr);

/// ExtractCore from ClassifyCells(grid, bvh)'s result: the same result as ExtractCore(grid,
/// surface, bvh, options). kInvalidOption when `cells` is not of grid's size.
CoreResult ExtractCore(const HexMesh& grid, const CoreCells& cells, const geometry::Bvh& bvh,
                       const CoreOptions& options = {});

/// The same for the cells of a grid (built into its conforming mesh first).
CoreResult ExtractCore(const grid::Grid& grid, const Surface& surface, const geometry::Bvh& bvh,
                       const CoreOptions& options = {}, const FractionFn& progress = nullptr);

/// Boundary faces of a hex mesh: faces used by one hex, as 4 node ids each, oriented
/// outward (the hex's own kHexFaces order), in hex order.
std::vector<uint32_t> BoundaryQuads(const HexMesh& mesh);

}  // namespace hex::mesh
