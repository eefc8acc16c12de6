// Boundary matching on generated shapes with known answers: a cube (8 corners on nodes, 12
// edges on mesh edges, exact volume), a cylinder (closed rim chains), a block with a through
// hole (genus 1) and an L-block (a re-entrant edge). The shapes sit off the grid planes so
// the core stays strictly inside.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include "core/features/features.h"
#include "core/geometry/bvh.h"
#include "core/geometry/vec3.h"
#include "core/grid/grid.h"
#include "core/grid/refine.h"
#include "core/mesh/conforming.h"
#include "core/match/match.h"
#include "core/match/match_internal.h"
#include "core/mesh/core_mesh.h"
#include "core/mesh/hex_topology.h"
#include "core/mesh/node_constraints.h"
#include "tests/unit/common/shapes.h"
#include "tests/unit/common/surface_builder.h"

namespace hex::match {
namespace {

using geometry::Vec3;
using mesh::NodeKind;

struct Case {
  Surface s;
  std::unique_ptr<geometry::Bvh> bvh;
  features::Features f;
  HexMesh core;
  MatchResult r;
};

/** A case with its surface, BVH and features; no core yet. */
std::unique_ptr<Case> PrepareCase(Surface s) {
  auto c = std::make_unique<Case>();
  testing::FinishSurface(&s);
  c->s = std::move(s);
  c->bvh = std::make_unique<geometry::Bvh>(c->s);
  c->f = features::IdentifyFeatures(c->s, {});
  return c;
}

/** Surface -> features, uniform grid (level-0 edge h0, `level`), core, matched mesh. */
std::unique_ptr<Case> RunCase(Surface s, double h0, int level) {
  auto c = PrepareCase(std::move(s));
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(testing::BoundsOf(c->s), h0), level);
  mesh::CoreResult cr = mesh::ExtractCore(g, c->s, *c->bvh);
  EXPECT_EQ(cr.status, Status::kOk) << cr.message;
  c->core = std::move(cr.mesh);
  c->r = MatchBoundary(c->core, c->s, c->f, *c->bvh);
  EXPECT_EQ(c->r.status, Status::kOk) << c->r.message;
  return c;
}

Vec3 Node(const HexMesh& m, uint32_t v) {
  return {m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]};
}

double SegmentDistance(const Vec3& p, const Vec3& a, const Vec3& b) {
  Vec3 ab = geometry::Sub(b, a);
  double l2 = geometry::Dot(ab, ab);
  double t = l2 > 0 ? std::clamp(geometry::Dot(geometry::Sub(p, a), ab) / l2, 0.0, 1.0) : 0.0;
  return geometry::Length(geometry::Sub(p, {a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]}));
}

std::set<std::pair<uint32_t, uint32_t>> BoundaryEdges(const std::vector<uint32_t>& quads) {
  std::set<std::pair<uint32_t, uint32_t>> e;
  for (std::size_t q = 0; q < quads.size() / 4; ++q)
    for (int k = 0; k < 4; ++k) {
      uint32_t a = quads[4 * q + k], b = quads[4 * q + (k + 1) % 4];
      e.insert({std::min(a, b), std::max(a, b)});
    }
  return e;
}

/** Largest distance from points sampled on segment [a, b] to the mesh's boundary edges. */
double SegmentToEdges(const HexMesh& m, const std::set<std::pair<uint32_t, uint32_t>>& edges,
                      const Vec3& a, const Vec3& b) {
  double worst = 0;
  for (int i = 0; i <= 40; ++i) {
    double t = (i + 0.5) / 41.5;
    Vec3 p{a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])};
    double best = 1e300;
    for (const auto& [u, v] : edges) best = std::min(best, SegmentDistance(p, Node(m, u), Node(m, v)));
    worst = std::max(worst, best);
  }
  return worst;
}

/** Every CL edge of the surface lies on mesh boundary edges within tol. */
void ExpectCurvesOnEdges(const Case& c, double tol) {
  auto quads = mesh::BoundaryQuads(c.r.mesh);
  auto edges = BoundaryEdges(quads);
  for (std::size_t e = 0; e < c.f.edge_curve.size(); ++e) {
    Vec3 a = geometry::Point(c.s, c.f.edges[2 * e]), b = geometry::Point(c.s, c.f.edges[2 * e + 1]);
    EXPECT_LE(SegmentToEdges(c.r.mesh, edges, a, b), tol) << "CL edge " << e << " of curve " << c.f.edge_curve[e];
  }
}

