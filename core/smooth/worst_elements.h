// The worst elements of a hex mesh for the report and the web app's list: lowest scaled
// Jacobian first, with the condition number and where the element is.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/mesh/node_constraints.h"
#include "core/types.h"

namespace hex::smooth {

struct WorstElement {
  uint32_t id = 0;              ///< hex index
  double scaled_jacobian = 0;   ///< Verdict (quality::ScaledJacobian)
  double condition = 0;         ///< Verdict (quality::Condition); +inf when singular
  /// "cv" (a node on a corner), "cl" (on a feature curve), "boundary" (on a patch or, with
  /// no constraints, on a boundary face), "interior".
  const char* where = "interior";
};

/// The `count` hexes with the lowest scaled Jacobian (ties: lower id first). With
/// constraints (#N entries) `where` comes from the most constrained node of the hex;
/// without (nullptr or a table of the wrong size) from the mesh's boundary faces.
std::vector<WorstElement> WorstElements(const HexMesh& m, const mesh::NodeConstraints* c,
                                        std::size_t count);

}  // namespace hex::smooth
