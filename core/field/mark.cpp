// Marking grid cells with the refinement field (paper section 2.2: curvature,
// thickness and the sizing extension) and choosing the level of a uniform grid.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "core/field/field.h"
#include "core/field/leaf_index.h"

namespace hex::field {
namespace {

using internal::LeafIndex;
using internal::Vec3;

constexpr uint8_t kCurvature = kMarkedByCurvature,
                  kThickness = kMarkedByThickness, kSizing = kMarkedBySizing;

bool Overlap(const Box3& a, const Box3& b) {
  for (int c = 0; c < 3; ++c)
    if (a.min[c] > b.max[c] || b.min[c] > a.max[c]) return false;
  return true;
}

/** Segment [p, q] against a closed box (slab clipping). */
bool SegmentHitsBox(const Vec3& p, const Vec3& q, const Box3& b) {
  double t0 = 0, t1 = 1;
  for (int a = 0; a < 3; ++a) {
    double d = q[a] - p[a];
    if (d == 0) {
      if (p[a] < b.min[a] || p[a] > b.max[a]) return false;
      continue;
    }
    double u = (b.min[a] - p[a]) / d, w = (b.max[a] - p[a]) / d;
    if (u > w) std::swap(u, w);
    t0 = std::max(t0, u);
    t1 = std::min(t1, w);
    if (t0 > t1) return false;
  }
  return true;
}

/** Per-leaf state of one marking pass. */
struct Pass {
  const RefinementField& field;
  const LeafIndex& index;
  const geometry::Bvh& bvh;
  const FieldOptions& o;
  std::vector<uint8_t>
      straddle;  ///< 1 when the leaf's closed box overlaps the surface
  std::vector<int8_t> inside;  ///< -1 unknown, else Inside(centre)
  std::vector<uint8_t> mark;   ///< kCurvature | kThickness | kSizing
  std::size_t straddling = 0;
  const FractionFn* progress = nullptr;
  bool cancelled = false;
  /// InteriorAt of cells that are not leaves, by packed (level, ijk).
  std::unordered_map<uint64_t, bool> virtual_interior;
  /// Packed (level, ijk) of every proper ancestor of a leaf, when the leaves
  /// are not one complete uniform grid (prunes FindStraddling's descent).
  std::unordered_set<uint64_t> ancestors;
  /// CL segments bucketed by level-0 cell (packed level-0 ijk -> segment ids).
  std::unordered_map<uint64_t, std::vector<uint32_t>> segment_buckets;
};

/** Buckets every CL segment into the level-0 cells its bounding box overlaps. */
void BucketSegments(Pass* p) {
  const std::vector<double>& s = p->field.curve_segments;
  const LeafIndex& x = p->index;
  const double h = x.CellSize(0);
  for (std::size_t e = 0; 6 * e + 5 < s.size(); ++e) {
    int64_t lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      double mn = std::min(s[6 * e + a], s[6 * e + 3 + a]), mx = std::max(s[6 * e + a], s[6 * e + 3 + a]);
      lo[a] = std::max<int64_t>(0, static_cast<int64_t>(std::floor((mn - x.Origin()[a]) / h)));
      hi[a] = std::min<int64_t>(x.Extent(0, a) - 1, static_cast<int64_t>(std::floor((mx - x.Origin()[a]) / h)));
    }
    for (int64_t k = lo[2]; k <= hi[2]; ++k)
      for (int64_t j = lo[1]; j <= hi[1]; ++j)
        for (int64_t i = lo[0]; i <= hi[0]; ++i)
          p->segment_buckets[LeafIndex::Key(0, i, j, k)].push_back(static_cast<uint32_t>(e));
  }
}

/** True when a CL segment passes within two cells (of c's size) of cell c: there the
 *  thickness rule cannot be met at any level (a wedge at a crease looks the same at every
 *  scale), so those cells are exempt from it. */
bool NearCrease(const Pass* p, const grid::GridCell& c) {
  if (p->segment_buckets.empty()) return false;
  const LeafIndex& x = p->index;
  Box3 b = x.CellBox(c);
  const double reach = 2 * x.CellSize(c.level), h0 = x.CellSize(0);
  for (int a = 0; a < 3; ++a) b.min[a] -= reach, b.max[a] += reach;
  int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max<int64_t>(0, static_cast<int64_t>(std::floor((b.min[a] - x.Origin()[a]) / h0)));
    hi[a] = std::min<int64_t>(x.Extent(0, a) - 1, static_cast<int64_t>(std::floor((b.max[a] - x.Origin()[a]) / h0)));
  }
  const std::vector<double>& s = p->field.curve_segments;
  for (int64_t k = lo[2]; k <= hi[2]; ++k)
    for (int64_t j = lo[1]; j <= hi[1]; ++j)
      for (int64_t i = lo[0]; i <= hi[0]; ++i) {
        auto it = p->segment_buckets.find(LeafIndex::Key(0, i, j, k));
        if (it == p->segment_buckets.end()) continue;
        for (uint32_t e : it->second)
          if (SegmentHitsBox({s[6 * e], s[6 * e + 1], s[6 * e + 2]},
                             {s[6 * e + 3], s[6 * e + 4], s[6 * e + 5]}, b))
            return true;
      }
  return false;
}