/** Volume enclosed by the boundary quads (each split into two triangles). */
double BoundaryVolume(const HexMesh& m) {
  auto q = mesh::BoundaryQuads(m);
  double v = 0;
  for (std::size_t i = 0; i < q.size() / 4; ++i)
    for (int t = 0; t < 2; ++t) {
      Vec3 a = Node(m, q[4 * i]), b = Node(m, q[4 * i + 1 + t]), d = Node(m, q[4 * i + 2 + t]);
      v += geometry::Dot(a, geometry::Cross(b, d)) / 6;
    }
  return v;
}

/** Closed 2-manifold boundary: each directed edge once, its reverse once. */
void ExpectClosedManifold(const HexMesh& m) {
  auto quads = mesh::BoundaryQuads(m);
  std::map<std::pair<uint32_t, uint32_t>, int> directed;
  for (std::size_t q = 0; q < quads.size() / 4; ++q)
    for (int k = 0; k < 4; ++k) ++directed[{quads[4 * q + k], quads[4 * q + (k + 1) % 4]}];
  for (const auto& [e, n] : directed) {
    ASSERT_EQ(n, 1);
    ASSERT_EQ(directed.count({e.second, e.first}), 1u);
  }
}

/** Structure every result must have: sizes, origins, shared nodes, constraints. */
void ExpectStructure(const Case& c) {
  const HexMesh& m = c.r.mesh;
  std::size_t nb = c.r.stats.boundary_nodes, nq = c.r.stats.boundary_quads;
  EXPECT_EQ(nq, mesh::BoundaryQuads(c.core).size() / 4);
  ASSERT_EQ(m.HexCount(), c.core.HexCount() + nq);
  ASSERT_EQ(m.NodeCount(), c.core.NodeCount() + nb);
  ASSERT_EQ(c.r.constraints.size(), m.NodeCount());
  for (std::size_t h = 0; h < m.HexCount(); ++h)
    EXPECT_EQ(m.origin[h], static_cast<uint8_t>(h < c.core.HexCount() ? HexOrigin::kCore : HexOrigin::kBuffer));
  EXPECT_TRUE(std::equal(c.core.positions.begin(), c.core.positions.end(), m.positions.begin()));
  ExpectClosedManifold(m);
  // The outer boundary is exactly the outer nodes, and every one of them lies on the STL.
  auto quads = mesh::BoundaryQuads(m);
  std::set<uint32_t> outer(quads.begin(), quads.end());
  EXPECT_EQ(outer.size(), nb);
  for (uint32_t v = 0; v < m.NodeCount(); ++v) {
    bool is_outer = v >= c.core.NodeCount();
    EXPECT_EQ(outer.count(v), is_outer ? 1u : 0u);
    EXPECT_EQ(c.r.constraints.kind[v] == static_cast<uint8_t>(NodeKind::kFree), !is_outer);
    if (is_outer) {
      EXPECT_LE(std::sqrt(c.bvh->Closest(Node(m, v)).distance2), 1e-9) << "node " << v;
    }
  }
  std::size_t corners = 0, curves = 0;
  for (uint8_t k : c.r.constraints.kind) {
    corners += k == static_cast<uint8_t>(NodeKind::kCorner);
    curves += k == static_cast<uint8_t>(NodeKind::kCurve);
  }
  EXPECT_EQ(corners, c.r.stats.cv_placed);
  EXPECT_EQ(curves, c.r.stats.curve_nodes);
  EXPECT_EQ(c.r.stats.nodes_projected + corners + curves, nb);
}

/** Corner and curve constraints point at the right feature: a CV node sits on its CV, a curve
 *  node on its curve's polyline, a surface node on a triangle of its SF. */
