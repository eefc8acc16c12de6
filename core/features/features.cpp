// Feature identification, paper section 2.1 (see features.h for the
// definitions).
#include "core/features/features.h"
#include "core/geometry/vec3.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <utility>

namespace hex::features {
namespace {

using Vec = geometry::Vec3;
using geometry::Dot;
using geometry::Point;
using geometry::Sub;
constexpr double kPi = 3.14159265358979323846;

/** Unit normal of every triangle (zero for a zero-area triangle). */
std::vector<Vec> TriangleNormals(const Surface& s) {
  std::vector<Vec> normals(s.TriangleCount());
  for (std::size_t t = 0; t < normals.size(); ++t) {
    Vec a = Point(s, s.triangles[3 * t]);
    Vec u = Sub(Point(s, s.triangles[3 * t + 1]), a);
    Vec w = Sub(Point(s, s.triangles[3 * t + 2]), a);
    Vec n = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
             u[0] * w[1] - u[1] * w[0]};
    double len = std::sqrt(Dot(n, n));
    if (len > 0) normals[t] = {n[0] / len, n[1] / len, n[2] / len};
  }
  return normals;
}

/** Breadth-first growth of SF across manifold edges flatter than the feature
 * angle. */
std::size_t GrowSurfaces(const Surface& s, const std::vector<Vec>& normals,
                         double cos_max, std::vector<uint32_t>* surface_id) {
  const std::size_t nt = s.TriangleCount();
  const uint32_t kUnset = 0xffffffffu;
  surface_id->assign(nt, kUnset);
  std::vector<uint32_t> queue;
  uint32_t next_id = 0;
  for (std::size_t seed = 0; seed < nt; ++seed) {
    if ((*surface_id)[seed] != kUnset) continue;
    (*surface_id)[seed] = next_id;
    queue.assign(1, static_cast<uint32_t>(seed));
    for (std::size_t q = 0; q < queue.size(); ++q) {
      uint32_t t = queue[q];
      for (int k = 0; k < 3; ++k) {
        int32_t n = s.neighbors[3 * t + k];
        if (n < 0 || (*surface_id)[n] != kUnset) continue;
        if (Dot(normals[t], normals[n]) <= cos_max) continue;
        (*surface_id)[n] = next_id;
        queue.push_back(static_cast<uint32_t>(n));
      }
    }
    ++next_id;
  }
  return next_id;
}

/** CL edges (a < b), sorted and unique: open, non-manifold, between two SF, or
 * sharper than the feature angle inside one SF (a crease that fades out, so
 * the SF grows around its end). */
std::vector<std::pair<uint32_t, uint32_t>> FeatureEdges(
    const Surface& s, const std::vector<uint32_t>& sf,
    const std::vector<Vec>& normals, double cos_max) {
  std::vector<std::pair<uint32_t, uint32_t>> edges;
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    for (int k = 0; k < 3; ++k) {
      int32_t n = s.neighbors[3 * t + k];
      if (n >= 0 && sf[n] == sf[t] && Dot(normals[t], normals[n]) > cos_max)
        continue;
      uint32_t a = s.triangles[3 * t + k], b = s.triangles[3 * t + (k + 1) % 3];
      edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  return edges;
}

/** Vertex -> incident CL edge ids, compressed rows. */
struct Incidence {
  std::vector<uint32_t> offsets;  ///< #V + 1
  std::vector<uint32_t> edges;
  uint32_t Degree(uint32_t v) const { return offsets[v + 1] - offsets[v]; }
};

Incidence BuildIncidence(std::size_t nv, const std::vector<uint32_t>& edges) {
  Incidence inc;
  inc.offsets.assign(nv + 1, 0);
  for (uint32_t v : edges) ++inc.offsets[v + 1];
  for (std::size_t v = 0; v < nv; ++v) inc.offsets[v + 1] += inc.offsets[v];
  inc.edges.resize(edges.size());
  std::vector<uint32_t> fill(inc.offsets.begin(), inc.offsets.end() - 1);
  for (std::size_t i = 0; i < edges.size(); ++i)
    inc.edges[fill[edges[i]]++] = i / 2;
  return inc;
}

uint32_t OtherEnd(const std::vector<uint32_t>& edges, uint32_t e, uint32_t v) {
  return edges[2 * e] == v ? edges[2 * e + 1] : edges[2 * e];
}

/** CV flags: degree 1 or >= 3, or a turn sharper than the feature angle. */
std::vector<uint8_t> FindCorners(const Surface& s,
                                 const std::vector<uint32_t>& edges,
                                 const Incidence& inc, double cos_max) {
  const std::size_t nv = s.VertexCount();
  std::vector<uint8_t> corner(nv, 0);
  for (uint32_t v = 0; v < nv; ++v) {
    uint32_t deg = inc.Degree(v);
    if (deg == 0) continue;
    if (deg != 2) {
      corner[v] = 1;
      continue;
    }
    uint32_t p = OtherEnd(edges, inc.edges[inc.offsets[v]], v);
    uint32_t q = OtherEnd(edges, inc.edges[inc.offsets[v] + 1], v);
    Vec d1 = Sub(Point(s, v), Point(s, p));
    Vec d2 = Sub(Point(s, q), Point(s, v));
    double l = std::sqrt(Dot(d1, d1) * Dot(d2, d2));
    if (l > 0 && Dot(d1, d2) < cos_max * l) corner[v] = 1;
  }
  return corner;
}

/** Walks one curve from vertex `start` along edge `e` until a CV or back at
 * `start`. */
void WalkCurve(uint32_t start, uint32_t e, const std::vector<uint8_t>& corner,
               const Incidence& inc, Features* f,
               std::vector<uint8_t>* visited) {
  const uint32_t curve = static_cast<uint32_t>(f->curve_closed.size());
  uint32_t cur = start;
  f->curve_vertices.push_back(start);
  while (true) {
    (*visited)[e] = 1;
    f->edge_curve[e] = curve;
    uint32_t next = OtherEnd(f->edges, e, cur);
    f->curve_vertices.push_back(next);
    if (corner[next] || next == start) break;
    uint32_t follow = e;
    for (uint32_t i = inc.offsets[next]; i < inc.offsets[next + 1]; ++i)
      if (inc.edges[i] != e) follow = inc.edges[i];
    if ((*visited)[follow]) break;
    e = follow;
    cur = next;
  }
  f->curve_closed.push_back(f->curve_vertices.back() == start ? 1 : 0);
  f->curve_offsets.push_back(static_cast<uint32_t>(f->curve_vertices.size()));
}

/** Chains the CL into curves: corner-bounded chains first, then corner-free
 * loops. */
void ChainCurves(const std::vector<uint8_t>& corner, const Incidence& inc,
                 Features* f) {
  const std::size_t ne = f->edges.size() / 2;
  f->edge_curve.assign(ne, 0);
  f->curve_offsets.assign(1, 0);
  std::vector<uint8_t> visited(ne, 0);
  for (int pass = 0; pass < 2; ++pass) {
    for (uint32_t e = 0; e < ne; ++e) {
      if (visited[e]) continue;
      uint32_t a = f->edges[2 * e], b = f->edges[2 * e + 1];
      if (pass == 0 && !corner[a] && !corner[b]) continue;
      uint32_t start = (pass == 1 || corner[a]) ? a : b;
      WalkCurve(start, e, corner, inc, f, &visited);
    }
  }
}

}  // namespace

Features IdentifyFeatures(const Surface& s, const FeatureOptions& o) {
  Features f;
  const double cos_max = std::cos(o.feature_angle_deg * kPi / 180.0);
  std::vector<Vec> normals = TriangleNormals(s);
  f.surfaces = GrowSurfaces(s, normals, cos_max, &f.surface_id);
  for (const auto& [a, b] : FeatureEdges(s, f.surface_id, normals, cos_max)) {
    f.edges.push_back(a);
    f.edges.push_back(b);
  }
  Incidence inc = BuildIncidence(s.VertexCount(), f.edges);
  std::vector<uint8_t> corner = FindCorners(s, f.edges, inc, cos_max);
  ChainCurves(corner, inc, &f);
  f.vertex_kind.assign(s.VertexCount(), 0);
  for (uint32_t v = 0; v < s.VertexCount(); ++v) {
    if (corner[v]) {
      f.vertex_kind[v] = 2;
      f.corners.push_back(v);
    } else if (inc.Degree(v) > 0) {
      f.vertex_kind[v] = 1;
    }
  }
  return f;
}

namespace {

/** printf-style append. */
template <typename... Args>
void Appendf(std::string* out, const char* fmt, Args... args) {
  char buf[128];
  int n = std::snprintf(buf, sizeof buf, fmt, args...);
  if (n > 0) out->append(buf, std::min<std::size_t>(n, sizeof buf - 1));
}

/** One integer array of a FIELD block (readers load every FIELD array, unlike
 * SCALARS). */
void AppendIntArray(const char* name, const std::vector<long long>& values,
                    std::string* out) {
  Appendf(out, "%s 1 %zu int\n", name, values.size());
  for (long long v : values) Appendf(out, "%lld\n", v);
}

}  // namespace

std::string FeaturesVtk(const Surface& s, const Features& f) {
  std::string out =
      "# vtk DataFile Version 3.0\nhexmesh features (SF / CL / CV)\nASCII\n";
  out += "DATASET POLYDATA\n";
  Appendf(&out, "POINTS %zu double\n", s.VertexCount());
  for (std::size_t v = 0; v < s.VertexCount(); ++v)
    Appendf(&out, "%.10g %.10g %.10g\n", s.positions[3 * v],
            s.positions[3 * v + 1], s.positions[3 * v + 2]);
  const std::size_t nc = f.corners.size(), ne = f.FeatureEdgeCount(),
                    nt = s.TriangleCount();
  Appendf(&out, "VERTICES %zu %zu\n", nc, 2 * nc);
  for (uint32_t v : f.corners) Appendf(&out, "1 %u\n", v);
  Appendf(&out, "LINES %zu %zu\n", ne, 3 * ne);
  for (std::size_t e = 0; e < ne; ++e)
    Appendf(&out, "2 %u %u\n", f.edges[2 * e], f.edges[2 * e + 1]);
  Appendf(&out, "POLYGONS %zu %zu\n", nt, 4 * nt);
  for (std::size_t t = 0; t < nt; ++t)
    Appendf(&out, "3 %u %u %u\n", s.triangles[3 * t], s.triangles[3 * t + 1],
            s.triangles[3 * t + 2]);
  std::vector<long long> sf, curve, kind;
  for (std::size_t i = 0; i < nc; ++i)
    sf.push_back(-1), curve.push_back(-1), kind.push_back(0);
  for (std::size_t e = 0; e < ne; ++e)
    sf.push_back(-1), curve.push_back(f.edge_curve[e]), kind.push_back(1);
  for (std::size_t t = 0; t < nt; ++t)
    sf.push_back(f.surface_id[t]), curve.push_back(-1), kind.push_back(2);
  Appendf(&out, "CELL_DATA %zu\nFIELD FieldData 3\n", nc + ne + nt);
  AppendIntArray("sf", sf, &out);
  AppendIntArray("curve", curve, &out);
  AppendIntArray("kind", kind, &out);
  return out;
}

}  // namespace hex::features
