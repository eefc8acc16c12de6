#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <random>

#include "common/mesh_checks.h"
#include "common/shapes.h"
#include "common/surface_builder.h"
#include "core/geometry/bvh.h"
#include "core/geometry/vec3.h"
#include "core/grid/grid.h"
#include "core/grid/refine.h"
#include "core/mesh/conforming.h"
#include "core/mesh/core_mesh.h"
#include "core/mesh/hex_topology.h"
#include "core/quality/hex_quality.h"

namespace hex {
namespace {

using testing::BoundsOf;

/** The core's boundary is a closed, oriented 2-manifold (edges and vertices), and
    mesh::BoundaryQuads finds the same boundary as the independent check. */
void ExpectClosedManifold(const HexMesh& m) {
  EXPECT_TRUE(testing::IsClosedManifold(m));
  EXPECT_EQ(mesh::BoundaryQuads(m).size() / 4, testing::CheckBoundary(m).boundary_quads);
}

TEST(GridTest, CoarseGridCoversBoxWithMargin) {
  Box3 b;
  b.min = {0.1, 0.1, 0.1};
  b.max = {2.9, 1.0, 0.5};
  grid::Grid g = grid::CoarseGrid(b, 1.0);
  EXPECT_EQ(g.dims[0], 4);
  for (int a = 0; a < 3; ++a) {
    EXPECT_LE(g.origin[a], b.min[a] - 0.25);
    EXPECT_GE(g.origin[a] + g.dims[a] * g.coarse_size, b.max[a] + 0.25);
  }
  grid::Grid u = grid::UniformGrid(g, 2);
  EXPECT_EQ(u.cells.size(), static_cast<std::size_t>(grid::UniformCellCount(g, 2)));
  EXPECT_NEAR(u.CellSize(2), 1.0 / 9, 1e-15);
}

TEST(CoreMeshTest, BoxGivesExactCellCountAndPerfectQuality) {
  Surface s = testing::Box({0.1, 0.1, 0.1}, {2.9, 2.9, 2.9});
  testing::FinishSurface(&s);
  geometry::Bvh bvh(s);
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 1.0), 1);
  mesh::CoreResult r = mesh::ExtractCore(g, s, bvh);
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  // Cells [-0.5 + i/3, -0.5 + (i+1)/3] inside [0.1, 2.9] for i = 2..9: 8 per axis.
  EXPECT_EQ(r.mesh.HexCount(), 512u);
  EXPECT_EQ(r.mesh.NodeCount(), 729u);
  EXPECT_EQ(r.removed_for_manifold, 0u);
  std::vector<uint32_t> quads = mesh::BoundaryQuads(r.mesh);
  EXPECT_EQ(quads.size() / 4, 6u * 64u);
  ExpectClosedManifold(r.mesh);
  std::vector<float> sj;
  quality::QualitySummary q = quality::Summarize(r.mesh, &sj);
  EXPECT_NEAR(q.min_scaled_jacobian, 1.0, 1e-12);
}

// Faces of the model on grid planes: grid points on the surface count as outside, whatever
// the last bit of their winding number (which differs between math libraries).
TEST(CoreMeshTest, FacesOnGridPlanesAreOutside) {
  const double e = 5.0 / 3.0;  // with coarse size 1, level-1 planes fall on 0 and 5/3
  Surface s = testing::Box({0, 0, 0}, {e, e, e});
  testing::FinishSurface(&s);
  geometry::Bvh bvh(s);
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 1.0), 1);
  ASSERT_NEAR(g.origin[0], -2.0 / 3.0, 1e-12);
  mesh::CoreResult r = mesh::ExtractCore(g, s, bvh);
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  // Cells [i/3 - 2/3, (i+1)/3 - 2/3] with corners strictly inside (0, 5/3): i = 3..5.
  EXPECT_EQ(r.mesh.HexCount(), 27u);
}

TEST(CoreMeshTest, GridMeshIsTheWholeLattice) {
  Box3 b;
  b.min = {0, 0, 0};
  b.max = {1, 1, 1};
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(b, 0.5), 1);
  mesh::ConformingResult r = mesh::BuildConformingGrid(g);
  ASSERT_EQ(r.status, Status::kOk);
  std::size_t n = 9;  // 3 coarse cells of 3 per axis
  EXPECT_EQ(r.mesh.HexCount(), n * n * n);
  EXPECT_EQ(r.mesh.NodeCount(), (n + 1) * (n + 1) * (n + 1));
  ExpectClosedManifold(r.mesh);
}