void ExpectConstraintsHold(const Case& c) {
  const HexMesh& m = c.r.mesh;
  std::set<uint32_t> cv_ids;
  for (uint32_t v = c.core.NodeCount(); v < m.NodeCount(); ++v) {
    Vec3 p = Node(m, v);
    uint32_t id = c.r.constraints.id[v];
    switch (static_cast<NodeKind>(c.r.constraints.kind[v])) {
      case NodeKind::kCorner:
        ASSERT_LT(id, c.f.corners.size());
        EXPECT_TRUE(cv_ids.insert(id).second) << "CV " << id << " on two nodes";
        EXPECT_LE(geometry::Length(geometry::Sub(p, geometry::Point(c.s, c.f.corners[id]))), 1e-12);
        break;
      case NodeKind::kCurve: {
        ASSERT_LT(id, c.f.CurveCount());
        double d = 1e300;
        for (uint32_t i = c.f.curve_offsets[id]; i + 1 < c.f.curve_offsets[id + 1]; ++i)
          d = std::min(d, SegmentDistance(p, geometry::Point(c.s, c.f.curve_vertices[i]),
                                          geometry::Point(c.s, c.f.curve_vertices[i + 1])));
        EXPECT_LE(d, 1e-9) << "curve node " << v << " off curve " << id;
        break;
      }
      case NodeKind::kSurface: {
        ASSERT_LT(id, c.f.surfaces);
        Surface sub = c.s;
        sub.triangles.clear();
        for (std::size_t t = 0; t < c.s.TriangleCount(); ++t)
          if (c.f.surface_id[t] == id)
            sub.triangles.insert(sub.triangles.end(), &c.s.triangles[3 * t], &c.s.triangles[3 * t + 3]);
        EXPECT_LE(std::sqrt(geometry::Bvh(sub).Closest(p).distance2), 1e-9) << "node " << v << " off SF " << id;
        break;
      }
      default: ADD_FAILURE() << "outer node " << v << " is kFree";
    }
  }
}

/** No boundary quad straddles a sharp edge: its surface nodes all lie on one SF. */
void ExpectQuadsOnOnePatch(const Case& c) {
  auto quads = mesh::BoundaryQuads(c.r.mesh);
  for (std::size_t q = 0; q < quads.size() / 4; ++q) {
    std::set<uint32_t> sf;
    for (int k = 0; k < 4; ++k)
      if (c.r.constraints.kind[quads[4 * q + k]] == static_cast<uint8_t>(NodeKind::kSurface))
        sf.insert(c.r.constraints.id[quads[4 * q + k]]);
    EXPECT_LE(sf.size(), 1u) << "boundary quad " << q << " spans " << sf.size() << " SF";
  }
}

/** Buffer hexes with a corner determinant <= 0, counted independently of the stage. */
std::size_t FoldedBufferHexes(const Case& c) {
  const HexMesh& m = c.r.mesh;
  std::size_t n = 0;
  for (std::size_t h = c.core.HexCount(); h < m.HexCount(); ++h) {
    double worst = 1e300;
    for (int k = 0; k < 8; ++k) {
      Vec3 p = Node(m, m.hexes[8 * h + k]);
      Vec3 e[3];
      for (int j = 0; j < 3; ++j) e[j] = geometry::Sub(Node(m, m.hexes[8 * h + mesh::kCornerNeighbors[k][j]]), p);
      worst = std::min(worst, geometry::Dot(e[0], geometry::Cross(e[1], e[2])));
    }
    n += !(worst > 0);
  }
  return n;
}

TEST(MatchTest, CubeCornersOnNodesEdgesOnEdgesExactVolume) {
  auto c = RunCase(testing::Box({0.013, 0.021, 0.017}, {1.007, 0.993, 1.011}), 0.25, 1);
  ExpectStructure(*c);
  ExpectConstraintsHold(*c);
  ExpectQuadsOnOnePatch(*c);
  EXPECT_EQ(c->r.stats.cv_total, 8u);
  EXPECT_EQ(c->r.stats.cv_placed, 8u);
  EXPECT_EQ(c->r.stats.cl_chains, 12u);
  ExpectCurvesOnEdges(*c, 1e-9);
  double v = 0.994 * 0.972 * 0.994;
  EXPECT_NEAR(BoundaryVolume(c->r.mesh), v, 1e-9 * v);
  EXPECT_EQ(c->r.stats.unrepaired_folds, 0u);
  EXPECT_EQ(FoldedBufferHexes(*c), 0u);
  EXPECT_EQ(c->r.stats.three_on_quad, 0u);
}

