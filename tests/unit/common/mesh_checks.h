// Test helper: is a hex mesh's boundary a closed, consistently oriented 2-manifold?
// Works on any conforming hex mesh (uniform or mixed-level: it only looks at connectivity),
// and finds the boundary itself from kHexFaces instead of trusting mesh::BoundaryQuads.
//
//   EXPECT_TRUE(hex::testing::IsClosedManifold(mesh));
//   hex::testing::BoundaryCheck c = hex::testing::CheckBoundary(mesh);  // the counts
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <map>
#include <numeric>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh/hex_topology.h"
#include "core/types.h"

namespace hex::testing {

/** What CheckBoundary found. Every count is 0 for a closed, oriented 2-manifold. */
struct BoundaryCheck {
  std::size_t boundary_quads = 0;
  std::size_t overshared_faces = 0;       ///< faces used by more than 2 hexes
  std::size_t degenerate_hexes = 0;       ///< hexes with a repeated node
  std::size_t nonmanifold_edges = 0;      ///< boundary edges not in exactly 2 boundary quads
  std::size_t misoriented_edges = 0;      ///< edges whose 2 quads run it the same way
  std::size_t nonmanifold_vertices = 0;   ///< boundary vertices whose quads form > 1 fan
  double enclosed_volume = 0;             ///< signed volume inside the boundary (> 0: outward)
  std::string first_problem;              ///< a description of the first defect found
  bool Ok() const {
    return overshared_faces == 0 && degenerate_hexes == 0 && nonmanifold_edges == 0 &&
           misoriented_edges == 0 && nonmanifold_vertices == 0;
  }
};

namespace mesh_checks_detail {

using Quad = std::array<uint32_t, 4>;
using Edge = std::pair<uint32_t, uint32_t>;

inline void Note(BoundaryCheck* c, const std::string& what) {
  if (c->first_problem.empty()) c->first_problem = what;
}

/** Faces used by exactly one hex, in that hex's outward kHexFaces order. */
inline std::vector<Quad> FindBoundaryQuads(const HexMesh& m, BoundaryCheck* c) {
  std::map<Quad, std::pair<int, Quad>> faces;  // sorted nodes -> (uses, oriented quad)
  for (std::size_t h = 0; h < m.HexCount(); ++h) {
    std::array<uint32_t, 8> n;
    std::copy_n(m.hexes.begin() + 8 * h, 8, n.begin());
    std::array<uint32_t, 8> sorted = n;
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) {
      ++c->degenerate_hexes;
      Note(c, "hex " + std::to_string(h) + " repeats a node");
    }
    for (const auto& f : mesh::kHexFaces) {
      Quad q{n[f[0]], n[f[1]], n[f[2]], n[f[3]]}, key = q;
      std::sort(key.begin(), key.end());
      auto& e = faces[key];
      if (++e.first == 1) e.second = q;
    }
  }
  std::vector<Quad> out;
  for (const auto& [key, use] : faces) {
    if (use.first == 1) out.push_back(use.second);
    if (use.first > 2) {
      ++c->overshared_faces;
      Note(c, "a face with node " + std::to_string(key[0]) + " is shared by " +
                  std::to_string(use.first) + " hexes");
    }
  }
  return out;
}

/** Edge manifoldness and orientation: each undirected edge in 2 quads, once each way. */
inline void CheckEdges(const std::vector<Quad>& quads, BoundaryCheck* c) {
  std::map<Edge, std::pair<int, int>> edges;  // (min, max) -> (uses min->max, uses max->min)
  for (const Quad& q : quads)
    for (int k = 0; k < 4; ++k) {
      uint32_t a = q[k], b = q[(k + 1) % 4];
      auto& e = edges[{std::min(a, b), std::max(a, b)}];
      ++(a < b ? e.first : e.second);
    }
  for (const auto& [e, uses] : edges) {
    const std::string name = std::to_string(e.first) + "-" + std::to_string(e.second);
    if (uses.first + uses.second != 2) {
      ++c->nonmanifold_edges;
      Note(c, "boundary edge " + name + " is in " + std::to_string(uses.first + uses.second) +
                  " boundary quads");
    } else if (uses.first != 1) {
      ++c->misoriented_edges;
      Note(c, "boundary edge " + name + " runs the same way in both of its quads");
    }
  }
}

/** Vertex manifoldness: around each boundary vertex, the quads joined through the edges
    at that vertex must form one fan (one connected set), not two sheets touching. */
inline void CheckVertices(const std::vector<Quad>& quads, BoundaryCheck* c) {
  std::map<uint32_t, std::vector<std::size_t>> around;
  for (std::size_t q = 0; q < quads.size(); ++q)
    for (uint32_t v : quads[q]) around[v].push_back(q);
  for (const auto& [v, qs] : around) {
    std::vector<std::size_t> parent(qs.size());
    std::iota(parent.begin(), parent.end(), 0);
    auto find = [&](std::size_t i) {
      while (parent[i] != i) i = parent[i] = parent[parent[i]];
      return i;
    };
    std::map<uint32_t, std::size_t> first_with;  // the other end of an edge at v -> a quad
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const Quad& q = quads[qs[i]];
      const int k = static_cast<int>(std::find(q.begin(), q.end(), v) - q.begin());
      for (uint32_t w : {q[(k + 1) % 4], q[(k + 3) % 4]}) {
        auto [it, fresh] = first_with.emplace(w, i);
        if (!fresh) parent[find(i)] = find(it->second);
      }
    }
    std::size_t fans = 0;
    for (std::size_t i = 0; i < qs.size(); ++i) fans += find(i) == i;
    if (fans > 1) {
      ++c->nonmanifold_vertices;
      Note(c, "boundary vertex " + std::to_string(v) + " has " + std::to_string(fans) +
                  " separate fans of quads");
    }
  }
}