/** Fills p->ancestors unless the leaves form one complete uniform grid. */
void CollectAncestors(Pass* p) {
  const LeafIndex& x = p->index;
  if (x.IsCompleteUniform()) return;
  for (std::size_t n = 0; n < x.Count(); ++n) {
    grid::GridCell c = x.Cell(n);
    int64_t i = c.ijk[0], j = c.ijk[1], k = c.ijk[2];
    for (int m = c.level - 1; m >= 0; --m) {
      i /= 3, j /= 3, k /= 3;
      if (!p->ancestors.insert(LeafIndex::Key(m, i, j, k)).second) break;
    }
  }
}

/** Progress checkpoint: false (and cancelled set) when the caller said stop. */
bool Checkpoint(Pass* p, double fraction) {
  if (!p->cancelled && p->progress && *p->progress &&
      !(*p->progress)(fraction))
    p->cancelled = true;
  return !p->cancelled;
}

/** Straddle flags by descent from the level-0 cells, pruned where a region
 * misses. */
void FindStraddling(Pass* p, int level, int64_t i, int64_t j, int64_t k) {
  const LeafIndex& x = p->index;
  grid::GridCell c;
  c.ijk = {static_cast<int32_t>(i), static_cast<int32_t>(j),
           static_cast<int32_t>(k)};
  c.level = static_cast<uint8_t>(level);
  // Cheap lookups first: regions holding no leaf need no surface query.
  int64_t leaf = x.Find(level, i, j, k);
  if (leaf < 0 && (level >= x.MaxLevel() ||
                   (!p->ancestors.empty() &&
                    !p->ancestors.count(LeafIndex::Key(level, i, j, k)))))
    return;
  if (!p->bvh.BoxOverlapsAny(x.CellBox(c))) return;
  if (leaf >= 0) {
    p->straddle[leaf] = 1;
    ++p->straddling;
    return;
  }
  for (int64_t dk = 0; dk < 3; ++dk)
    for (int64_t dj = 0; dj < 3; ++dj)
      for (int64_t di = 0; di < 3; ++di)
        FindStraddling(p, level + 1, 3 * i + di, 3 * j + dj, 3 * k + dk);
}

/** Interior leaf: no surface overlap and centre inside (cached). */
bool Interior(Pass* p, int64_t leaf) {
  if (leaf < 0 || p->straddle[leaf]) return false;
  if (p->inside[leaf] < 0)
    p->inside[leaf] =
        p->bvh.Inside(p->index.Centre(p->index.Cell(leaf))) ? 1 : 0;
  return p->inside[leaf] == 1;
}