// The core of a mixed-level grid: the transition elements are classified like any cell, the
// boundary is a closed manifold, and the margin removes the cells too near the surface.
TEST(CoreMeshTest, AdaptiveGridCoreIsManifoldAndHonoursTheMargin) {
  Surface s = testing::Sphere({0, 0, 0}, 1);
  testing::FinishSurface(&s);
  geometry::Bvh bvh(s);
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 0.5), 1);
  std::vector<uint32_t> pick;
  for (std::size_t n = 0; n < g.cells.size(); ++n)
    if (g.CellBox(g.cells[n]).min[0] > 0.2) pick.push_back(static_cast<uint32_t>(n));
  g = grid::RefineCells(g, pick);
  grid::BalanceGrid(&g);
  mesh::ConformingResult c = mesh::BuildConformingGrid(g);
  ASSERT_EQ(c.status, Status::kOk);
  mesh::CoreResult r0 = mesh::ExtractCore(c.mesh, s, bvh);
  ASSERT_EQ(r0.status, Status::kOk) << r0.message;
  std::set<int> levels(r0.mesh.level.begin(), r0.mesh.level.end());
  EXPECT_GE(levels.size(), 2u);
  ExpectClosedManifold(r0.mesh);
  mesh::CoreOptions o;
  o.margin = 0.3;
  mesh::CoreResult r1 = mesh::ExtractCore(c.mesh, s, bvh, o);
  ASSERT_EQ(r1.status, Status::kOk) << r1.message;
  EXPECT_GT(r1.removed_for_margin, 0u);
  EXPECT_LT(r1.mesh.HexCount(), r0.mesh.HexCount());
  ExpectClosedManifold(r1.mesh);
  // Every kept cell's nodes are at least margin x its size from the surface.
  for (std::size_t h = 0; h < r1.mesh.HexCount(); ++h) {
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (int k = 0; k < 8; ++k)
      for (int a = 0; a < 3; ++a) {
        double x = r1.mesh.positions[3 * r1.mesh.hexes[8 * h + k] + a];
        lo[a] = std::min(lo[a], x), hi[a] = std::max(hi[a], x);
      }
    double size = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    for (int k = 0; k < 8; ++k) {
      const double* p = &r1.mesh.positions[3 * r1.mesh.hexes[8 * h + k]];
      double d = 1 - std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);  // sphere of radius 1
      ASSERT_GE(d, 0.3 * size * 0.98) << "hex " << h;
    }
  }
}

// The pipeline's margin search classifies the cells once (ClassifyCells) and extracts the
// core for each margin from that: the same cores as ExtractCore on its own, bit for bit.
TEST(CoreMeshTest, ClassifiedCellsGiveTheSameCoreForEveryMargin) {
  Surface s = testing::Sphere({0, 0, 0}, 1);
  testing::FinishSurface(&s);
  geometry::Bvh bvh(s);
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 0.5), 1);
  mesh::ConformingResult c = mesh::BuildConformingGrid(g);
  ASSERT_EQ(c.status, Status::kOk);
  const mesh::CoreCells cells = mesh::ClassifyCells(c.mesh, bvh);
  ASSERT_EQ(cells.status, Status::kOk);
  ASSERT_EQ(cells.inside.size(), c.mesh.HexCount());
  std::size_t removed = 0;
  for (double margin : {0.0, 0.15, 0.2, 0.3}) {
    mesh::CoreOptions o;
    o.margin = margin;
    o.visible_normals = margin > 0;
    const mesh::CoreResult a = mesh::ExtractCore(c.mesh, s, bvh, o);
    const mesh::CoreResult b = mesh::ExtractCore(c.mesh, cells, bvh, o);
    ASSERT_EQ(a.status, Status::kOk) << a.message;
    ASSERT_EQ(b.status, Status::kOk) << b.message;
    EXPECT_EQ(a.mesh.hexes, b.mesh.hexes) << margin;
    EXPECT_EQ(a.mesh.positions, b.mesh.positions) << margin;
    EXPECT_EQ(a.removed_for_margin, b.removed_for_margin) << margin;
    EXPECT_EQ(a.removed_for_visibility, b.removed_for_visibility) << margin;
    EXPECT_GE(a.removed_for_margin, removed) << "a larger margin removes at least as many cells";
    removed = a.removed_for_margin;
  }
  EXPECT_GT(removed, 0u);
  mesh::CoreCells wrong = cells;
  wrong.inside.pop_back();
  EXPECT_EQ(mesh::ExtractCore(c.mesh, wrong, bvh).status, Status::kInvalidOption);
}

// Property: a union of random overlapping spheres gives many edge- and vertex-touching cell
// configurations; after cleanup the core boundary must be a closed, oriented 2-manifold.
/** Eight random spheres (centres in `pos`^3, radii from `rad`), finished as one surface. */
Surface BlobUnion(std::mt19937& rng, std::uniform_real_distribution<double>& pos,
                  std::uniform_real_distribution<double>& rad) {
  Surface s;
  for (int k = 0; k < 8; ++k) testing::Append(&s, testing::Sphere({pos(rng), pos(rng), pos(rng)}, rad(rng)));
  testing::FinishSurface(&s);
  return s;
}

