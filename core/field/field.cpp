// Building the refinement field (paper section 2.2): curvature source points,
// thickness samples, sizing spec. Marking cells with it is in mark.cpp.
#include <array>
#include <unordered_map>
#include "core/field/field.h"
#include "core/geometry/vec3.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <utility>

namespace hex::field {
namespace {

/** Most curvature source points placed along one edge. */
constexpr int kMaxEdgeSources = 64;

using geometry::Cross;
using geometry::Dot;
using geometry::Length;
using geometry::Point;
using geometry::Sub;
using geometry::Vec3;
constexpr double kPi = 3.14159265358979323846;

/** Unnormalised normal (twice the area) of triangle t. */
Vec3 AreaNormal(const Surface& s, std::size_t t) {
  Vec3 a = Point(s, s.triangles[3 * t]);
  return Cross(Sub(Point(s, s.triangles[3 * t + 1]), a),
               Sub(Point(s, s.triangles[3 * t + 2]), a));
}

Vec3 Unit(const Vec3& v) {
  double l = Length(v);
  return l > 0 ? Vec3{v[0] / l, v[1] / l, v[2] / l} : Vec3{0, 0, 0};
}

/** Shortest of the edges of triangles t and u. */
double ShortestEdge(const Surface& s, std::size_t t, std::size_t u) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t tri : {t, u})
    for (int k = 0; k < 3; ++k)
      best = std::min(
          best, Length(Sub(Point(s, s.triangles[3 * tri + k]),
                           Point(s, s.triangles[3 * tri + (k + 1) % 3]))));
  return best;
}

/** Curvature source points (see field.h): vertex sources, then edge sources. */
std::vector<double> CurvatureSources(const Surface& s,
                                     const features::Features& f,
                                     double eps_deg) {
  const std::size_t nt = s.TriangleCount();
  std::vector<Vec3> normals(nt);
  for (std::size_t t = 0; t < nt; ++t) normals[t] = Unit(AreaNormal(s, t));
  const double cos_eps = std::cos(eps_deg * kPi / 180.0);
  std::vector<uint8_t> on_cl(s.VertexCount(), 0),
      vertex_source(s.VertexCount(), 0);
  for (uint32_t v : f.edges) on_cl[v] = 1;
  std::vector<double> edge_points;
  for (std::size_t t = 0; t < nt; ++t) {
    for (int k = 0; k < 3; ++k) {
      int32_t n = s.neighbors[3 * t + k];
      if (n < 0 || static_cast<std::size_t>(n) <= t) continue;
      if (f.surface_id[t] != f.surface_id[n])
        continue;  // a CL, not an interior edge
      if (Dot(normals[t], normals[n]) >= cos_eps) continue;
      uint32_t a = s.triangles[3 * t + k], b = s.triangles[3 * t + (k + 1) % 3];
      if (!on_cl[a] && !on_cl[b]) {
        vertex_source[a] = vertex_source[b] = 1;
        continue;
      }
      Vec3 pa = Point(s, a), d = Sub(Point(s, b), pa);
      double shortest = ShortestEdge(s, t, n);
      // The paper's count (edge length / shortest edge), capped: a sliver next to a long
      // edge would otherwise ask for millions of points, and a cell only needs two.
      int64_t count = shortest > 0 ? std::max<int64_t>(1, std::llround(std::min(
                                         Length(d) / shortest, double(kMaxEdgeSources))))
                                   : 1;
      for (int64_t i = 0; i < count; ++i) {
        double u = (i + 0.5) / count;
        for (int c = 0; c < 3; ++c) edge_points.push_back(pa[c] + u * d[c]);
      }
    }
  }
  std::vector<double> points;
  for (uint32_t v = 0; v < s.VertexCount(); ++v)
    if (vertex_source[v])
      for (int c = 0; c < 3; ++c) points.push_back(s.positions[3 * v + c]);
  points.insert(points.end(), edge_points.begin(), edge_points.end());
  return points;
}

/** Distance along -normal from `start` (a point on t) to where the ray leaves
 * the solid, inf when it never does. Crossings are counted (entering another shell
 * raises the depth, leaving lowers it), so overlapping shells (a union) measure
 * their combined thickness. */
double InwardThickness(const Surface& s, const geometry::Bvh& bvh,
                       std::size_t t, const Vec3& start, const Vec3& normal,
                       double t_min) {
  const Vec3 dir = {-normal[0], -normal[1], -normal[2]};
  int depth = 1;
  double from = t_min;
  for (int crossing = 0; crossing < 32; ++crossing) {
    geometry::RayHit hit = bvh.FirstHit(start, dir, from);
    if (hit.triangle < 0) break;
    if (static_cast<std::size_t>(hit.triangle) != t)
      depth += Dot(AreaNormal(s, hit.triangle), dir) > 0 ? -1 : 1;
    if (depth <= 0) return hit.t;
    from = hit.t + t_min;
  }
  return std::numeric_limits<double>::infinity();
}

