// Any grid's leaves as hexes, for looking at an adaptive (mixed-level) grid.
#include <algorithm>
#include <unordered_map>

#include "core/mesh/core_mesh.h"
#include "core/mesh/hex_topology.h"

namespace hex::mesh {

HexMesh LeavesToHexMesh(const grid::Grid& g) {
  HexMesh m;
  int finest = 0;
  for (const grid::GridCell& c : g.cells) finest = std::max<int>(finest, c.level);
  const double h = g.CellSize(finest);
  // Corners keyed on the finest level's lattice: i, j, k < 2^21 each (the adaptive grid
  // keeps every level under 2^20 cells per axis).
  std::unordered_map<uint64_t, uint32_t> node_of;
  node_of.reserve(g.cells.size() * 2);
  m.hexes.reserve(8 * g.cells.size());
  for (const grid::GridCell& c : g.cells) {
    int64_t scale = 1;
    for (int l = c.level; l < finest; ++l) scale *= 3;
    for (int k = 0; k < 8; ++k) {
      const int64_t i = (c.ijk[0] + kHexCorner[k][0]) * scale;
      const int64_t j = (c.ijk[1] + kHexCorner[k][1]) * scale;
      const int64_t l = (c.ijk[2] + kHexCorner[k][2]) * scale;
      const uint64_t key = static_cast<uint64_t>(i) << 42 | static_cast<uint64_t>(j) << 21 |
                           static_cast<uint64_t>(l);
      auto [it, added] = node_of.try_emplace(key, static_cast<uint32_t>(m.NodeCount()));
      if (added) {
        m.positions.push_back(g.origin[0] + i * h);
        m.positions.push_back(g.origin[1] + j * h);
        m.positions.push_back(g.origin[2] + l * h);
      }
      m.hexes.push_back(it->second);
    }
    m.level.push_back(c.level);
    m.origin.push_back(static_cast<uint8_t>(HexOrigin::kGrid));
  }
  return m;
}

}  // namespace hex::mesh