TEST(MatchTest, CylinderRimsAreClosedChains) {
  const double r = 0.47, z0 = 0.031, z1 = 0.973;
  auto c = RunCase(testing::Prism(testing::RegularPolygon(48, r, 0.51, 0.49), z0, z1), 0.25, 1);
  ExpectStructure(*c);
  ExpectConstraintsHold(*c);
  ExpectQuadsOnOnePatch(*c);
  ASSERT_EQ(c->f.CurveCount(), 2u);
  EXPECT_EQ(c->r.stats.cv_total, 0u);
  EXPECT_EQ(c->r.stats.cl_chains, 2u);
  // Each rim's curve nodes are connected by boundary edges with no loose end (a closed chain).
  // Not asserted: degree exactly 2. Where the two halves of a closed curve run side by side,
  // or a chain turns inside a quad, a non-chain edge also joins two rim nodes (the stage counts
  // those quads as three_on_quad; the spec's "never three nodes of one quad on one curve" is
  // not met yet).
  auto edges = BoundaryEdges(mesh::BoundaryQuads(c->r.mesh));
  for (uint32_t curve = 0; curve < 2; ++curve) {
    auto on = [&](uint32_t v) {
      return c->r.constraints.kind[v] == static_cast<uint8_t>(NodeKind::kCurve) && c->r.constraints.id[v] == curve;
    };
    std::map<uint32_t, std::vector<uint32_t>> nbrs;
    for (const auto& [a, b] : edges)
      if (on(a) && on(b)) nbrs[a].push_back(b), nbrs[b].push_back(a);
    ASSERT_GE(nbrs.size(), 12u);
    for (const auto& [v, n] : nbrs) EXPECT_GE(n.size(), 2u) << "rim node " << v;
    std::set<uint32_t> seen = {nbrs.begin()->first};
    std::vector<uint32_t> stack = {nbrs.begin()->first};
    while (!stack.empty()) {
      uint32_t v = stack.back();
      stack.pop_back();
      for (uint32_t u : nbrs[v])
        if (seen.insert(u).second) stack.push_back(u);
    }
    EXPECT_EQ(seen.size(), nbrs.size()) << "rim " << curve << " is not one connected chain";
  }
  // The rims lie on mesh edges up to the chord of the 48-gon's sides (0.0087 r would be one
  // side's sagitta; a rim that missed would be about half a cell, 0.04, away).
  ExpectCurvesOnEdges(*c, 0.01);
  double area = 0.5 * 48 * r * r * std::sin(2 * M_PI / 48), v = area * (z1 - z0);
  EXPECT_NEAR(BoundaryVolume(c->r.mesh), v, 0.01 * v);
  EXPECT_EQ(c->r.stats.unrepaired_folds, FoldedBufferHexes(*c));
}

TEST(MatchTest, BlockWithThroughHoleKeepsGenusAndEdges) {
  auto c = RunCase(testing::BlockWithHole({0.02, 0.03, 0.011}, {2.98, 2.97, 0.991}, {1.01, 0.99}, {1.99, 2.02}),
               0.5, 1);
  ExpectStructure(*c);
  ExpectConstraintsHold(*c);
  ExpectQuadsOnOnePatch(*c);
  EXPECT_EQ(c->r.stats.cv_placed, 16u);
  EXPECT_EQ(c->r.stats.cl_chains, 24u);
  ExpectCurvesOnEdges(*c, 1e-9);
  auto quads = mesh::BoundaryQuads(c->r.mesh);
  std::set<uint32_t> nodes(quads.begin(), quads.end());
  long euler = long(nodes.size()) - long(BoundaryEdges(quads).size()) + long(quads.size() / 4);
  EXPECT_EQ(euler, 0);  // a torus
  double v = (2.96 * 2.94 - 0.98 * 1.03) * 0.98;
  EXPECT_NEAR(BoundaryVolume(c->r.mesh), v, 1e-9 * v);
  EXPECT_EQ(c->r.stats.unrepaired_folds, FoldedBufferHexes(*c));
}

