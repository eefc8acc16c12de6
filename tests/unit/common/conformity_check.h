// An independent conformity checker for hex meshes, written for the tests (it shares no
// code with core/mesh): face hashing, duplicate nodes, corner Jacobians, and explicit
// point-on-edge / point-on-face searches for hanging nodes.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/types.h"

namespace hex::testing {

struct ConformityReport {
  std::size_t inverted_corners = 0;   ///< corner Jacobian determinants <= 0
  std::size_t duplicate_nodes = 0;    ///< node pairs closer than 1e-9 of the smallest edge
  std::size_t overused_faces = 0;     ///< faces (as node sets) in more than 2 hexes
  std::size_t inner_boundary = 0;     ///< faces used once that do not lie on the box `box`
  std::size_t nodes_on_edges = 0;     ///< nodes strictly inside another element's edge
  std::size_t nodes_on_faces = 0;     ///< nodes strictly inside another element's face
  double volume = 0;                  ///< sum of hex volumes (24 tets about the centroid)
  std::string first_problem;
  bool Ok() const {
    return inverted_corners + duplicate_nodes + overused_faces + inner_boundary +
               nodes_on_edges + nodes_on_faces == 0;
  }
};

namespace conformity_internal {

using V = std::array<double, 3>;
inline V Sub(const V& a, const V& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline double Dot(const V& a, const V& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline V Cross(const V& a, const V& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double Norm(const V& a) { return std::sqrt(Dot(a, a)); }

// VTK hexahedron: corner c's three neighbours (right-handed), faces, edges.
constexpr int kNb[8][3] = {{1, 3, 4}, {2, 0, 5}, {3, 1, 6}, {0, 2, 7},
                           {7, 5, 0}, {4, 6, 1}, {5, 7, 2}, {6, 4, 3}};
constexpr int kFaces[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                              {2, 3, 7, 6}, {1, 2, 6, 5}, {3, 0, 4, 7}};
constexpr int kEdges[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                               {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};

/** Buckets node ids by a regular grid of cell `h`. */
struct Buckets {
  double h = 1;
  std::unordered_map<uint64_t, std::vector<uint32_t>> map;
  static uint64_t Key(int64_t i, int64_t j, int64_t k) {
    return (uint64_t(i + (1 << 20)) << 42) | (uint64_t(j + (1 << 20)) << 21) | uint64_t(k + (1 << 20));
  }
  int64_t Cell(double x) const { return static_cast<int64_t>(std::floor(x / h)); }
};

}  // namespace conformity_internal

/** Checks `m`; faces used once must lie on a face of the box [lo, hi] (pass an empty box,
 *  lo > hi, to accept any boundary). */
inline ConformityReport CheckConformity(const HexMesh& m, std::array<double, 3> lo,
                                        std::array<double, 3> hi) {
  using namespace conformity_internal;
  ConformityReport r;
  const std::size_t nh = m.HexCount(), nn = m.NodeCount();
  auto P = [&](uint32_t v) { return V{m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]}; };
  auto note = [&](const std::string& s) { if (r.first_problem.empty()) r.first_problem = s; };
  double min_edge = 1e300;
  for (std::size_t h = 0; h < nh; ++h) {
    const uint32_t* c = &m.hexes[8 * h];
    for (const auto& e : kEdges) min_edge = std::min(min_edge, Norm(Sub(P(c[e[1]]), P(c[e[0]]))));
    V ctr{0, 0, 0};
    for (int i = 0; i < 8; ++i)
      for (int a = 0; a < 3; ++a) ctr[a] += P(c[i])[a] / 8;
    for (int i = 0; i < 8; ++i) {
      V a = Sub(P(c[kNb[i][0]]), P(c[i])), b = Sub(P(c[kNb[i][1]]), P(c[i])),
        d = Sub(P(c[kNb[i][2]]), P(c[i]));
      if (Dot(a, Cross(b, d)) <= 0) {
        ++r.inverted_corners;
        note("hex " + std::to_string(h) + " corner " + std::to_string(i) + " not positive");
      }
    }
    for (const auto& f : kFaces) {
      V mid{0, 0, 0};
      for (int k = 0; k < 4; ++k)
        for (int a = 0; a < 3; ++a) mid[a] += P(c[f[k]])[a] / 4;
      for (int k = 0; k < 4; ++k) {
        V a = Sub(P(c[f[k]]), ctr), b = Sub(P(c[f[(k + 1) % 4]]), ctr), d = Sub(mid, ctr);
        r.volume += Dot(a, Cross(b, d)) / 6;
      }
    }
  }
  // Faces as sorted node sets.
  std::map<std::array<uint32_t, 4>, int> faces;
  for (std::size_t h = 0; h < nh; ++h)
    for (const auto& f : kFaces) {
      std::array<uint32_t, 4> k;
      for (int i = 0; i < 4; ++i) k[i] = m.hexes[8 * h + f[i]];
      std::sort(k.begin(), k.end());
      ++faces[k];
    }
  const bool box = lo[0] <= hi[0];
  const double tol = 1e-9 * std::max(1.0, min_edge);
  for (const auto& [k, n] : faces) {
    if (n > 2) ++r.overused_faces, note("a face is used by " + std::to_string(n) + " hexes");
    if (n != 1 || !box) continue;
    bool on = false;
    for (int a = 0; a < 3 && !on; ++a)
      for (double side : {lo[a], hi[a]}) {
        bool all = true;
        for (uint32_t v : k) all &= std::fabs(P(v)[a] - side) <= tol * 1e3;
        on |= all;
      }
    if (!on) ++r.inner_boundary, note("a face used once lies inside the box");
  }
  // Nodes strictly inside edges and faces of other elements.
  Buckets b;
  b.h = std::max(min_edge, 1e-300);
  for (uint32_t v = 0; v < nn; ++v) {
    V p = P(v);
    b.map[Buckets::Key(b.Cell(p[0]), b.Cell(p[1]), b.Cell(p[2]))].push_back(v);
  }
  std::vector<uint8_t> seen_dup(nn, 0);
  for (uint32_t v = 0; v < nn; ++v) {
    V p = P(v);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = b.map.find(Buckets::Key(b.Cell(p[0]) + dx, b.Cell(p[1]) + dy, b.Cell(p[2]) + dz));
          if (it == b.map.end()) continue;
          for (uint32_t w : it->second)
            if (w > v && Norm(Sub(P(w), p)) <= 1e-9 * min_edge) ++r.duplicate_nodes, note("duplicate nodes");
        }
  }
  auto candidates = [&](V lo3, V hi3, auto&& fn) {
    for (int64_t i = b.Cell(lo3[0]); i <= b.Cell(hi3[0]); ++i)
      for (int64_t j = b.Cell(lo3[1]); j <= b.Cell(hi3[1]); ++j)
        for (int64_t k = b.Cell(lo3[2]); k <= b.Cell(hi3[2]); ++k) {
          auto it = b.map.find(Buckets::Key(i, j, k));
          if (it != b.map.end())
            for (uint32_t w : it->second) fn(w);
        }
  };
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  for (std::size_t h = 0; h < nh; ++h)
    for (const auto& e : kEdges) {
      uint32_t a = m.hexes[8 * h + e[0]], c = m.hexes[8 * h + e[1]];
      edges[{std::min(a, c), std::max(a, c)}] = 1;
    }
  for (const auto& [e, unused] : edges) {
    V a = P(e.first), c = P(e.second), d = Sub(c, a);
    double len = Norm(d);
    V lo3, hi3;
    for (int x = 0; x < 3; ++x) lo3[x] = std::min(a[x], c[x]), hi3[x] = std::max(a[x], c[x]);
    candidates(lo3, hi3, [&](uint32_t w) {
      if (w == e.first || w == e.second) return;
      V q = Sub(P(w), a);
      double t = Dot(q, d) / (len * len);
      if (t <= 1e-9 || t >= 1 - 1e-9) return;
      if (Norm(Cross(q, d)) / len <= 1e-7 * len) ++r.nodes_on_edges, note("node on an edge");
    });
  }
  for (const auto& [k, unused] : faces) {
    // The face's own corner order is lost in the sorted key; test both triangles of
    // every diagonal split: a node inside the quad lies inside one of them.
    V q[4] = {P(k[0]), P(k[1]), P(k[2]), P(k[3])};
    V lo3 = q[0], hi3 = q[0];
    for (const V& x : q)
      for (int a = 0; a < 3; ++a) lo3[a] = std::min(lo3[a], x[a]), hi3[a] = std::max(hi3[a], x[a]);
    candidates(lo3, hi3, [&](uint32_t w) {
      if (w == k[0] || w == k[1] || w == k[2] || w == k[3]) return;
      V p = P(w);
      for (int t0 = 0; t0 < 4; ++t0) {
        V A = q[t0], B = q[(t0 + 1) % 4], C = q[(t0 + 2) % 4];
        V n = Cross(Sub(B, A), Sub(C, A));
        double area2 = Norm(n);
        if (area2 <= 0) continue;
        if (std::fabs(Dot(Sub(p, A), n)) / area2 > 1e-7 * min_edge) continue;
        double u = Dot(Cross(Sub(B, A), Sub(p, A)), n) / (area2 * area2);
        double v2 = Dot(Cross(Sub(C, B), Sub(p, B)), n) / (area2 * area2);
        double w2 = Dot(Cross(Sub(A, C), Sub(p, C)), n) / (area2 * area2);
        if (u > 1e-7 && v2 > 1e-7 && w2 > 1e-7) {
          ++r.nodes_on_faces;
          note("node on a face");
          return;
        }
      }
    });
  }
  return r;
}

}  // namespace hex::testing
