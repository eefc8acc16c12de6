// Topological repair at feature curves (Zhang & Huang section 2.5: "some elements sharing a
// CL with other elements and some elements with three nodes of a free facet fixed on a same
// CL ... cannot be improved with any node position smoothing"), by boundary pillowing
// (Mitchell & Tautges 1995; ../shared/reference/matching-and-quality.md section 5): a new
// layer of hexes is inserted under the boundary quads of chosen SF patches, so that the
// bad element no longer has to span the feature curve with two of its own faces.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/features/features.h"
#include "core/mesh/node_constraints.h"
#include "core/types.h"

namespace hex::smooth {

/// A boundary face: hex, local face (kHexFaces index) and its 4 nodes, outward.
struct BoundaryFace {
  uint32_t hex = 0;
  uint8_t face = 0;
  uint32_t nodes[4] = {0, 0, 0, 0};
};

/// Faces used by exactly one hex, in (hex, face) order.
std::vector<BoundaryFace> BoundaryFaces(const HexMesh& m);
/// The same, among the faces whose 4 nodes all have `on[v]` set (only those are sorted, so
/// this costs about the size of the marked part, not the mesh's).
std::vector<BoundaryFace> BoundaryFaces(const HexMesh& m, const std::vector<uint8_t>& on);

/// The two patterns of the paper, among hexes whose scaled Jacobian is below `max_sj`:
/// `wrap_hexes`: two boundary faces of the hex share an edge whose two nodes are on one
/// feature curve (kCurve of that curve, or kCorner at one of its ends); `three_on_curve`:
/// a boundary face with three consecutive nodes on one curve. Both ascending, unique.
/// `patches`: the SF patches (ascending) whose layer a pillow would thicken: for a wrap hex
/// the patch of its first boundary face with a surface node, for a three-on-curve face the
/// patch of that face.
struct FeatureDefects {
  std::vector<uint32_t> wrap_hexes;
  std::vector<uint32_t> three_on_curve_hexes;
  std::vector<uint32_t> patches;
};
FeatureDefects FindFeatureDefects(const HexMesh& m, const mesh::NodeConstraints& c,
                                  const features::Features& f, double max_sj);

struct PillowResult {
  Status status = Status::kOk;
  std::string message;
  HexMesh mesh;
  mesh::NodeConstraints constraints;
  std::size_t added_hexes = 0;
  std::size_t added_nodes = 0;
  /// SplitThreeOnCurve: hexes of the pattern left alone because no placement of the copies
  /// kept all six parts positive.
  std::size_t skipped_hexes = 0;
};

/// Boundary pillowing of the faces `region` (indices into BoundaryFaces(m)): every node v of
/// the region gets a copy v'; every hex of m uses v' instead of v; each region face
/// (a, b, c, d) gets the new hex (a', b', c', d', a, b, c, d) between the copies and the
/// boundary. The mesh stays conforming: the old nodes now belong to the new layer only; at
/// the border of the region the new hexes' side faces become boundary faces. Copies go
/// inward by `depth` times the mean edge length at the node: along the region's inward
/// normal inside the region (constraint kFree), along the neighbouring faces at its border
/// (a surface node on the patch of those faces, when their nodes name one; else kFree).
/// New hexes copy level and origin of the hex under their face. kInvalidOption for a face
/// index out of range or a constraint table of the wrong size.
PillowResult PillowBoundary(const HexMesh& m, const mesh::NodeConstraints& c,
                            const std::vector<uint32_t>& region, double depth);

/// The paper's "insertion" at a boundary face with three consecutive nodes on one CL
/// (a 180-degree turn inside one quad, which no node move can open): each hex of `hexes`
/// that has exactly one boundary face, with three consecutive nodes on one curve and the
/// fourth on an SF patch, is pillowed on its own. Its 8 nodes get copies inside it (the
/// boundary face's copies inside that face, on its patch; the others `shrink` of the way to
/// the hex centre, kFree); the hex becomes the shrunk copy plus one hex on each of its five
/// other faces, so the boundary quad becomes five quads and the straight angle at the
/// middle curve node is split between two of them. Conforming: every face the neighbours
/// see is unchanged. Hexes that do not fit the pattern are left alone (added_hexes counts
/// what was added: 5 per split hex), and so is a hex for which neither `shrink` nor a few
/// other fractions (0.25, 0.55, 0.15, 0.7) keep all six parts above a scaled Jacobian of
/// 0.001 (skipped_hexes): the smoothing after cannot be relied on to untangle them.
PillowResult SplitThreeOnCurve(const HexMesh& m, const mesh::NodeConstraints& c,
                               const features::Features& f, const std::vector<uint32_t>& hexes,
                               double shrink);

}  // namespace hex::smooth
