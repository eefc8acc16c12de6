#include "core/grid/grid.h"

#include <algorithm>
#include <cmath>

namespace hex::grid {

namespace {

/** Level-0 cells along axis a (at least 1), in double. */
double AxisCells(const Box3& bbox, double coarse_size, int a) {
  double extent = std::max(0.0, bbox.max[a] - bbox.min[a]);
  return std::max(1.0, std::ceil(extent / coarse_size - 1e-9) + 1);
}

}  // namespace

double CoarseCellCount(const Box3& bbox, double coarse_size) {
  return AxisCells(bbox, coarse_size, 0) * AxisCells(bbox, coarse_size, 1) *
         AxisCells(bbox, coarse_size, 2);
}

Grid CoarseGrid(const Box3& bbox, double coarse_size) {
  Grid g;
  g.coarse_size = coarse_size;
  for (int a = 0; a < 3; ++a) {
    // At least half a cell of margin on each side, so every surface point is strictly
    // inside the grid and the outermost cells are outside the solid.
    g.dims[a] = static_cast<int32_t>(std::min(AxisCells(bbox, coarse_size, a), 1e9));
    double center = 0.5 * (bbox.min[a] + bbox.max[a]);
    g.origin[a] = center - 0.5 * g.dims[a] * coarse_size;
  }
  g.cells.reserve(static_cast<std::size_t>(g.dims[0]) * g.dims[1] * g.dims[2]);
  for (int k = 0; k < g.dims[2]; ++k)
    for (int j = 0; j < g.dims[1]; ++j)
      for (int i = 0; i < g.dims[0]; ++i) g.cells.push_back({{i, j, k}, 0});
  return g;
}

double UniformCellCount(const Grid& coarse, int level) {
  double f = std::pow(3.0, level);
  return coarse.dims[0] * f * coarse.dims[1] * f * coarse.dims[2] * f;
}

Grid UniformGrid(const Grid& coarse, int level) {
  Grid g = coarse;
  g.cells.clear();
  int f = 1;
  for (int l = 0; l < level; ++l) f *= 3;
  std::array<int32_t, 3> n = {coarse.dims[0] * f, coarse.dims[1] * f, coarse.dims[2] * f};
  g.cells.reserve(static_cast<std::size_t>(n[0]) * n[1] * n[2]);
  auto lv = static_cast<uint8_t>(level);
  for (int32_t k = 0; k < n[2]; ++k)
    for (int32_t j = 0; j < n[1]; ++j)
      for (int32_t i = 0; i < n[0]; ++i) g.cells.push_back({{i, j, k}, lv});
  return g;
}

double DefaultCoarseSize(const Box3& bbox) {
  double longest = 0;
  for (int a = 0; a < 3; ++a) longest = std::max(longest, bbox.max[a] - bbox.min[a]);
  return longest > 0 ? longest / 8 : 1;
}

}  // namespace hex::grid
