// 3-refinement (27-subdivision) transition templates: how a leaf of the background grid is
// split into hexes so that a grid whose neighbouring leaves differ by one level becomes a
// conforming all-hex mesh (Zhang & Huang, section 2.2 and Figure 3; Schneiders 1996).
//
// Convention ("refine around marked vertices", convention A of
// ../shared/reference/3-refinement-templates.md): a vertex of a level-L leaf is *marked*
// when the level-L cells around it must meet one level finer there, i.e. when it is a corner
// of a refined level-L cell, or when the closure (below) marks it. A leaf with marks is
// split in place: a fine level-(L+1) cube (a third of the leaf's edge) sits at every marked
// corner, along every edge with both ends marked and on every face with all four corners
// marked; transition hexes fill the rest. Fine cubes and transition hexes are final: they
// are never refined again (grid::conforming refines the leaf itself instead).
//
// Conformity: the subdivision of a leaf face depends only on which of the face's four
// corners are marked, and each 2D face pattern is symmetric under the face symmetries that
// keep its marks. Two leaves sharing a face therefore split it identically.
//   0 marks: one quad. 1 mark: the fine square and two quads fanning to the far corner.
//   2 marks on an edge: three fine squares and a "3 to 1" strip of four quads whose two
//   inner nodes lie 2.25 thirds from the marked edge. 4 marks: the 3 x 3 grid.
//
// Templates (kept once each, in canonical position; the 48 cube symmetries are applied in
// code). min SJ = Verdict scaled Jacobian over the template's elements before smoothing,
// checked by tests/unit/mesh_templates_test.cpp:
//   zero  (a0) no mark                           1 hex                 min SJ 1.000
//   node  (f)  corner 0                          1 fine + 3            min SJ 0.577
//   edge  (e)  corners 0, 3 (edge x=0, z=0)      3 fine + 8            min SJ 0.485
//   face  (c)  corners 0-3 (face z=0)            9 fine + 13           min SJ 0.480
//   all   (a)  every corner: the leaf is refined into its 27 children (never a template)
// The seed's (d) "two node-sharing edges" (3 marks on a face) and (b) "two edge-sharing
// faces" (6 marks) are NOT templates of this build: the closure rule turns them into (c)
// and (a) (Schneiders' closure), at the cost of extra fine cells there.
// A constraint on adding them: a hex mesh has an even number of boundary quads (6 * hexes
// = 2 * inner faces + boundary faces). An L3 leaf carries 1 + 7 + 7 + 3 + 3 = 21 quads on
// its five other faces, so its face with 3 marks needs an odd number of quads. "5 fine
// squares + 3 quads fanning to the free corner" (8 quads) is therefore impossible; and as
// F2's L faces must use the same pattern, F2 cannot use it either once L3 exists
// (tests/unit/mesh_templates_test.cpp checks the counts).
//
// Closure rule (ClosePattern): a pattern that is not one of the above becomes
//   - its face, when all its marks lie on one face (a face diagonal, 3 corners of a face);
//   - every corner otherwise.
// It only ever adds marks, so repeating it terminates (at worst every corner is marked).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace hex::mesh {

enum class TemplateKind : uint8_t { kZero = 0, kNode = 1, kEdge = 2, kFace = 3, kAll = 4 };
inline constexpr int kTemplateKinds = 5;

/// "zero", "node", "edge", "face", "all".
const char* TemplateName(TemplateKind k);

/// Integer template coordinates: 1/12 of the leaf's edge (a third is 4 units, 2.25 thirds
/// is 9), so every template node is exact and neighbours agree bit for bit.
inline constexpr int kTemplateUnits = 12;

/// One element of a template: 8 corners in template units inside [0, 12]^3, VTK_HEXAHEDRON
/// order, positively oriented; `fine` for the level-(L+1) cubes.
struct TemplateHex {
  std::array<std::array<int, 3>, 8> p{};
  bool fine = false;
};

/// Bit k of a pattern = corner k (core/mesh/hex_topology.h numbering) is marked.
/// True for the patterns that have a template (zero, node, edge, face) and for 255 (all).
bool Admissible(uint8_t pattern);

/// The kind of an admissible pattern (kAll for 255).
TemplateKind KindOf(uint8_t pattern);

/// The closure of a pattern (see the file comment): the smallest admissible pattern the
/// rule reaches from `pattern`; `pattern` itself when admissible.
uint8_t ClosePattern(uint8_t pattern);

/// The elements of a leaf with an admissible pattern other than 255, in leaf coordinates:
/// the canonical template moved onto the marks by the first cube symmetry (in a fixed order)
/// that maps the canonical marks onto `pattern`. The same pattern always gives the same
/// list. Empty for 255 and for patterns that are not admissible.
const std::vector<TemplateHex>& TemplateElements(uint8_t pattern);

/// Index (0-47) of the symmetry TemplateElements uses for `pattern`, -1 when none.
int TemplateSymmetry(uint8_t pattern);

}  // namespace hex::mesh