/** Interior test of the cell (level, ijk), which need not be a leaf: a leaf's
 * result is cached per leaf, any other cell's in a hash map. Cells outside the
 * grid are not interior. */
bool InteriorAt(Pass* p, int level, int64_t i, int64_t j, int64_t k) {
  const LeafIndex& x = p->index;
  if (i < 0 || j < 0 || k < 0 || i >= x.Extent(level, 0) ||
      j >= x.Extent(level, 1) || k >= x.Extent(level, 2))
    return false;
  int64_t leaf = x.Find(level, i, j, k);
  if (leaf >= 0) return Interior(p, leaf);
  auto [it, added] =
      p->virtual_interior.try_emplace(LeafIndex::Key(level, i, j, k), false);
  if (added) {
    grid::GridCell c;
    c.ijk = {static_cast<int32_t>(i), static_cast<int32_t>(j),
             static_cast<int32_t>(k)};
    c.level = static_cast<uint8_t>(level);
    it->second = !p->bvh.BoxOverlapsAny(x.CellBox(c)) && p->bvh.Inside(x.Centre(c));
  }
  return it->second;
}

/** True when a cell of c's own size sharing at least a corner with c is
 * interior. On a mixed grid that neighbour may be part of a coarser leaf or
 * refined further; the rule is about layers of the local cell size (the
 * transition templates later split coarse cells next to fine ones). */
bool TouchingInterior(Pass* p, const grid::GridCell& c) {
  for (int n = 0; n < 27; ++n) {
    if (n == 13) continue;
    if (InteriorAt(p, c.level, c.ijk[0] + n % 3 - 1, c.ijk[1] + (n / 3) % 3 - 1,
                   c.ijk[2] + n / 9 - 1))
      return true;
  }
  return false;
}

/** min_layers > 3: along one of the 26 directions, k - 2 interior cells of
 * c's size in a row. */
bool InteriorChain(Pass* p, const grid::GridCell& c) {
  for (int d = 0; d < 27; ++d) {
    int di = d % 3 - 1, dj = (d / 3) % 3 - 1, dk = d / 9 - 1;
    if (di == 0 && dj == 0 && dk == 0) continue;
    bool ok = true;
    for (int j = 1; ok && j <= p->o.min_layers - 2; ++j)
      ok = InteriorAt(p, c.level, c.ijk[0] + j * di, c.ijk[1] + j * dj,
                      c.ijk[2] + j * dk);
    if (ok) return true;
  }
  return false;
}

/** Thickness criterion on every straddling leaf below max_level that is not within two
 *  cells of a CL (NearCrease). */
void MarkThickness(Pass* p) {
  if (p->o.min_layers <= 2) return;
  const LeafIndex& x = p->index;
  BucketSegments(p);
  for (std::size_t n = 0; n < x.Count(); ++n) {
    if (n % 16384 == 0 && !Checkpoint(p, 0.5 + 0.4 * n / x.Count())) return;
    if (!p->straddle[n]) continue;
    grid::GridCell c = x.Cell(n);
    if (c.level >= p->o.max_level) continue;
    if (NearCrease(p, c)) continue;
    bool ok = false;
    if (p->o.min_layers == 3) {
      ok = TouchingInterior(p, c);
    } else {
      ok = InteriorChain(p, c);
    }
    if (!ok) p->mark[n] |= kThickness;
  }
}

