// Internal to core/match: the core's boundary as a quad graph, a node hash grid, and the
// steps MatchBoundary chains together (one .cpp each).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/features/features.h"
#include "core/geometry/bvh.h"
#include "core/match/match.h"
#include "core/types.h"

namespace hex::match::internal {

using geometry::Vec3;

/// The core's boundary surface. Boundary node ids are local (0 .. #B-1).
struct BoundaryGraph {
  std::vector<uint32_t> quads;       ///< 4 * #Q local node ids, outward
  std::vector<uint32_t> quad_level;  ///< #Q level of the core hex under the quad
  std::vector<uint32_t> node_of;     ///< #B mesh node id of each boundary node
  std::vector<Vec3> pos;             ///< #B core positions
  std::vector<uint32_t> adj_off, adj;  ///< CSR: boundary-edge neighbours, ascending
  std::vector<uint32_t> nq_off, nq;    ///< CSR: quads at each node, ascending
  std::vector<double> h;             ///< #B mean length of the boundary edges at the node
  std::vector<Vec3> normal;          ///< #B unit outward normal (smoothed)
  std::size_t NodeCount() const { return pos.size(); }
  std::size_t QuadCount() const { return quads.size() / 4; }
};

/** Builds the graph from a core mesh's boundary quads; normals smoothed `smoothing` times. */
BoundaryGraph BuildBoundaryGraph(const HexMesh& core, int smoothing);

/** The quad sharing edge (a, b) with quad q, or -1. */
int64_t QuadAcross(const BoundaryGraph& g, uint32_t q, uint32_t a, uint32_t b);

/// Points in a uniform hash grid, for radius queries.
struct PointGrid {
  double cell = 1;
  Vec3 origin{};
  std::vector<uint64_t> keys;    ///< sorted cell keys
  std::vector<uint32_t> starts;  ///< #keys + 1 into ids
  std::vector<uint32_t> ids;
};
PointGrid BuildPointGrid(const std::vector<Vec3>& pts, double cell);
/** Calls visit(id) for every point in a cell that overlaps the box [lo, hi]. */
template <class Visit>
void VisitBox(const PointGrid& g, const Vec3& lo, const Vec3& hi, Visit&& visit);

/// One patch-restricted index per SF (built on demand).
struct PatchIndex {
  const Surface* s = nullptr;
  const features::Features* f = nullptr;
  std::vector<std::unique_ptr<geometry::Bvh>> bvh;      ///< #SF, null until built
  std::vector<std::vector<uint32_t>> triangles;        ///< #SF: global triangle ids
};
PatchIndex MakePatchIndex(const Surface& s, const features::Features& f);
/** The patch's Bvh (local triangle ids index triangles[sf]); built the first time. */
const geometry::Bvh& PatchBvh(PatchIndex& p, uint32_t sf);

/// Where a boundary node goes.
struct Target {
  Vec3 point{};
  uint8_t kind = 0;   ///< mesh::NodeKind
  uint32_t id = 0;    ///< SF, curve or CV index
  int32_t triangle = -1;  ///< global triangle of point (-1 for curve points)
  bool by_ray = false;
};

/** Normal ray onto `bvh` if it passes the checks (MatchOptions::ray_reach), else the closest
 *  point. tri_map maps `bvh`'s triangle ids to ids of `s` (null: the same). */
Target ProjectNode(const geometry::Bvh& bvh, const Surface& s, const uint32_t* tri_map,
                   const Vec3& p, const Vec3& n, double h, const MatchOptions& o);

/// Feature capture result on the boundary graph.
struct Capture {
  std::vector<int32_t> corner_node;  ///< #CV boundary node or -1
  std::vector<uint8_t> kind;         ///< #B NodeKind decided by capture (kFree = not yet)
  std::vector<uint32_t> id;          ///< #B curve / CV id
  std::vector<Vec3> point;           ///< #B target of corner and curve nodes
  std::vector<uint64_t> chain_edges;  ///< sorted edge keys (EdgeKey) of every chain
  std::vector<uint32_t> chain_curve;  ///< curve of each chain edge
  std::size_t chains_ok = 0;
  std::vector<Warning> warnings;
};

/** Places CV on nodes and CL on chains (paper 2.4 with GAO-C's order). `prelim` gives each
 *  boundary node's unrestricted target on the surface (guides the search). */
Capture CaptureFeatures(const BoundaryGraph& g, const Surface& s, const features::Features& f,
                        const std::vector<Vec3>& prelim, const std::vector<int32_t>& vote,
                        const MatchOptions& o);

/** The SF each boundary quad's centroid target falls on (from the preliminary targets),
 *  or -1. */
std::vector<int32_t> QuadVotes(const BoundaryGraph& g, const std::vector<Vec3>& prelim,
                               const features::Features& f, const geometry::Bvh& bvh);

/** Quad components cut by the chain edges (sorted EdgeKeys), each labelled with the SF most
 *  of its quads vote for (label[q]; -1 when under half of them do). Returns the number of
 *  voting quads whose vote differs from their component's majority: quads that would be
 *  projected onto another SF than their own, where a missing chain merged two patches.
 *  `label` may be null. */
std::size_t LabelComponents(const BoundaryGraph& g, const std::vector<uint64_t>& chain_edges,
                            const std::vector<int32_t>& vote, std::vector<int32_t>* label);

/** Smallest corner Jacobian determinant of the buffer hex on quad q (core quad below,
 *  targets above). */
double MinCornerDet(const BoundaryGraph& g, const std::vector<Target>& t, std::size_t q);
/** Quads whose buffer hex has a corner determinant <= 0, ascending. */
std::vector<uint32_t> FoldedQuads(const BoundaryGraph& g, const std::vector<Target>& t);
/** Up to `rounds` rounds of local target moves within each node's patch or curve
 *  (repair.cpp); returns the quads still folded. */
std::vector<uint32_t> RepairFolds(const BoundaryGraph& g, const Surface& s, const features::Features& f,
                                  PatchIndex& patches, int rounds, std::vector<Target>& t);

inline uint64_t EdgeKey(uint32_t a, uint32_t b) {
  return a < b ? (uint64_t(a) << 32 | b) : (uint64_t(b) << 32 | a);
}

inline int64_t CellCoord(double x, double o, double cell) {
  return static_cast<int64_t>(std::floor((x - o) / cell));
}
inline uint64_t CellKey(int64_t i, int64_t j, int64_t k) {
  const uint64_t m = (1u << 21) - 1;
  return (uint64_t(i + (1 << 20)) & m) << 42 | (uint64_t(j + (1 << 20)) & m) << 21 |
         (uint64_t(k + (1 << 20)) & m);
}

template <class Visit>
void VisitBox(const PointGrid& g, const Vec3& lo, const Vec3& hi, Visit&& visit) {
  int64_t a[3], b[3];
  for (int d = 0; d < 3; ++d) {
    a[d] = CellCoord(lo[d], g.origin[d], g.cell);
    b[d] = CellCoord(hi[d], g.origin[d], g.cell);
  }
  // The keys of one (i, j) column are contiguous and ascend with k: one binary search per
  // column, then a scan (the same cells in the same order as a search per cell).
  for (int64_t i = a[0]; i <= b[0]; ++i)
    for (int64_t j = a[1]; j <= b[1]; ++j) {
      const uint64_t last = CellKey(i, j, b[2]);
      auto it = std::lower_bound(g.keys.begin(), g.keys.end(), CellKey(i, j, a[2]));
      for (; it != g.keys.end() && *it <= last; ++it) {
        const std::size_t c = static_cast<std::size_t>(it - g.keys.begin());
        for (uint32_t e = g.starts[c]; e < g.starts[c + 1]; ++e) visit(g.ids[e]);
      }
    }
}

}  // namespace hex::match::internal
