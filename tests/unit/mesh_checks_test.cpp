// Tests of the test helper tests/unit/common/mesh_checks.h: each defect it is meant to catch,
// on a few unit cubes, must be caught and counted.
#include <gtest/gtest.h>

#include <array>
#include <map>
#include <utility>
#include <vector>

#include "common/mesh_checks.h"
#include "core/mesh/hex_topology.h"

namespace hex {
namespace {

/** Unit cubes at integer positions, corners shared where they coincide, VTK order. */
HexMesh Cubes(const std::vector<std::array<int, 3>>& cells) {
  HexMesh m;
  std::map<std::array<int, 3>, uint32_t> id;
  for (const auto& c : cells)
    for (const auto& d : mesh::kHexCorner) {
      std::array<int, 3> p{c[0] + d[0], c[1] + d[1], c[2] + d[2]};
      auto [it, fresh] = id.emplace(p, static_cast<uint32_t>(id.size()));
      if (fresh) m.positions.insert(m.positions.end(), {1.0 * p[0], 1.0 * p[1], 1.0 * p[2]});
      m.hexes.push_back(it->second);
    }
  m.level.assign(cells.size(), 0);
  return m;
}

TEST(MeshChecks, BlockOfCubesIsAClosedManifold) {
  HexMesh m = Cubes({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {0, 0, 1}});
  EXPECT_TRUE(testing::IsClosedManifold(m));
  testing::BoundaryCheck c = testing::CheckBoundary(m);
  EXPECT_EQ(c.boundary_quads, 5u * 6u - 2u * 5u);  // 5 shared faces
  EXPECT_NEAR(c.enclosed_volume, 5.0, 1e-12);
}

TEST(MeshChecks, CubesSharingOnlyACornerAreVertexNonManifold) {
  HexMesh m = Cubes({{0, 0, 0}, {1, 1, 1}});
  testing::BoundaryCheck c = testing::CheckBoundary(m);
  EXPECT_EQ(c.nonmanifold_edges, 0u);  // edges alone cannot see it
  EXPECT_EQ(c.misoriented_edges, 0u);
  EXPECT_EQ(c.nonmanifold_vertices, 1u);
  EXPECT_FALSE(testing::IsClosedManifold(m));
}

TEST(MeshChecks, CubesSharingOnlyAnEdgeAreEdgeNonManifold) {
  HexMesh m = Cubes({{0, 0, 0}, {1, 1, 0}});
  testing::BoundaryCheck c = testing::CheckBoundary(m);
  EXPECT_EQ(c.nonmanifold_edges, 1u);  // the shared edge is in 4 boundary quads
  EXPECT_FALSE(testing::IsClosedManifold(m));
}

TEST(MeshChecks, OneMirroredHexIsMisoriented) {
  HexMesh m = Cubes({{0, 0, 0}, {1, 0, 0}});
  // Swap the bottom and top faces of the second hex: same cell, inside-out node order.
  for (int k = 0; k < 4; ++k) std::swap(m.hexes[8 + k], m.hexes[8 + 4 + k]);
  testing::BoundaryCheck c = testing::CheckBoundary(m);
  EXPECT_GT(c.misoriented_edges, 0u);
  EXPECT_FALSE(testing::IsClosedManifold(m));
}

TEST(MeshChecks, AllHexesInsideOutHaveNegativeVolume) {
  HexMesh m = Cubes({{0, 0, 0}, {1, 0, 0}});
  for (std::size_t h = 0; h < m.HexCount(); ++h)
    for (int k = 0; k < 4; ++k) std::swap(m.hexes[8 * h + k], m.hexes[8 * h + 4 + k]);
  testing::BoundaryCheck c = testing::CheckBoundary(m);
  EXPECT_TRUE(c.Ok());  // consistent, but inward
  EXPECT_NEAR(c.enclosed_volume, -2.0, 1e-12);
  EXPECT_FALSE(testing::IsClosedManifold(m));
}

TEST(MeshChecks, FaceInThreeHexesAndRepeatedNodesAreCounted) {
  HexMesh m = Cubes({{0, 0, 0}, {1, 0, 0}});
  m.hexes.insert(m.hexes.end(), m.hexes.begin() + 8, m.hexes.begin() + 16);  // a duplicate hex
  testing::BoundaryCheck c = testing::CheckBoundary(m);
  EXPECT_GT(c.overshared_faces, 0u);
  HexMesh d = Cubes({{0, 0, 0}});
  d.hexes[6] = d.hexes[0];
  EXPECT_EQ(testing::CheckBoundary(d).degenerate_hexes, 1u);
  EXPECT_FALSE(testing::IsClosedManifold(d));
}

}  // namespace
}  // namespace hex
