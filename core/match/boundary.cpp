// The core's boundary as a quad graph (nodes, edges, quads, local sizes, normals), the
// point hash grid, the per-patch BVHs and the node projection. Paper section 2.4: "the
// surfaces of the core mesh ... are picked up and the normal vectors of the whole nodes on
// surfaces are calculated".
#include <algorithm>
#include <cmath>
#include <utility>

#include "core/geometry/vec3.h"
#include "core/match/match_internal.h"
#include "core/mesh/core_mesh.h"

namespace hex::match::internal {
namespace {

using geometry::Cross;
using geometry::Dot;
using geometry::Length;
using geometry::Sub;

Vec3 Normalized(const Vec3& v) {
  double l = Length(v);
  return l > 0 ? Vec3{v[0] / l, v[1] / l, v[2] / l} : Vec3{0, 0, 0};
}

/** CSR from (key, value) pairs, sorted and deduplicated; keys in [0, n). */
void ToCsr(std::vector<std::pair<uint32_t, uint32_t>>& pairs, std::size_t n,
           std::vector<uint32_t>* off, std::vector<uint32_t>* val) {
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  off->assign(n + 1, 0);
  for (const auto& p : pairs) ++(*off)[p.first + 1];
  for (std::size_t i = 0; i < n; ++i) (*off)[i + 1] += (*off)[i];
  val->resize(pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i) (*val)[i] = pairs[i].second;
}

/** Level of the core hex owning each boundary quad (the one hex holding its 4 nodes). */
std::vector<uint32_t> QuadLevels(const HexMesh& core, const std::vector<uint32_t>& quads) {
  std::vector<std::pair<uint32_t, uint32_t>> nh;
  nh.reserve(core.hexes.size());
  for (std::size_t h = 0; h < core.HexCount(); ++h)
    for (int k = 0; k < 8; ++k) nh.push_back({core.hexes[8 * h + k], static_cast<uint32_t>(h)});
  std::vector<uint32_t> off, hexes;
  ToCsr(nh, core.NodeCount(), &off, &hexes);
  std::vector<uint32_t> level(quads.size() / 4, 0);
  for (std::size_t q = 0; q < level.size(); ++q) {
    const uint32_t* v = &quads[4 * q];
    for (uint32_t e = off[v[0]]; e < off[v[0] + 1]; ++e) {
      const uint32_t* hx = &core.hexes[8 * std::size_t(hexes[e])];
      int found = 0;
      for (int i = 1; i < 4; ++i) found += std::count(hx, hx + 8, v[i]) > 0;
      if (found == 3) {
        level[q] = core.level.empty() ? 0 : core.level[hexes[e]];
        break;
      }
    }
  }
  return level;
}

/** Area-weighted quad normals summed at the nodes, then Laplacian sweeps. */
void ComputeNormals(BoundaryGraph& g, int smoothing) {
  std::vector<Vec3> n(g.NodeCount(), Vec3{0, 0, 0});
  for (std::size_t q = 0; q < g.QuadCount(); ++q) {
    const uint32_t* v = &g.quads[4 * q];
    Vec3 a = Cross(Sub(g.pos[v[2]], g.pos[v[0]]), Sub(g.pos[v[3]], g.pos[v[1]]));
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) n[v[k]][d] += 0.5 * a[d];
  }
  for (Vec3& x : n) x = Normalized(x);
  std::vector<Vec3> next(n.size());
  for (int it = 0; it < smoothing; ++it) {
    for (std::size_t i = 0; i < n.size(); ++i) {
      Vec3 sum = n[i];
      for (uint32_t e = g.adj_off[i]; e < g.adj_off[i + 1]; ++e)
        for (int d = 0; d < 3; ++d) sum[d] += n[g.adj[e]][d];
      next[i] = Normalized(sum);
      if (Length(next[i]) == 0) next[i] = n[i];
    }
    n.swap(next);
  }
  g.normal = std::move(n);
}

}  // namespace

BoundaryGraph BuildBoundaryGraph(const HexMesh& core, int smoothing) {
  BoundaryGraph g;
  std::vector<uint32_t> quads = mesh::BoundaryQuads(core);
  g.quad_level = QuadLevels(core, quads);
  g.node_of = quads;
  std::sort(g.node_of.begin(), g.node_of.end());
  g.node_of.erase(std::unique(g.node_of.begin(), g.node_of.end()), g.node_of.end());
  std::vector<int32_t> local(core.NodeCount(), -1);
  for (std::size_t i = 0; i < g.node_of.size(); ++i) local[g.node_of[i]] = static_cast<int32_t>(i);
  g.quads.resize(quads.size());
  for (std::size_t i = 0; i < quads.size(); ++i) g.quads[i] = static_cast<uint32_t>(local[quads[i]]);
  g.pos.resize(g.node_of.size());
  for (std::size_t i = 0; i < g.node_of.size(); ++i)
    for (int d = 0; d < 3; ++d) g.pos[i][d] = core.positions[3 * std::size_t(g.node_of[i]) + d];
  std::vector<std::pair<uint32_t, uint32_t>> edges, nq;
  for (uint32_t q = 0; q < g.QuadCount(); ++q)
    for (int k = 0; k < 4; ++k) {
      uint32_t a = g.quads[4 * q + k], b = g.quads[4 * q + (k + 1) % 4];
      edges.push_back({a, b});
      edges.push_back({b, a});
      nq.push_back({a, q});
    }
  ToCsr(edges, g.NodeCount(), &g.adj_off, &g.adj);
  ToCsr(nq, g.NodeCount(), &g.nq_off, &g.nq);
  g.h.assign(g.NodeCount(), 0);
  for (std::size_t i = 0; i < g.NodeCount(); ++i) {
    double sum = 0;
    for (uint32_t e = g.adj_off[i]; e < g.adj_off[i + 1]; ++e) sum += Length(Sub(g.pos[g.adj[e]], g.pos[i]));
    uint32_t deg = g.adj_off[i + 1] - g.adj_off[i];
    g.h[i] = deg ? sum / deg : 0;
  }
  ComputeNormals(g, smoothing);
  return g;
}