/** Thickness samples spread by area: a triangle of area a gets the centroids
 * of a k x k subdivision (k^2 samples, k = floor(sqrt(budget * a / total
 * area)), at least 1), so large triangles of coarse CAD tessellations are
 * measured across their whole extent, not only at their centroid; beyond
 * `max_thickness_samples` triangles, every stride-th triangle gets one. */
bool ThicknessSamples(const Surface& s, const features::Features& f,
                      const geometry::Bvh& bvh, const FieldOptions& o,
                      double diagonal, const FractionFn& progress,
                      RefinementField* field) {
  const std::size_t nt = s.TriangleCount();
  const std::size_t limit = std::max<std::size_t>(1, o.max_thickness_samples);
  const std::size_t stride = std::max<std::size_t>(1, (nt + limit - 1) / limit);
  const double t_min = 1e-9 * diagonal;
  double total_area = 0;
  for (std::size_t t = 0; t < nt; t += stride)
    total_area += 0.5 * Length(AreaNormal(s, t));
  std::size_t cast = 0;
  for (std::size_t t = 0; t < nt; t += stride) {
    Vec3 an = AreaNormal(s, t);
    double area = 0.5 * Length(an);
    if (!(area > 0)) continue;
    const int k = stride > 1 ? 1
                             : std::max(1, static_cast<int>(std::sqrt(
                                               limit * area / total_area)));
    Vec3 p[3];
    for (int v = 0; v < 3; ++v) p[v] = Point(s, s.triangles[3 * t + v]);
    const Vec3 n = Unit(an);
    // Sub-triangles of the k x k split: (i, j) upward ones, centroid at
    // barycentrics ((i + 1/3) / k, (j + 1/3) / k); downward ones at +1/3.
    for (int i = 0; i < k; ++i)
      for (int j = 0; i + j < k; ++j)
        for (int down = 0; down < (i + j + 1 < k ? 2 : 1); ++down) {
          double u = (i + (down ? 2.0 : 1.0) / 3) / k;
          double w = (j + (down ? 2.0 : 1.0) / 3) / k;
          Vec3 c;
          for (int a = 0; a < 3; ++a)
            c[a] = p[0][a] + u * (p[1][a] - p[0][a]) + w * (p[2][a] - p[0][a]);
          if (progress && ++cast % 1024 == 0 &&
              !progress(std::min(1.0, cast / (limit + nt / stride + 1.0))))
            return false;
          double th = InwardThickness(s, bvh, t, c, n, t_min);
          field->sample_points.insert(field->sample_points.end(), c.begin(),
                                      c.end());
          field->sample_thickness.push_back(static_cast<float>(th));
          field->sample_area.push_back(
              static_cast<float>(area * stride / (double(k) * k)));
          field->sample_surface.push_back(
              t < f.surface_id.size() ? f.surface_id[t] : 0);
        }
  }
  return true;
}

/** Minimum and area-weighted quantile q of the finite thickness samples. */
void ThicknessSummary(double q, RefinementField* field) {
  std::vector<uint32_t> order;
  double total = 0;
  for (uint32_t i = 0; i < field->sample_thickness.size(); ++i) {
    if (!std::isfinite(field->sample_thickness[i])) continue;
    order.push_back(i);
    total += field->sample_area[i];
  }
  if (order.empty()) return;
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    float ta = field->sample_thickness[a], tb = field->sample_thickness[b];
    return ta != tb ? ta < tb : a < b;
  });
  field->thickness_min = field->sample_thickness[order.front()];
  double acc = 0;
  for (uint32_t i : order) {
    acc += field->sample_area[i];
    field->thickness_estimate = field->sample_thickness[i];
    if (acc >= q * total) break;
  }
}

/** Rejects option values the criteria cannot use. */
bool CheckOptions(const FieldOptions& o, std::string* message) {
  if (!(o.curvature_angle_deg >= 0 && o.curvature_angle_deg <= 180))
    *message = "curvature-angle must be in [0, 180] degrees";
  else if (o.min_layers < 1)
    *message = "min-layers must be >= 1";
  else if (o.max_level < 0 || o.max_level > kMaxLevel)
    *message = "max-level must be in [0, " + std::to_string(kMaxLevel) + "]";
  else if (!(o.alpha >= 0 && o.alpha <= 1))
    *message = "alpha must be in [0, 1]";
  else if (!(o.max_cells >= 1))
    *message = "max-cells must be >= 1";
  else
    return true;
  return false;
}

