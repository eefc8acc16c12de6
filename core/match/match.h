// Boundary matching and sharp-feature capture (Zhang & Huang, "A density control based
// adaptive hexahedral mesh generation algorithm", sections 2.3-2.4, Figure 2 (e)-(f)):
// the jagged core mesh gets one buffer hex per boundary quad, whose outer face lies on the
// STL, with the feature corners (CV) on mesh nodes and the feature curves (CL) on chains
// of mesh edges. Feature capture follows the order of Gao, Shen and Panozzo's
// feature-preserving octree hex meshing code (../shared/reference/matching-and-quality.md,
// section 2): corners to nodes, curves to shortest paths guided by the curve, then every
// other node projected onto its own surface patch only.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/features/features.h"
#include "core/geometry/bvh.h"
#include "core/mesh/node_constraints.h"
#include "core/types.h"

namespace hex::match {

struct MatchOptions {
  /// A node's normal ray is followed up to this many of its local edge lengths (the mean
  /// length of the boundary edges at the node). Beyond, or when the ray exits through a
  /// triangle facing the other way, or hits much farther than the closest point, the node
  /// goes to its closest point instead.
  double ray_reach = 3.0;
  /// Laplacian sweeps over the node normals (the core is stair-stepped: raw normals at a
  /// step point 45 degrees off).
  int normal_smoothing = 3;
  /// Weight of the squared distance to the curve (in local edge lengths) in the edge cost
  /// of the chain search: cost = |e| * (1 + curve_weight * (d / h)^2).
  double curve_weight = 20.0;
  /// Rip-up and retry for curves left without a chain: the chains near one are traced
  /// again after it, kept when the curves with chains get longer in total and no patch
  /// merges (capture.cpp, RetryFailed).
  bool retry_chains = true;
  /// Rounds of the fold repair (relaxing targets within their patch, then re-projecting).
  int repair_rounds = 16;
};

struct MatchStats {
  std::size_t boundary_nodes = 0;    ///< core boundary nodes (= buffer-layer outer nodes)
  std::size_t boundary_quads = 0;    ///< = buffer hexes
  std::size_t nodes_projected = 0;   ///< outer nodes placed on a surface patch (not CV/CL)
  std::size_t by_ray = 0;            ///< of those, by their normal ray
  std::size_t by_closest = 0;        ///< of those, by the closest point
  std::size_t unrestricted = 0;      ///< of those, onto the whole surface (patch unclear)
  std::size_t cv_total = 0;          ///< CV of the surface
  std::size_t cv_placed = 0;         ///< CV with a mesh node on them
  std::size_t curves = 0;            ///< feature curves of the surface
  std::size_t cl_chains = 0;         ///< curves whose whole chain was found
  std::size_t curve_nodes = 0;       ///< outer nodes placed on a curve (not counting CV)
  std::size_t three_on_quad = 0;     ///< outer quads with 3+ nodes on one curve
  std::size_t folds_before_repair = 0;  ///< buffer hexes with a corner Jacobian <= 0
  std::size_t unrepaired_folds = 0;     ///< of those, still folded after the repair
};

struct MatchResult {
  Status status = Status::kOk;
  std::string message;
  /// Core hexes first (same order, origin kCore, their level), then one buffer hex per core
  /// boundary quad (origin kBuffer, the level of the core hex under it, template 0 when the
  /// core has templates). Nodes: the core's
  /// nodes (same ids and positions), then one outer node per core boundary node, shared by
  /// every buffer hex at it: conforming, with no duplicate node.
  HexMesh mesh;
  /// Per node of `mesh` (see core/mesh/node_constraints.h): core nodes kFree; outer nodes
  /// kCorner (CV index), kCurve (curve index) or kSurface (SF id of the patch they lie on).
  mesh::NodeConstraints constraints;
  MatchStats stats;
  std::vector<Warning> warnings;  ///< codes: match_chain_failed, match_cv_unplaced, match_folds
};

/// Matches a core mesh's boundary to the surface. Works on any conforming core (uniform or
/// mixed-level): every size it uses is local (edge lengths around a node). The buffer hex
/// of boundary quad (a, b, c, d) (outward, as mesh::BoundaryQuads gives it) is
/// (a, b, c, d, a', b', c', d') in VTK order, so it is positive when a' lies outward of a.
/// `bvh` must be built from `s`; `f` from `s` too. kEmptyInput for an empty core;
/// kCancelled if progress returned false. Folds that the repair cannot undo do not fail the
/// stage: they are counted (stats.unrepaired_folds) and warned about.
MatchResult MatchBoundary(const HexMesh& core, const Surface& s, const features::Features& f,
                          const geometry::Bvh& bvh, const MatchOptions& o = {},
                          const FractionFn& progress = nullptr);

}  // namespace hex::match