int64_t QuadAcross(const BoundaryGraph& g, uint32_t q, uint32_t a, uint32_t b) {
  for (uint32_t e = g.nq_off[a]; e < g.nq_off[a + 1]; ++e) {
    uint32_t o = g.nq[e];
    if (o == q) continue;
    const uint32_t* v = &g.quads[4 * std::size_t(o)];
    if (std::count(v, v + 4, b)) return o;
  }
  return -1;
}

PointGrid BuildPointGrid(const std::vector<Vec3>& pts, double cell) {
  PointGrid g;
  g.cell = cell > 0 ? cell : 1;
  for (int d = 0; d < 3; ++d) g.origin[d] = 0;
  if (!pts.empty()) g.origin = pts[0];
  std::vector<std::pair<uint64_t, uint32_t>> kv(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Vec3& p = pts[i];
    kv[i] = {CellKey(CellCoord(p[0], g.origin[0], g.cell), CellCoord(p[1], g.origin[1], g.cell),
                     CellCoord(p[2], g.origin[2], g.cell)),
             static_cast<uint32_t>(i)};
  }
  std::sort(kv.begin(), kv.end());
  for (std::size_t i = 0; i < kv.size(); ++i) {
    if (g.keys.empty() || g.keys.back() != kv[i].first) {
      g.keys.push_back(kv[i].first);
      g.starts.push_back(static_cast<uint32_t>(i));
    }
    g.ids.push_back(kv[i].second);
  }
  g.starts.push_back(static_cast<uint32_t>(kv.size()));
  return g;
}

PatchIndex MakePatchIndex(const Surface& s, const features::Features& f) {
  PatchIndex p;
  p.s = &s;
  p.f = &f;
  p.bvh.resize(f.surfaces);
  p.triangles.resize(f.surfaces);
  for (uint32_t t = 0; t < f.surface_id.size(); ++t) p.triangles[f.surface_id[t]].push_back(t);
  return p;
}

const geometry::Bvh& PatchBvh(PatchIndex& p, uint32_t sf) {
  if (!p.bvh[sf]) {
    Surface sub;
    std::vector<uint32_t> verts;
    for (uint32_t t : p.triangles[sf])
      for (int k = 0; k < 3; ++k) verts.push_back(p.s->triangles[3 * std::size_t(t) + k]);
    std::vector<uint32_t> corners = verts;
    std::sort(verts.begin(), verts.end());
    verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
    for (uint32_t v : verts)
      for (int d = 0; d < 3; ++d) sub.positions.push_back(p.s->positions[3 * std::size_t(v) + d]);
    for (uint32_t v : corners)
      sub.triangles.push_back(static_cast<uint32_t>(
          std::lower_bound(verts.begin(), verts.end(), v) - verts.begin()));
    p.bvh[sf] = std::make_unique<geometry::Bvh>(sub);
  }
  return *p.bvh[sf];
}

Target ProjectNode(const geometry::Bvh& bvh, const Surface& s, const uint32_t* tri_map,
                   const Vec3& p, const Vec3& n, double h, const MatchOptions& o) {
  Target t;
  geometry::ClosestHit c = bvh.Closest(p);
  if (c.triangle < 0) return t;
  double dc = std::sqrt(c.distance2);
  geometry::RayHit r = bvh.FirstHit(p, n, 0, std::min(o.ray_reach * h, 2 * dc + 0.25 * h));
  if (r.triangle >= 0) {
    uint32_t gt = tri_map ? tri_map[r.triangle] : static_cast<uint32_t>(r.triangle);
    const uint32_t* v = &s.triangles[3 * std::size_t(gt)];
    Vec3 a = geometry::Point(s, v[0]), b = geometry::Point(s, v[1]), cc = geometry::Point(s, v[2]);
    if (Dot(Cross(Sub(b, a), Sub(cc, a)), n) > 0) {
      t.point = {p[0] + r.t * n[0], p[1] + r.t * n[1], p[2] + r.t * n[2]};
      // The ray point is within rounding of the triangle; snap it with the barycentrics.
      for (int d = 0; d < 3; ++d) t.point[d] = r.bary[0] * a[d] + r.bary[1] * b[d] + r.bary[2] * cc[d];
      t.triangle = static_cast<int32_t>(gt);
      t.by_ray = true;
      return t;
    }
  }
  t.point = c.point;
  t.triangle = static_cast<int32_t>(tri_map ? tri_map[c.triangle] : static_cast<uint32_t>(c.triangle));
  return t;
}

}  // namespace hex::match::internal
