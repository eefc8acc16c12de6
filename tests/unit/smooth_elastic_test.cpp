// Tests of the global untangler (core/smooth/elastic.h) on structured blocks built here:
// folds that it must open, anchors it must honour, and the same bits for the same input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "core/quality/hex_quality.h"
#include "core/smooth/elastic.h"

namespace hex::smooth {
namespace {

/** n^3 unit cubes, node (i, j, k) at (i, j, k). */
struct Grid {
  int n = 0;
  std::vector<double> pos;
  std::vector<uint32_t> hexes;
  uint32_t Node(int i, int j, int k) const { return uint32_t((k * (n + 1) + j) * (n + 1) + i); }
  bool OnBoundary(uint32_t v) const {
    const int i = v % (n + 1), j = v / (n + 1) % (n + 1), k = v / ((n + 1) * (n + 1));
    return i == 0 || j == 0 || k == 0 || i == n || j == n || k == n;
  }
};

Grid MakeGrid(int n) {
  Grid g;
  g.n = n;
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) g.pos.insert(g.pos.end(), {double(i), double(j), double(k)});
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        g.hexes.insert(g.hexes.end(), {g.Node(i, j, k), g.Node(i + 1, j, k), g.Node(i + 1, j + 1, k),
                                       g.Node(i, j + 1, k), g.Node(i, j, k + 1), g.Node(i + 1, j, k + 1),
                                       g.Node(i + 1, j + 1, k + 1), g.Node(i, j + 1, k + 1)});
  return g;
}

/** Elements with scaled Jacobian <= 0 (Verdict's definition, core/quality). */
std::size_t Inverted(const std::vector<double>& pos, const std::vector<uint32_t>& hexes) {
  std::size_t bad = 0;
  for (std::size_t h = 0; h < hexes.size() / 8; ++h) {
    quality::HexPoints p;
    for (int i = 0; i < 8; ++i)
      for (int a = 0; a < 3; ++a) p[i][a] = pos[3 * hexes[8 * h + i] + a];
    bad += quality::ScaledJacobian(p) <= 0;
  }
  return bad;
}

TEST(Elastic, OpensAFoldTheBoundaryHoldsFixed) {
  Grid g = MakeGrid(5);
  // Two interior nodes pushed through their +x and +y neighbours.
  g.pos[3 * g.Node(2, 2, 2)] += 1.6;
  g.pos[3 * g.Node(3, 2, 3) + 1] += 1.4;
  ASSERT_GT(Inverted(g.pos, g.hexes), 4u);
  std::vector<uint8_t> movable(g.pos.size() / 3);
  for (uint32_t v = 0; v < movable.size(); ++v) movable[v] = !g.OnBoundary(v);
  const ElasticResult r = UntangleElastic(g.pos, g.hexes, movable, {}, {});
  EXPECT_GT(r.inverted_before, 0u);
  EXPECT_EQ(r.inverted_after, 0u);
  EXPECT_GT(r.min_det_after, 0);
  EXPECT_EQ(Inverted(r.positions, g.hexes), 0u);
  EXPECT_EQ(r.region_nodes, 64u);
  for (uint32_t v = 0; v < movable.size(); ++v)
    if (!movable[v]) {
      for (int a = 0; a < 3; ++a) EXPECT_EQ(r.positions[3 * v + a], g.pos[3 * v + a]) << v;
    }
}

TEST(Elastic, AnchoredBoundaryNodesStayNearTheirPlaneAndTheFoldOpens) {
  // The top face's inner nodes move, held on the plane z = n - 0.4 (below where they are);
  // a node under them is pushed up through the top face.
  Grid g = MakeGrid(4);
  const int n = g.n;
  g.pos[3 * g.Node(2, 2, 3) + 2] += 1.5;
  ASSERT_GT(Inverted(g.pos, g.hexes), 0u);
  std::vector<uint8_t> movable(g.pos.size() / 3);
  std::vector<Anchor> anchors(movable.size());
  for (uint32_t v = 0; v < movable.size(); ++v) {
    const int i = v % (n + 1), j = v / (n + 1) % (n + 1), k = v / ((n + 1) * (n + 1));
    const bool side = i == 0 || j == 0 || i == n || j == n || k == 0;
    movable[v] = !side;
    if (k == n && !side) {
      anchors[v].kind = Anchor::kPlane;
      anchors[v].p = {g.pos[3 * v], g.pos[3 * v + 1], n - 0.4};
      anchors[v].d = {0, 0, 1};
    }
  }
  ElasticOptions o;
  o.anchor_weight = 100;
  const ElasticResult r = UntangleElastic(g.pos, g.hexes, movable, anchors, o);
  EXPECT_EQ(r.inverted_after, 0u);
  EXPECT_EQ(Inverted(r.positions, g.hexes), 0u);
  for (uint32_t v = 0; v < movable.size(); ++v)
    if (anchors[v].kind == Anchor::kPlane) {
      EXPECT_NEAR(r.positions[3 * v + 2], n - 0.4, 0.05) << v;
    }
  // Without the anchors the top nodes stay far from that plane: the anchors moved them.
  const ElasticResult loose = UntangleElastic(g.pos, g.hexes, movable, {}, o);
  double lift = 0;
  for (uint32_t v = 0; v < movable.size(); ++v)
    if (anchors[v].kind == Anchor::kPlane) {
      lift = std::fmax(lift, std::fabs(loose.positions[3 * v + 2] - (n - 0.4)));
    }
  EXPECT_GT(lift, 0.2);
}

TEST(Elastic, SameInputSameBits) {
  Grid g = MakeGrid(4);
  g.pos[3 * g.Node(2, 1, 2)] += 1.3;
  std::vector<uint8_t> movable(g.pos.size() / 3);
  for (uint32_t v = 0; v < movable.size(); ++v) movable[v] = !g.OnBoundary(v);
  const ElasticResult a = UntangleElastic(g.pos, g.hexes, movable, {}, {});
  const ElasticResult b = UntangleElastic(g.pos, g.hexes, movable, {}, {});
  EXPECT_EQ(a.positions, b.positions);
  EXPECT_EQ(a.iterations, b.iterations);
}

TEST(Elastic, WrongSizesOrNothingMovableLeaveThePositions) {
  const Grid g = MakeGrid(2);
  std::vector<uint8_t> none(g.pos.size() / 3, 0);
  EXPECT_EQ(UntangleElastic(g.pos, g.hexes, none, {}, {}).positions, g.pos);
  std::vector<uint8_t> short_mask(3, 1);
  EXPECT_EQ(UntangleElastic(g.pos, g.hexes, short_mask, {}, {}).positions, g.pos);
  std::vector<uint8_t> all(g.pos.size() / 3, 1);
  std::vector<Anchor> short_anchors(2);
  EXPECT_EQ(UntangleElastic(g.pos, g.hexes, all, short_anchors, {}).positions, g.pos);
}

}  // namespace
}  // namespace hex::smooth