/** Curvature criterion: leaves holding more than one source point. */
void MarkCurvature(Pass* p) {
  // A point counts for the leaf its floor lands in at that leaf's level, at
  // every level: so a leaf's count depends on its own cell only (a point on a
  // cell plane never moves between leaves with the rest of the grid).
  const LeafIndex& x = p->index;
  std::vector<uint8_t> count(x.Count(), 0);
  const std::vector<double>& sp = p->field.source_points;
  for (std::size_t s = 0; s + 2 < sp.size(); s += 3)
    for (int level = x.MinLevel(); level <= x.MaxLevel(); ++level) {
      int64_t leaf = x.FindAtLevel(level, {sp[s], sp[s + 1], sp[s + 2]});
      if (leaf < 0 || count[leaf] >= 2) continue;
      if (++count[leaf] == 2 && level < p->o.max_level) p->mark[leaf] |= kCurvature;
    }
}

/** Sizing: per-SF sizes on straddling leaves (triangles in the box). */
void MarkSurfaceSizing(Pass* p, double h_min_asked) {
  const SizingSpec& sz = p->field.sizing;
  if (sz.surfaces.empty()) return;
  std::vector<double> size_of;
  for (const SizingEntry& e : sz.surfaces) {
    if (e.id >= size_of.size())
      size_of.resize(e.id + 1, std::numeric_limits<double>::infinity());
    size_of[e.id] = std::min(size_of[e.id], e.size);
  }
  const LeafIndex& x = p->index;
  for (std::size_t n = 0; n < x.Count(); ++n) {
    if (!p->straddle[n] || (p->mark[n] & kSizing)) continue;
    grid::GridCell c = x.Cell(n);
    double h = x.CellSize(c.level);
    if (c.level >= p->o.max_level || h <= h_min_asked) continue;
    for (uint32_t t : p->bvh.BoxTriangles(x.CellBox(c))) {
      uint32_t sf = t < p->field.triangle_surface.size()
                        ? p->field.triangle_surface[t]
                        : 0;
      if (sf < size_of.size() && h > size_of[sf]) {
        p->mark[n] |= kSizing;
        break;
      }
    }
  }
}

/** Sizing: per-curve sizes, by walking the cells each segment's box covers. */
void MarkCurveSizing(Pass* p) {
  const RefinementField& f = p->field;
  const LeafIndex& x = p->index;
  for (const SizingEntry& e : f.sizing.curves) {
    for (std::size_t s = 0; s < f.segment_curve.size(); ++s) {
      if (f.segment_curve[s] != e.id) continue;
      Vec3 a = {f.curve_segments[6 * s], f.curve_segments[6 * s + 1],
                f.curve_segments[6 * s + 2]};
      Vec3 b = {f.curve_segments[6 * s + 3], f.curve_segments[6 * s + 4],
                f.curve_segments[6 * s + 5]};
      for (int l = x.MinLevel(); l <= x.MaxLevel() && l < p->o.max_level; ++l) {
        double h = x.CellSize(l);
        if (!x.HasLevel(l) || h <= e.size) continue;
        std::array<int64_t, 3> lo, hi;
        for (int c = 0; c < 3; ++c) {
          double org = x.Origin()[c];
          lo[c] = static_cast<int64_t>(
                      std::floor((std::min(a[c], b[c]) - org) / h)) -
                  1;
          hi[c] = static_cast<int64_t>(
                      std::floor((std::max(a[c], b[c]) - org) / h)) +
                  1;
        }
        for (int64_t k = lo[2]; k <= hi[2]; ++k)
          for (int64_t j = lo[1]; j <= hi[1]; ++j)
            for (int64_t i = lo[0]; i <= hi[0]; ++i) {
              int64_t leaf = x.Find(l, i, j, k);
              if (leaf >= 0 && SegmentHitsBox(a, b, x.CellBox(x.Cell(leaf))))
                p->mark[leaf] |= kSizing;
            }
      }
    }
  }
}

