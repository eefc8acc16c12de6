// Single-triangle geometric kernels behind Bvh, in double precision. Exposed so
// the unit tests (and stages needing one triangle at a time) use exactly the
// arithmetic the hierarchy uses.
//
// References (formulas only):
//  - closest point: C. Ericson, Real-Time Collision Detection (2005),
//  sec. 5.1.5;
//  - ray/triangle: S. Woop, C. Benthin, I. Wald, "Watertight Ray/Triangle
//  Intersection",
//    JCGT 2(1), 2013;
//  - box/triangle: T. Akenine-Moeller, "Fast 3D Triangle-Box Overlap Testing",
//  JGT 2001;
//  - solid angle: A. Van Oosterom, J. Strackee, "The Solid Angle of a Plane
//  Triangle",
//    IEEE TBME 30(2), 1983.
#pragma once

#include <algorithm>
#include <cmath>
#include <utility>

#include "core/geometry/bvh.h"
#include "core/geometry/vec3.h"

namespace hex::geometry::internal {

using geometry::Cross;
using geometry::Dot;
using geometry::Sub;

inline Vec3 Add(const Vec3& a, const Vec3& b) {
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
inline Vec3 Scale(const Vec3& a, double s) {
  return {a[0] * s, a[1] * s, a[2] * s};
}
inline double Norm2(const Vec3& a) { return Dot(a, a); }
inline double Norm(const Vec3& a) { return std::sqrt(Dot(a, a)); }

/// Closest point of a triangle with its barycentric weights: point = b0*a +
/// b1*b + b2*c.
struct TrianglePoint {
  Vec3 point{};
  Vec3 bary{};
};

/// Closest point to p on segment [a, b]; bary = {weight of a, weight of b, 0}.
inline TrianglePoint ClosestPointOnSegment(const Vec3& p, const Vec3& a,
                                           const Vec3& b) {
  const Vec3 ab = Sub(b, a);
  const double len2 = Norm2(ab);
  double t = len2 > 0 ? Dot(Sub(p, a), ab) / len2 : 0.0;
  t = std::min(1.0, std::max(0.0, t));
  return {Add(a, Scale(ab, t)), {1 - t, t, 0}};
}

/// Fallback for zero-area (collinear) triangles: the best of the three edges.
inline TrianglePoint ClosestPointOnDegenerate(const Vec3& p, const Vec3& a,
                                              const Vec3& b, const Vec3& c) {
  TrianglePoint best = ClosestPointOnSegment(p, a, b);
  double best_d2 = Norm2(Sub(p, best.point));
  TrianglePoint e = ClosestPointOnSegment(p, b, c);
  double d2 = Norm2(Sub(p, e.point));
  if (d2 < best_d2) {
    best = {e.point, {0, e.bary[0], e.bary[1]}};
    best_d2 = d2;
  }
  e = ClosestPointOnSegment(p, c, a);
  d2 = Norm2(Sub(p, e.point));
  if (d2 < best_d2) best = {e.point, {e.bary[1], 0, e.bary[0]}};
  return best;
}

/// Exact closest point to p on triangle (a, b, c) by Voronoi regions
/// (Ericson 5.1.5). Zero-area triangles fall back to their edges.
inline TrianglePoint ClosestPointOnTriangle(const Vec3& p, const Vec3& a,
                                            const Vec3& b, const Vec3& c) {
  const Vec3 ab = Sub(b, a), ac = Sub(c, a), ap = Sub(p, a);
  const double d1 = Dot(ab, ap), d2 = Dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return {a, {1, 0, 0}};
  const Vec3 bp = Sub(p, b);
  const double d3 = Dot(ab, bp), d4 = Dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return {b, {0, 1, 0}};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 - d3 > 0) {
    const double v = d1 / (d1 - d3);
    return {Add(a, Scale(ab, v)), {1 - v, v, 0}};
  }
  const Vec3 cp = Sub(p, c);
  const double d5 = Dot(ab, cp), d6 = Dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return {c, {0, 0, 1}};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 - d6 > 0) {
    const double w = d2 / (d2 - d6);
    return {Add(a, Scale(ac, w)), {1 - w, 0, w}};
  }
  const double va = d3 * d6 - d5 * d4;
  const double e1 = d4 - d3, e2 = d5 - d6;
  if (va <= 0 && e1 >= 0 && e2 >= 0 && e1 + e2 > 0) {
    const double w = e1 / (e1 + e2);
    return {Add(b, Scale(Sub(c, b), w)), {0, 1 - w, w}};
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) return ClosestPointOnDegenerate(p, a, b, c);
  const double v = vb / sum, w = vc / sum;
  return {Add(a, Add(Scale(ab, v), Scale(ac, w))), {1 - v - w, v, w}};
}

/// Per-ray constants of the watertight test: the axis permutation (kz =
/// dominant axis of dir, kx/ky swapped to keep the winding) and the shear that
/// maps dir onto +z.
struct RayShear {
  Vec3 origin{};
  int kx = 0, ky = 1, kz = 2;
  double sx = 0, sy = 0, sz = 0;
  bool valid = false;  ///< false for a zero or non-finite direction
};

