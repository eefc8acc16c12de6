// Bounding volume hierarchy over a Surface's triangles: the one spatial index every stage
// after reading uses (closest point, rays, segments, boxes, inside/outside).
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/types.h"

namespace hex::geometry {

using Vec3 = std::array<double, 3>;

struct ClosestHit {
  int32_t triangle = -1;     ///< -1 when nothing within max_distance
  Vec3 point{};              ///< closest point on the surface
  Vec3 bary{};               ///< barycentric coordinates of `point` in `triangle`
  double distance2 = std::numeric_limits<double>::infinity();
};

struct RayHit {
  int32_t triangle = -1;     ///< -1 for a miss
  double t = std::numeric_limits<double>::infinity();  ///< hit = origin + t * dir
  Vec3 bary{};
};

/// Built once from a Surface (copies what it needs, so the Surface may go away).
/// All queries are const and thread-compatible.
class Bvh {
 public:
  Bvh() = default;
  explicit Bvh(const Surface& surface);

  std::size_t TriangleCount() const { return triangles_.size() / 3; }
  Box3 Bounds() const;

  /// Closest point on the surface to p, searching within sqrt(max_distance2).
  ClosestHit Closest(const Vec3& p,
                     double max_distance2 = std::numeric_limits<double>::infinity()) const;

  /// First hit of the ray origin + t*dir with t in (t_min, t_max]; dir need not be unit.
  RayHit FirstHit(const Vec3& origin, const Vec3& dir, double t_min = 0,
                  double t_max = std::numeric_limits<double>::infinity()) const;

  /// First hit in each direction along the line: {hit with t > 0, hit with t < 0 (t < 0)}.
  std::array<RayHit, 2> FirstHitBothWays(const Vec3& origin, const Vec3& dir) const;

  /// All triangles crossed by segment [a, b], sorted by t in [0, 1].
  std::vector<RayHit> SegmentHits(const Vec3& a, const Vec3& b) const;

  /// Triangles overlapping the closed box (exact separating-axis test), ascending ids.
  std::vector<uint32_t> BoxTriangles(const Box3& box) const;
  /// True when any triangle overlaps the box (same test, stops at the first).
  bool BoxOverlapsAny(const Box3& box) const;

  /// Generalised winding number of the surface at p (Jacobson et al. 2013), evaluated
  /// hierarchically (Barill et al. 2018: far clusters by their dipole expansion, near
  /// triangles exactly). ~1 inside a closed outward shell, ~0 outside, ~0.5 on it.
  double WindingNumber(const Vec3& p) const;

  /// Robust inside test: WindingNumber(p) >= 0.5. Correct for points off the surface by
  /// more than ~1e-6 of the diagonal, for small holes, and for overlapping shells (union).
  bool Inside(const Vec3& p) const { return WindingNumber(p) >= 0.5; }

 private:
  struct Node {
    Box3 box;
    uint32_t first = 0;   ///< leaf: first index into order_; inner: left child
    uint32_t count = 0;   ///< leaf: number of triangles; inner: 0
    uint32_t right = 0;   ///< inner: right child
    Vec3 dipole_center{}; ///< area-weighted centroid of the triangles below
    Vec3 dipole{};        ///< sum of area-weighted normals (0.5 * cross products)
    double radius = 0;    ///< max distance from dipole_center to a triangle corner
  };
  std::vector<double> positions_;
  std::vector<uint32_t> triangles_;
  std::vector<uint32_t> order_;  ///< triangle ids in leaf order
  std::vector<Node> nodes_;
};

}  // namespace hex::geometry
