// Bounding volume hierarchy over a Surface's triangles: the one spatial index
// every stage after reading uses (closest point, rays, segments, boxes,
// inside/outside).
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/types.h"

namespace hex::geometry {

using Vec3 = std::array<double, 3>;

namespace internal {
/// Traversal node (32 bytes). Boxes are float, rounded outward, so they contain
/// the double-precision triangles. Siblings are stored side by side: an inner
/// node's children are nodes first and first + 1.
struct BvhNode {
  float lo[3] = {0, 0, 0};
  float hi[3] = {0, 0, 0};
  /// Leaf: first leaf-order entry; inner: left child index.
  uint32_t first = 0;
  uint32_t count = 0;  ///< leaf: number of triangles (1..4); inner: 0
};
/// Node of the 4-wide tree that closest-point queries walk, collapsed from the
/// binary tree (two binary levels per node; 128 bytes): the four children's
/// float boxes side by side per axis.
struct alignas(64) BvhWideNode {
  float lo[3][4] = {};  ///< [axis][slot]
  float hi[3][4] = {};
  /// Per slot: a wide node index; kLeaf | (count - 1) << kCountShift | first
  /// leaf-order entry; or kEmpty.
  uint32_t child[4] = {kEmpty, kEmpty, kEmpty, kEmpty};
  static constexpr uint32_t kLeaf = 0x80000000u;
  static constexpr uint32_t kEmpty = 0xffffffffu;
  static constexpr int kCountShift = 29;
  static constexpr uint32_t kFirstMask = (1u << kCountShift) - 1;
};
/// Far-field data of a node for the winding number (same index as the node), 64
/// bytes.
struct BvhWinding {
  /// Area-weighted centroid of the triangles below.
  float center[3] = {0, 0, 0};
  /// Sum of area-weighted normals (0.5 * cross products).
  float dipole[3] = {0, 0, 0};
  float far2 = 0;  ///< (beta * radius)^2: beyond it the expansion is used
  /// Second-order moment, row-major: sum over triangles of N_i * (centroid -
  /// center)_j, N = 0.5 * cross product (Barill et al. 2018, order-2 term).
  float moment[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
};
}  // namespace internal

struct ClosestHit {
  int32_t triangle = -1;  ///< -1 when nothing within max_distance
  Vec3 point{};           ///< closest point on the surface
  /// Weights of the triangle's vertices 0, 1, 2: point = sum bary[k] * v_k.
  Vec3 bary{};
  double distance2 = std::numeric_limits<double>::infinity();
};

struct RayHit {
  int32_t triangle = -1;  ///< -1 for a miss
  /// Hit point = origin + t * dir.
  double t = std::numeric_limits<double>::infinity();
  Vec3 bary{};  ///< weights of the triangle's vertices 0, 1, 2
};

class ClosestQuery;

/// Built once from a Surface (copies what it needs, so the Surface may go
/// away). All queries are const and thread-compatible. Binned-SAH tree, at most
/// 4 triangles per leaf, plus a 4-wide copy of its inner levels for closest
/// points; the tree depends only on the input (same on native and
/// WebAssembly builds). Triangles with an out-of-range vertex index or a
/// non-finite corner are left out of the index (never reported). Triangle ids
/// in results are indices into surface.triangles.
class Bvh {
 public:
  Bvh() = default;
  explicit Bvh(const Surface& surface);

  std::size_t TriangleCount() const { return triangle_count_; }
  Box3 Bounds() const;

  /// Closest point on the surface to p, searching within sqrt(max_distance2) (a
  /// triangle at exactly that distance counts). Exact point-triangle distance;
  /// ties go to the lowest triangle id. triangle = -1 when nothing is that
  /// close. Walks the 4-wide tree (float box distances against a bound padded
  /// for the rounding of p to float, so no candidate is ever skipped); the
  /// answer is the same as the binary tree's, bit for bit.
  ClosestHit Closest(
      const Vec3& p,
      double max_distance2 = std::numeric_limits<double>::infinity()) const;

  /// Closest() for many points at once: out[i] = Closest(points[i],
  /// max_distance2), identical in every field. The points are visited in the
  /// order of a Morton curve over the bounding box (a radix sort of 30-bit
  /// codes, in chunks of 2^20 points), so that consecutive searches share
  /// cached nodes, and each point and output slot is prefetched a few queries
  /// ahead. For points in no particular order this is about 3x faster than a
  /// loop over Closest on 1M triangles (tools/bench_bvh). Scratch: 16 bytes per
  /// point of a chunk. out must hold n hits.
  void ClosestMany(
      const Vec3* points, std::size_t n, ClosestHit* out,
      double max_distance2 = std::numeric_limits<double>::infinity()) const;

