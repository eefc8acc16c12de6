// Adaptive refinement of the background grid (Zhang & Huang, section 2.2): start from the
// level-0 cubes, refine where the refinement field asks, re-evaluate, repeat until the
// share of marked cells falls below alpha. Every refinement is the 3-refinement: a cell
// becomes its 27 children. After each round the grid is balanced: leaves that share a
// corner differ by at most one level, which is what the conformal 27-subdivision
// transition templates need.
//
// The loop (RefineToField):
//  1. up front: cells are refined until every cell is at least at the level the field's
//     data ask for there (field::TargetLevels: measured wall thickness / min_layers,
//     sizing, curvature source binning), so the criteria rarely need many rounds;
//  2. then rounds of field::MarkCells on the current leaves -> refine the marked cells ->
//     balance, until MarkCells' ratio < alpha (and, with FieldOptions::strict_thickness,
//     no thickness-marked cell is left), nothing is marked, or the next round would pass
//     FieldOptions::max_cells (warning "max_cells", the grid stays within the budget).
// Cells at FieldOptions::max_level are never refined by the criteria; when the criteria
// still fail there the warning is "max_level".
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/field/field.h"
#include "core/geometry/bvh.h"
#include "core/grid/grid.h"
#include "core/types.h"

namespace hex::grid {

/// One round of the loop, as measured before its refinement.
struct RefineRound {
  std::size_t cells = 0;    ///< leaves of the grid (only new ones re-marked)
  std::size_t marked = 0;   ///< cells the criteria marked
  double ratio = 0;         ///< marked / cells
  std::size_t curvature = 0, thickness = 0, sizing = 0;  ///< per criterion
  std::size_t balance = 0;  ///< extra cells refined to keep the grid balanced
};

struct AdaptiveGridResult {
  Status status = Status::kOk;  ///< kOk, kCancelled or kInvalidOption
  std::string message;
  Grid grid;                       ///< balanced leaves
  std::size_t upfront_refined = 0;  ///< cells refined from the field data (step 1)
  std::vector<RefineRound> rounds;  ///< step 2; the last one is the final grid's state
  std::vector<Warning> warnings;    ///< "max_cells", "max_level", "max_rounds" (256)
  int finest_level = 0;
};

/// The adaptive grid over `coarse` (a level-0 grid, e.g. CoarseGrid) for the field (see
/// the file comment). Deterministic: the same leaves in the same order on every
/// platform. `progress` gets a rough fraction; when it returns false the result is
/// kCancelled.
AdaptiveGridResult RefineToField(const Grid& coarse, const field::RefinementField& field,
                                 const geometry::Bvh& bvh, const field::FieldOptions& o,
                                 const FractionFn& progress = nullptr);

/// `g` with the leaves at the given indices (ascending, unique) replaced by their 27
/// children (i fastest, then j, then k), in place of the parent, so the order stays
/// deterministic.
Grid RefineCells(const Grid& g, const std::vector<uint32_t>& cells);

/// Replaces the leaves `cells` (ascending, unique) of the balanced grid *g by their
/// children and balances again, checking only the new leaves. Returns the number of leaves
/// the balancing refined.
std::size_t RefineAndBalance(Grid* g, const std::vector<uint32_t>& cells);

/// Refines leaves of `g` until every two leaves sharing a corner (or more) differ by at
/// most one level. Returns the number of leaves refined. Only ever refines (never
/// coarsens), so every cell that was at least at level L stays so.
std::size_t BalanceGrid(Grid* g);

/// True when `g` is balanced as BalanceGrid leaves it. Otherwise false, with *why naming
/// two offending leaves (when why is not null).
bool IsBalanced(const Grid& g, std::string* why = nullptr);

/// Cells the grid would have after refining `marked` leaves: cells + 26 * marked.
inline double RefinedCellCount(std::size_t cells, std::size_t marked) {
  return static_cast<double>(cells) + 26.0 * static_cast<double>(marked);
}

}  // namespace hex::grid
