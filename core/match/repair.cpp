// Fold repair of the buffer layer (issue 11: "a buffer hex with a non-positive corner
// Jacobian is repaired before the stage ends: move the target within its surface patch, re-
// project"). A greedy local search: each outer node of a folded buffer hex (and its
// neighbours) tries a few targets on its own patch or curve (closest point to its core node,
// to the mean of its neighbours' targets, halfway there) and keeps the one that most raises
// the smallest corner Jacobian of the buffer hexes around it. A move never lowers that
// minimum, so the repair cannot make a node's neighbourhood worse. CV nodes stay fixed.
// Simplified: no layer is added where the core is too jagged (the third remedy).
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/geometry/vec3.h"
#include "core/match/match_internal.h"
#include "core/mesh/hex_topology.h"
#include "core/mesh/node_constraints.h"

namespace hex::match::internal {
namespace {

using geometry::Dot;
using geometry::Length;
using geometry::Sub;
using mesh::NodeKind;

/** Closest point to p on curve c's polyline. */
Vec3 ClosestOnCurve(const Surface& s, const features::Features& f, uint32_t c, const Vec3& p) {
  Vec3 best = p;
  double bd = std::numeric_limits<double>::infinity();
  for (uint32_t i = f.curve_offsets[c]; i + 1 < f.curve_offsets[c + 1]; ++i) {
    Vec3 a = geometry::Point(s, f.curve_vertices[i]), b = geometry::Point(s, f.curve_vertices[i + 1]);
    Vec3 ab = Sub(b, a);
    double l2 = Dot(ab, ab);
    double u = l2 > 0 ? std::clamp(Dot(Sub(p, a), ab) / l2, 0.0, 1.0) : 0.0;
    Vec3 q{a[0] + u * ab[0], a[1] + u * ab[1], a[2] + u * ab[2]};
    double d = Dot(Sub(q, p), Sub(q, p));
    if (d < bd) bd = d, best = q;
  }
  return best;
}

struct RepairContext {
  const BoundaryGraph& g;
  const Surface& s;
  const features::Features& f;
  PatchIndex& patches;
  std::vector<Target>& t;
};

/** Where x lands on v's own patch or curve. */
Vec3 OnOwnSet(RepairContext& c, uint32_t v, const Vec3& x) {
  const Target& tv = c.t[v];
  if (tv.kind == static_cast<uint8_t>(NodeKind::kCurve)) return ClosestOnCurve(c.s, c.f, tv.id, x);
  if (tv.id >= c.patches.triangles.size() || c.patches.triangles[tv.id].empty()) return tv.point;
  geometry::ClosestHit h = PatchBvh(c.patches, tv.id).Closest(x);
  return h.triangle >= 0 ? h.point : tv.point;
}

/** Smallest corner determinant over the buffer hexes at v, scaled by h^3. */
double LocalScore(RepairContext& c, uint32_t v) {
  double m = std::numeric_limits<double>::infinity();
  for (uint32_t e = c.g.nq_off[v]; e < c.g.nq_off[v + 1]; ++e) m = std::min(m, MinCornerDet(c.g, c.t, c.g.nq[e]));
  double h = c.g.h[v] > 0 ? c.g.h[v] : 1;
  return m / (h * h * h);
}

/** Mean target of v's neighbours (on a curve: its neighbours on the same chain). */
Vec3 NeighbourMean(RepairContext& c, uint32_t v) {
  Vec3 m{0, 0, 0};
  int n = 0;
  bool curve = c.t[v].kind == static_cast<uint8_t>(NodeKind::kCurve);
  for (uint32_t e = c.g.adj_off[v]; e < c.g.adj_off[v + 1]; ++e) {
    const Target& u = c.t[c.g.adj[e]];
    if (curve && u.kind == static_cast<uint8_t>(NodeKind::kSurface)) continue;
    for (int d = 0; d < 3; ++d) m[d] += u.point[d];
    ++n;
  }
  if (n == 0) return c.t[v].point;
  for (double& x : m) x /= n;
  return m;
}

/** Tries the candidate targets of v; keeps the best if it beats the current one. */
void ImproveNode(RepairContext& c, uint32_t v) {
  Target& tv = c.t[v];
  if (tv.kind == static_cast<uint8_t>(NodeKind::kCorner) || tv.kind == static_cast<uint8_t>(NodeKind::kFree))
    return;
  const Vec3 current = tv.point;
  Vec3 mean = NeighbourMean(c, v);
  Vec3 half{0.5 * (current[0] + mean[0]), 0.5 * (current[1] + mean[1]), 0.5 * (current[2] + mean[2])};
  std::vector<Vec3> cands = {OnOwnSet(c, v, c.g.pos[v]), OnOwnSet(c, v, mean), OnOwnSet(c, v, half)};
  for (uint32_t e = c.g.adj_off[v]; e < c.g.adj_off[v + 1]; ++e) {
    const Vec3& u = c.t[c.g.adj[e]].point;
    for (double a : {0.2, 0.45}) {
      Vec3 x{current[0] + a * (u[0] - current[0]), current[1] + a * (u[1] - current[1]),
             current[2] + a * (u[2] - current[2])};
      cands.push_back(OnOwnSet(c, v, x));
    }
  }
  double best = LocalScore(c, v);
  Vec3 best_point = current;
  for (const Vec3& x : cands) {
    tv.point = x;
    double sc = LocalScore(c, v);
    if (sc > best) best = sc, best_point = x;
  }
  tv.point = best_point;
  if (best_point != current) tv.by_ray = false;
}

}  // namespace

double MinCornerDet(const BoundaryGraph& g, const std::vector<Target>& t, std::size_t q) {
  Vec3 p[8];
  for (int k = 0; k < 4; ++k) p[k] = g.pos[g.quads[4 * q + k]], p[k + 4] = t[g.quads[4 * q + k]].point;
  double m = std::numeric_limits<double>::infinity();
  for (int c = 0; c < 8; ++c) {
    Vec3 a = Sub(p[mesh::kCornerNeighbors[c][0]], p[c]), b = Sub(p[mesh::kCornerNeighbors[c][1]], p[c]),
         e = Sub(p[mesh::kCornerNeighbors[c][2]], p[c]);
    m = std::min(m, Dot(a, geometry::Cross(b, e)));
  }
  return m;
}

std::vector<uint32_t> FoldedQuads(const BoundaryGraph& g, const std::vector<Target>& t) {
  std::vector<uint32_t> bad;
  for (std::size_t q = 0; q < g.QuadCount(); ++q)
    if (!(MinCornerDet(g, t, q) > 0)) bad.push_back(static_cast<uint32_t>(q));
  return bad;
}

std::vector<uint32_t> RepairFolds(const BoundaryGraph& g, const Surface& s, const features::Features& f,
                                  PatchIndex& patches, int rounds, std::vector<Target>& t) {
  RepairContext c{g, s, f, patches, t};
  std::vector<uint32_t> bad = FoldedQuads(g, t);
  for (int round = 0; round < rounds && !bad.empty(); ++round) {
    std::vector<uint32_t> nodes;
    for (uint32_t q : bad)
      for (int k = 0; k < 4; ++k) {
        uint32_t v = g.quads[4 * q + k];
        nodes.push_back(v);
        for (uint32_t e = g.adj_off[v]; e < g.adj_off[v + 1]; ++e) nodes.push_back(g.adj[e]);
      }
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    for (uint32_t v : nodes) ImproveNode(c, v);
    bad = FoldedQuads(g, t);
  }
  return bad;
}

}  // namespace hex::match::internal
