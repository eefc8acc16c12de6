#include "core/smooth/projection.h"

#include <algorithm>
#include <cmath>

#include "core/geometry/vec3.h"

namespace hex::smooth {

using geometry::Cross;
using geometry::Dot;
using geometry::Length;
using geometry::Sub;

namespace {

/** Unit normal of triangle t of s (zero for a degenerate one). */
Vec3 TriangleNormal(const Surface& s, uint32_t t) {
  const Vec3 a = geometry::Point(s, s.triangles[3 * t]);
  const Vec3 b = geometry::Point(s, s.triangles[3 * t + 1]);
  const Vec3 c = geometry::Point(s, s.triangles[3 * t + 2]);
  Vec3 n = Cross(Sub(b, a), Sub(c, a));
  const double len = Length(n);
  if (len > 0) n = {n[0] / len, n[1] / len, n[2] / len};
  return n;
}

/** Closest point of segment [a, b] to p as a parameter in [0, 1]. */
double SegmentParam(const Vec3& a, const Vec3& b, const Vec3& p) {
  const Vec3 d = Sub(b, a);
  const double dd = Dot(d, d);
  if (!(dd > 0)) return 0;
  return std::clamp(Dot(Sub(p, a), d) / dd, 0.0, 1.0);
}

/** Index of CL edge {a, b} in f.edges (sorted pairs), or the edge count when absent. */
std::size_t FindEdge(const features::Features& f, uint32_t a, uint32_t b) {
  const uint32_t lo = std::min(a, b), hi = std::max(a, b);
  std::size_t l = 0, r = f.FeatureEdgeCount();
  while (l < r) {
    const std::size_t m = (l + r) / 2;
    const uint32_t ma = f.edges[2 * m], mb = f.edges[2 * m + 1];
    if (ma < lo || (ma == lo && mb < hi)) l = m + 1; else r = m;
  }
  if (l < f.FeatureEdgeCount() && f.edges[2 * l] == lo && f.edges[2 * l + 1] == hi) return l;
  return f.FeatureEdgeCount();
}

}  // namespace

/** The triangles of one SF patch as their own surface, its Bvh and normals. */
struct Projector::Patch {
  Surface surface;
  std::unique_ptr<geometry::Bvh> bvh;
  std::vector<Vec3> normals;  ///< per patch triangle
  bool whole = false;         ///< the patch is the whole surface: use the global Bvh
};

Projector::Projector(const Surface& s, const features::Features& f, const geometry::Bvh& bvh)
    : s_(s), f_(f), bvh_(bvh) {
  patches_.resize(f.surfaces);
  BuildEdgeNormals();
}

Projector::~Projector() = default;

void Projector::BuildEdgeNormals() {
  const std::size_t ne = f_.FeatureEdgeCount();
  std::vector<int64_t> tri(2 * ne, -1);
  std::vector<uint8_t> uses(ne, 0);
  for (uint32_t t = 0; t < s_.TriangleCount(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = s_.triangles[3 * t + k], b = s_.triangles[3 * t + (k + 1) % 3];
      const std::size_t l = FindEdge(f_, a, b);
      if (l == ne) continue;
      if (uses[l] < 2) tri[2 * l + uses[l]] = t;
      if (uses[l] < 3) ++uses[l];
    }
  }
  edge_dot_.assign(ne, 2.0);
  edge_cross_.assign(ne, 0.0);
  for (std::size_t e = 0; e < ne; ++e) {
    if (uses[e] != 2) continue;
    const Vec3 n1 = TriangleNormal(s_, static_cast<uint32_t>(tri[2 * e]));
    const Vec3 n2 = TriangleNormal(s_, static_cast<uint32_t>(tri[2 * e + 1]));
    edge_dot_[e] = Dot(n1, n2);
    edge_cross_[e] = Length(Cross(n1, n2));
  }
}

bool Projector::OnPatch(uint32_t patch, const Vec3& p, Vec3* out, Vec3* normal) {
  if (patch >= patches_.size()) return false;
  // The unrestricted closest point is the patch's own when it lands on the patch.
  geometry::ClosestHit g = bvh_.Closest(p);
  if (g.triangle >= 0 && f_.surface_id[g.triangle] == patch) {
    *out = g.point;
    *normal = TriangleNormal(s_, static_cast<uint32_t>(g.triangle));
    return true;
  }
  std::unique_ptr<Patch>& pp = patches_[patch];
  if (!pp) {
    pp = std::make_unique<Patch>();
    std::vector<uint32_t> remap(s_.VertexCount(), UINT32_MAX);
    for (uint32_t t = 0; t < s_.TriangleCount(); ++t) {
      if (f_.surface_id[t] != patch) continue;
      for (int k = 0; k < 3; ++k) {
        const uint32_t v = s_.triangles[3 * t + k];
        if (remap[v] == UINT32_MAX) {
          remap[v] = static_cast<uint32_t>(pp->surface.VertexCount());
          for (int a = 0; a < 3; ++a) pp->surface.positions.push_back(s_.positions[3 * v + a]);
        }
        pp->surface.triangles.push_back(remap[v]);
      }
      pp->normals.push_back(TriangleNormal(s_, t));
    }
    pp->bvh = std::make_unique<geometry::Bvh>(pp->surface);
  }
  if (pp->normals.empty()) return false;
  geometry::ClosestHit h = pp->bvh->Closest(p);
  if (h.triangle < 0) return false;
  *out = h.point;
  *normal = pp->normals[h.triangle];
  return true;
}

bool Projector::OnSurface(const Vec3& p, Vec3* out, Vec3* normal) const {
  geometry::ClosestHit g = bvh_.Closest(p);
  if (g.triangle < 0) return false;
  *out = g.point;
  *normal = TriangleNormal(s_, static_cast<uint32_t>(g.triangle));
  return true;
}

uint32_t Projector::PatchAt(const Vec3& p) const {
  geometry::ClosestHit g = bvh_.Closest(p);
  return g.triangle < 0 ? 0 : f_.surface_id[g.triangle];
}

uint32_t Projector::Segments(uint32_t c) const {
  if (c + 1 >= f_.curve_offsets.size()) return 0;
  return f_.curve_offsets[c + 1] - f_.curve_offsets[c] - 1;
}

Vec3 Projector::Vertex(uint32_t c, uint32_t k) const {
  return geometry::Point(s_, f_.curve_vertices[f_.curve_offsets[c] + k]);
}

CurvePos Projector::Locate(uint32_t c, const Vec3& p) const {
  CurvePos best;
  double best_d2 = INFINITY;
  for (uint32_t k = 0; k < Segments(c); ++k) {
    const Vec3 a = Vertex(c, k), b = Vertex(c, k + 1);
    const double u = SegmentParam(a, b, p);
    const Vec3 d = Sub(p, Point(c, {k, u}));
    const double d2 = Dot(d, d);
    if (d2 < best_d2) {
      best_d2 = d2;
      best = {k, u};
    }
  }
  return best;
}

Vec3 Projector::Point(uint32_t c, CurvePos cp) const {
  const Vec3 a = Vertex(c, cp.seg), b = Vertex(c, cp.seg + 1);
  if (cp.u == 0) return a;
  if (cp.u == 1) return b;
  return {a[0] + cp.u * (b[0] - a[0]), a[1] + cp.u * (b[1] - a[1]), a[2] + cp.u * (b[2] - a[2])};
}

Vec3 Projector::Tangent(uint32_t c, CurvePos cp) const {
  Vec3 d = Sub(Vertex(c, cp.seg + 1), Vertex(c, cp.seg));
  const double len = Length(d);
  if (len > 0) d = {d[0] / len, d[1] / len, d[2] / len};
  return d;
}

CurvePos Projector::Walk(uint32_t c, CurvePos cp, double s) const {
  const uint32_t n = Segments(c);
  const bool closed = c < f_.curve_closed.size() && f_.curve_closed[c];
  // At most one lap: a longer walk on a closed curve is a step far beyond any element.
  for (uint32_t guard = 0; guard <= n + 1; ++guard) {
    const double len = Length(Sub(Vertex(c, cp.seg + 1), Vertex(c, cp.seg)));
    const double here = cp.u * len;
    if (s >= 0 && here + s <= len) return {cp.seg, len > 0 ? (here + s) / len : 0};
    if (s < 0 && here + s >= 0) return {cp.seg, len > 0 ? (here + s) / len : 0};
    if (s >= 0) {
      s -= len - here;
      if (cp.seg + 1 < n) cp = {cp.seg + 1, 0};
      else if (closed) cp = {0, 0};
      else return {cp.seg, 1};
    } else {
      s += here;
      if (cp.seg > 0) cp = {cp.seg - 1, 1};
      else if (closed) cp = {n - 1, 1};
      else return {0, 0};
    }
  }
  return cp;
}

bool Projector::SegmentAcute(uint32_t c, uint32_t seg, double min_sin) const {
  const uint32_t a = f_.curve_vertices[f_.curve_offsets[c] + seg];
  const uint32_t b = f_.curve_vertices[f_.curve_offsets[c] + seg + 1];
  const std::size_t l = FindEdge(f_, a, b);
  if (l == f_.FeatureEdgeCount()) return false;
  return edge_dot_[l] < 0 && edge_cross_[l] < min_sin;
}

}  // namespace hex::smooth