/** Sizing: global size and boxes, then per-SF and per-curve sizes. */
void MarkSizing(Pass* p) {
  const SizingSpec& sz = p->field.sizing;
  if (sz.Empty()) return;
  const LeafIndex& x = p->index;
  const double slack = 1 + 1e-9;
  for (std::size_t n = 0; n < x.Count(); ++n) {
    grid::GridCell c = x.Cell(n);
    if (c.level >= p->o.max_level) continue;
    double h = x.CellSize(c.level) / slack;
    bool want = sz.global > 0 && h > sz.global;
    for (std::size_t b = 0; !want && b < sz.boxes.size(); ++b)
      want = h > sz.boxes[b].size && Overlap(x.CellBox(c), sz.boxes[b].box);
    if (want) p->mark[n] |= kSizing;
  }
  double smallest = std::numeric_limits<double>::infinity();
  for (const SizingEntry& e : sz.surfaces)
    smallest = std::min(smallest, e.size);
  MarkSurfaceSizing(p, smallest * slack);
  MarkCurveSizing(p);
}

/** All criteria over one indexed grid. */
MarkResult Mark(const RefinementField& field, const LeafIndex& index,
                const geometry::Bvh& bvh, const FieldOptions& o,
                const FractionFn& progress) {
  Pass p{field, index, bvh, o, {}, {}, {}, 0, &progress, false, {}, {}};
  CollectAncestors(&p);
  const std::size_t n = index.Count();
  p.straddle.assign(n, 0);
  p.inside.assign(n, -1);
  p.mark.assign(n, 0);
  const int l0 = 0;
  const int64_t nk = index.Extent(l0, 2);
  for (int64_t k = 0; k < nk && Checkpoint(&p, 0.5 * k / nk); ++k)
    for (int64_t j = 0; j < index.Extent(l0, 1); ++j)
      for (int64_t i = 0; i < index.Extent(l0, 0); ++i)
        FindStraddling(&p, l0, i, j, k);
  if (!p.cancelled) MarkCurvature(&p);
  if (!p.cancelled) MarkThickness(&p);
  if (!p.cancelled) MarkSizing(&p);
  MarkResult r;
  if (p.cancelled) {
    r.status = Status::kCancelled;
    return r;
  }
  r.straddling = p.straddling;
  for (std::size_t c = 0; c < n; ++c) {
    if (!p.mark[c]) continue;
    r.cells.push_back(static_cast<uint32_t>(c));
    r.why.push_back(p.mark[c]);
    r.curvature += (p.mark[c] & kCurvature) != 0;
    r.thickness += (p.mark[c] & kThickness) != 0;
    r.sizing += (p.mark[c] & kSizing) != 0;
  }
  r.ratio = n ? static_cast<double>(r.cells.size()) / n : 0;
  return r;
}

}  // namespace

MarkResult MarkCells(const RefinementField& field, const grid::Grid& grid,
                     const geometry::Bvh& bvh, const FieldOptions& o,
                     const FractionFn& progress) {
  return Mark(field, LeafIndex::Of(grid), bvh, o, progress);
}