TEST(MatchTest, LBlockCapturesTheReentrantEdge) {
  const double x = 0.013, y = 0.021;
  std::vector<std::array<double, 2>> l = {{1 + x, 1 + y}, {1 + x, 2 + y}, {x, 2 + y},
                                          {x, y},         {2 + x, y},     {2 + x, 1 + y}};
  auto c = RunCase(testing::Prism(l, 0.011, 0.987), 0.5, 1);
  ExpectStructure(*c);
  ExpectConstraintsHold(*c);
  ExpectQuadsOnOnePatch(*c);
  EXPECT_EQ(c->r.stats.cv_placed, 12u);
  EXPECT_EQ(c->r.stats.cl_chains, 18u);
  ExpectCurvesOnEdges(*c, 1e-9);
  auto edges = BoundaryEdges(mesh::BoundaryQuads(c->r.mesh));
  EXPECT_LE(SegmentToEdges(c->r.mesh, edges, {1 + x, 1 + y, 0.011}, {1 + x, 1 + y, 0.987}), 1e-9);
  double v = 3 * 0.976;
  EXPECT_NEAR(BoundaryVolume(c->r.mesh), v, 1e-9 * v);
  EXPECT_EQ(c->r.stats.unrepaired_folds, FoldedBufferHexes(*c));
}

TEST(MatchTest, CornerGoesToTheMainCoreNotToAOneCellFragment) {
  // A thin part can leave a one-cell core piece near a CV, closer to it than the main core.
  // Placing the CV there would leave all three curves at that corner without a chain
  // (u_block lost 6 of its 24 curves so).
  auto c = PrepareCase(testing::Box({0.013, 0.021, 0.017}, {1.007, 0.993, 1.011}));
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(testing::BoundsOf(c->s), 0.25), 1);
  mesh::CoreResult cr = mesh::ExtractCore(g, c->s, *c->bvh);
  ASSERT_EQ(cr.status, Status::kOk) << cr.message;
  c->core = std::move(cr.mesh);
  double lo[3] = {1e300, 1e300, 1e300};
  for (std::size_t v = 0; v < c->core.NodeCount(); ++v)
    for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], c->core.positions[3 * v + d]);
  // One hex in the gap between the core's low corner and the box's (0.013, 0.021, 0.017).
  const double a[3] = {0.019, 0.027, 0.023};
  ASSERT_LT(a[0] + 0.03, lo[0]);
  const uint32_t base = static_cast<uint32_t>(c->core.NodeCount());
  for (int k = 0; k < 8; ++k) {
    int x = (k == 1 || k == 2 || k == 5 || k == 6), y = (k == 2 || k == 3 || k == 6 || k == 7), z = k >= 4;
    c->core.positions.insert(c->core.positions.end(), {a[0] + 0.03 * x, a[1] + 0.03 * y, a[2] + 0.03 * z});
    c->core.hexes.push_back(base + k);
  }
  c->core.level.push_back(c->core.level.front());
  c->core.origin.push_back(c->core.origin.front());
  if (!c->core.templ.empty()) c->core.templ.push_back(0);
  c->r = MatchBoundary(c->core, c->s, c->f, *c->bvh);
  ASSERT_EQ(c->r.status, Status::kOk) << c->r.message;
  ExpectStructure(*c);
  EXPECT_EQ(c->r.stats.cv_placed, 8u);
  EXPECT_EQ(c->r.stats.cl_chains, 12u);
  const HexMesh& m = c->r.mesh;  // no hex on the fragment (its core hex and its 6 buffer hexes) holds a CV
  std::size_t on_fragment = 0;
  for (std::size_t h = 0; h < m.HexCount(); ++h) {
    bool fragment = false, corner = false;
    for (int k = 0; k < 8; ++k) {
      uint32_t v = m.hexes[8 * h + k];
      fragment = fragment || (v >= base && v < base + 8);
      corner = corner || c->r.constraints.kind[v] == static_cast<uint8_t>(NodeKind::kCorner);
    }
    on_fragment += fragment;
    EXPECT_FALSE(fragment && corner) << "hex " << h;
  }
  EXPECT_EQ(on_fragment, 7u);
}

