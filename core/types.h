// Plain data shared by every stage of the hexmesh pipeline: status codes, warnings,
// triangle surfaces and hexahedral meshes. No behaviour lives here.
//
// Pipeline (Zhang & Huang, "A density control based adaptive hexahedral mesh generation
// algorithm"): read STL -> features (SF/CL/CV) -> refinement field -> grid -> core mesh
// -> matched mesh -> final (quality-improved) mesh.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hex {

/// Outcome of a stage. Stages never throw across their boundary; they return one of these
/// together with a human-readable message that names the problem (file offset, line,
/// triangle index, option name).
enum class Status : int {
  kOk = 0,
  kEmptyInput,       ///< zero bytes, or nothing left after repair
  kInvalidStl,       ///< not an STL, truncated, malformed text, non-finite coordinate
  kTooLarge,         ///< more triangles than the configured limit
  kInvalidOption,    ///< an option value out of range or unknown
  kNotImplemented,   ///< a stage this build of the core does not have yet
  kTooManyCells,     ///< the cell budget cannot hold the requested grid
  kCancelled,        ///< the progress callback asked to stop
  kInternal,         ///< a bug or an allocation failure; message says where
};

/// Stable lower-case name of a status ("ok", "invalid_stl", ...), used in JSON and JS.
const char* StatusName(Status s);

/// Progress of a long step, a fraction in [0, 1]; return false to cancel (the step then
/// ends with Status::kCancelled at its next checkpoint).
using FractionFn = std::function<bool(double)>;

/// A problem that did not stop the stage (a repair, an unused option, a budget hit).
/// `code` is a stable machine-readable key, `message` is for people.
struct Warning {
  std::string code;
  std::string message;
};

/// Axis-aligned box. An empty box has min > max.
struct Box3 {
  std::array<double, 3> min{1e300, 1e300, 1e300};
  std::array<double, 3> max{-1e300, -1e300, -1e300};
};

/// Triangle soup exactly as stored in an STL file (float32 corners).
/// corners: 9 * #T floats, triangle t = corners[9t .. 9t+8] = (x0 y0 z0 x1 y1 z1 x2 y2 z2).
struct TriangleSoup {
  std::vector<float> corners;
  bool ascii = false;        ///< which STL flavour the bytes were
  std::size_t Count() const { return corners.size() / 9; }
};

/// Indexed, repaired triangle surface: welded vertices, no degenerate or duplicate
/// triangles, every shell oriented consistently and outward (counter-clockwise seen from
/// outside, so normals point out of the solid).
struct Surface {
  std::vector<double> positions;      ///< 3 * #V, x y z per vertex
  std::vector<uint32_t> triangles;    ///< 3 * #T vertex indices
  std::vector<uint32_t> source;       ///< #T: index of the triangle in the input file
  /// 3 * #T: neighbour across edge k of triangle t (edge k = vertices k and (k+1)%3);
  /// kOpenEdge for a boundary edge, kNonManifoldEdge when 3+ triangles share it.
  std::vector<int32_t> neighbors;
  std::vector<uint32_t> shell;        ///< #T: connected component (shell) id
  static constexpr int32_t kOpenEdge = -1;
  static constexpr int32_t kNonManifoldEdge = -2;
  std::size_t VertexCount() const { return positions.size() / 3; }
  std::size_t TriangleCount() const { return triangles.size() / 3; }
};

/// What reading and repair found; the report's `input` block.
struct SurfaceStats {
  std::size_t input_triangles = 0;     ///< triangles in the file
  std::size_t triangles = 0;           ///< after repair
  std::size_t vertices = 0;            ///< after welding
  std::size_t degenerate_removed = 0;  ///< zero-area (or repeated-vertex) triangles dropped
  std::size_t duplicates_removed = 0;  ///< triangles with the same three vertices as another
  std::size_t welded_exact = 0;        ///< corners merged because bit-identical
  std::size_t welded_tolerance = 0;    ///< further vertices merged within the weld tolerance
  std::size_t open_edges = 0;          ///< edges with one triangle
  std::size_t nonmanifold_edges = 0;   ///< edges with three or more triangles
  std::size_t shells = 0;              ///< edge-connected components
  std::size_t flipped = 0;             ///< triangles re-oriented for consistency/outwardness
  double volume = 0;                   ///< signed volume after orientation (> 0 when closed)
  Box3 bbox;
  bool ascii = false;
};

/// Where a hexahedron came from (HexMesh::origin).
enum class HexOrigin : uint8_t { kGrid = 0, kCore = 1, kBuffer = 2 };

/// Hexahedral mesh. Node order per hex is VTK_HEXAHEDRON (see core/mesh/hex_topology.h):
/// 0-3 the bottom face counter-clockwise seen from above (from +z for an axis-aligned
/// cell), 4-7 the top face above 0-3. A positively oriented hex has positive Jacobian.
struct HexMesh {
  std::vector<double> positions;   ///< 3 * #N node coordinates
  std::vector<uint32_t> hexes;     ///< 8 * #H node indices, VTK_HEXAHEDRON order
  std::vector<uint8_t> level;      ///< #H refinement level (0 = coarsest cell size)
  std::vector<uint8_t> origin;     ///< #H HexOrigin
  std::vector<float> quality;      ///< #H scaled Jacobian (Verdict definition); may be empty
  /// #H 3-refinement template of the grid leaf the hex comes from (mesh::TemplateKind:
  /// 0 zero, 1 node, 2 edge, 3 face); may be empty (then every hex is a plain cell).
  std::vector<uint8_t> templ;
  std::size_t NodeCount() const { return positions.size() / 3; }
  std::size_t HexCount() const { return hexes.size() / 8; }
};

}  // namespace hex