/** Warnings for sizing ids that name no SF / curve. */
void CheckSizingIds(const SizingSpec& sz, const features::Features& f,
                    std::vector<Warning>* warnings) {
  for (int kind = 0; kind < 2; ++kind) {
    const auto& entries = kind == 0 ? sz.surfaces : sz.curves;
    std::size_t limit = kind == 0 ? f.surfaces : f.CurveCount();
    for (const SizingEntry& e : entries)
      if (e.id >= limit)
        warnings->push_back({"sizing_unknown_id",
                             std::string("sizing: ") +
                                 (kind == 0 ? "surface" : "curve") + " id " +
                                 std::to_string(e.id) + " does not exist (" +
                                 std::to_string(limit) + " in this model)"});
  }
}

}  // namespace

namespace {

/** Per CL edge (features order): 1 when the solid's angle there is below 90 degrees
 *  (convex, normals turning by more than 90); 0 for open and non-manifold edges. */
std::vector<uint8_t> AcuteSegments(const Surface& s, const features::Features& f) {
  const std::size_t ne = f.edges.size() / 2;
  std::vector<uint8_t> acute(ne, 0);
  std::unordered_map<uint64_t, std::size_t> index;
  for (std::size_t e = 0; e < ne; ++e)
    index[(uint64_t(std::min(f.edges[2 * e], f.edges[2 * e + 1])) << 32) |
          std::max(f.edges[2 * e], f.edges[2 * e + 1])] = e;
  auto P = [&](uint32_t v) {
    return std::array<double, 3>{s.positions[3 * v], s.positions[3 * v + 1], s.positions[3 * v + 2]};
  };
  auto normal = [&](uint32_t t) {
    auto a = P(s.triangles[3 * t]), b = P(s.triangles[3 * t + 1]), c = P(s.triangles[3 * t + 2]);
    std::array<double, 3> u{b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w{c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    return std::array<double, 3>{u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
  };
  for (uint32_t t = 0; t < s.TriangleCount(); ++t)
    for (int k = 0; k < 3; ++k) {
      int32_t o = s.neighbors[3 * t + k];
      if (o < 0 || static_cast<uint32_t>(o) < t) continue;
      uint32_t a = s.triangles[3 * t + k], b = s.triangles[3 * t + (k + 1) % 3];
      std::pair<uint32_t, uint32_t> key{std::min(a, b), std::max(a, b)};
      auto it = index.find((uint64_t(key.first) << 32) | key.second);
      if (it == index.end()) continue;
      const std::size_t lo = it->second;
      auto n1 = normal(t), n2 = normal(static_cast<uint32_t>(o));
      double dot = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2];
      // The other triangle's far vertex below t's plane: the edge is convex.
      uint32_t far = s.triangles[3 * o];
      for (int j = 0; j < 3; ++j)
        if (s.triangles[3 * o + j] != a && s.triangles[3 * o + j] != b) far = s.triangles[3 * o + j];
      auto pa = P(a), pf = P(far);
      double side = n1[0] * (pf[0] - pa[0]) + n1[1] * (pf[1] - pa[1]) + n1[2] * (pf[2] - pa[2]);
      acute[lo] = side < 0 && dot < 0 ? 1 : 0;
    }
  return acute;
}

}  // namespace

FieldResult BuildRefinementField(const Surface& s, const features::Features& f,
                                 const geometry::Bvh& bvh,
                                 const FieldOptions& o,
                                 const FractionFn& progress) {
  FieldResult r;
  if (!CheckOptions(o, &r.message)) {
    r.status = Status::kInvalidOption;
    return r;
  }
  r.status = ParseSizing(o.sizing_json, &r.field.sizing, &r.message);
  if (r.status != Status::kOk) return r;
  CheckSizingIds(r.field.sizing, f, &r.warnings);
  RefinementField& field = r.field;
  field.min_layers = o.min_layers;
  field.max_level = o.max_level;
  for (std::size_t v = 0; v < s.VertexCount(); ++v)
    for (int a = 0; a < 3; ++a) {
      field.bounds.min[a] =
          std::min(field.bounds.min[a], s.positions[3 * v + a]);
      field.bounds.max[a] =
          std::max(field.bounds.max[a], s.positions[3 * v + a]);
    }
  double diagonal =
      s.VertexCount() ? Length(Sub(field.bounds.max, field.bounds.min)) : 0;
  if (f.surface_id.size() != s.TriangleCount()) {
    r.status = Status::kInternal;
    r.message = "field: features do not belong to this surface";
    return r;
  }
  field.source_points = CurvatureSources(s, f, o.curvature_angle_deg);
  if (!ThicknessSamples(s, f, bvh, o, diagonal, progress, &field)) {
    r.status = Status::kCancelled;
    r.message = "cancelled while measuring the wall thickness";
    return r;
  }
  ThicknessSummary(o.thickness_quantile, &field);
  field.triangle_surface = f.surface_id;
  for (uint32_t v : f.edges)
    for (int a = 0; a < 3; ++a)
      field.curve_segments.push_back(s.positions[3 * v + a]);
  field.segment_curve = f.edge_curve;
  field.segment_acute = AcuteSegments(s, f);
  return r;
}

}  // namespace hex::field