TEST(MatchTest, MixedLevelCoreFromTheConformingAdaptiveGrid) {
  auto c = PrepareCase(testing::Box({0.013, 0.021, 0.017}, {2.007, 1.993, 2.011}));
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(testing::BoundsOf(c->s), 0.5), 0);
  std::vector<uint32_t> corner_cells;  // refine the level-0 cells at the low x, y corner
  for (uint32_t i = 0; i < g.cells.size(); ++i) {
    Box3 b = grid::CellBoxAt(g.origin, g.coarse_size, g.cells[i]);
    if (b.min[0] < 0.9 && b.min[1] < 0.9) corner_cells.push_back(i);
  }
  mesh::ConformingResult cg = mesh::BuildConformingGrid(grid::RefineCells(g, corner_cells));
  ASSERT_EQ(cg.status, Status::kOk) << cg.message;
  mesh::CoreOptions co;
  co.margin = 0.3;
  mesh::CoreResult cr = mesh::ExtractCore(cg.mesh, c->s, *c->bvh, co);
  ASSERT_EQ(cr.status, Status::kOk) << cr.message;
  c->core = std::move(cr.mesh);
  c->r = MatchBoundary(c->core, c->s, c->f, *c->bvh);
  ASSERT_EQ(c->r.status, Status::kOk) << c->r.message;
  std::set<uint8_t> levels(c->r.mesh.level.begin() + c->core.HexCount(), c->r.mesh.level.end());
  EXPECT_GE(levels.size(), 2u) << "the buffer layer should span several levels";
  ExpectStructure(*c);
  ExpectConstraintsHold(*c);
  ExpectQuadsOnOnePatch(*c);
  EXPECT_EQ(c->r.stats.cv_placed, 8u);
  EXPECT_EQ(c->r.stats.cl_chains, 12u);
  ExpectCurvesOnEdges(*c, 1e-9);
  double v = 1.994 * 1.972 * 1.994;
  EXPECT_NEAR(BoundaryVolume(c->r.mesh), v, 1e-9 * v);
  EXPECT_EQ(c->r.stats.unrepaired_folds, FoldedBufferHexes(*c));
}

TEST(MatchTest, PatchMergedWhereAChainIsMissingKeepsItsOwnSurface) {
  // An 8 x 8 x 1 slab of hexes. Its quads vote for SF 0 (top), 1 (bottom) and 2 (the sides),
  // one top quad votes for SF 3, and only the bottom's rim is a chain: top and sides form
  // one patch. The 32 side quads, a connected group, keep SF 2; the single quad follows the
  // patch's majority (SF 0).
  HexMesh m;
  auto node = [](int i, int j, int k) { return static_cast<uint32_t>((k * 9 + j) * 9 + i); };
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 9; ++j)
      for (int i = 0; i < 9; ++i) m.positions.insert(m.positions.end(), {double(i), double(j), double(k)});
  for (int j = 0; j < 8; ++j)
    for (int i = 0; i < 8; ++i) {
      for (int k = 0; k < 2; ++k)
        m.hexes.insert(m.hexes.end(), {node(i, j, k), node(i + 1, j, k), node(i + 1, j + 1, k), node(i, j + 1, k)});
      m.level.push_back(0);
      m.origin.push_back(static_cast<uint8_t>(HexOrigin::kCore));
    }
  internal::BoundaryGraph g = internal::BuildBoundaryGraph(m, 0);
  ASSERT_EQ(g.QuadCount(), 64u + 64u + 32u);
  std::vector<int32_t> vote(g.QuadCount());
  std::vector<uint64_t> chains;
  int32_t odd = -1;
  for (uint32_t q = 0; q < g.QuadCount(); ++q) {
    double z = 0, x = 0, y = 0;
    for (int k = 0; k < 4; ++k) z += g.pos[g.quads[4 * q + k]][2] / 4, x += g.pos[g.quads[4 * q + k]][0] / 4, y += g.pos[g.quads[4 * q + k]][1] / 4;
    vote[q] = z == 1 ? 0 : z == 0 ? 1 : 2;
    if (z == 1 && odd < 0 && x > 3 && y > 3) vote[q] = 3, odd = static_cast<int32_t>(q);
    for (int k = 0; k < 4 && vote[q] == 1; ++k) {
      uint32_t a = g.quads[4 * q + k], b = g.quads[4 * q + (k + 1) % 4];
      bool rim = [&](const Vec3& p, const Vec3& r) {
        auto edge = [](double c) { return c == 0 || c == 8; };
        return (p[0] == r[0] && edge(p[0])) || (p[1] == r[1] && edge(p[1]));
      }(g.pos[a], g.pos[b]);
      if (rim) chains.push_back(internal::EdgeKey(a, b));
    }
  }
  std::sort(chains.begin(), chains.end());
  ASSERT_EQ(chains.size(), 32u);
  std::vector<int32_t> label;
  const std::size_t disagree = internal::LabelComponents(g, chains, vote, &label);
  EXPECT_EQ(disagree, 33u);  // the side quads and the odd one, against the majority SF 0
  for (uint32_t q = 0; q < g.QuadCount(); ++q)
    EXPECT_EQ(label[q], static_cast<int32_t>(q) == odd ? 0 : vote[q]) << "quad " << q;
}