TEST(CoreMeshTest, RandomBlobUnionsGiveManifoldCore) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> pos(0.0, 1.0), rad(0.12, 0.3);
  std::size_t total_removed = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const Surface s = BlobUnion(rng, pos, rad);
    geometry::Bvh bvh(s);
    grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 0.25), 1);
    mesh::CoreResult r = mesh::ExtractCore(g, s, bvh);
    ASSERT_EQ(r.status, Status::kOk) << r.message;
    ASSERT_GT(r.mesh.HexCount(), 0u);
    ExpectClosedManifold(r.mesh);
    // Every kept cell's corners are inside the union.
    for (std::size_t v = 0; v < r.mesh.NodeCount(); ++v) {
      geometry::Vec3 p{r.mesh.positions[3 * v], r.mesh.positions[3 * v + 1], r.mesh.positions[3 * v + 2]};
      ASSERT_TRUE(bvh.Inside(p));
    }
    total_removed += r.removed_for_manifold;
  }
  EXPECT_GT(total_removed, 0u) << "the random trials should exercise the cleanup";
}

/** Boundary nodes of m that no direction sees from outside: for none of 20,000 directions
 * (a Fibonacci sphere, about 1.4 degrees apart) is the cosine with the outward normal of
 * every boundary quad at the node at least 0.03. (The core's own test takes a few
 * candidate directions at 0.05; a node it passes has a sample here within 0.0125 of that.) */
std::size_t InvisibleBoundaryNodes(const HexMesh& m) {
  const std::vector<uint32_t> q = mesh::BoundaryQuads(m);
  std::map<uint32_t, std::vector<geometry::Vec3>> at;
  auto P = [&](uint32_t v) { return geometry::Vec3{m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]}; };
  for (std::size_t i = 0; i < q.size(); i += 4) {
    geometry::Vec3 n = geometry::Cross(geometry::Sub(P(q[i + 2]), P(q[i])), geometry::Sub(P(q[i + 3]), P(q[i + 1])));
    const double l = geometry::Length(n);
    for (double& x : n) x /= l;
    for (int k = 0; k < 4; ++k) at[q[i + k]].push_back(n);
  }
  const int ns = 20000;
  std::vector<geometry::Vec3> dirs(ns);
  for (int i = 0; i < ns; ++i) {
    const double z = 1 - (2.0 * i + 1) / ns, r = std::sqrt(1 - z * z), phi = i * 2.399963229728653;
    dirs[i] = {r * std::cos(phi), r * std::sin(phi), z};
  }
  std::size_t bad = 0;
  for (const auto& [v, normals] : at) {
    bool seen = false;
    for (const geometry::Vec3& d : dirs) {
      bool all = true;
      for (const geometry::Vec3& n : normals) all = all && geometry::Dot(d, n) >= 0.03;
      if (all) { seen = true; break; }
    }
    bad += !seen;
  }
  return bad;
}

TEST(CoreMeshTest, VisibilityCleanupLeavesEveryBoundaryNodeSeenFromOutside) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> pos(0.0, 1.0), rad(0.1, 0.25);
  std::size_t invisible_without = 0, removed = 0, cores = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const Surface s = BlobUnion(rng, pos, rad);
    geometry::Bvh bvh(s);
    grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 0.25), 1);
    const mesh::CoreResult plain = mesh::ExtractCore(g, s, bvh);
    ASSERT_EQ(plain.status, Status::kOk) << plain.message;
    invisible_without += InvisibleBoundaryNodes(plain.mesh);
    mesh::CoreOptions o;
    o.visible_normals = true;
    const mesh::CoreResult r = mesh::ExtractCore(g, s, bvh, o);
    if (r.status == Status::kEmptyInput) continue;  // every cell went: nothing left to check
    ASSERT_EQ(r.status, Status::kOk) << r.message;
    ++cores;
    removed += r.removed_for_visibility;
    EXPECT_EQ(r.mesh.HexCount() + r.removed_for_visibility, plain.mesh.HexCount());
    ExpectClosedManifold(r.mesh);
    EXPECT_EQ(InvisibleBoundaryNodes(r.mesh), 0u) << "trial " << trial;
  }
  EXPECT_GT(invisible_without, 0u) << "the trials should have nodes the cleanup must fix";
  EXPECT_GT(removed, 0u);
  EXPECT_GE(cores, 4u);
}

TEST(CoreMeshTest, CancelStopsTheStage) {
  Surface s = testing::Sphere({0, 0, 0}, 1);
  testing::FinishSurface(&s);
  geometry::Bvh bvh(s);
  grid::Grid g = grid::UniformGrid(grid::CoarseGrid(BoundsOf(s), 0.5), 1);
  int calls = 0;
  mesh::CoreResult r = mesh::ExtractCore(g, s, bvh, {}, [&](double) { return ++calls < 3; });
  EXPECT_EQ(r.status, Status::kCancelled);
  EXPECT_EQ(r.mesh.HexCount(), 0u);
}

}  // namespace
}  // namespace hex
