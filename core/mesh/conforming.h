// The conforming adaptive grid (Zhang & Huang, section 2.2, "constructed and modified
// according to the conformal refinement templates"): the balanced leaves of a 3-refinement
// hierarchy (grid::RefineToField) become an all-hex mesh with no hanging node, each leaf
// split by the template of its marked corners (core/mesh/templates.h).
//
// Marks (level L): the corners of every refined level-L cell, plus the marks the closure
// adds. Closure, repeated until nothing changes:
//  - a leaf whose pattern has no template gets the marks ClosePattern adds, when each new
//    mark is allowed: no coarser (level L-1) leaf touches the vertex. A mark there would
//    need that coarser leaf's template elements to be refined, which is never done:
//    instead that coarser leaf is refined into its 27 children (the paper's rule);
//  - a leaf whose closure is "all" is refined into its 27 children;
//  - after refinements the grid is balanced again (leaves sharing a corner differ by at
//    most one level) and the marks are recomputed.
// Marks and refinements only ever grow and no level deeper than the grid's finest is ever
// made, so the loop ends; ConformingResult::closure_passes reports how many passes it took.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/grid/grid.h"
#include "core/mesh/templates.h"
#include "core/types.h"

namespace hex::mesh {

struct ConformingResult {
  Status status = Status::kOk;  ///< kOk, kCancelled, kInternal (closure did not settle)
  std::string message;
  grid::Grid tree;       ///< the balanced, closed leaves the mesh was built from
  /// Every element, origin kGrid; level = the leaf's level for its unsplit or transition
  /// hexes and level + 1 for a template's fine cubes; HexMesh::templ = the leaf's
  /// TemplateKind.
  HexMesh mesh;
  std::array<std::size_t, kTemplateKinds> leaves_per_kind{};    ///< leaves by template
  std::array<std::size_t, kTemplateKinds> elements_per_kind{};  ///< elements by template
  std::size_t closure_passes = 0;   ///< passes of the closure loop (1 = nothing to close)
  std::size_t closure_refined = 0;  ///< leaves the closure (and re-balancing) refined
  std::size_t closure_marks = 0;    ///< marks the closure added
};

/// The conforming mesh of the balanced grid `tree` (see the file comment). Deterministic.
/// `progress` gets a rough fraction; when it returns false the result is kCancelled.
/// Node positions are origin + integer multiples of (finest cell edge / 12), so nodes that
/// coincide are one node, exactly.
ConformingResult BuildConformingGrid(grid::Grid tree, const FractionFn& progress = nullptr);

}  // namespace hex::mesh
