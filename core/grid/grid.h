// The background grid: a set of leaf cells of a 3-refinement (27-subdivision) hierarchy over
// a box of level-0 cubes. Level l cells have edge coarse_size / 3^l. A uniform grid is the
// special case where every leaf has the same level.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/types.h"

namespace hex::grid {

/// A leaf cell: [origin + ijk * h, origin + (ijk + 1) * h] with h = CellSize(level).
struct GridCell {
  std::array<int32_t, 3> ijk{};
  uint8_t level = 0;
};

/// Edge of a level-`level` cell: coarse_size / 3^level (exact integer power).
inline double CellSizeAt(double coarse_size, int level) {
  double p = 1;
  for (int l = 0; l < level; ++l) p *= 3;
  return coarse_size / p;
}

/// Box of cell c of a hierarchy with level-0 cells of edge coarse_size from origin.
inline Box3 CellBoxAt(const std::array<double, 3>& origin, double coarse_size,
                      const GridCell& c) {
  double h = CellSizeAt(coarse_size, c.level);
  Box3 b;
  for (int a = 0; a < 3; ++a) {
    b.min[a] = origin[a] + c.ijk[a] * h;
    b.max[a] = origin[a] + (c.ijk[a] + 1) * h;
  }
  return b;
}

struct Grid {
  std::array<double, 3> origin{};
  double coarse_size = 1;            ///< edge of a level-0 cell
  std::array<int32_t, 3> dims{};     ///< level-0 cells per axis
  std::vector<GridCell> cells;       ///< the leaves

  double CellSize(int level) const { return CellSizeAt(coarse_size, level); }
  Box3 CellBox(const GridCell& c) const { return CellBoxAt(origin, coarse_size, c); }
};

/// Level-0 box for a surface: the bounding box plus at least half a cell on every side (so
/// the solid is strictly inside), cells of edge `coarse_size`, centred on the box.
/// Precondition: CoarseCellCount(bbox, coarse_size) fits the caller's cell budget.
Grid CoarseGrid(const Box3& bbox, double coarse_size);

/// Number of cells CoarseGrid(bbox, coarse_size) would have, computed in double (so the
/// caller can check a budget before anything is allocated).
double CoarseCellCount(const Box3& bbox, double coarse_size);

/// Every level-0 cell of `coarse` subdivided `level` times (27^level children each).
Grid UniformGrid(const Grid& coarse, int level);

/// Number of leaves UniformGrid(coarse, level) would have (to check budgets first).
double UniformCellCount(const Grid& coarse, int level);

/// Default coarse cell size for a bounding box: longest side / 8.
double DefaultCoarseSize(const Box3& bbox);

}  // namespace hex::grid
