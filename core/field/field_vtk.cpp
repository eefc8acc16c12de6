// Target levels from the field data alone, and the --dump-field VTK writer.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "core/field/field.h"
#include "core/field/leaf_index.h"

namespace hex::field {
namespace {

using internal::LeafIndex;
using internal::Vec3;

/** Smallest level whose cell edge is <= size (0 for no size; capped at 30). */
int LevelFor(const LeafIndex& x, double size) {
  if (!(size > 0) || !std::isfinite(size)) return 0;
  int l = 0;
  while (l < 30 && x.CellSize(l) > size * (1 + 1e-9)) ++l;
  return l;
}

/** Raises target[leaf containing p] to `level`. */
void Raise(const LeafIndex& x, const Vec3& p, int level,
           std::vector<int>* target) {
  int64_t leaf = x.FindContaining(p);
  if (leaf >= 0) (*target)[leaf] = std::max((*target)[leaf], level);
}

/** Thickness and per-SF sizing at the samples. */
void SampleTargets(const RefinementField& f, const LeafIndex& x,
                   std::vector<int>* target) {
  std::vector<double> sf_size;
  for (const SizingEntry& e : f.sizing.surfaces) {
    if (e.id >= sf_size.size()) sf_size.resize(e.id + 1, 0);
    sf_size[e.id] =
        sf_size[e.id] > 0 ? std::min(sf_size[e.id], e.size) : e.size;
  }
  for (std::size_t k = 0; k < f.sample_thickness.size(); ++k) {
    Vec3 p = {f.sample_points[3 * k], f.sample_points[3 * k + 1],
              f.sample_points[3 * k + 2]};
    int level = 0;
    if (f.min_layers >= 3)
      level = LevelFor(x, f.sample_thickness[k] / f.min_layers);
    uint32_t sf = f.sample_surface[k];
    if (sf < sf_size.size()) level = std::max(level, LevelFor(x, sf_size[sf]));
    Raise(x, p, level, target);
  }
}

/** Per-curve sizing at segment end and middle points. */
void CurveTargets(const RefinementField& f, const LeafIndex& x,
                  std::vector<int>* target) {
  for (const SizingEntry& e : f.sizing.curves) {
    int level = LevelFor(x, e.size);
    for (std::size_t s = 0; s < f.segment_curve.size(); ++s) {
      if (f.segment_curve[s] != e.id) continue;
      const double* q = &f.curve_segments[6 * s];
      for (double u : {0.0, 0.5, 1.0})
        Raise(x,
              {q[0] + u * (q[3] - q[0]), q[1] + u * (q[4] - q[1]),
               q[2] + u * (q[5] - q[2])},
              level, target);
    }
  }
}

}  // namespace

std::vector<int> TargetLevels(const RefinementField& f,
                              const grid::Grid& grid) {
  LeafIndex x = LeafIndex::Of(grid);
  std::vector<int> target(x.Count(), 0);
  SampleTargets(f, x, &target);
  CurveTargets(f, x, &target);
  std::vector<uint8_t> count(x.Count(), 0);
  for (std::size_t s = 0; s + 2 < f.source_points.size(); s += 3) {
    int64_t leaf = x.FindContaining(
        {f.source_points[s], f.source_points[s + 1], f.source_points[s + 2]});
    if (leaf >= 0 && count[leaf] < 2 && ++count[leaf] == 2)
      target[leaf] = std::max(target[leaf], x.Cell(leaf).level + 1);
  }
  const int global = LevelFor(x, f.sizing.global);
  for (std::size_t n = 0; n < x.Count(); ++n) {
    grid::GridCell c = x.Cell(n);
    int t = std::max(target[n], global);
    for (const SizingBox& b : f.sizing.boxes) {
      Box3 box = x.CellBox(c);
      bool overlap = true;
      for (int a = 0; a < 3; ++a)
        overlap =
            overlap && box.min[a] <= b.box.max[a] && b.box.min[a] <= box.max[a];
      if (overlap) t = std::max(t, LevelFor(x, b.size));
    }
    target[n] = std::clamp(t, static_cast<int>(c.level),
                           std::max<int>(c.level, f.max_level));
  }
  return target;
}

namespace {

template <typename... Args>
void Appendf(std::string* out, const char* fmt, Args... args) {
  char buf[160];
  int n = std::snprintf(buf, sizeof buf, fmt, args...);
  if (n > 0) out->append(buf, std::min<std::size_t>(n, sizeof buf - 1));
}

/** The cell faces (VTK_HEXAHEDRON corner numbering) as quads of corner offsets.
 */
constexpr int kFaces[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                              {1, 2, 6, 5}, {2, 3, 7, 6}, {3, 0, 4, 7}};

}  // namespace

namespace {

/** Source points, samples, then 8 corners per written cell. */
void AppendPoints(const RefinementField& f, const LeafIndex& x,
                  const grid::Grid* grid, const std::vector<uint32_t>& cells,
                  std::string* out) {
  const std::size_t ns = f.source_points.size() / 3,
                    nk = f.sample_thickness.size();
  Appendf(out, "POINTS %zu double\n", ns + nk + 8 * cells.size());
  for (std::size_t s = 0; s < 3 * ns; s += 3)
    Appendf(out, "%.10g %.10g %.10g\n", f.source_points[s],
            f.source_points[s + 1], f.source_points[s + 2]);
  for (std::size_t k = 0; k < 3 * nk; k += 3)
    Appendf(out, "%.10g %.10g %.10g\n", f.sample_points[k],
            f.sample_points[k + 1], f.sample_points[k + 2]);
  for (uint32_t n : cells) {
    Box3 b = x.CellBox(grid->cells[n]);
    for (int c = 0; c < 8; ++c) {
      int bx = ((c + 1) / 2) % 2, by = (c / 2) % 2,
          bz = c / 4;  // VTK hexahedron corners
      Appendf(out, "%.10g %.10g %.10g\n", bx ? b.max[0] : b.min[0],
              by ? b.max[1] : b.min[1], bz ? b.max[2] : b.min[2]);
    }
  }
  Appendf(out, "VERTICES %zu %zu\n", ns + nk, 2 * (ns + nk));
  for (std::size_t v = 0; v < ns + nk; ++v) Appendf(out, "1 %zu\n", v);
  Appendf(out, "POLYGONS %zu %zu\n", 6 * cells.size(), 30 * cells.size());
  for (std::size_t i = 0; i < cells.size(); ++i) {
    std::size_t base = ns + nk + 8 * i;
    for (const auto& q : kFaces)
      Appendf(out, "4 %zu %zu %zu %zu\n", base + q[0], base + q[1], base + q[2],
              base + q[3]);
  }
}

/** The FIELD block: kind, thickness, target_level, level. */
void AppendArrays(const RefinementField& f, const grid::Grid* grid,
                  const std::vector<uint32_t>& cells,
                  const std::vector<int>& target, std::string* out) {
  const std::size_t ns = f.source_points.size() / 3,
                    nk = f.sample_thickness.size();
  const std::size_t total = ns + nk + 6 * cells.size();
  Appendf(out, "CELL_DATA %zu\nFIELD FieldData 4\nkind 1 %zu int\n", total,
          total);
  for (std::size_t i = 0; i < total; ++i)
    *out += i < ns ? "0\n" : i < ns + nk ? "1\n" : "2\n";
  Appendf(out, "thickness 1 %zu float\n", total);
  for (std::size_t i = 0; i < total; ++i) {
    double t = i >= ns && i < ns + nk ? f.sample_thickness[i - ns] : -1.0;
    Appendf(out, "%.7g\n", std::isfinite(t) ? t : -1.0);
  }
  for (int pass = 0; pass < 2; ++pass) {
    Appendf(out, "%s 1 %zu int\n", pass == 0 ? "target_level" : "level", total);
    for (std::size_t i = 0; i < total; ++i) {
      long v = -1;
      if (i >= ns + nk) {
        uint32_t n = cells[(i - ns - nk) / 6];
        v = pass == 0 ? target[n] : grid->cells[n].level;
      }
      Appendf(out, "%ld\n", v);
    }
  }
}

}  // namespace

std::string FieldVtk(const RefinementField& f, const grid::Grid* grid) {
  std::vector<uint32_t> cells;
  std::vector<int> target;
  LeafIndex x = grid ? LeafIndex::Of(*grid) : LeafIndex{};
  if (grid) {
    target = TargetLevels(f, *grid);
    bool all = grid->cells.size() <= 20000;
    for (uint32_t n = 0; n < grid->cells.size(); ++n)
      if (all || target[n] > grid->cells[n].level) cells.push_back(n);
  }
  std::string out =
      "# vtk DataFile Version 3.0\nhexmesh refinement field\nASCII\n";
  out += "DATASET POLYDATA\n";
  AppendPoints(f, x, grid, cells, &out);
  AppendArrays(f, grid, cells, target, &out);
  return out;
}

}  // namespace hex::field