  /// First hit of the ray origin + t*dir with t in (t_min, t_max]; dir need not
  /// be unit. Watertight test (Woop et al. 2013): both orientations hit; a ray
  /// through a shared edge or vertex never slips between triangles. Equal t:
  /// the lowest triangle id.
  RayHit FirstHit(const Vec3& origin, const Vec3& dir, double t_min = 0,
                  double t_max = std::numeric_limits<double>::infinity()) const;

  /// First hit in each direction along the line: {hit with t > 0, hit with t <
  /// 0 (t < 0)}.
  std::array<RayHit, 2> FirstHitBothWays(const Vec3& origin,
                                         const Vec3& dir) const;

  /// All triangles crossed by segment [a, b], sorted by t in [0, 1] (then by
  /// triangle id). A crossing through an edge or vertex shared by k triangles
  /// is reported k times (once per triangle, with nearly equal t); callers
  /// counting crossings must merge those.
  std::vector<RayHit> SegmentHits(const Vec3& a, const Vec3& b) const;

  /// Triangles overlapping the closed box (exact separating-axis test),
  /// ascending ids.
  std::vector<uint32_t> BoxTriangles(const Box3& box) const;
  /// True when any triangle overlaps the box (same test, stops at the first).
  bool BoxOverlapsAny(const Box3& box) const;

  /// Generalised winding number of the surface at p (Jacobson et al. 2013),
  /// evaluated hierarchically (Barill et al. 2018): clusters whose centre is
  /// farther than beta = 2 radii by their expansion to second order (dipole +
  /// moment), near triangles exactly (Van Oosterom-Strackee solid angles). ~1
  /// inside a closed outward shell, ~0 outside, ~0.5 on it; k inside k
  /// nested/overlapping shells. Accuracy: the truncated expansion at beta = 2
  /// has errors of about 1e-2 (mean ~0.01, max ~0.06 measured on spheres and
  /// tori), enough for inside/outside; use WindingNumberWithBeta for more.
  double WindingNumber(const Vec3& p) const;

  /// Same with a chosen acceptance ratio beta (>= 1.5; smaller values are
  /// raised to 1.5). The error falls roughly like 1/beta^2 and the cost grows
  /// like beta^2 (beta = 16: errors below 1e-3 on the test shapes); a huge beta
  /// gives the exact sum.
  double WindingNumberWithBeta(const Vec3& p, double beta) const;

  /// Robust inside test: winding number >= 0.5. When the fast value is within
  /// 0.25 of 0.5 (only near holes, open parts or the surface itself) it is
  /// recomputed with beta = 16. Correct for points off a closed surface by more
  /// than ~1e-6 of the diagonal, for small holes, and for overlapping shells
  /// (union).
  bool Inside(const Vec3& p) const;

 private:
  friend class ClosestQuery;
  /// Search state of a closest-point query.
  struct ClosestState {
    ClosestHit best;
    double best_d2 = 0;  ///< current bound: best.distance2 or max_distance2
    uint32_t leaf = 0;   ///< leaf node holding best.triangle
  };
  /// Tests the triangles of leaf node `leaf` against the state.
  void ClosestInLeaf(uint32_t leaf, const Vec3& p, ClosestState& st) const;
  /// Tests leaf-order entries [first, first + count); true when the best
  /// changed (st.leaf is left alone).
  bool ClosestInEntries(uint32_t first, uint32_t count, const Vec3& p,
                        ClosestState& st) const;
  /// The closest-point search over wide_ (same result as ClosestInSubtree(0)
  /// except st.leaf); p finite and within the float range.
  void ClosestWide(const Vec3& p, ClosestState& st) const;
  /// Depth-first, nearer child first search of the subtree at `root`, whose own
  /// box the caller has tested.
  void ClosestInSubtree(uint32_t root, const Vec3& p, ClosestState& st) const;
  double ExactLeafWinding(const internal::BvhNode& node, const Vec3& p) const;
  /// Winding number with the far-field radius scaled by sqrt(far_scale2).
  double Winding(const Vec3& p, double far_scale2) const;
  bool TriangleHitsBox(uint32_t entry, const Box3& box) const;
  /// Calls stop(leaf-order index) for each triangle overlapping `box`, in
  /// traversal order, until it returns true; returns whether it did.
  template <class Stop>
  bool VisitBoxTriangles(const Box3& box, Stop&& stop) const;