namespace {

/** Smallest level whose cell edge is <= size (capped at 30). */
int LevelForSize(double coarse_size, double size) {
  if (!(size > 0) || !std::isfinite(size)) return 0;
  int l = 0;
  while (l < 30 && coarse_size / LeafIndex::Pow3(l) > size * (1 + 1e-9)) ++l;
  return l;
}

/** Fraction of the uniform level-L cells holding more than one source point. */
double CurvatureRatio(const RefinementField& field, const grid::Grid& coarse,
                      int level) {
  LeafIndex x = LeafIndex::Uniform(coarse, level);
  std::vector<int64_t> cells;
  const std::vector<double>& sp = field.source_points;
  for (std::size_t s = 0; s + 2 < sp.size(); s += 3)
    cells.push_back(x.FindContaining({sp[s], sp[s + 1], sp[s + 2]}));
  std::sort(cells.begin(), cells.end());
  std::size_t crowded = 0;
  for (std::size_t i = 1; i < cells.size(); ++i)
    crowded += cells[i] >= 0 && cells[i] == cells[i - 1] &&
               (i < 2 || cells[i - 1] != cells[i - 2]);
  return x.Count() ? static_cast<double>(crowded) / x.Count() : 0;
}

/** The first guess: thickness, global size and source binning. */
int GuessLevel(const RefinementField& field, const grid::Grid& coarse,
               const FieldOptions& o, int cap) {
  int guess = 0;
  if (o.min_layers >= 3 && std::isfinite(field.thickness_estimate))
    guess = LevelForSize(coarse.coarse_size,
                         field.thickness_estimate / o.min_layers);
  if (field.sizing.global > 0)
    guess =
        std::max(guess, LevelForSize(coarse.coarse_size, field.sizing.global));
  int curvature = 0;
  while (curvature < cap && curvature < o.max_level &&
         CurvatureRatio(field, coarse, curvature) >= o.alpha)
    ++curvature;
  return std::min(std::max(guess, curvature), cap);
}

/** The warning when no level within the caps meets the criteria. */
Warning CapWarning(int level, const MarkResult& m, const FieldOptions& o,
                   bool by_budget) {
  std::string why = "refinement criteria not met at level " +
                    std::to_string(level) + ": marked ratio " +
                    std::to_string(m.ratio) + ", " +
                    std::to_string(m.thickness) + " cells too thin for " +
                    std::to_string(o.min_layers) + " layers";
  if (by_budget)
    return {"max_cells", why + "; level " + std::to_string(level + 1) +
                             " would exceed --max-cells"};
  return {"max_level", why + "; --max-level is " + std::to_string(o.max_level)};
}

}  // namespace

LevelChoice ChooseUniformLevel(const RefinementField& field,
                               const grid::Grid& coarse,
                               const geometry::Bvh& bvh,
                               const FieldOptions& o,
                               const FractionFn& progress) {
  LevelChoice choice;
  const int max_level = std::max(0, o.max_level);
  auto cells_at = [&](int level) {
    double f = static_cast<double>(LeafIndex::Pow3(level));
    return coarse.dims[0] * f * coarse.dims[1] * f * coarse.dims[2] * f;
  };
  int cap = 0;
  while (cap < max_level && cells_at(cap + 1) <= o.max_cells) ++cap;
  if (cells_at(0) > o.max_cells)
    choice.warnings.push_back(
        {"max_cells", "even the coarse grid has " +
                          std::to_string(static_cast<long long>(cells_at(0))) +
                          " cells, over --max-cells"});
  // Cells at max_level are never marked for refinement, but the choice needs to
  // know whether the criteria hold there too.
  FieldOptions unlimited = o;
  unlimited.max_level = 1 << 20;
  int tried = 0;
  auto evaluate = [&](int level) {
    FractionFn step;
    if (progress)
      step = [&progress, k = tried](double f) {
        return progress(1.0 - 1.0 / (1.0 + k + f));
      };
    ++tried;
    MarkResult m = Mark(field, LeafIndex::Uniform(coarse, level), bvh,
                        unlimited, step);
    if (m.status != Status::kOk) choice.status = m.status;
    return std::make_pair(
        m.ratio < o.alpha && (!o.strict_thickness || m.thickness == 0), m);
  };
  int level = GuessLevel(field, coarse, o, cap);
  auto [pass, m] = evaluate(level);
  while (pass && level > 0 && choice.status == Status::kOk) {
    auto [lower_pass, lower] = evaluate(level - 1);
    if (!lower_pass) break;
    --level;
    m = lower;
  }
  while (!pass && level < cap && choice.status == Status::kOk) {
    ++level;
    std::tie(pass, m) = evaluate(level);
  }
  if (choice.status != Status::kOk) return choice;
  choice.level = level;
  choice.ratio = m.ratio;
  choice.thickness = m.thickness;
  if (!pass)
    choice.warnings.push_back(CapWarning(level, m, o, cap < max_level));
  return choice;
}

}  // namespace hex::field