/** Signed volume enclosed by the quads (each split into 2 triangles), by the divergence theorem. */
inline double EnclosedVolume(const HexMesh& m, const std::vector<Quad>& quads) {
  auto p = [&](uint32_t v) { return &m.positions[3 * v]; };
  double vol = 0;
  for (const Quad& q : quads)
    for (int t = 1; t < 3; ++t) {
      const double *a = p(q[0]), *b = p(q[t]), *d = p(q[t + 1]);
      vol += (a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0]) +
              a[2] * (b[0] * d[1] - b[1] * d[0])) / 6.0;
    }
  return vol;
}

}  // namespace mesh_checks_detail

/** Finds the boundary of `m` (faces used by one hex) and checks it: no face in more than 2
    hexes, no hex with a repeated node, every boundary edge in exactly 2 boundary quads run
    in opposite directions, every boundary vertex's quads a single fan. */
inline BoundaryCheck CheckBoundary(const HexMesh& m) {
  namespace d = mesh_checks_detail;
  BoundaryCheck c;
  const std::vector<d::Quad> quads = d::FindBoundaryQuads(m, &c);
  c.boundary_quads = quads.size();
  d::CheckEdges(quads, &c);
  d::CheckVertices(quads, &c);
  c.enclosed_volume = d::EnclosedVolume(m, quads);
  return c;
}

/** gtest predicate: the boundary is a closed, consistently and outward oriented
    2-manifold (edge and vertex manifold), and not empty. */
inline ::testing::AssertionResult IsClosedManifold(const HexMesh& m) {
  const BoundaryCheck c = CheckBoundary(m);
  if (c.Ok() && c.boundary_quads > 0 && c.enclosed_volume > 0)
    return ::testing::AssertionSuccess();
  std::ostringstream s;
  s << c.boundary_quads << " boundary quads, " << c.overshared_faces << " faces in >2 hexes, "
    << c.degenerate_hexes << " degenerate hexes, " << c.nonmanifold_edges
    << " non-manifold edges, " << c.misoriented_edges << " misoriented edges, "
    << c.nonmanifold_vertices << " non-manifold vertices, enclosed volume " << c.enclosed_volume;
  if (!c.first_problem.empty()) s << "; first: " << c.first_problem;
  return ::testing::AssertionFailure() << s.str();
}

}  // namespace hex::testing