  std::size_t triangle_count_ = 0;
  Box3 bounds_;  ///< exact bounds of the indexed triangles
  /// Storage of large arrays: cache-line aligned and, on Linux, backed by
  /// transparent huge pages where available (fewer TLB misses in random
  /// queries and fewer page faults while building). Results do not depend on
  /// it.
  static void* AllocateArray(std::size_t bytes);
  static void FreeArray(void* p, std::size_t bytes);
  template <class T>
  struct ArrayAllocator {
    using value_type = T;
    ArrayAllocator() = default;
    template <class U>
    ArrayAllocator(const ArrayAllocator<U>&) {}
    T* allocate(std::size_t n) {
      return static_cast<T*>(AllocateArray(n * sizeof(T)));
    }
    void deallocate(T* p, std::size_t n) { FreeArray(p, n * sizeof(T)); }
    bool operator==(const ArrayAllocator&) const { return true; }
    bool operator!=(const ArrayAllocator&) const { return false; }
  };
  template <class T>
  using Array = std::vector<T, ArrayAllocator<T>>;

  /// Corners of the indexed triangles, renumbered in first-use leaf order.
  Array<double> positions_;
  /// Per leaf-order entry: 3 vertex ids (into positions_), original triangle
  /// id.
  Array<uint32_t> tri_;
  Array<internal::BvhNode> nodes_;
  /// The 4-wide closest-point tree (empty when the model is too large for it:
  /// then Closest walks nodes_).
  Array<internal::BvhWideNode> wide_;
  /// Parent of each node (0 for the root and the unused slot 1).
  Array<uint32_t> parent_;
  Array<internal::BvhWinding> winding_;
};

/// Closest-point queries issued in a spatially coherent order (a grid sweep,
/// Morton-sorted points). The cursor keeps an anchor: a small subtree (four
/// levels above the leaf of an earlier answer), the sibling subtrees on its
/// path to the root, and their box distances from the point that set the
/// anchor. A query searches the anchor subtree, then walks up the path; a
/// sibling is skipped without touching it when the triangle inequality (stored
/// distance minus the move since then) already puts it beyond the current
/// bound, otherwise its box is tested and its subtree searched as in
/// Bvh::Closest. Those siblings cover every other triangle, so every result is
/// identical to Bvh::Closest(p, max_distance2) (same triangle, point, bary and
/// distance2; ties to the lowest id); only the speed depends on the order. A
/// point far from the anchor is searched from the root instead. Measured
/// (tools/bench_bvh, points within 0.1% of the diagonal, Morton order): ~25%
/// faster than Bvh::Closest (which walks the 4-wide tree) on a 20k-triangle
/// torus, ~30% slower on 1M triangles; slower for scattered points. Holds a
/// pointer to the Bvh, which must outlive it; one cursor per thread (the Bvh
/// itself stays const and shareable).
class ClosestQuery {
 public:
  explicit ClosestQuery(const Bvh& bvh) : bvh_(&bvh) {}

  /// Same contract as Bvh::Closest.
  ClosestHit Closest(
      const Vec3& p,
      double max_distance2 = std::numeric_limits<double>::infinity());

  /// Forgets the anchor (the next query descends from the root).
  void Reset() { anchor_ = pending_ = kNoLeaf; }

 private:
  static constexpr uint32_t kNoLeaf = 0xffffffffu;
  static constexpr int kMaxPath = 128;  ///< > the deepest leaf of any Bvh
  /// Anchors at the subtree a few levels above `leaf`. refresh: measure every
  /// path distance again from p; otherwise keep the anchor if unchanged, or
  /// keep the shared upper part of the path and its distances from ref_.
  void Anchor(uint32_t leaf, const Vec3& p, bool refresh);
  /// Makes `anchor` the anchor; fills path levels [0, count) from it upwards
  /// with distances from ref_ (count 0: the whole path).
  void SetAnchor(uint32_t anchor, int count);
  ClosestHit FromRoot(const Vec3& p, double max_distance2);

  const Bvh* bvh_;
  uint32_t anchor_ = kNoLeaf;  ///< anchor node (kNoLeaf: none yet)
  /// Leaf of the last root search, anchored if the next point is within
  /// pending_far2_ of pending_ref_.
  uint32_t pending_ = kNoLeaf;
  Vec3 pending_ref_{};
  double pending_far2_ = 0;
  Vec3 ref_{};       ///< the point the distances below are from
  double far2_ = 0;  ///< beyond this squared move from ref_, start at the root
  double refresh2_ = 0;  ///< beyond this one, re-measure the path from p
  int levels_ = 0;
  uint32_t path_[kMaxPath] = {};  ///< anchor upwards to a child of the root
  double clear2_[kMaxPath] = {};  ///< BoxDistance2(sibling of path_[k], ref_)
};

}  // namespace hex::geometry
