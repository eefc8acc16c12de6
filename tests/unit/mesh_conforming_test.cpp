// The conforming adaptive grid: uniform grids give the closed-form counts, and random
// balanced refinements (vertex-driven and field-like) give meshes that an independent
// checker finds conforming, positive, hanging-node free and exactly filling the box.
#include <gtest/gtest.h>

#include <random>

#include "common/conformity_check.h"
#include "core/grid/grid.h"
#include "core/grid/refine.h"
#include "core/mesh/conforming.h"
#include "core/mesh/templates.h"

namespace hex {
namespace {

grid::Grid Coarse(int nx, int ny, int nz) {
  Box3 b;
  b.min = {0, 0, 0};
  b.max = {nx - 1.0, ny - 1.0, nz - 1.0};
  return grid::CoarseGrid(b, 1.0);  // CoarseGrid adds a cell: n cells per axis
}

void ExpectConforming(const grid::Grid& tree, const mesh::ConformingResult& r) {
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  std::array<double, 3> lo = tree.origin, hi;
  for (int a = 0; a < 3; ++a) hi[a] = lo[a] + tree.dims[a] * tree.coarse_size;
  testing::ConformityReport c = testing::CheckConformity(r.mesh, lo, hi);
  EXPECT_TRUE(c.Ok()) << c.first_problem << " (inverted " << c.inverted_corners << ", dup "
                      << c.duplicate_nodes << ", faces>2 " << c.overused_faces << ", inner "
                      << c.inner_boundary << ", on edges " << c.nodes_on_edges << ", on faces "
                      << c.nodes_on_faces << ")";
  double box = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
  EXPECT_NEAR(c.volume, box, 1e-9 * box);
  EXPECT_EQ(r.mesh.level.size(), r.mesh.HexCount());
  EXPECT_EQ(r.mesh.templ.size(), r.mesh.HexCount());
  EXPECT_TRUE(grid::IsBalanced(r.tree));
}

TEST(ConformingTest, UniformGridGivesClosedFormCounts) {
  for (int level = 0; level <= 2; ++level) {
    grid::Grid g = grid::UniformGrid(Coarse(2, 3, 2), level);
    mesh::ConformingResult r = mesh::BuildConformingGrid(g);
    ASSERT_EQ(r.status, Status::kOk);
    int64_t n = 1;
    for (int l = 0; l < level; ++l) n *= 3;
    EXPECT_EQ(r.mesh.HexCount(), static_cast<std::size_t>(g.dims[0] * g.dims[1] * g.dims[2] * n * n * n));
    EXPECT_EQ(r.mesh.NodeCount(),
              static_cast<std::size_t>((g.dims[0] * n + 1) * (g.dims[1] * n + 1) * (g.dims[2] * n + 1)));
    EXPECT_EQ(r.closure_passes, 1u);
    EXPECT_EQ(r.leaves_per_kind[0], g.cells.size());
  }
}

TEST(ConformingTest, OneRefinedCellUsesNodeEdgeAndFaceTemplates) {
  grid::Grid g = grid::RefineCells(grid::UniformGrid(Coarse(3, 3, 3), 0), {13});  // the centre
  mesh::ConformingResult r = mesh::BuildConformingGrid(g);
  ExpectConforming(g, r);
  // Around the refined centre: 6 face, 12 edge and 8 node neighbours.
  EXPECT_EQ(r.leaves_per_kind[static_cast<int>(mesh::TemplateKind::kFace)], 6u);
  EXPECT_EQ(r.leaves_per_kind[static_cast<int>(mesh::TemplateKind::kEdge)], 12u);
  EXPECT_EQ(r.leaves_per_kind[static_cast<int>(mesh::TemplateKind::kNode)], 8u);
  EXPECT_EQ(r.mesh.HexCount(), 27u + 6 * 22 + 12 * 11 + 8 * 4);
  EXPECT_EQ(r.closure_refined, 0u);
}

TEST(ConformingTest, RandomRefinementsConform) {
  std::mt19937 rng(12345);
  std::size_t max_passes = 0, total = 0;
  for (int trial = 0; trial < 60; ++trial) {
    grid::Grid g = grid::UniformGrid(Coarse(1 + rng() % 3, 1 + rng() % 3, 1 + rng() % 3), 0);
    int rounds = 1 + rng() % 3;
    for (int round = 0; round < rounds; ++round) {
      std::vector<uint32_t> pick;
      double p = 0.05 + 0.3 * (rng() % 100) / 100.0;
      for (std::size_t n = 0; n < g.cells.size(); ++n)
        if (g.cells[n].level < 2 && (rng() % 1000) < p * 1000) pick.push_back(static_cast<uint32_t>(n));
      if (pick.empty()) pick.push_back(static_cast<uint32_t>(rng() % g.cells.size()));
      g = grid::RefineCells(g, pick);
      grid::BalanceGrid(&g);
      if (g.cells.size() > 300) break;
    }
    mesh::ConformingResult r = mesh::BuildConformingGrid(g);
    ExpectConforming(g, r);
    if (::testing::Test::HasFailure()) {
      ADD_FAILURE() << "trial " << trial;
      return;
    }
    max_passes = std::max(max_passes, r.closure_passes);
    total += r.mesh.HexCount();
  }
  std::printf("60 random grids: %zu elements, at most %zu closure passes\n", total, max_passes);
  // Closure passes grow with the cascades the balance carries; bounded by kMaxPasses.
  EXPECT_LE(max_passes, 40u);
}

TEST(ConformingTest, RandomVertexMarkingsConform) {
  // Mark random vertices of a level-1 grid by refining the level-1 cells around them: every
  // pattern class appears, and the closure must settle each.
  std::mt19937 rng(777);
  std::array<std::size_t, mesh::kTemplateKinds> seen{};
  for (int trial = 0; trial < 150; ++trial) {
    grid::Grid g = grid::UniformGrid(Coarse(2, 2, 1), 1);
    std::vector<uint32_t> pick;
    int marks = 1 + rng() % 6;
    for (int k = 0; k < marks; ++k) pick.push_back(static_cast<uint32_t>(rng() % g.cells.size()));
    std::sort(pick.begin(), pick.end());
    pick.erase(std::unique(pick.begin(), pick.end()), pick.end());
    g = grid::RefineCells(g, pick);
    grid::BalanceGrid(&g);
    mesh::ConformingResult r = mesh::BuildConformingGrid(g);
    ExpectConforming(g, r);
    if (::testing::Test::HasFailure()) {
      ADD_FAILURE() << "trial " << trial;
      return;
    }
    for (int k = 0; k < mesh::kTemplateKinds; ++k) seen[k] += r.leaves_per_kind[k];
  }
  EXPECT_GT(seen[1], 0u);
  EXPECT_GT(seen[2], 0u);
  EXPECT_GT(seen[3], 0u);
}

}  // namespace
}  // namespace hex