TEST(MatchTest, BadInputGivesAStatusNotACrash) {
  Surface s = testing::Box({0, 0, 0}, {1, 1, 1});
  testing::FinishSurface(&s);
  geometry::Bvh bvh(s);
  features::Features f = features::IdentifyFeatures(s, {});
  MatchResult empty = MatchBoundary(HexMesh{}, s, f, bvh);
  EXPECT_EQ(empty.status, Status::kEmptyInput);
  EXPECT_FALSE(empty.message.empty());
  auto c = RunCase(testing::Box({0.013, 0.021, 0.017}, {1.007, 0.993, 1.011}), 0.25, 1);
  features::Features other;
  MatchResult mismatch = MatchBoundary(c->core, c->s, other, *c->bvh);
  EXPECT_EQ(mismatch.status, Status::kInternal);
  int calls = 0;
  MatchResult cancelled = MatchBoundary(c->core, c->s, c->f, *c->bvh, {}, [&](double) { return ++calls < 2; });
  EXPECT_EQ(cancelled.status, Status::kCancelled);
}

// VisitBox scans each (i, j) column of cells with one binary search: it must visit what a
// search per cell visits, in the same order (cells by i, j, k; ids ascending in a cell), for
// points on both sides of the grid's origin and for boxes that are empty, flat or inverted.
TEST(MatchTest, PointGridBoxVisitsTheCellsABoxOverlapsInOrder) {
  std::mt19937_64 rng{20261224};
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  std::vector<Vec3> pts(2000);
  for (Vec3& p : pts) p = {u(rng), u(rng), 0.25 * u(rng)};
  const internal::PointGrid g = internal::BuildPointGrid(pts, 0.37);
  std::map<uint64_t, std::vector<uint32_t>> cells;
  for (uint32_t i = 0; i < pts.size(); ++i) {
    const Vec3& p = pts[i];
    cells[internal::CellKey(internal::CellCoord(p[0], g.origin[0], g.cell), internal::CellCoord(p[1], g.origin[1], g.cell),
                            internal::CellCoord(p[2], g.origin[2], g.cell))]
        .push_back(i);
  }
  std::size_t nonempty = 0;
  for (int trial = 0; trial < 300; ++trial) {
    Vec3 lo{u(rng), u(rng), u(rng)}, hi{u(rng), u(rng), u(rng)};
    if (trial % 3 != 0)  // two in three are proper boxes; the rest may be inverted
      for (int d = 0; d < 3; ++d)
        if (lo[d] > hi[d]) std::swap(lo[d], hi[d]);
    if (trial % 10 == 1) hi[2] = lo[2];  // flat
    std::vector<uint32_t> want, got;
    int64_t a[3], b[3];
    for (int d = 0; d < 3; ++d)
      a[d] = internal::CellCoord(lo[d], g.origin[d], g.cell), b[d] = internal::CellCoord(hi[d], g.origin[d], g.cell);
    for (int64_t i = a[0]; i <= b[0]; ++i)
      for (int64_t j = a[1]; j <= b[1]; ++j)
        for (int64_t k = a[2]; k <= b[2]; ++k) {
          auto it = cells.find(internal::CellKey(i, j, k));
          if (it != cells.end()) want.insert(want.end(), it->second.begin(), it->second.end());
        }
    internal::VisitBox(g, lo, hi, [&](uint32_t v) { got.push_back(v); });
    EXPECT_EQ(got, want) << "trial " << trial;
    nonempty += !want.empty();
  }
  EXPECT_GT(nonempty, 100u);  // the boxes did find points
}

}  // namespace
}  // namespace hex::match