/// Precomputes the shear of the ray origin + t*dir.
inline RayShear MakeRayShear(const Vec3& origin, const Vec3& dir) {
  RayShear r;
  r.origin = origin;
  const double ax = std::fabs(dir[0]), ay = std::fabs(dir[1]),
               az = std::fabs(dir[2]);
  r.kz = ax >= ay ? (ax >= az ? 0 : 2) : (ay >= az ? 1 : 2);
  r.kx = (r.kz + 1) % 3;
  r.ky = (r.kx + 1) % 3;
  if (dir[r.kz] < 0) std::swap(r.kx, r.ky);
  const double dz = dir[r.kz];
  r.valid = dz != 0 && std::isfinite(dz) && std::isfinite(dir[r.kx]) &&
            std::isfinite(dir[r.ky]);
  if (!r.valid) return r;
  r.sx = dir[r.kx] / dz;
  r.sy = dir[r.ky] / dz;
  r.sz = 1.0 / dz;
  return r;
}

/// Watertight ray/triangle test (Woop et al. 2013) in double precision. Both
/// orientations hit; an edge or vertex shared by several triangles is hit in
/// each of them (never in none). On a hit with t in [t_lo, t_hi] sets t and
/// bary (weights of a, b, c).
inline bool RayTriangle(const RayShear& r, const Vec3& a, const Vec3& b,
                        const Vec3& c, double t_lo, double t_hi, double& t,
                        Vec3& bary) {
  const Vec3 pa = Sub(a, r.origin), pb = Sub(b, r.origin),
             pc = Sub(c, r.origin);
  const double ax = pa[r.kx] - r.sx * pa[r.kz], ay = pa[r.ky] - r.sy * pa[r.kz];
  const double bx = pb[r.kx] - r.sx * pb[r.kz], by = pb[r.ky] - r.sy * pb[r.kz];
  const double cx = pc[r.kx] - r.sx * pc[r.kz], cy = pc[r.ky] - r.sy * pc[r.kz];
  const double u = cx * by - cy * bx;
  const double v = ax * cy - ay * cx;
  const double w = bx * ay - by * ax;
  if ((u < 0 || v < 0 || w < 0) && (u > 0 || v > 0 || w > 0)) return false;
  const double det = u + v + w;
  if (det == 0) return false;
  const double tt =
      (u * (r.sz * pa[r.kz]) + v * (r.sz * pb[r.kz]) + w * (r.sz * pc[r.kz])) /
      det;
  if (!(tt >= t_lo && tt <= t_hi)) return false;
  t = tt;
  bary = {u / det, v / det, w / det};
  return true;
}

/// Closed-interval overlap of [lo, hi] with the projections p0..p2 on one axis,
/// after centring: separated when min(p) > rad or max(p) < -rad.
inline bool AxisSeparates(double p0, double p1, double p2, double rad) {
  const double mn = std::min(p0, std::min(p1, p2));
  const double mx = std::max(p0, std::max(p1, p2));
  return mn > rad || mx < -rad;
}

/// Exact separating-axis test of triangle (a, b, c) against the closed box [lo,
/// hi] (Akenine-Moeller 2001): touching counts as overlapping.
inline bool TriangleOverlapsBox(const Vec3& a, const Vec3& b, const Vec3& c,
                                const Vec3& lo, const Vec3& hi) {
  for (int k = 0; k < 3; ++k) {
    if (std::min(a[k], std::min(b[k], c[k])) > hi[k]) return false;
    if (std::max(a[k], std::max(b[k], c[k])) < lo[k]) return false;
  }
  const Vec3 center = Scale(Add(lo, hi), 0.5);
  const Vec3 half = Scale(Sub(hi, lo), 0.5);
  const Vec3 v[3] = {Sub(a, center), Sub(b, center), Sub(c, center)};
  const Vec3 e[3] = {Sub(v[1], v[0]), Sub(v[2], v[1]), Sub(v[0], v[2])};
  for (int i = 0; i < 3; ++i) {  // box axis i
    const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
    for (int j = 0; j < 3; ++j) {                    // axis = unit_i x e_j
      const double ax1 = -e[j][i2], ax2 = e[j][i1];  // components on i1, i2
      const double p0 = ax1 * v[0][i1] + ax2 * v[0][i2];
      const double p1 = ax1 * v[1][i1] + ax2 * v[1][i2];
      const double p2 = ax1 * v[2][i1] + ax2 * v[2][i2];
      const double rad = half[i1] * std::fabs(ax1) + half[i2] * std::fabs(ax2);
      if (AxisSeparates(p0, p1, p2, rad)) return false;
    }
  }
  const Vec3 n = Cross(e[0], e[1]);
  const double rad = half[0] * std::fabs(n[0]) + half[1] * std::fabs(n[1]) +
                     half[2] * std::fabs(n[2]);
  return std::fabs(Dot(n, v[0])) <= rad;
}

/// Signed solid angle (steradians) of triangle (a, b, c) seen from p (Van
/// Oosterom & Strackee): positive when p is on the side opposite to the normal
/// (b-a) x (c-a), i.e. inside an outward-oriented closed surface. In [-2*pi,
/// 2*pi].
inline double SolidAngle(const Vec3& p, const Vec3& a, const Vec3& b,
                         const Vec3& c) {
  const Vec3 pa = Sub(a, p), pb = Sub(b, p), pc = Sub(c, p);
  const double la = Norm(pa), lb = Norm(pb), lc = Norm(pc);
  const double num = Dot(pa, Cross(pb, pc));
  const double den =
      la * lb * lc + Dot(pa, pb) * lc + Dot(pa, pc) * lb + Dot(pb, pc) * la;
  return 2.0 * std::atan2(num, den);
}

}  // namespace hex::geometry::internal
