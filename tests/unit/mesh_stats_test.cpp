// ComponentCount, HexVolume and BodyCount (core/mesh/mesh_stats.h) on small hand-built
// meshes whose answers are known: face-sharing, edge-sharing and corner-sharing cubes.
#include <gtest/gtest.h>

#include <array>
#include <map>
#include <tuple>
#include <vector>

#include "common/shapes.h"
#include "core/mesh/hex_topology.h"
#include "core/mesh/mesh_stats.h"

namespace hex::mesh {
namespace {

/** Unit cubes at integer cells (scaled by h), nodes shared where they coincide. */
HexMesh Cubes(const std::vector<std::array<int, 3>>& cells, double h = 1.0) {
  HexMesh m;
  std::map<std::tuple<int, int, int>, uint32_t> ids;
  for (const auto& c : cells) {
    for (const auto& k : kHexCorner) {
      auto key = std::make_tuple(c[0] + k[0], c[1] + k[1], c[2] + k[2]);
      auto it = ids.find(key);
      if (it == ids.end()) {
        it = ids.emplace(key, static_cast<uint32_t>(ids.size())).first;
        m.positions.insert(m.positions.end(), {h * std::get<0>(key), h * std::get<1>(key),
                                               h * std::get<2>(key)});
      }
      m.hexes.push_back(it->second);
    }
    m.level.push_back(0);
    m.origin.push_back(1);
  }
  return m;
}

TEST(MeshStatsTest, FaceNeighboursAreOnePiece) {
  EXPECT_EQ(ComponentCount(Cubes({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {1, 1, 1}})), 1u);
  EXPECT_EQ(ComponentCount(HexMesh{}), 0u);
}

TEST(MeshStatsTest, EdgeOrCornerContactIsNotConnection) {
  EXPECT_EQ(ComponentCount(Cubes({{0, 0, 0}, {1, 1, 0}})), 2u);           // shared edge
  EXPECT_EQ(ComponentCount(Cubes({{0, 0, 0}, {1, 1, 1}})), 2u);           // shared corner
  EXPECT_EQ(ComponentCount(Cubes({{0, 0, 0}, {5, 0, 0}, {5, 1, 0}})), 2u);  // apart
}

TEST(MeshStatsTest, VolumeOfCubesAndOfAWarpedHex) {
  EXPECT_NEAR(HexVolume(Cubes({{0, 0, 0}, {1, 0, 0}, {3, 3, 3}}, 0.5)), 3 * 0.125, 1e-12);
  HexMesh m = Cubes({{0, 0, 0}});
  // Stretch the top face to z = 3: a box 1 x 1 x 3.
  for (int i = 4; i < 8; ++i) m.positions[3 * m.hexes[i] + 2] = 3;
  EXPECT_NEAR(HexVolume(m), 3.0, 1e-12);
  // A prism-like shear keeps the volume (top face shifted by 0.4 in x).
  for (int i = 4; i < 8; ++i) m.positions[3 * m.hexes[i]] += 0.4;
  EXPECT_NEAR(HexVolume(m), 3.0, 1e-12);
}

TEST(MeshStatsTest, BodiesSkipCavities) {
  using hex::testing::Box;
  Surface one = Box({0, 0, 0}, {1, 1, 1});
  one.shell.assign(one.TriangleCount(), 0);
  EXPECT_EQ(BodyCount(one), 1u);
  // Two disjoint boxes in two shells: two bodies.
  Surface two = one;
  hex::testing::Append(&two, Box({3, 0, 0}, {4, 1, 1}));
  two.shell.resize(two.TriangleCount(), 1);
  EXPECT_EQ(BodyCount(two), 2u);
  // A box with an inward-oriented box inside it (a cavity): still one body.
  Surface hollow = one;
  Surface inner = Box({0.25, 0.25, 0.25}, {0.75, 0.75, 0.75});
  for (std::size_t t = 0; t < inner.TriangleCount(); ++t)
    std::swap(inner.triangles[3 * t + 1], inner.triangles[3 * t + 2]);
  hex::testing::Append(&hollow, inner);
  hollow.shell.resize(hollow.TriangleCount(), 1);
  EXPECT_EQ(BodyCount(hollow), 1u);
}

}  // namespace
}  // namespace hex::mesh
