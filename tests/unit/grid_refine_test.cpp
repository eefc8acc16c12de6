// Tests of the adaptive 3-refinement grid: refinement, balancing and the
// refine -> re-evaluate loop over the refinement field, on generated shapes and
// on the thin-walled public models.
#include "core/grid/refine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <array>
#include <string>
#include <vector>

#include "common/field_model.h"
#include "common/shapes.h"
#include "common/surface_builder.h"
#include "core/features/features.h"
#include "core/field/field.h"
#include "core/geometry/bvh.h"

namespace hex::grid {
namespace {

using testing::BoundsOf;
using testing::LoadBinaryStl;
using P3 = geometry::Vec3;

bool Touch(const Box3& a, const Box3& b) {
  const double eps = 1e-9 * (a.max[0] - a.min[0]);
  for (int c = 0; c < 3; ++c)
    if (a.min[c] > b.max[c] + eps || b.min[c] > a.max[c] + eps) return false;
  return true;
}

bool Overlap(const Box3& a, const Box3& b) {
  for (int c = 0; c < 3; ++c)
    if (a.min[c] >= b.max[c] || b.min[c] >= a.max[c]) return false;
  return true;
}

double Volume(const Box3& b) {
  return (b.max[0] - b.min[0]) * (b.max[1] - b.min[1]) * (b.max[2] - b.min[2]);
}

/** O(n^2) check: leaves tile the domain (no overlap, volumes add up) and every
 * two touching leaves differ by at most one level. */
void ExpectTiledAndBalanced(const Grid& g) {
  double total = 0;
  for (std::size_t a = 0; a < g.cells.size(); ++a) {
    Box3 ba = g.CellBox(g.cells[a]);
    total += Volume(ba);
    for (std::size_t b = a + 1; b < g.cells.size(); ++b) {
      Box3 bb = g.CellBox(g.cells[b]);
      ASSERT_FALSE(Overlap(ba, bb)) << a << " " << b;
      if (Touch(ba, bb)) {
        ASSERT_LE(std::abs(g.cells[a].level - g.cells[b].level), 1) << a << " " << b;
      }
    }
  }
  double domain = g.dims[0] * g.dims[1] * g.dims[2] * std::pow(g.coarse_size, 3);
  EXPECT_NEAR(total, domain, 1e-9 * domain);
}

Grid UnitCoarse(int n) {
  Box3 b;
  b.min = {0, 0, 0};
  b.max = {n - 1.0, n - 1.0, n - 1.0};  // CoarseGrid adds half a cell each side
  Grid g = CoarseGrid(b, 1.0);
  EXPECT_EQ(g.dims[0], n);
  return g;
}

TEST(Refine, ChildrenTileTheParentInOrder) {
  Grid g = UnitCoarse(2);
  Grid r = RefineCells(g, {3});
  ASSERT_EQ(r.cells.size(), 8u + 26u);
  for (int d = 0; d < 27; ++d) {
    const GridCell& c = r.cells[3 + d];
    EXPECT_EQ(c.level, 1);
    EXPECT_EQ(c.ijk[0], 3 * g.cells[3].ijk[0] + d % 3);
    EXPECT_EQ(c.ijk[1], 3 * g.cells[3].ijk[1] + (d / 3) % 3);
    EXPECT_EQ(c.ijk[2], 3 * g.cells[3].ijk[2] + d / 9);
  }
  EXPECT_EQ(r.cells[3 + 27].ijk, g.cells[4].ijk);
  ExpectTiledAndBalanced(r);
}

TEST(Refine, BalanceRipplesAndOnlyRefines) {
  // Refine the centre cell of a 3x3x3 grid, then the far-corner child, down to
  // level 4: the level-4 leaves touch level-0 leaves until balancing ripples out.
  Grid g = UnitCoarse(3);
  uint32_t cell = 13;
  for (int level = 0; level < 4; ++level) {
    g = RefineCells(g, {cell});
    cell += 26;  // the (2, 2, 2) child, at the corner shared with level-0 cells
  }
  std::string why;
  EXPECT_FALSE(IsBalanced(g, &why));
  EXPECT_NE(why.find("touches"), std::string::npos) << why;
  Grid before = g;
  std::size_t refined = BalanceGrid(&g);
  EXPECT_GT(refined, 0u);
  EXPECT_TRUE(IsBalanced(g, &why)) << why;
  ExpectTiledAndBalanced(g);
  // Only refinement: every old leaf is covered by new leaves of at least its level.
  for (const GridCell& old : before.cells) {
    Box3 ob = before.CellBox(old);
    double covered = 0;
    for (const GridCell& c : g.cells) {
      Box3 cb = g.CellBox(c);
      if (!Overlap(ob, cb)) continue;
      EXPECT_GE(c.level, old.level);
      covered += Volume(cb);
    }
    EXPECT_NEAR(covered, Volume(ob), 1e-12);
  }
  // Balancing a balanced grid changes nothing.
  Grid again = g;
  EXPECT_EQ(BalanceGrid(&again), 0u);
  EXPECT_EQ(again.cells.size(), g.cells.size());
}

TEST(Refine, BalanceOfRandomRefinementsMatchesBruteForce) {
  uint64_t seed = 12345;
  auto next = [&seed]() {
    seed = seed * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<uint32_t>(seed >> 33);
  };
  for (int trial = 0; trial < 4; ++trial) {
    Grid g = UnitCoarse(2);
    for (int step = 0; step < 4; ++step) {
      std::vector<uint32_t> pick;
      for (int k = 0; k < 2; ++k) pick.push_back(next() % g.cells.size());
      std::sort(pick.begin(), pick.end());
      pick.erase(std::unique(pick.begin(), pick.end()), pick.end());
      g = RefineCells(g, pick);
    }
    BalanceGrid(&g);
    SCOPED_TRACE("trial " + std::to_string(trial));
    ExpectTiledAndBalanced(g);
    EXPECT_TRUE(IsBalanced(g));
  }
}

// ---- the refinement loop over the field

using Model = testing::FieldModel;

/** testing::Box with adjacency, as the features stage needs it. */
Surface Box(P3 lo, P3 hi) {
  Surface s = testing::Box(lo, hi);
  testing::FinishSurface(&s);
  return s;
}

/** Options with the strict thickness rule as the only criterion. */
field::FieldOptions ThicknessOnly(int max_level) {
  field::FieldOptions o;
  o.curvature_angle_deg = 179;
  o.max_level = max_level;
  o.strict_thickness = true;
  return o;
}

TEST(RefineToField, ThinPlateGetsThreeLayersOnlyWhereNeeded) {
  // A 10 x 10 x 0.1 plate: the thickness rule needs cells of ~0.033 across it.
  field::FieldOptions o = ThicknessOnly(6);
  Model m = testing::MakeFieldModel(Box({0, 0, 0}, {10, 10, 0.1}), o);
  Grid coarse = CoarseGrid(BoundsOf(m.s), 2.0);
  AdaptiveGridResult r = RefineToField(coarse, m.field, m.bvh, o);
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  EXPECT_TRUE(r.warnings.empty()) << r.warnings[0].message;
  ASSERT_FALSE(r.rounds.empty());
  EXPECT_EQ(r.rounds.back().thickness, 0u);
  EXPECT_TRUE(IsBalanced(r.grid));
  field::MarkResult check = field::MarkCells(m.field, r.grid, m.bvh, o);
  EXPECT_EQ(check.thickness, 0u);
  // Adaptive: far fewer cells than the uniform grid at the finest level reached.
  EXPECT_LT(static_cast<double>(r.grid.cells.size()),
            0.2 * UniformCellCount(coarse, r.finest_level));
  EXPECT_GE(r.finest_level, 4);  // 2 / 3^4 = 0.025 <= 0.1 / 3
  std::printf("[ refine ] plate: %zu cells, finest level %d, %zu rounds, %zu up front\n",
              r.grid.cells.size(), r.finest_level, r.rounds.size(), r.upfront_refined);
}

TEST(RefineToField, BudgetStopsWithWarningWithinBudget) {
  field::FieldOptions o = ThicknessOnly(8);
  o.max_cells = 3000;
  Model m = testing::MakeFieldModel(Box({0, 0, 0}, {10, 10, 0.01}), o);
  AdaptiveGridResult r = RefineToField(CoarseGrid(BoundsOf(m.s), 2.0), m.field, m.bvh, o);
  ASSERT_EQ(r.status, Status::kOk);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_EQ(r.warnings.back().code, "max_cells") << r.warnings.back().message;
  EXPECT_LE(static_cast<double>(r.grid.cells.size()), o.max_cells);
  EXPECT_TRUE(IsBalanced(r.grid));
}

TEST(RefineToField, MaxLevelCapIsReported) {
  field::FieldOptions o = ThicknessOnly(1);
  Model m = testing::MakeFieldModel(Box({0, 0, 0}, {10, 10, 0.1}), o);
  AdaptiveGridResult r = RefineToField(CoarseGrid(BoundsOf(m.s), 2.0), m.field, m.bvh, o);
  ASSERT_EQ(r.status, Status::kOk);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_EQ(r.warnings.back().code, "max_level");
  EXPECT_GT(r.rounds.back().thickness, 0u);
  EXPECT_EQ(r.finest_level, 1);
}

TEST(RefineToField, NeverPassesMaxLevelEvenWhenTheFieldAsks) {
  // The field was built for level 6; the grid is asked for level 2.
  field::FieldOptions o = ThicknessOnly(6);
  Model m = testing::MakeFieldModel(Box({0, 0, 0}, {10, 10, 0.1}), o);
  o.max_level = 2;
  AdaptiveGridResult r = RefineToField(CoarseGrid(BoundsOf(m.s), 2.0), m.field, m.bvh, o);
  ASSERT_EQ(r.status, Status::kOk);
  EXPECT_EQ(r.finest_level, 2);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_EQ(r.warnings.back().code, "max_level");
}

TEST(RefineToField, CancelStopsTheLoop) {
  field::FieldOptions o = ThicknessOnly(6);
  o.strict_thickness = false;
  Model m = testing::MakeFieldModel(Box({0, 0, 0}, {10, 10, 0.1}), o);
  int calls = 0;
  AdaptiveGridResult r =
      RefineToField(CoarseGrid(BoundsOf(m.s), 2.0), m.field, m.bvh, o, [&](double f) {
        EXPECT_GE(f, 0.0);
        EXPECT_LE(f, 1.0);
        return ++calls < 2;
      });
  EXPECT_EQ(r.status, Status::kCancelled);
}

/** Edges where the two triangles' normals turn by more than `eps_deg`
 * (creases, feature or not), as segments. */
std::vector<std::array<P3, 2>> Creases(const Surface& s, double eps_deg) {
  std::vector<std::array<P3, 2>> out;
  auto point = [&](uint32_t v) {
    return P3{s.positions[3 * v], s.positions[3 * v + 1], s.positions[3 * v + 2]};
  };
  auto normal = [&](std::size_t t) {
    P3 a = point(s.triangles[3 * t]);
    P3 n = geometry::Cross(geometry::Sub(point(s.triangles[3 * t + 1]), a),
                           geometry::Sub(point(s.triangles[3 * t + 2]), a));
    double l = std::sqrt(geometry::Dot(n, n));
    return P3{n[0] / l, n[1] / l, n[2] / l};
  };
  const double cos_eps = std::cos(eps_deg * 3.14159265358979323846 / 180);
  for (std::size_t t = 0; t < s.TriangleCount(); ++t)
    for (int e = 0; e < 3; ++e) {
      int32_t nb = s.neighbors[3 * t + e];
      if (nb >= 0 && static_cast<std::size_t>(nb) > t &&
          geometry::Dot(normal(t), normal(nb)) < cos_eps)
        out.push_back({point(s.triangles[3 * t + e]), point(s.triangles[3 * t + (e + 1) % 3])});
    }
  return out;
}

/** Shell (edge-connected component) of every triangle. */
std::vector<int> ShellOf(const Surface& s) {
  std::vector<int> shell(s.TriangleCount(), -1);
  int next = 0;
  for (std::size_t seed = 0; seed < shell.size(); ++seed) {
    if (shell[seed] >= 0) continue;
    std::vector<std::size_t> stack = {seed};
    shell[seed] = next;
    while (!stack.empty()) {
      std::size_t t = stack.back();
      stack.pop_back();
      for (int e = 0; e < 3; ++e) {
        int32_t nb = s.neighbors[3 * t + e];
        if (nb >= 0 && shell[nb] < 0) {
          shell[nb] = next;
          stack.push_back(nb);
        }
      }
    }
    ++next;
  }
  return shell;
}

double SegmentDistance(const P3& p, const std::array<P3, 2>& sg) {
  P3 ab = geometry::Sub(sg[1], sg[0]);
  double u = geometry::Dot(geometry::Sub(p, sg[0]), ab) / std::max(1e-300, geometry::Dot(ab, ab));
  u = std::max(0.0, std::min(1.0, u));
  P3 d = {p[0] - sg[0][0] - u * ab[0], p[1] - sg[0][1] - u * ab[1], p[2] - sg[0][2] - u * ab[2]};
  return std::sqrt(geometry::Dot(d, d));
}

// The thin-walled public models, on the adaptive grid at the levels the field
// asks for (up-front target levels from the measured thickness, then refine ->
// re-evaluate, strict thickness). What is checked:
//  - the incremental marking of the loop agrees with a full MarkCells of the
//    final grid, which is balanced and within the budget;
//  - the counts are printed next to the uniform grid's at level 3 (the best
//    uniform grid within 5M cells);
//  - every such cell lies within two cells of a crease: an edge whose normals
//    turn by more than eps, or, for overlapping shells (fan has six), the
//    curve where two shells cut each other (the union's crease, which is no
//    mesh edge): the rule holds across every wall. At a crease the rule is
//    scale-invariant (a wedge looks the same at every level), so refining
//    never clears those cells; they reach --max-level and the loop says so.
void CheckThinWalled(const std::string& name, int max_level) {
  Surface s;
  ASSERT_TRUE(LoadBinaryStl(std::string(HEXMESH_SHARED_DIR) + "/corpus/public/" + name, &s));
  field::FieldOptions o;
  o.max_level = max_level;
  o.strict_thickness = true;
  auto t0 = std::chrono::steady_clock::now();
  Model m = testing::MakeFieldModel(std::move(s), o);
  Box3 bb = BoundsOf(m.s);
  Grid coarse = CoarseGrid(bb, DefaultCoarseSize(bb));
  AdaptiveGridResult r = RefineToField(coarse, m.field, m.bvh, o);
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  ASSERT_FALSE(r.rounds.empty());
  EXPECT_TRUE(IsBalanced(r.grid));
  EXPECT_LE(static_cast<double>(r.grid.cells.size()), o.max_cells);
  field::FieldOptions every = o;
  every.max_level = 99;
  field::MarkResult check = field::MarkCells(m.field, r.grid, m.bvh, every);
  EXPECT_EQ(check.thickness, r.rounds.back().thickness) << "incremental marking";
  EXPECT_EQ(check.cells.size(), r.rounds.back().marked);
  ASSERT_GT(check.straddling, 0u);
  // The uniform grid at level 3 for comparison.
  field::MarkResult uniform =
      field::MarkCells(m.field, UniformGrid(coarse, 3), m.bvh, every);
  double share = static_cast<double>(check.thickness) / check.straddling;
  double uniform_share = static_cast<double>(uniform.thickness) / uniform.straddling;
  std::vector<std::array<P3, 2>> creases = Creases(m.s, o.curvature_angle_deg);
  std::vector<int> shell = ShellOf(m.s);
  std::size_t away = 0;
  for (std::size_t k = 0; k < check.cells.size(); ++k) {
    if (!(check.why[k] & field::kMarkedByThickness)) continue;
    const GridCell& c = r.grid.cells[check.cells[k]];
    Box3 b = r.grid.CellBox(c);
    P3 ctr = {(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2, (b.min[2] + b.max[2]) / 2};
    const double h = b.max[0] - b.min[0];
    double nearest = 1e300;
    for (const auto& sg : creases) nearest = std::min(nearest, SegmentDistance(ctr, sg));
    if (nearest <= 2 * h) continue;
    Box3 around = b;  // the cell and its neighbours
    for (int a = 0; a < 3; ++a) around.min[a] -= h, around.max[a] += h;
    std::vector<uint32_t> near = m.bvh.BoxTriangles(around);
    bool two_shells = false;
    for (uint32_t tr : near) two_shells = two_shells || shell[tr] != shell[near[0]];
    away += !two_shells;
  }
  EXPECT_EQ(away, 0u) << name;
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_EQ(r.warnings.back().code, "max_level") << r.warnings.back().message;
  std::printf("[ refine ] %s: %zu cells (uniform level %d: %.0f), %zu rounds, %zu up front; "
              "%zu of %zu straddling cells without interior neighbour (%.3f%%; uniform level "
              "3: %zu of %zu, %.3f%%), %zu of them away from creases; %.2f s; %s\n",
              name.c_str(), r.grid.cells.size(), r.finest_level,
              UniformCellCount(coarse, r.finest_level), r.rounds.size(), r.upfront_refined,
              check.thickness, check.straddling, 100 * share, uniform.thickness,
              uniform.straddling, 100 * uniform_share, away, secs,
              r.warnings.back().message.c_str());
}

TEST(RefineToField, ThinWalledScadExample019) { CheckThinWalled("scad_example019.stl", 7); }
TEST(RefineToField, ThinWalledFan) { CheckThinWalled("fan.stl", 7); }

}  // namespace
}  // namespace hex::grid
